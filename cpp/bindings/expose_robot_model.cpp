/// \file expose_robot_model.cpp
/// Bindings of robot_model.hpp, kinematics.hpp and dynamics.hpp. Every kinematic function takes one state (q of shape
/// (nq,)) or a batch (N, nq); batches release the GIL and run on latentctl's threads.

#include <pybind11/eigen.h>
#include <pybind11/stl.h>

#include "common.hpp"
#include "latentctl/dynamics.hpp"
#include "latentctl/kinematics.hpp"
#include "latentctl/parallel.hpp"
#include "latentctl/batch.hpp"

namespace latentctl::bind {
namespace {

using Eigen::Map;
using Eigen::VectorXd;

/// States per thread below which a batch of kinematics stays on one thread: a state's forward kinematics
/// costs about 0.5 us and starting a thread tens of microseconds on the 2-core machines (200 states took 308 us
/// on two threads against 109 us on one).
constexpr long kKinematicsChunk = 512;

/// The core's forEachState, without the GIL; `min_chunk` states at least per thread.
template <class F>
void releasedForEachState(const RobotModel& model, py::ssize_t n, F&& f, long min_chunk = kKinematicsChunk) {
  py::gil_scoped_release release;
  latentctl::forEachState(model, n, std::forward<F>(f), min_chunk);
}

Array footPositions(const RobotModel& model, const py::handle& q_obj) {
  const int nq = model.nq();
  const Batch q = asBatch(q_obj, "q", {nq});
  Array out = makeResult(q.batched, q.n, {kNumLegs, 3});
  double* o = out.mutable_data();
  const double* qd = q.data();
  releasedForEachState(model, q.n, [&](KinematicsData& d, long i) {
    forwardKinematics(model, d, Map<const VectorXd>(qd + i * nq, nq));
    Map<Matrix43>(o + i * 3 * kNumLegs) = d.feet;
  });
  return out;
}

Array centerOfMass(const RobotModel& model, const py::handle& q_obj) {
  const int nq = model.nq();
  const Batch q = asBatch(q_obj, "q", {nq});
  Array out = makeResult(q.batched, q.n, {3});
  double* o = out.mutable_data();
  const double* qd = q.data();
  releasedForEachState(model, q.n, [&](KinematicsData& d, long i) {
    forwardKinematics(model, d, Map<const VectorXd>(qd + i * nq, nq));
    Map<Eigen::Vector3d>(o + 3 * i) = latentctl::centerOfMass(model, d);
  });
  return out;
}

Array footJacobians(const RobotModel& model, const py::handle& q_obj) {
  const int nq = model.nq();
  const Batch q = asBatch(q_obj, "q", {nq});
  Array out = makeResult(q.batched, q.n, {kNumLegs, 3, nq});
  double* o = out.mutable_data();
  const double* qd = q.data();
  using RowMat = Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::RowMajor>;
  releasedForEachState(model, q.n, [&](KinematicsData& d, long i) {
    forwardKinematics(model, d, Map<const VectorXd>(qd + i * nq, nq));
    for (int f = 0; f < kNumLegs; ++f)
      Map<RowMat>(o + (i * kNumLegs + f) * 3 * nq, 3, nq) = footJacobian(model, d, f);
  });
  return out;
}

Array comJacobian(const RobotModel& model, const py::handle& q_obj) {
  const int nq = model.nq();
  const Batch q = asBatch(q_obj, "q", {nq});
  Array out = makeResult(q.batched, q.n, {3, nq});
  double* o = out.mutable_data();
  const double* qd = q.data();
  using RowMat = Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::RowMajor>;
  releasedForEachState(model, q.n, [&](KinematicsData& d, long i) {
    forwardKinematics(model, d, Map<const VectorXd>(qd + i * nq, nq));
    latentctl::centerOfMass(model, d);
    Map<RowMat>(o + i * 3 * nq, 3, nq) = latentctl::comJacobian(model, d);
  });
  return out;
}

Array gravityTorques(const RobotModel& model, const py::handle& q_obj, const py::handle& g_obj) {
  const int nq = model.nq();
  const Batch q = asBatch(q_obj, "q", {nq});
  const Batch g = asBatch(g_obj, "g_b", {3});
  const py::ssize_t n = commonSize(q, "q", g, "g_b");
  Array out = makeResult(q.batched || g.batched, n, {nq});
  double* o = out.mutable_data();
  const double *qd = q.data(), *gd = g.data();
  const bool qb = q.batched, gb = g.batched;
  releasedForEachState(model, n, [&](KinematicsData& d, long i) {
    forwardKinematics(model, d, Map<const VectorXd>(qd + (qb ? i : 0) * nq, nq));
    latentctl::centerOfMass(model, d);
    Map<VectorXd>(o + i * nq, nq) = latentctl::gravityTorques(model, d, Map<const Eigen::Vector3d>(gd + (gb ? 3 * i : 0)));
  });
  return out;
}

/// `f(data, i)` for every state i < n with one DynamicsData per thread, without the GIL.
template <class F>
void releasedForEachDynamics(const RobotModel& model, py::ssize_t n, F&& f) {
  py::gil_scoped_release release;
  latentctl::parallelFor(n, [&](long begin, long end) {
    DynamicsData data(model);
    for (long i = begin; i < end; ++i) f(data, i);
  }, kKinematicsChunk);
}

/// The rows of one argument that is a single item or a batch of n: row i (row 0 when single).
struct RowsOf {
  const double* data;
  long stride;
  bool batched;
  const double* operator()(long i) const { return data + (batched ? i * stride : 0); }
};

Array inverseDynamics(const RobotModel& model, const py::handle& q_obj, const py::handle& v_obj,
                      const py::handle& a_obj, const py::handle& g_obj) {
  const int nq = model.nq(), nv = 6 + nq;
  const Batch q = asBatch(q_obj, "q", {nq}), v = asBatch(v_obj, "v", {nv}), g = asBatch(g_obj, "g_b", {3});
  const bool with_a = !a_obj.is_none();
  const Batch a = with_a ? asBatch(a_obj, "a", {nv}) : Batch();
  // one state, or N: every batched argument has the same N, the others are shared by all rows
  const std::vector<std::pair<const Batch*, const char*>> args{{&q, "q"}, {&v, "v"}, {&g, "g_b"}, {&a, "a"}};
  py::ssize_t n = 1;
  for (const auto& [b, name] : args)
    if (b->batched) n = b->n;
  for (const auto& [b, name] : args)
    if (b->batched && b->n != n)
      throw py::value_error(std::string("batch sizes differ: ") + name + " has " + std::to_string(b->n) + " rows, "
                            "another argument " + std::to_string(n));
  const bool batched = q.batched || v.batched || g.batched || (with_a && a.batched);
  Array out = makeResult(batched, n, {nv});
  double* o = out.mutable_data();
  const RowsOf qr{q.data(), nq, q.batched}, vr{v.data(), nv, v.batched}, gr{g.data(), 3, g.batched};
  const RowsOf ar{with_a ? a.data() : nullptr, nv, with_a && a.batched};
  const VectorXd zero = VectorXd::Zero(nv);
  releasedForEachDynamics(model, n, [&](DynamicsData& d, long i) {
    Map<VectorXd>(o + i * nv, nv) = rnea(model, d, Map<const VectorXd>(qr(i), nq), Map<const VectorXd>(vr(i), nv),
                                         with_a ? Map<const VectorXd>(ar(i), nv) : Map<const VectorXd>(zero.data(), nv),
                                         Map<const Eigen::Vector3d>(gr(i)));
  });
  return out;
}

Array massMatrix(const RobotModel& model, const py::handle& q_obj) {
  const int nq = model.nq(), nv = 6 + nq;
  const Batch q = asBatch(q_obj, "q", {nq});
  Array out = makeResult(q.batched, q.n, {nv, nv});
  double* o = out.mutable_data();
  const double* qd = q.data();
  releasedForEachDynamics(model, q.n, [&](DynamicsData& d, long i) {
    Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(o + i * nv * nv, nv, nv) =
        latentctl::massMatrix(model, d, Map<const VectorXd>(qd + i * nq, nq));
  });
  return out;
}

/// One state's tau and its partial derivatives (dynamics.hpp, rneaDerivatives).
py::tuple rneaDerivatives(const RobotModel& model, const py::handle& q_obj, const py::handle& v_obj,
                          const py::handle& a_obj, const py::handle& g_obj) {
  const int nq = model.nq(), nv = 6 + nq;
  const Batch q = asBatch(q_obj, "q", {nq}), v = asBatch(v_obj, "v", {nv}), a = asBatch(a_obj, "a", {nv}),
              g = asBatch(g_obj, "g_b", {3});
  if (q.batched || v.batched || a.batched || g.batched) throw py::value_error("rnea_derivatives takes one state");
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const RneaDerivatives d = latentctl::rneaDerivatives(model, Map<const VectorXd>(q.data(), nq), Map<const VectorXd>(v.data(), nv),
                                                       Map<const VectorXd>(a.data(), nv), Map<const Eigen::Vector3d>(g.data()));
  return py::make_tuple(d.tau, RowMajor(d.dq), RowMajor(d.dv), RowMajor(d.da));
}

Array centroidalMotion(const RobotModel& model, const py::handle& q_obj, const py::handle& cdd_obj,
                       const py::handle& ldot_obj) {
  const int nq = model.nq(), nv = 6 + nq;
  const Batch q = asBatch(q_obj, "q", {nq}), cdd = asBatch(cdd_obj, "com_acceleration", {3});
  const Batch ldot = ldot_obj.is_none() ? Batch() : asBatch(ldot_obj, "angular_momentum_rate", {3});
  const bool has_ldot = !ldot_obj.is_none();
  py::ssize_t n = q.n;
  for (const auto& [b, name] : {std::pair{&cdd, "com_acceleration"}, std::pair{&ldot, "angular_momentum_rate"}})
    if (b->batched) {
      if (q.batched && b->n != q.n)
        throw py::value_error(std::string("batch sizes differ: ") + name + " has " + std::to_string(b->n) +
                              " rows, q has " + std::to_string(q.n));
      n = b->n;
    }
  const bool batched = q.batched || cdd.batched || (has_ldot && ldot.batched);
  Array out = makeResult(batched, n, {nv});
  double* o = out.mutable_data();
  const RowsOf qr{q.data(), nq, q.batched}, cr{cdd.data(), 3, cdd.batched};
  const RowsOf lr{has_ldot ? ldot.data() : nullptr, 3, has_ldot && ldot.batched};
  releasedForEachDynamics(model, n, [&](DynamicsData& d, long i) {
    const Eigen::Vector3d l = has_ldot ? Eigen::Vector3d(Map<const Eigen::Vector3d>(lr(i))) : Eigen::Vector3d::Zero();
    Map<VectorXd>(o + i * nv, nv) =
        latentctl::centroidalMotion(model, d, Map<const VectorXd>(qr(i), nq), Map<const Eigen::Vector3d>(cr(i)), l).a;
  });
  return out;
}

py::tuple inverseKinematics(const RobotModel& model, const py::handle& feet_obj, const py::handle& seed_obj,
                            double tolerance, int max_iterations) {
  if (!model.hasLegStructure())
    throw py::value_error("inverse kinematics needs four legs of three joints each; robot '" + model.name() +
                          "' does not have them");
  if (!(tolerance > 0.0)) throw py::value_error("tolerance must be positive [m]");
  if (max_iterations < 1) throw py::value_error("max_iterations must be at least 1");
  const int nq = model.nq();
  const Batch feet = asBatch(feet_obj, "feet", {kNumLegs, 3});
  Batch seed;
  if (seed_obj.is_none()) {
    const auto& refs = model.referenceConfigurations();
    const auto it = refs.find("standing");
    const VectorXd s = it != refs.end() ? it->second : VectorXd::Zero(nq);
    seed = asBatch(py::cast(s), "q_seed", {nq});
  } else {
    seed = asBatch(seed_obj, "q_seed", {nq});
  }
  const py::ssize_t n = commonSize(feet, "feet", seed, "q_seed");
  const bool batched = feet.batched || seed.batched;
  Array q_out = makeResult(batched, n, {nq});
  Array res_out = makeResult(batched, n, {kNumLegs});
  py::array_t<bool> ok_out(batched ? std::vector<py::ssize_t>{n, kNumLegs} : std::vector<py::ssize_t>{kNumLegs});
  double *qo = q_out.mutable_data(), *ro = res_out.mutable_data();
  bool* oo = ok_out.mutable_data();
  const double *fd = feet.data(), *sd = seed.data();
  const bool fb = feet.batched, sb = seed.batched;
  IkOptions options;
  options.tolerance = tolerance;
  options.max_iterations = max_iterations;
  releasedForEachState(model, n, [&](KinematicsData&, long i) {
    const Matrix43 target = Map<const Matrix43>(fd + (fb ? i : 0) * 3 * kNumLegs);
    const IkResult r = latentctl::inverseKinematics(model, target, Map<const VectorXd>(sd + (sb ? i : 0) * nq, nq), options);
    Map<VectorXd>(qo + i * nq, nq) = r.q;
    for (int f = 0; f < kNumLegs; ++f) {
      ro[i * kNumLegs + f] = r.residual[f];
      oo[i * kNumLegs + f] = r.converged[f];
    }
  }, /*min_chunk=*/64);  // a few microseconds a state: threads pay from a hundred states on
  return py::make_tuple(q_out, ok_out, res_out);
}

}  // namespace

void exposeRobotModel(py::module_& m) {
  py::class_<RobotModel>(m, "RobotModel", R"doc(
Kinematic and inertial model of a quadruped parsed from a URDF (urdfdom), all quantities in the base frame.

Joint order is the URDF/Pinocchio depth-first order (LF_HAA, LF_HFE, LF_KFE, LH_*, RF_*, RH_* for ANYmal).
Every kinematic method takes one state, q of shape (nq,), or a batch of shape (N, nq); batches release
the GIL and run on `latentctl.set_num_threads` threads.
)doc")
      .def(py::init([](const std::string& urdf_path, const std::vector<std::string>& feet, const std::string& srdf_path) {
             return RobotModel(urdf_path, feet, srdf_path);
           }),
           py::arg("urdf_path"), py::arg("feet"), py::arg("srdf_path") = "",
           "Parse `urdf_path`; `feet` are the four foot link names (LF, LH, RF, RH order); an optional SRDF "
           "provides reference configurations.")
      .def_static("from_urdf_string", [](const std::string& xml, const std::vector<std::string>& feet, const std::string& name) {
             return RobotModel::fromUrdfString(xml, feet, name);
           }, py::arg("urdf_xml"), py::arg("feet"), py::arg("name") = "robot", "Build a model from URDF text.")
      .def_property_readonly("name", &RobotModel::name)
      .def_property_readonly("nq", &RobotModel::nq, "Number of actuated (revolute) joints.")
      .def_property_readonly("joint_names", &RobotModel::jointNames)
      .def_property_readonly("foot_names", &RobotModel::footNames)
      .def_property_readonly("total_mass", &RobotModel::totalMass, "Total mass [kg].")
      .def_property_readonly("base_mass", &RobotModel::baseMass, "Mass of the base and everything welded to it [kg].")
      .def_property_readonly("lower_limits", &RobotModel::lowerLimits, "Joint position lower limits (nq,) [rad].")
      .def_property_readonly("upper_limits", &RobotModel::upperLimits, "Joint position upper limits (nq,) [rad].")
      .def_property_readonly("effort_limits", &RobotModel::effortLimits, "URDF effort limits (nq,) [N m].")
      .def_property_readonly("velocity_limits", &RobotModel::velocityLimits, "URDF velocity limits (nq,) [rad/s].")
      .def("set_position_limits", [](RobotModel& self, const py::handle& lower, const py::handle& upper) {
             const Batch lo = asBatch(lower, "lower", {self.nq()}), up = asBatch(upper, "upper", {self.nq()});
             if (lo.batched || up.batched) throw py::value_error("position limits must have shape (nq,)");
             self.setPositionLimits(Map<const VectorXd>(lo.data(), self.nq()), Map<const VectorXd>(up.data(), self.nq()));
           }, py::arg("lower"), py::arg("upper"), "Override the joint position limits (nq,) [rad].")
      .def_property_readonly("has_leg_structure", &RobotModel::hasLegStructure,
                             "True when the feet hang from four disjoint 3-joint chains covering all joints.")
      .def("leg_joints", [](const RobotModel& self, int leg) {
             if (leg < 0 || leg >= kNumLegs) throw py::value_error("leg index must be in [0, 4)");
             const auto& j = self.legJoints(leg);
             return std::vector<int>(j.begin(), j.end());
           }, py::arg("leg"), "Joint indices of leg `leg` from hip to knee.")
      .def_property_readonly("reference_configurations", &RobotModel::referenceConfigurations,
                             "Named configurations from the SRDF: dict name -> q (nq,) [rad].")
      .def("reference_configuration", [](const RobotModel& self, const std::string& name) {
             return self.referenceConfiguration(name);
           }, py::arg("name"))
      .def("add_reference_configuration", [](RobotModel& self, const std::string& name, const py::handle& q) {
             const Batch b = asBatch(q, "q", {self.nq()});
             if (b.batched) throw py::value_error("q must have shape (nq,)");
             self.addReferenceConfiguration(name, Map<const VectorXd>(b.data(), self.nq()));
           }, py::arg("name"), py::arg("q"))
      .def("joint_index", [](const RobotModel& self, const std::string& name) {
             return self.jointIndex(name);
           }, py::arg("name"))
      .def("foot_positions", &footPositions, py::arg("q"),
           "Foot positions in the base frame: (4, 3) for q (nq,), (N, 4, 3) for q (N, nq) [m].")
      .def("center_of_mass", &centerOfMass, py::arg("q"),
           "Whole-body centre of mass in the base frame: (3,) or (N, 3) [m].")
      .def("foot_jacobians", &footJacobians, py::arg("q"),
           "Foot Jacobians d p_foot / d q: (4, 3, nq) or (N, 4, 3, nq) [m/rad].")
      .def("com_jacobian", &comJacobian, py::arg("q"), "CoM Jacobian d c / d q: (3, nq) or (N, 3, nq) [m/rad].")
      .def("gravity_torques", &gravityTorques, py::arg("q"), py::arg("g_b"),
           "Joint torques holding the legs' own weight, G(q, g_b): (nq,) or (N, nq) [N m]. g_b is gravity in the "
           "base frame, (3,) or (N, 3) [m/s^2].")
      .def("rnea", &inverseDynamics, py::arg("q"), py::arg("v"), py::arg("a"), py::arg("g_b"),
           "Inverse dynamics of the floating base at the identity (Pinocchio's free-flyer convention, base frame): "
           "tau = M(q) a + h(q, v), (6 + nq,) or (N, 6 + nq): the force [N] and moment [N m] on the base, then the "
           "joint torques [N m]. q (nq,) [rad]; v = (v_b, w_b, qd) and a = (a_b, wd_b, qdd), (6 + nq,) [m/s, rad/s; "
           "m/s^2, rad/s^2]; g_b (3,) [m/s^2]; each (N, ...) for a batch.")
      .def("nonlinear_effects", [](const RobotModel& self, const py::handle& q, const py::handle& v, const py::handle& g) {
             return inverseDynamics(self, q, v, py::none(), g);
           }, py::arg("q"), py::arg("v"), py::arg("g_b"),
           "h(q, v) = rnea(q, v, 0, g_b): Coriolis, centrifugal and gravity terms, (6 + nq,) or (N, 6 + nq).")
      .def("mass_matrix", &massMatrix, py::arg("q"),
           "The joint-space inertia matrix M(q) of the floating base at the identity, (6 + nq, 6 + nq) or (N, ...) "
           "[kg, kg m, kg m^2], by the composite rigid-body algorithm.")
      .def("rnea_derivatives", &rneaDerivatives, py::arg("q"), py::arg("v"), py::arg("a"), py::arg("g_b"),
           "One state's rnea and its exact partial derivatives (forward-mode automatic differentiation of the same "
           "recursion): (tau (6 + nq,), dtau_dq (6 + nq, nq), dtau_dv (6 + nq, 6 + nq), dtau_da = M(q)).")
      .def("centroidal_motion", &centroidalMotion, py::arg("q"), py::arg("com_acceleration"),
           py::arg("angular_momentum_rate") = py::none(),
           "The centroidal form's generalised acceleration a (6 + nq,) or (N, 6 + nq): the robot moving as one rigid body "
           "from rest (v = 0, qdd = 0) with CoM acceleration com_acceleration (3,) [m/s^2] and rate of angular "
           "momentum about the CoM angular_momentum_rate (3,) [N m] (default 0), both in the base frame.")
      .def_property_readonly("base_inertia", &RobotModel::baseInertia,
           "The base body's rotational inertia about the base frame's origin (3, 3) [kg m^2].")
      .def("inverse_kinematics", &inverseKinematics, py::arg("feet"), py::arg("q_seed") = py::none(),
           py::arg("tolerance") = 1e-10, py::arg("max_iterations") = 100,
           "Leg IK: joint angles placing the feet at `feet` (4, 3) or (N, 4, 3) [m, base frame], seeded by q_seed "
           "(default: the SRDF 'standing' configuration), which selects the knee branch. Returns (q, converged, "
           "residual): q (nq,) or (N, nq) [rad], converged (4,) or (N, 4) bool per leg, residual [m] per leg. "
           "converged means the foot is reached (residual <= tolerance) by joint angles within the robot's position "
           "limits; a target out of reach gives converged = False and the closest reach found, one reachable only "
           "outside the limits converged = False with a small residual.");
}

}  // namespace latentctl::bind
