/// \file expose_network.cpp
/// Bindings of network.hpp: the learned stability oracle without torch.

#include <pybind11/eigen.h>
#include <pybind11/stl.h>

#include "common.hpp"
#include "latentctl/network.hpp"

namespace latentctl::bind {

namespace {
/// A str or os.PathLike path as a string (os.fspath); bytes and other objects raise TypeError.
std::string fsPath(const py::object& path) {
  const py::object p = py::module_::import("os").attr("fspath")(path);
  if (!py::isinstance<py::str>(p)) throw py::type_error("path: expected str or os.PathLike of str");
  return py::cast<std::string>(p);
}
}  // namespace

void exposeNetwork(py::module_& m) {
  using FArray = py::array_t<float, py::array::c_style | py::array::forcecast>;
  py::class_<NetworkOracle>(m, "NetworkOracle", R"doc(
The learned stability oracle in C++ (Eigen, float32): standardise x, a chain of dense layers (ELU), one
logit, sigmoid. Build it from a trained run with `latentctl.export_network(run)` or load an exported file.
)doc")
      .def(py::init([](const std::vector<std::tuple<Eigen::MatrixXf, Eigen::VectorXf, bool>>& layers,
                       const Eigen::VectorXf& mean, const Eigen::VectorXf& std) {
             std::vector<DenseLayer> ls;
             for (const auto& [w, b, elu] : layers) ls.push_back({w, b, elu});
             return NetworkOracle(std::move(ls), mean, std);  // std::invalid_argument reaches Python as ValueError
           }),
           py::arg("layers"), py::arg("mean"), py::arg("std"),
           "layers: [(weight (out, in), bias (out,), elu: bool)], the last giving one logit; mean, std (in,).")
      .def_static("load", [](const py::object& path) { return NetworkOracle::load(fsPath(path)); }, py::arg("path"),
                  "Read a file written by `save` / `latentctl export` (str or os.PathLike).")
      .def("save", [](const NetworkOracle& o, const py::object& path) { o.save(fsPath(path)); }, py::arg("path"),
           "Write the network (str or os.PathLike); `latentctl.export_network` writes atomically.")
      .def_property_readonly("input_dim", &NetworkOracle::inputDim)
      .def_property_readonly("num_layers", [](const NetworkOracle& o) { return o.layers().size(); })
      .def("probabilities", [](const NetworkOracle& o, const py::handle& x_obj) {
             // float32 end to end (torch's precision): one cast of the input, no float64 detour.
             FArray xf = unset<FArray>();
             try {  // a C-contiguous float32 array (the common case) is borrowed, not converted
               xf = FArray::check_(x_obj) ? py::reinterpret_borrow<FArray>(x_obj) : py::cast<FArray>(x_obj);
             } catch (const std::exception&) {
               throw py::value_error("x: expected an array of floats with shape " + expectedShapes({o.inputDim()}));
             }
             const bool batched = xf.ndim() == 2;
             if (!(xf.ndim() == 1 || batched) || xf.shape(xf.ndim() - 1) != o.inputDim())
               throw py::value_error("x: expected shape " + expectedShapes({o.inputDim()}) + ", got " + shapeString(xf));
             const py::ssize_t n = batched ? xf.shape(0) : 1;
             const float* xp = xf.data();
             for (py::ssize_t i = 0; i < xf.size(); ++i)
               if (!std::isfinite(xp[i])) throw py::value_error("x: contains NaN or infinite values");
             if (!batched) {  // one state: no output array, and the GIL kept (the call is a few microseconds)
               float p = 0.0f;
               o.probabilities(xp, 1, &p);
               return py::object(py::float_(p));
             }
             FArray out(std::vector<py::ssize_t>{n});
             float* op = out.mutable_data();
             {
               py::gil_scoped_release release;
               o.probabilities(xp, n, op);
             }
             return py::object(out);
           }, py::arg("x"),
           "Stability probability: x (d,) -> float, x (N, d) -> (N,) float32 (GIL released, threads).");
}

}  // namespace latentctl::bind
