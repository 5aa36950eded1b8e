/// \file batch.cpp
/// The loops over states of batch.hpp.

#include "latentctl/batch.hpp"

#include <stdexcept>

namespace latentctl {

namespace {
void writeGradient(const CheckRows::Gradient& out, long i, int nq, const StateGradient& g) {
  Eigen::Map<Eigen::VectorXd>(out.q + nq * i, nq) = g.q;
  Eigen::Map<Eigen::Vector3d>(out.g_b + 3 * i) = g.g_b;
  Eigen::Map<Eigen::Vector3d>(out.com + 3 * i) = g.com;
  if (out.v != nullptr) Eigen::Map<Eigen::VectorXd>(out.v + (6 + nq) * i, 6 + nq) = g.v;
  if (out.a != nullptr) Eigen::Map<Eigen::VectorXd>(out.a + (6 + nq) * i, 6 + nq) = g.a;
  out.degenerate[i] = g.degenerate;
}
}  // namespace

bool hasSurfaces(const StateRows& s) { return s.normals.given() || s.friction.given(); }

bool hasMotion(const StateRows& s) {
  const bool generalised = s.v.given() || s.a.given();
  const bool centroidal = s.com_acceleration.given() || s.angular_momentum_rate.given();
  if (generalised && centroidal)
    throw std::invalid_argument("the motion is (v, a) or the centroidal (com_acceleration, angular_momentum_rate), "
                                "not both");
  return generalised || centroidal;
}

Motion motionAt(const RobotModel& model, const StateRows& s, long i, DynamicsData& data) {
  const int nv = 6 + model.nq();
  auto vector = [&](const Rows& r, int size) -> Eigen::VectorXd {
    if (!r.given()) return Eigen::VectorXd::Zero(size);
    return Eigen::Map<const Eigen::VectorXd>(r.row(i), size);
  };
  if (s.v.given() || s.a.given()) return Motion{vector(s.v, nv), vector(s.a, nv)};
  const Eigen::Map<const Eigen::VectorXd> q(s.q.row(i), model.nq());
  return centroidalMotion(model, data, q, vector(s.com_acceleration, 3), vector(s.angular_momentum_rate, 3));
}

ContactSurfaces surfacesAt(const StateRows& s, long i, double friction) {
  ContactSurfaces surface;
  if (s.normals.given()) surface.normals = Eigen::Map<const Matrix43>(s.normals.row(i));
  else surface.normals.rowwise() = (-Eigen::Map<const Eigen::Vector3d>(s.g_b.row(i)).normalized()).transpose();
  if (s.friction.given()) surface.friction = Eigen::Map<const Eigen::Vector4d>(s.friction.row(i));
  else surface.friction.setConstant(friction);
  return surface;
}

void checkBatch(const StabilityOracle& oracle, const StateRows& s, const CheckOptions& options, const CheckRows& out) {
  const RobotModel& model = oracle.model();
  const int nq = model.nq();
  const bool surfaces = hasSurfaces(s), moving = hasMotion(s);
  forEachState(model, s.n, [&](KinematicsData& data, long i) {
    const Eigen::Map<const Eigen::VectorXd> q(s.q.row(i), nq);
    const Eigen::Vector3d g = Eigen::Map<const Eigen::Vector3d>(s.g_b.row(i));
    CheckOptions state = options;
    ContactSurfaces surface;
    if (surfaces) {
      surface = surfacesAt(s, i, oracle.params().friction);
      state.surfaces = &surface;
    }
    Motion motion;
    if (moving) {
      motion = motionAt(model, s, i, dynamicsScratch(model));
      state.motion = &motion;
    }
    const StabilityResult r = oracle.check(data, q, g, s.contactsAt(i), state);
    out.stable[i] = r.stable;
    out.status[i] = static_cast<int>(r.status);
    out.iterations[i] = r.iterations;
    out.margin[i] = r.margin;
    out.depth[i] = r.depth;
    out.violation[i] = r.violation;
    Eigen::Map<Matrix43>(out.forces + 12 * i) = r.forces;
    Eigen::Map<Eigen::VectorXd>(out.torques + nq * i, nq) = r.torques;
    if (options.gradient) {
      writeGradient(out.depth_gradient, i, nq, r.depth_gradient);
      if (options.margin) writeGradient(out.margin_gradient, i, nq, r.margin_gradient);
    }
  },
  // Debian's Ipopt uses sequential MUMPS, which is not thread-safe: the ipopt backend runs serially.
  oracle.backend() == Backend::kIpopt ? std::max<long>(s.n, 1) : 16);
}

void balanceForcesBatch(const StabilityOracle& oracle, const StateRows& s, double* forces, double* torques) {
  const int nq = oracle.model().nq();
  const bool moving = hasMotion(s);
  forEachState(oracle.model(), s.n, [&](KinematicsData& data, long i) {
    Motion motion;
    if (moving) motion = motionAt(oracle.model(), s, i, dynamicsScratch(oracle.model()));
    const auto [f, t] = oracle.balanceForces(data, Eigen::Map<const Eigen::VectorXd>(s.q.row(i), nq),
                                             Eigen::Map<const Eigen::Vector3d>(s.g_b.row(i)), s.contactsAt(i),
                                             moving ? &motion : nullptr);
    Eigen::Map<Matrix43>(forces + 12 * i) = f;
    Eigen::Map<Eigen::VectorXd>(torques + nq * i, nq) = t;
  });
}

void supportMarginBatch(const RobotModel& model, const StateRows& s, double shrink, Rows com, double* out) {
  if (!(shrink >= 0.0 && shrink < 1.0)) throw std::invalid_argument("shrink must be in [0, 1)");
  const int nq = model.nq();
  forEachState(model, s.n, [&](KinematicsData& data, long i) {
    forwardKinematics(model, data, Eigen::Map<const Eigen::VectorXd>(s.q.row(i), nq));
    const Eigen::Vector3d c = com.given() ? Eigen::Vector3d(Eigen::Map<const Eigen::Vector3d>(com.row(i)))
                                          : centerOfMass(model, data);
    const GroundFrame frame = groundFrame(Eigen::Map<const Eigen::Vector3d>(s.g_b.row(i)));
    const Polygon poly = shrinkPolygon(supportPolygon(data.feet, s.contactsAt(i), frame), shrink);
    out[i] = signedDistance(poly, projectToGround(c, frame));
  });
}

}  // namespace latentctl
