#pragma once
/// \file common.hpp
/// Shared helpers of the bindings: checked conversion of NumPy arrays to single states or batches.
/// Every check raises ValueError with the argument's name, the shape received and the shape expected.

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cmath>
#include <initializer_list>
#include <sstream>
#include <string>
#include <vector>

namespace latentctl::bind {

namespace py = pybind11;
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

inline std::string shapeString(const py::array& a) {
  std::ostringstream s;
  s << "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s << (i ? ", " : "") << a.shape(i);
  s << (a.ndim() == 1 ? ",)" : ")");
  return s.str();
}

inline std::string shapeString(const std::vector<py::ssize_t>& shape) {
  std::ostringstream s;
  s << "(";
  for (size_t i = 0; i < shape.size(); ++i) s << (i ? ", " : "") << shape[i];
  s << (shape.size() == 1 ? ",)" : ")");
  return s.str();
}

/// "(12,) or (N, 12)" for item shape {12}.
inline std::string expectedShapes(const std::vector<py::ssize_t>& item) {
  std::vector<py::ssize_t> batch{-1};
  batch.insert(batch.end(), item.begin(), item.end());
  std::string b = shapeString(batch);
  return shapeString(item) + " or (N" + b.substr(b.find(','));
}

/// An array handle that holds nothing yet. A default-constructed py::array_t is a new empty NumPy array: two
/// heap allocations and a Python object, a sizeable share of a single call that then replaces it.
template <typename A>
A unset() {
  return py::reinterpret_steal<A>(py::handle());
}

/// A C-contiguous float64 view of an argument that is either one item of shape `item` or a batch of
/// shape (N, *item). `batched` tells which, `n` is N (1 for a single item).
struct Batch {
  Array array = unset<Array>();
  bool batched = false;
  py::ssize_t n = 1;
  const double* data() const { return array.data(); }
};

/// Convert `obj` to a Batch, checking shape and finiteness. \throws py::value_error
inline Batch asBatch(const py::handle& obj, const char* name, std::initializer_list<py::ssize_t> item_shape) {
  const auto item = [&] { return std::vector<py::ssize_t>(item_shape); };  // made for an error message only
  Array a = unset<Array>();
  if (Array::check_(obj)) {  // already a C-contiguous float64 array (the common case): borrowed, not converted
    a = py::reinterpret_borrow<Array>(obj);
  } else {
    // Complex values would be cast to their real part with only NumPy's warning.
    if (const py::array raw = py::array::ensure(obj); raw && raw.dtype().kind() == 'c')
      throw py::value_error(std::string(name) + ": expected real values, got the complex dtype '" +
                            std::string(py::str(raw.dtype())) + "'");
    try {
      a = py::cast<Array>(obj);
    } catch (const py::cast_error&) {
      throw py::value_error(std::string(name) + ": expected an array of floats with shape " + expectedShapes(item()));
    } catch (const py::error_already_set&) {
      throw py::value_error(std::string(name) + ": expected an array of floats with shape " + expectedShapes(item()));
    }
  }
  Batch b;
  const auto nd = static_cast<py::ssize_t>(item_shape.size());
  if (a.ndim() == nd) {
    b.batched = false;
  } else if (a.ndim() == nd + 1) {
    b.batched = true;
  } else {
    throw py::value_error(std::string(name) + ": expected shape " + expectedShapes(item()) + ", got " + shapeString(a));
  }
  for (py::ssize_t k = 0; k < nd; ++k) {
    if (a.shape(k + (b.batched ? 1 : 0)) != item_shape.begin()[k]) {
      throw py::value_error(std::string(name) + ": expected shape " + expectedShapes(item()) + ", got " + shapeString(a));
    }
  }
  b.n = b.batched ? a.shape(0) : 1;
  const double* p = a.data();
  for (py::ssize_t i = 0; i < a.size(); ++i) {
    if (!std::isfinite(p[i])) {
      throw py::value_error(std::string(name) + ": contains NaN or infinite values (first at flat index " +
                            std::to_string(i) + ")");
    }
  }
  b.array = std::move(a);
  return b;
}

/// Check that batch sizes agree, where both are batched. Returns the common N.
inline py::ssize_t commonSize(const Batch& a, const char* an, const Batch& b, const char* bn) {
  if (a.batched && b.batched && a.n != b.n)
    throw py::value_error(std::string("batch sizes differ: ") + an + " has " + std::to_string(a.n) + " rows, " + bn +
                          " has " + std::to_string(b.n));
  return a.batched ? a.n : b.n;
}

/// Allocate the result: shape `item` for a single state, (N, *item) for a batch.
inline Array makeResult(bool batched, py::ssize_t n, const std::vector<py::ssize_t>& item) {
  std::vector<py::ssize_t> shape;
  if (batched) shape.push_back(n);
  shape.insert(shape.end(), item.begin(), item.end());
  return Array(shape);
}

}  // namespace latentctl::bind
