/// \file expose_stability.cpp
/// Bindings of stability.hpp, feasible_region.hpp and the dense solvers (the latter for tests).

#include <memory>

#include <pybind11/eigen.h>
#include <pybind11/stl.h>

#include "common.hpp"
#include "latentctl/batch.hpp"

namespace latentctl::bind {
namespace {

using Eigen::Map;
using Eigen::VectorXd;
using Contacts = std::array<bool, kNumLegs>;

/// Contact flags: (4,) or (N, 4) of bools (or 0/1), each state with at least one foot down.
struct ContactBatch {
  using Flags = py::array_t<bool, py::array::c_style | py::array::forcecast>;
  Flags array = unset<Flags>();
  bool batched = false;
  py::ssize_t n = 1;
  Contacts at(py::ssize_t i) const {
    const bool* p = array.data() + (batched ? i : 0) * kNumLegs;
    return {p[0], p[1], p[2], p[3]};
  }
};

ContactBatch asContacts(const py::handle& obj) {
  using Flags = ContactBatch::Flags;
  ContactBatch c;
  if (Flags::check_(obj)) {  // already a C-contiguous bool array (the common case): borrowed, not converted
    c.array = py::reinterpret_borrow<Flags>(obj);
  } else {
    py::array raw = py::array::ensure(obj);
    if (!raw) throw py::value_error("contacts: expected booleans of shape (4,) or (N, 4)");
    // booleans, or integers and floats that are exactly 0 or 1; never truthiness ('0', -1 and None are errors)
    const char kind = raw.dtype().kind();
    if (kind == 'f' || kind == 'i' || kind == 'u') {
      const auto values = py::cast<py::array_t<double, py::array::c_style | py::array::forcecast>>(raw);
      for (py::ssize_t i = 0; i < values.size(); ++i)
        if (values.data()[i] != 0.0 && values.data()[i] != 1.0)
          throw py::value_error("contacts: expected booleans (or 0/1), got the value " + std::to_string(values.data()[i]));
    } else if (kind != 'b') {
      throw py::value_error("contacts: expected booleans (or 0/1), got an array of dtype '" +
                            std::string(py::str(raw.dtype())) + "'");
    }
    c.array = py::cast<Flags>(raw);
  }
  if (c.array.ndim() == 1 && c.array.shape(0) == kNumLegs) {
    c.batched = false;
  } else if (c.array.ndim() == 2 && c.array.shape(1) == kNumLegs) {
    c.batched = true;
    c.n = c.array.shape(0);
  } else {
    throw py::value_error("contacts: expected shape (4,) or (N, 4), got " + shapeString(c.array));
  }
  for (py::ssize_t i = 0; i < c.n; ++i) {
    const Contacts k = c.at(i);
    if (!(k[0] || k[1] || k[2] || k[3]))
      throw py::value_error("contacts: state " + std::to_string(i) + " has no foot in contact (at least one needed)");
  }
  return c;
}

Eigen::Vector3d gravityAt(const Batch& g, py::ssize_t i) {
  const Eigen::Vector3d v = Map<const Eigen::Vector3d>(g.data() + (g.batched ? 3 * i : 0));
  return v;
}

/// Gravity beyond this magnitude is not a physical input: the LP's rows scale with it, and at ~1e154 the
/// ground normal's norm overflows and the margin silently comes out 0.
constexpr double kMaxGravity = 1e4;  // [m/s^2], about 1000 g

void checkGravity(const Batch& g) {
  for (py::ssize_t i = 0; i < g.n; ++i) {
    const double norm = gravityAt(g, i).norm();
    if (!(norm > 1e-6)) throw py::value_error("g_b: gravity vector must be nonzero [m/s^2]");
    if (!(norm <= kMaxGravity))
      throw py::value_error("g_b: gravity magnitude must be at most " + std::to_string(kMaxGravity) +
                            " m/s^2 (a physical acceleration), got " + std::to_string(norm));
  }
}

/// This thread's kinematics scratch space sized for `model` (single-state calls: no allocation per call). Its
/// contents are overwritten by every call; only its sizes depend on the model, and they are checked.
KinematicsData& scratch(const RobotModel& model) {
  thread_local std::unique_ptr<KinematicsData> data;
  if (!data || data->oMi.size() != static_cast<size_t>(model.nq())) data = std::make_unique<KinematicsData>(model);
  return *data;
}

/// The inputs of one stability call, checked and broadcast.
struct StateBatch {
  Batch q, g;
  ContactBatch contacts;
  py::ssize_t n = 1;
  bool batched = false;
};

StateBatch asStates(const RobotModel& model, const py::handle& q, const py::handle& g_b, const py::handle& contacts) {
  StateBatch s{asBatch(q, "q", {model.nq()}), asBatch(g_b, "g_b", {3}), asContacts(contacts)};
  checkGravity(s.g);
  s.batched = s.q.batched || s.g.batched || s.contacts.batched;
  s.n = commonSize(s.q, "q", s.g, "g_b");
  if (s.contacts.batched) {
    if ((s.q.batched || s.g.batched) && s.contacts.n != s.n)
      throw py::value_error("batch sizes differ: contacts has " + std::to_string(s.contacts.n) + " rows, q/g_b have " +
                            std::to_string(s.n));
    s.n = s.contacts.n;
  }
  return s;
}

/// Per-contact surfaces: normals (4, 3) or (N, 4, 3), friction (4,) or (N, 4); either may be None (then the
/// ground normal to each state's gravity, or the oracle's mu). Values are checked by the core.
struct SurfaceBatch {
  Batch normals, friction;
  bool has_normals = false, has_friction = false;
  bool given() const { return has_normals || has_friction; }
};

SurfaceBatch asSurfaces(const py::handle& normals, const py::handle& friction, const StateBatch& s) {
  SurfaceBatch b;
  b.has_normals = !normals.is_none();
  b.has_friction = !friction.is_none();
  if (b.has_normals) b.normals = asBatch(normals, "normals", {kNumLegs, 3});
  if (b.has_friction) b.friction = asBatch(friction, "friction", {kNumLegs});
  for (const auto& [given, batch, name] : {std::tuple{b.has_normals, &b.normals, "normals"},
                                            std::tuple{b.has_friction, &b.friction, "friction"}}) {
    if (!given || !batch->batched) continue;
    if (!s.batched || batch->n != s.n)
      throw py::value_error(std::string(name) + ": a batch of " + std::to_string(batch->n) + " needs as many states, got " +
                            (s.batched ? std::to_string(s.n) : std::string("one")));
  }
  return b;
}

/// A state's motion: v and a ((6 + nq,) or (N, 6 + nq)), or the centroidal com_acceleration and
/// angular_momentum_rate ((3,) or (N, 3)); any may be None. The core decides what the combination means
/// (hasMotion, motionAt) and checks the values (validateMotion).
struct MotionBatch {
  Batch v, a, cdd, ldot;
  bool has[4] = {false, false, false, false};
  bool given() const { return has[0] || has[1] || has[2] || has[3]; }
};

MotionBatch asMotion(const py::handle& v, const py::handle& a, const py::handle& cdd, const py::handle& ldot,
                     const StateBatch& s, int nq) {
  MotionBatch b;
  const std::tuple<const py::handle*, Batch*, const char*, py::ssize_t> inputs[] = {
      {&v, &b.v, "v", 6 + nq}, {&a, &b.a, "a", 6 + nq}, {&cdd, &b.cdd, "com_acceleration", 3},
      {&ldot, &b.ldot, "angular_momentum_rate", 3}};
  for (int k = 0; k < 4; ++k) {
    const auto& [obj, batch, name, size] = inputs[k];
    if (obj->is_none()) continue;
    b.has[k] = true;
    *batch = asBatch(*obj, name, {size});
    if (batch->batched && (!s.batched || batch->n != s.n))
      throw py::value_error(std::string(name) + ": a batch of " + std::to_string(batch->n) + " needs as many states, got " +
                            (s.batched ? std::to_string(s.n) : std::string("one")));
  }
  return b;
}

/// Convert the Python parameters; their values are checked once, by the oracle (validateParams).
StaticsParams makeParams(const RobotModel& model, double friction, const py::handle& torque_limit, int cone_edges,
                         const std::string& cone) {
  StaticsParams p;
  p.friction = friction;
  p.cone_edges = cone_edges;
  if (cone == "pyramid") p.cone = ConeModel::kPyramid;
  else if (cone == "exact") p.cone = ConeModel::kExact;
  else throw py::value_error("cone must be 'pyramid' or 'exact', got '" + cone + "'");
  // A scalar of any real type (float, int, np.float32, a 0-d array) or one limit per joint; inf is allowed.
  const std::string expected = "torque_limit: expected a real scalar or shape (" + std::to_string(model.nq()) + ",) [N m]";
  const py::array raw = py::array::ensure(torque_limit);
  if (!raw || (raw.dtype().kind() != 'f' && raw.dtype().kind() != 'i' && raw.dtype().kind() != 'u'))
    throw py::value_error(expected);
  const auto t = py::cast<Array>(raw);
  if (t.ndim() == 0) p.torque_limits = VectorXd::Constant(model.nq(), t.data()[0]);
  else if (t.ndim() == 1 && t.shape(0) == model.nq()) p.torque_limits = Map<const VectorXd>(t.data(), model.nq());
  else throw py::value_error(expected + ", got shape " + shapeString(t));
  return p;
}

/// The gradient keys of one state: depth_grad_q, depth_grad_g, depth_grad_com, depth_degenerate (and the
/// margin_* ones).
void addGradient(py::dict& d, const char* prefix, const StateGradient& g) {
  const std::string p(prefix);
  d[(p + "_grad_q").c_str()] = g.q;
  d[(p + "_grad_g").c_str()] = g.g_b;
  d[(p + "_grad_com").c_str()] = g.com;
  if (g.v.size() > 0) {
    d[(p + "_grad_v").c_str()] = g.v;
    d[(p + "_grad_a").c_str()] = g.a;
  }
  d[(p + "_degenerate").c_str()] = g.degenerate;
}

/// Batch arrays of the gradient keys (N rows), written by the core.
struct GradientArrays {
  Array q, g, com, v, a;  ///< v and a: (N, 6 + nq) with a motion, (0, 0) without
  py::array_t<bool> degenerate;
  bool moving;
  GradientArrays(py::ssize_t n, int nq, bool moving)
      : q(std::vector<py::ssize_t>{n, nq}), g(std::vector<py::ssize_t>{n, 3}), com(std::vector<py::ssize_t>{n, 3}),
        v(std::vector<py::ssize_t>{moving ? n : 0, 6 + nq}), a(std::vector<py::ssize_t>{moving ? n : 0, 6 + nq}),
        degenerate(n), moving(moving) {}
  CheckRows::Gradient rows() {
    return {q.mutable_data(), g.mutable_data(), com.mutable_data(), moving ? v.mutable_data() : nullptr,
            moving ? a.mutable_data() : nullptr, degenerate.mutable_data()};
  }
  void into(py::dict& d, const char* prefix) const {
    const std::string p(prefix);
    d[(p + "_grad_q").c_str()] = q;
    d[(p + "_grad_g").c_str()] = g;
    d[(p + "_grad_com").c_str()] = com;
    if (moving) {
      d[(p + "_grad_v").c_str()] = v;
      d[(p + "_grad_a").c_str()] = a;
    }
    d[(p + "_degenerate").c_str()] = degenerate;
  }
};

py::dict resultDict(const StabilityResult& r) {
  py::dict d;
  d["stable"] = r.stable;
  d["margin"] = r.margin;
  d["forces"] = Eigen::Matrix<double, kNumLegs, 3, Eigen::RowMajor>(r.forces);
  d["torques"] = r.torques;
  d["depth"] = r.depth;
  d["violation"] = r.violation;
  d["status"] = static_cast<int>(r.status);  // as check_batch's: SOLVER_STATUSES[status] names it
  d["iterations"] = r.iterations;
  return d;
}

/// CheckOptions from the keyword arguments, checked against the backend.
CheckOptions checkOptions(const StabilityOracle& oracle, bool margin, bool forces, bool gradient) {
  if (gradient && oracle.backend() != Backend::kLp)
    throw py::value_error("gradient=True: the gradients are those of the lp backend's depth and margin; this oracle "
                          "uses backend='ipopt'");
  CheckOptions o;
  o.margin = margin;
  o.forces = forces;
  o.gradient = gradient;
  return o;
}

/// The core's view of converted inputs (stride 0 where one row is broadcast).
StateRows stateRows(const StateBatch& s, int nq, const SurfaceBatch* surfaces = nullptr,
                    const MotionBatch* motion = nullptr) {
  StateRows r;
  r.n = s.n;
  r.q = {s.q.data(), s.q.batched ? nq : 0};
  r.g_b = {s.g.data(), s.g.batched ? 3 : 0};
  r.contacts = s.contacts.array.data();
  r.contacts_stride = s.contacts.batched ? kNumLegs : 0;
  if (surfaces != nullptr && surfaces->has_normals)
    r.normals = {surfaces->normals.data(), surfaces->normals.batched ? 3 * kNumLegs : 0};
  if (surfaces != nullptr && surfaces->has_friction)
    r.friction = {surfaces->friction.data(), surfaces->friction.batched ? kNumLegs : 0};
  if (motion != nullptr) {
    Rows* rows[] = {&r.v, &r.a, &r.com_acceleration, &r.angular_momentum_rate};
    const Batch* batches[] = {&motion->v, &motion->a, &motion->cdd, &motion->ldot};
    const long sizes[] = {6 + nq, 6 + nq, 3, 3};
    for (int k = 0; k < 4; ++k)
      if (motion->has[k]) *rows[k] = {batches[k]->data(), batches[k]->batched ? sizes[k] : 0};
  }
  return r;
}

py::dict checkBatch(const StabilityOracle& oracle, const py::handle& q_obj, const py::handle& g_obj,
                    const py::handle& c_obj, bool margin, bool with_forces, bool gradient, const py::handle& normals,
                    const py::handle& friction, bool with_depth, const py::handle& v, const py::handle& a,
                    const py::handle& cdd, const py::handle& ldot) {
  const int nq = oracle.model().nq();
  const StateBatch s = asStates(oracle.model(), q_obj, g_obj, c_obj);
  const SurfaceBatch surfaces = asSurfaces(normals, friction, s);
  const MotionBatch motion = asMotion(v, a, cdd, ldot, s, nq);
  const StateRows rows = stateRows(s, nq, &surfaces, &motion);
  const bool moving = hasMotion(rows);
  const py::ssize_t n = s.n, ng = gradient ? n : 0;
  GradientArrays depth_grad(ng, nq, moving), margin_grad(margin ? ng : 0, nq, moving);
  py::array_t<bool> stable(n);
  py::array_t<int> status(n), iterations(n);
  Array margin_out(std::vector<py::ssize_t>{n}), depth(std::vector<py::ssize_t>{n}), violation(std::vector<py::ssize_t>{n});
  Array forces(std::vector<py::ssize_t>{n, kNumLegs, 3}), torques(std::vector<py::ssize_t>{n, nq});
  CheckRows out;
  out.stable = stable.mutable_data();
  out.status = status.mutable_data();
  out.iterations = iterations.mutable_data();
  out.margin = margin_out.mutable_data();
  out.depth = depth.mutable_data();
  out.violation = violation.mutable_data();
  out.forces = forces.mutable_data();
  out.torques = torques.mutable_data();
  out.depth_gradient = depth_grad.rows();
  out.margin_gradient = margin_grad.rows();
  CheckOptions options = checkOptions(oracle, margin, with_forces, gradient);
  options.depth = with_depth;
  {
    py::gil_scoped_release release;
    latentctl::checkBatch(oracle, rows, options, out);
  }
  py::dict d;
  d["stable"] = stable;
  d["margin"] = margin_out;
  d["forces"] = forces;
  d["torques"] = torques;
  d["depth"] = depth;
  d["violation"] = violation;
  d["status"] = status;
  d["iterations"] = iterations;
  if (gradient) {
    depth_grad.into(d, "depth");
    if (margin) margin_grad.into(d, "margin");
  }
  return d;
}

/// A region (feasible or acceleration) as the bindings return it; `point` names region.com (the CoM's or the
/// commanded acceleration's ground coordinates).
py::dict regionDict(const FeasibleRegion& region, const Eigen::Vector3d& g_b, const char* point) {
  const GroundFrame frame = groundFrame(g_b);
  py::dict d;
  d["vertices"] = Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>(region.vertices);
  d[point] = region.com;
  d["margin"] = region.margin;
  d["lp_calls"] = region.lp_calls;
  d["complete"] = region.complete;
  d["t1"] = frame.t1;
  d["t2"] = frame.t2;
  return d;
}

py::tuple balanceForcesBatch(const StabilityOracle& oracle, const py::handle& q_obj, const py::handle& g_obj,
                             const py::handle& c_obj, const py::handle& v, const py::handle& a) {
  const int nq = oracle.model().nq();
  const StateBatch s = asStates(oracle.model(), q_obj, g_obj, c_obj);
  const MotionBatch motion = asMotion(v, a, py::none(), py::none(), s, nq);
  Array forces = makeResult(s.batched, s.n, {kNumLegs, 3}), torques = makeResult(s.batched, s.n, {nq});
  double *fo = forces.mutable_data(), *to = torques.mutable_data();
  {
    py::gil_scoped_release release;  // only around the core: the results are Python objects
    latentctl::balanceForcesBatch(oracle, stateRows(s, nq, nullptr, &motion), fo, to);
  }
  return py::make_tuple(forces, torques);
}

Array supportMarginBatch(const RobotModel& model, const py::handle& q_obj, const py::handle& g_obj,
                         const py::handle& c_obj, double shrink, const py::handle& com_obj) {
  StateBatch s = asStates(model, q_obj, g_obj, c_obj);
  Batch com;
  const bool have_com = !com_obj.is_none();
  if (have_com) {
    com = asBatch(com_obj, "com", {3});
    if (com.batched && com.n != s.n && s.batched)
      throw py::value_error("batch sizes differ: com has " + std::to_string(com.n) + " rows, the states " + std::to_string(s.n));
  }
  const bool batched = s.batched || (have_com && com.batched);
  StateRows rows = stateRows(s, model.nq());
  if (have_com && com.batched && !s.batched) rows.n = com.n;  // one state, many CoMs
  Array out = makeResult(batched, rows.n, {});
  const Rows com_rows = have_com ? Rows{com.data(), com.batched ? 3 : 0} : Rows{};
  double* o = out.mutable_data();
  {
    py::gil_scoped_release release;
    latentctl::supportMarginBatch(model, rows, shrink, com_rows, o);
  }
  return out;
}

}  // namespace

void exposeStability(py::module_& m) {
  py::class_<StabilityOracle>(m, "StabilityOracle", R"doc(
Static stability of a quadruped state (docs/design.md#statics-and-the-stability-lp): is there a contact force
distribution that balances the robot inside the friction cones (linearised pyramid or exact cone) and within
the joint-torque limits?

Args:
    robot: the RobotModel (kept alive by the oracle).
    friction: Coulomb coefficient mu [-], in [1e-6, 1e6].
    torque_limit: |tau_k| limit [N m], a scalar or one per joint (nq,); inf: no limit. None (default): the
        robot's own, `robot.default_torque_limit` (half its smallest effort limit; ANYmal B: 40); a bare
        RobotModel has none and raises ValueError.
    cone_edges: edges of the inscribed pyramid, in [3, 64].
    backend: 'lp' (dense LP/QP, fast, pyramid only) or 'ipopt' (NLP, exact cone or pyramid).
    cone: 'pyramid' or 'exact' (default: 'pyramid' for lp, 'exact' for ipopt).
)doc")
      .def(py::init([](const py::object& robot_obj, double friction, const py::object& given_limit, int cone_edges,
                       const std::string& backend, const py::object& cone) {
             const auto& robot = py::cast<const RobotModel&>(robot_obj);
             // None: the robot's own limit (latentctl.Robot.default_torque_limit); a bare RobotModel does not
             // know its actuators, and ANYmal's 40 N m would judge every other robot wrongly
             py::object torque_limit = given_limit;
             if (torque_limit.is_none()) {
               if (!py::hasattr(robot_obj, "default_torque_limit"))
                 throw py::value_error("torque_limit: a bare RobotModel does not know its actuators' limits; pass "
                                       "torque_limit [N m] (a scalar or one per joint), or use latentctl.load_robot, "
                                       "whose Robot knows its own");
               torque_limit = robot_obj.attr("default_torque_limit");
             }
             Backend b;
             if (backend == "lp") b = Backend::kLp;
             else if (backend == "ipopt") b = Backend::kIpopt;
             else throw py::value_error("backend must be 'lp' or 'ipopt', got '" + backend + "'");
             const std::string cone_name = cone.is_none() ? (b == Backend::kLp ? "pyramid" : "exact") : py::cast<std::string>(cone);
             // std::invalid_argument from the oracle's one parameter check reaches Python as ValueError
             return new StabilityOracle(robot, makeParams(robot, friction, torque_limit, cone_edges, cone_name), b);
           }),
           py::arg("robot"), py::arg("friction") = 0.5, py::arg("torque_limit") = py::none(), py::arg("cone_edges") = 4,
           py::arg("backend") = "lp", py::arg("cone") = py::none(), py::keep_alive<1, 2>())
      .def_property_readonly("friction", [](const StabilityOracle& o) { return o.params().friction; })
      .def_property_readonly("torque_limits", [](const StabilityOracle& o) { return o.params().torque_limits; })
      .def_property_readonly("cone_edges", [](const StabilityOracle& o) { return o.params().cone_edges; })
      .def_property_readonly("backend", [](const StabilityOracle& o) { return o.backend() == Backend::kLp ? "lp" : "ipopt"; })
      .def_property_readonly("cone", [](const StabilityOracle& o) { return o.params().cone == ConeModel::kExact ? "exact" : "pyramid"; })
      .def("label", [](const StabilityOracle& o, const py::handle& q, const py::handle& g, const py::handle& c) {
             const StateBatch s = asStates(o.model(), q, g, c);
             if (s.batched) throw py::value_error("label takes one state: q (nq,), g_b (3,), contacts (4,); use check_batch for N");
             CheckOptions options;
             options.forces = o.backend() != Backend::kLp;  // the lp backend decides by one LP, or none
             options.depth = false;
             return o.check(scratch(o.model()), Map<const VectorXd>(s.q.data(), o.model().nq()), gravityAt(s.g, 0),
                            s.contacts.at(0), options).stable;
           }, py::arg("q"), py::arg("g_b"), py::arg("contacts"),
           "One state's label alone (the fastest single call): q (nq,) [rad], g_b (3,) [m/s^2], contacts (4,) -> bool, "
           "check(...)['stable'].")
      .def("check", [](const StabilityOracle& o, const py::handle& q, const py::handle& g, const py::handle& c, bool margin,
                       const py::handle& com, bool gradient, const py::handle& normals, const py::handle& friction,
                       bool forces, const py::handle& v, const py::handle& a, const py::handle& cdd,
                       const py::handle& ldot) {
             const StateBatch s = asStates(o.model(), q, g, c);
             CheckOptions options = checkOptions(o, margin, forces, gradient);
             if (s.batched) throw py::value_error("check takes one state: q (nq,), g_b (3,), contacts (4,); use check_batch for N");
             const SurfaceBatch surfaces = asSurfaces(normals, friction, s);
             const MotionBatch motion_in = asMotion(v, a, cdd, ldot, s, o.model().nq());
             const StateRows rows = stateRows(s, o.model().nq(), &surfaces, &motion_in);
             const ContactSurfaces surface = surfacesAt(rows, 0, o.params().friction);
             if (surfaces.given()) options.surfaces = &surface;
             Motion motion;
             if (hasMotion(rows)) {
               motion = motionAt(o.model(), rows, 0, dynamicsScratch(o.model()));
               options.motion = &motion;
             }
             Eigen::Vector3d com_value;
             if (!com.is_none()) {
               const Batch cb = asBatch(com, "com", {3});
               if (cb.batched) throw py::value_error("com: expected shape (3,)");
               com_value = Map<const Eigen::Vector3d>(cb.data());
             }
             if (!com.is_none()) options.com = &com_value;
             const StabilityResult r = o.check(scratch(o.model()), Map<const VectorXd>(s.q.data(), o.model().nq()),
                                               gravityAt(s.g, 0), s.contacts.at(0), options);
             py::dict d = resultDict(r);
             if (gradient) {
               addGradient(d, "depth", r.depth_gradient);
               if (margin) addGradient(d, "margin", r.margin_gradient);
             }
             return d;
           }, py::arg("q"), py::arg("g_b"), py::arg("contacts"), py::arg("margin") = false, py::arg("com") = py::none(),
           py::arg("gradient") = false, py::arg("normals") = py::none(), py::arg("friction") = py::none(),
           py::arg("forces") = true, py::arg("v") = py::none(), py::arg("a") = py::none(),
           py::arg("com_acceleration") = py::none(), py::arg("angular_momentum_rate") = py::none(),
           "One state: q (nq,) [rad], g_b (3,) [m/s^2], contacts (4,) bool; optionally the surface under each foot: "
           "normals (4, 3) unit vectors in the base frame (default -g_b/|g_b|), friction (4,) (0 or in [1e-6, 1e6]; "
           "default the oracle's). Returns a dict: stable (bool), margin "
           "[m] (NaN unless margin=True), forces (4, 3) [N], torques (nq,) [N m], depth [N], violation, status (int: "
           "SOLVER_STATUSES[status] names it), iterations. "
           "`com` (3,) [m] overrides the CoM computed from q. gradient=True (lp backend) adds the exact gradients of the "
           "depth: depth_grad_q (nq,) [N/rad], depth_grad_g (3,) [N per m/s^2], depth_grad_com (3,) [N/m] (the CoM of the "
           "balance moved alone) and depth_degenerate (bool: not differentiable here, see docs/oracle.md); with "
           "margin=True also margin_grad_q, margin_grad_g, margin_grad_com [m per unit] and margin_degenerate. "
           "forces=False (lp backend): as check_batch's, the label and depth by one LP (forces zero, torques G, violation "
           "NaN where unstable). "
           "A moving state (dynamic feasibility, docs/oracle.md): v and a (6 + nq,) [m/s, rad/s; m/s^2, rad/s^2], the "
           "base's linear and angular velocity and acceleration in its own frame then the joints' (either may be None: "
           "zero), or the centroidal com_acceleration (3,) [m/s^2] and angular_momentum_rate (3,) [N m] (v = 0, qdd = 0); "
           "the balance then also holds M a + C v, torques are the motors' for the motion, and gradient=True adds "
           "depth_grad_v and depth_grad_a (6 + nq,) (and margin_grad_v, margin_grad_a).")
      .def("check_batch", &checkBatch, py::arg("q"), py::arg("g_b"), py::arg("contacts"), py::arg("margin") = false,
           py::arg("forces") = true, py::arg("gradient") = false, py::arg("normals") = py::none(),
           py::arg("friction") = py::none(), py::arg("depth") = true, py::arg("v") = py::none(), py::arg("a") = py::none(),
           py::arg("com_acceleration") = py::none(), py::arg("angular_momentum_rate") = py::none(),
           "N states (GIL released, threads): q (N, nq), g_b (3,) or (N, 3), contacts (4,) or (N, 4), normals (4, 3) "
           "or (N, 4, 3) and friction (4,) or (N, 4) as in check. Returns a dict "
           "of arrays: stable (N,), margin (N,), forces (N, 4, 3), torques (N, nq), depth (N,), violation (N,), "
           "status (N,) int (0 optimal, 1 infeasible, 2 unbounded, 3 iteration limit; SOLVER_STATUSES names them), "
           "iterations (N,) int: check's keys and types with a leading batch axis. forces=False (lp backend): label "
           "and depth only, one LP per state; forces zero, torques G, violation NaN where unstable. gradient=True adds "
           "the keys of check's gradient with a leading batch axis: depth_grad_q (N, nq), depth_grad_g (N, 3), "
           "depth_grad_com (N, 3), depth_degenerate (N,) (and margin_* with margin=True). depth=False with forces=False: "
           "the labels alone; a state whose balance-only forces already hold every row is stable without the LP (its "
           "depth NaN). v, a, com_acceleration, angular_momentum_rate as in check, each one row for all or (N, ...).")
      .def("balance_forces", &balanceForcesBatch, py::arg("q"), py::arg("g_b"), py::arg("contacts"),
           py::arg("v") = py::none(), py::arg("a") = py::none(),
           "Balance-only minimum-norm forces (pseudo-inverse of the balance equations, no cones or limits) and their "
           "torques: ((4, 3) [N], (nq,) [N m]) for one state, ((N, 4, 3), (N, nq)) for a batch; with v and a (as in check), "
           "of the balance that also holds the inertial load.")
      .def("feasible_region", [](const StabilityOracle& o, const py::handle& q, const py::handle& g, const py::handle& c,
                                 double tolerance, const py::handle& normals, const py::handle& friction) {
             const StateBatch s = asStates(o.model(), q, g, c);
             if (s.batched) throw py::value_error("feasible_region takes one state");
             const SurfaceBatch surfaces = asSurfaces(normals, friction, s);
             const ContactSurfaces surface = surfacesAt(stateRows(s, o.model().nq(), &surfaces), 0, o.params().friction);
             KinematicsData data(o.model());
             const FeasibleRegion region = o.feasibleRegion(data, Map<const VectorXd>(s.q.data(), o.model().nq()),
                                                            gravityAt(s.g, 0), s.contacts.at(0), tolerance,
                                                            surfaces.given() ? &surface : nullptr);
             return regionDict(region, gravityAt(s.g, 0), "com");
           }, py::arg("q"), py::arg("g_b"), py::arg("contacts"), py::arg("tolerance") = 1e-4, py::arg("normals") = py::none(),
           py::arg("friction") = py::none(),
           "Feasible region of the CoM projection along gravity (linearised cone, Jacobians frozen at q) by iterative "
           "projection, with the surfaces of check: dict with vertices (V, 2) CCW [m] in ground coordinates (t1, t2 of "
           "the plane normal to gravity), com (2,), margin [m] (> 0 inside), lp_calls, complete, t1, t2 (3,).")
      .def("acceleration_region", [](const StabilityOracle& o, const py::handle& q, const py::handle& g, const py::handle& c,
                                     const py::handle& cdd, double tolerance, const py::handle& normals,
                                     const py::handle& friction) {
             const StateBatch s = asStates(o.model(), q, g, c);
             if (s.batched) throw py::value_error("acceleration_region takes one state");
             Eigen::Vector3d command = Eigen::Vector3d::Zero();
             if (!cdd.is_none()) {
               const Batch b = asBatch(cdd, "com_acceleration", {3});
               if (b.batched) throw py::value_error("com_acceleration: expected shape (3,)");
               command = Map<const Eigen::Vector3d>(b.data());
             }
             const SurfaceBatch surfaces = asSurfaces(normals, friction, s);
             const ContactSurfaces surface = surfacesAt(stateRows(s, o.model().nq(), &surfaces), 0, o.params().friction);
             KinematicsData data(o.model());
             const FeasibleRegion region = o.accelerationRegion(data, Map<const VectorXd>(s.q.data(), o.model().nq()),
                                                                gravityAt(s.g, 0), s.contacts.at(0), command, tolerance,
                                                                surfaces.given() ? &surface : nullptr);
             return regionDict(region, gravityAt(s.g, 0), "com_acceleration");
           }, py::arg("q"), py::arg("g_b"), py::arg("contacts"), py::arg("com_acceleration") = py::none(),
           py::arg("tolerance") = 1e-4, py::arg("normals") = py::none(), py::arg("friction") = py::none(),
           "The acceleration region of a state at rest (docs/dynamics.md): the CoM accelerations in the ground plane of "
           "g_b (the robot translating rigidly: no angular momentum change, qdd = 0) for which it is feasible, by "
           "iterative projection (linearised cone). com_acceleration (3,) [m/s^2] (default 0): the commanded one; its "
           "component along the ground normal stays fixed. Returns a dict: vertices (V, 2) CCW [m/s^2] in (t1, t2) "
           "coordinates, com_acceleration (2,) the command's, margin [m/s^2] its acceleration margin (> 0 inside), "
           "lp_calls, complete, t1, t2 (3,). A push F on mass m is survivable at that instant iff command + F/m "
           "stays inside.");

  m.attr("SOLVER_STATUSES") = py::make_tuple(toString(SolverStatus::kOptimal), toString(SolverStatus::kInfeasible),
                                              toString(SolverStatus::kUnbounded), toString(SolverStatus::kIterationLimit));
  m.attr("VIOLATION_WEIGHT") = kViolationWeight;
  m.attr("SLACK_REGULARISATION") = kSlackRegularisation;
  m.def("ground_frame", [](const py::handle& g) {
          const Batch b = asBatch(g, "g_b", {3});
          if (b.batched) throw py::value_error("g_b: expected shape (3,)");
          checkGravity(b);
          const GroundFrame f = groundFrame(gravityAt(b, 0));
          return py::make_tuple(f.n, f.t1, f.t2);
        }, py::arg("g_b"), "Ground normal n = -g_b/|g_b| and tangents t1 (base x projected), t2 = n x t1.");
  m.def("support_polygon", [](const RobotModel& model, const py::handle& q, const py::handle& g, const py::handle& c,
                              double shrink) {
          const StateBatch s = asStates(model, q, g, c);
          if (s.batched) throw py::value_error("support_polygon takes one state");
          if (!(shrink >= 0.0 && shrink < 1.0)) throw py::value_error("shrink must be in [0, 1)");
          KinematicsData data(model);
          forwardKinematics(model, data, Map<const VectorXd>(s.q.data(), model.nq()));
          const Polygon poly = shrinkPolygon(supportPolygon(data.feet, s.contacts.at(0), groundFrame(gravityAt(s.g, 0))), shrink);
          return Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>(poly);
        }, py::arg("robot"), py::arg("q"), py::arg("g_b"), py::arg("contacts"), py::arg("shrink") = 0.0,
        "Support polygon (V, 2) CCW [m] in ground coordinates: contact feet projected along g_b, shrunk about its "
        "area centroid to (1 - shrink) of its area.");
  m.def("support_margin", &supportMarginBatch, py::arg("robot"), py::arg("q"), py::arg("g_b"), py::arg("contacts"),
        py::arg("shrink") = 0.0, py::arg("com") = py::none(),
        "Signed distance [m] (> 0 inside) of the CoM projection along g_b to the support polygon shrunk to (1 - "
        "shrink) of its area: a float for one state, (N,) for a batch (threads, GIL released). `com` (3,) or "
        "(N, 3) [m] overrides the CoM computed from q.");
  m.def("signed_distance", [](const Eigen::MatrixXd& poly, const Eigen::Vector2d& pt) {
          if (poly.cols() != 2) throw py::value_error("polygon: expected shape (V, 2)");
          return signedDistanceChecked(poly, pt);
        }, py::arg("polygon"), py::arg("point"),
        "Signed distance [m] of a point to a convex polygon (either orientation), > 0 inside. NaN or infinite "
        "coordinates raise ValueError.");
  m.def("_solve_lp", [](const VectorXd& c, const Eigen::MatrixXd& A, const VectorXd& b, double held_rhs) {
          const LpResult r = solveLp(c, A, b, 1e-9, 500, held_rhs);
          return py::make_tuple(std::string(toString(r.status)), r.y, r.objective);
        }, py::arg("c"), py::arg("A"), py::arg("b"), py::arg("held_rhs") = std::numeric_limits<double>::infinity(),
        "Test hook: min c^T y s.t. A y <= b (y free); rows with scaled rhs above held_rhs are held back.");
  m.def("_solve_qp", [](const Eigen::MatrixXd& H, const VectorXd& g, const Eigen::MatrixXd& CE, const VectorXd& ce,
                        const Eigen::MatrixXd& CI, const VectorXd& ci) {
          const QpResult r = solveQp(H, g, CE, ce, CI, ci);
          return py::make_tuple(std::string(toString(r.status)), r.x, r.objective);
        }, "Test hook: min 1/2 x'Hx + g'x s.t. CE x = ce, CI x >= ci.");
  m.def("_solve_l1_penalty", [](const Eigen::MatrixXd& A, const VectorXd& b) {
          const QpResult r = solveL1Penalty(A, b, kViolationWeight, kSlackRegularisation);
          return py::make_tuple(std::string(toString(r.status)), r.x, r.objective);
        }, py::arg("A"), py::arg("b"),
        "Bench hook: min_y |y|^2 + sum phi(A y - b) with the oracle's weights (the unstable states' force solve).");
  m.def("_nullspace_problems", [](const StabilityOracle& o, const py::handle& q, const py::handle& g, const py::handle& c) {
          const StateBatch s = asStates(o.model(), q, g, c);
          if (s.batched) throw py::value_error("_nullspace_problems takes one state");
          KinematicsData& data = scratch(o.model());
          forwardKinematics(o.model(), data, Map<const VectorXd>(s.q.data(), o.model().nq()));
          centerOfMass(o.model(), data);
          const StaticsProblem p = buildStaticsProblem(o.model(), data, gravityAt(s.g, 0), s.contacts.at(0), o.params());
          const NullspaceProblems n = nullspaceProblems(p, eliminateBalance(p));
          py::dict d;
          d["A"] = n.A;
          d["b"] = n.b;
          d["depth_c"] = n.depth_c;
          d["depth_A"] = n.depth_A;
          d["depth_b"] = n.depth_b;
          return d;
        }, py::arg("oracle"), py::arg("q"), py::arg("g_b"), py::arg("contacts"),
        "Bench hook: the LP backend's problems of one state in the balance nullspace (stability.hpp's "
        "NullspaceProblems): A y <= b, and the depth LP min depth_c.(y, t) s.t. depth_A (y, t) <= depth_b.");
}

}  // namespace latentctl::bind
