/// \file module.cpp
/// latentctl._core: the compiled core. Users import `latentctl`, which re-exports what they need.

#include <pybind11/pybind11.h>

#include "latentctl/parallel.hpp"

namespace py = pybind11;

namespace latentctl::bind {
void exposeRobotModel(py::module_& m);
void exposeStability(py::module_& m);
void exposeNetwork(py::module_& m);
}

PYBIND11_MODULE(_core, m) {
  m.doc() = "latentctl C++ core: robot model, kinematics and statics of quadrupeds (base frame, SI units).";
  m.attr("__version__") = LATENTCTL_VERSION;
  m.def("num_threads", &latentctl::numThreads, "Number of threads used by batch calls.");
  m.def("set_num_threads", &latentctl::setNumThreads, py::arg("n"),
        "Set the number of threads used by batch calls (0 = all hardware threads).");
  latentctl::bind::exposeRobotModel(m);
  latentctl::bind::exposeStability(m);
  latentctl::bind::exposeNetwork(m);
}
