/// \file dynamics.cpp
/// Recursive Newton-Euler and composite rigid-body algorithms on spatial vectors (linear part first, as
/// Pinocchio's), each body's quantities in its own frame.

#include "latentctl/dynamics.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <unsupported/Eigen/AutoDiff>

#include <memory>
#include <stdexcept>
#include <string>

namespace latentctl {
namespace {

template <class S>
using Vec3 = Eigen::Matrix<S, 3, 1>;
template <class S>
using Mat3 = Eigen::Matrix<S, 3, 3>;
template <class S>
using Vec6 = Eigen::Matrix<S, 6, 1>;
template <class S>
using VecX = Eigen::Matrix<S, Eigen::Dynamic, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d S;
  S << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return S;
}

/// A body's spatial inertia about its frame's origin: mass m, first moment h = m c, rotational inertia I_o.
struct Inertia {
  double m = 0.0;
  Eigen::Vector3d h = Eigen::Vector3d::Zero();
  Eigen::Matrix3d I = Eigen::Matrix3d::Zero();

  Matrix6d matrix() const {
    Matrix6d M;
    M << m * Eigen::Matrix3d::Identity(), -skew(h), skew(h), I;
    return M;
  }
};

Inertia bodyInertia(double mass, const Eigen::Vector3d& com, const Eigen::Matrix3d& I_origin) {
  return Inertia{mass, mass * com, I_origin};
}

/// The 6 x 6 matrix that takes a motion vector of the parent's frame to the child's (E: child axes in the
/// parent, r: child origin).
Matrix6d motionMatrix(const Eigen::Matrix3d& E, const Eigen::Vector3d& r) {
  Matrix6d X = Matrix6d::Zero();
  X.topLeftCorner<3, 3>() = E.transpose();
  X.topRightCorner<3, 3>() = -E.transpose() * skew(r);
  X.bottomRightCorner<3, 3>() = E.transpose();
  return X;
}

void checkSize(const RobotModel& model, Eigen::Index q, Eigen::Index v, Eigen::Index a) {
  const int nq = model.nq(), nv = 6 + nq;
  if (q != nq) throw std::invalid_argument("q: expected " + std::to_string(nq) + " joint angles");
  if (v != nv || a != nv)
    throw std::invalid_argument("v and a: expected " + std::to_string(nv) + " entries (base 6, then the joints)");
}

/// Parent -> joint rotation of joint j at angle q: placement, then the turn about the unit axis u by Rodrigues'
/// formula in closed form, c I + s [u]x + (1 - c) u u^T (any scalar type can evaluate it).
template <class S>
Mat3<S> jointRotation(const Joint& joint, const S& q) {
  using std::cos;
  using std::sin;
  const S s = sin(q), c = cos(q), k = S(1.0) - c;
  const Eigen::Vector3d& u = joint.axis;
  Mat3<S> turn;
  turn << c + k * (u.x() * u.x()), k * (u.x() * u.y()) - s * u.z(), k * (u.x() * u.z()) + s * u.y(),
          k * (u.y() * u.x()) + s * u.z(), c + k * (u.y() * u.y()), k * (u.y() * u.z()) - s * u.x(),
          k * (u.z() * u.x()) - s * u.y(), k * (u.z() * u.y()) + s * u.x(), c + k * (u.z() * u.z());
  return joint.placement.linear() * turn;   // double times S
}

/// A revolute joint's motion subspace (0, u).
Vector6d jointMotion(const Joint& joint) {
  Vector6d S;
  S.head<3>().setZero();
  S.tail<3>() = joint.axis;
  return S;
}

/// The force (f, n) = I A + V x* (I V) that moves a body of inertia I with velocity V = (vel, omega) and
/// acceleration A = (acc, domega), with its momentum (p, L) = (m vel - h x omega, I omega + h x vel); 3-vectors
/// throughout, which the compiler keeps in registers.
template <class S>
Vec6<S> bodyForce(const Inertia& I, const Vec3<S>& vel, const Vec3<S>& omega, const Vec3<S>& acc, const Vec3<S>& domega) {
  const Vec3<S> h = I.h.template cast<S>();
  const Vec3<S> p = vel * I.m - h.cross(omega);
  const Vec3<S> L = I.I * omega + h.cross(vel);   // double times S: no derivative arithmetic on constants
  Vec6<S> F;
  // by halves, not a comma initializer: GCC 12 flags that one's AVX path (-Warray-bounds, a false positive)
  F.template head<3>() = acc * I.m - h.cross(domega) + omega.cross(p);
  F.template tail<3>() = I.I * domega + h.cross(acc) + omega.cross(L) + vel.cross(p);
  return F;
}

/// The recursive Newton-Euler passes for any scalar type (double, or forward-mode derivatives): tau (6 + nq).
/// R, V, A, F are buffers of nq, nq + 1, nq + 1, nq + 1 entries.
template <class S, class Q, class V6, class A6>
void rneaPasses(const RobotModel& model, const Q& q, const V6& v, const A6& a, const Eigen::Vector3d& g_b,
                std::vector<Mat3<S>>& R, std::vector<Vec6<S>>& V, std::vector<Vec6<S>>& A, std::vector<Vec6<S>>& F,
                VecX<S>& tau) {
  const int nq = model.nq();
  for (int j = 0; j < nq; ++j) R[j] = jointRotation<S>(model.joints()[j], q[j]);
  // the base: its velocity, and its acceleration with gravity folded in (a - g: the supports hold it up)
  V[0] = v.template head<6>();
  A[0] = a.template head<6>();
  A[0].template head<3>() -= g_b.cast<S>();
  F[0] = bodyForce<S>(bodyInertia(model.baseMass(), model.baseCom(), model.baseInertia()), V[0].template head<3>(),
                      V[0].template tail<3>(), A[0].template head<3>(), A[0].template tail<3>());
  for (int j = 0; j < nq; ++j) {   // parents precede children
    const Joint& joint = model.joints()[j];
    const int parent = joint.parent + 1, body = j + 1;
    // The parent's motion moved into this body's frame, plus the joint's turn about u: its motion subspace is
    // (0, u), and V x (0, w) = (v x w, omega x w).
    const Mat3<S> Et = R[j].transpose();
    const Vec3<S> r = joint.placement.translation().template cast<S>();
    const Vec3<S> wp = V[parent].template tail<3>(), dwp = A[parent].template tail<3>();
    const Vec3<S> turn = joint.axis * v[6 + j];
    const Vec3<S> omega = Et * wp + turn;
    const Vec3<S> vel = Et * (V[parent].template head<3>() + wp.cross(r));
    const Vec3<S> domega = Et * dwp + joint.axis * a[6 + j] + omega.cross(turn);
    const Vec3<S> acc = Et * (A[parent].template head<3>() + dwp.cross(r)) + vel.cross(turn);
    V[body].template head<3>() = vel;
    V[body].template tail<3>() = omega;
    A[body].template head<3>() = acc;
    A[body].template tail<3>() = domega;
    F[body] = bodyForce<S>(bodyInertia(joint.mass, joint.com, joint.inertia), vel, omega, acc, domega);
  }
  for (int j = nq - 1; j >= 0; --j) {   // children's forces to their parents: (E f, E n + r x E f)
    const Joint& joint = model.joints()[j];
    tau[6 + j] = joint.axis.cast<S>().dot(F[j + 1].template tail<3>());
    const Vec3<S> f = R[j] * F[j + 1].template head<3>();
    const Vec3<S> n = R[j] * F[j + 1].template tail<3>() + joint.placement.translation().template cast<S>().cross(f);
    F[joint.parent + 1].template head<3>() += f;
    F[joint.parent + 1].template tail<3>() += n;
  }
  tau.template head<6>() = F[0];
}

}  // namespace

DynamicsData::DynamicsData(const RobotModel& model)
    : R(model.nq()), V(model.nq() + 1), A(model.nq() + 1), F(model.nq() + 1), tau(Eigen::VectorXd::Zero(6 + model.nq())) {}

DynamicsData& dynamicsScratch(const RobotModel& model) {
  thread_local std::unique_ptr<DynamicsData> data;
  if (!data || data->R.size() != static_cast<size_t>(model.nq())) data = std::make_unique<DynamicsData>(model);
  return *data;
}

const Eigen::VectorXd& rnea(const RobotModel& model, DynamicsData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                            const Eigen::Ref<const Eigen::VectorXd>& v, const Eigen::Ref<const Eigen::VectorXd>& a,
                            const Eigen::Vector3d& g_b) {
  checkSize(model, q.size(), v.size(), a.size());
  rneaPasses<double>(model, q, v, a, g_b, data.R, data.V, data.A, data.F, data.tau);
  return data.tau;
}

namespace {
/// rneaDerivatives with derivative vectors of type D (fixed size where the count is known: no heap, SIMD).
template <class D>
void differentiate(const RobotModel& model, const Eigen::Ref<const Eigen::VectorXd>& q,
                   const Eigen::Ref<const Eigen::VectorXd>& v, const Eigen::Ref<const Eigen::VectorXd>& a,
                   const Eigen::Vector3d& g_b, RneaDerivatives& out) {
  using AD = Eigen::AutoDiffScalar<D>;
  const int nq = model.nq(), nv = 6 + nq, nd = nq + nv;
  VecX<AD> qd(nq), vd(nv), ad(nv), tau(nv);
  for (int i = 0; i < nq; ++i) qd[i] = AD(q[i], nd, i);
  for (int i = 0; i < nv; ++i) vd[i] = AD(v[i], nd, nq + i);
  for (int i = 0; i < nv; ++i) ad[i] = AD(a[i], D::Zero(nd));
  std::vector<Mat3<AD>> R(nq);
  std::vector<Vec6<AD>> V(nq + 1), A(nq + 1), F(nq + 1);
  rneaPasses<AD>(model, qd, vd, ad, g_b, R, V, A, F, tau);
  out.tau.resize(nv);
  out.dq.resize(nv, nq);
  out.dv.resize(nv, nv);
  for (int r = 0; r < nv; ++r) {
    out.tau[r] = tau[r].value();
    const auto& d = tau[r].derivatives();
    if (d.size() == 0) {   // a row no input reaches (never for a connected model)
      out.dq.row(r).setZero();
      out.dv.row(r).setZero();
      continue;
    }
    out.dq.row(r) = d.head(nq).transpose();
    out.dv.row(r) = d.tail(nv).transpose();
  }
}

/// The directions of a quadruped's (q, v): 12 + 18.
constexpr int kQuadrupedDirections = 2 * kNumLegs * kJointsPerLeg + 6;
}  // namespace

RneaDerivatives rneaDerivatives(const RobotModel& model, const Eigen::Ref<const Eigen::VectorXd>& q,
                                const Eigen::Ref<const Eigen::VectorXd>& v, const Eigen::Ref<const Eigen::VectorXd>& a,
                                const Eigen::Vector3d& g_b) {
  checkSize(model, q.size(), v.size(), a.size());
  // Forward mode: one pass carries the derivatives along the nq + nv directions of (q, v); tau is affine in a,
  // with slope M(q).
  const int nd = 2 * model.nq() + 6;
  if (nd > kMaxDerivatives) throw std::invalid_argument("rneaDerivatives: the model has too many joints");
  RneaDerivatives out;
  if (nd == kQuadrupedDirections)
    differentiate<Eigen::Matrix<double, kQuadrupedDirections, 1>>(model, q, v, a, g_b, out);
  else
    differentiate<Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxDerivatives, 1>>(model, q, v, a, g_b, out);
  out.da = massMatrix(model, dynamicsScratch(model), q);
  return out;
}

Eigen::VectorXd nonlinearEffects(const RobotModel& model, DynamicsData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                                 const Eigen::Ref<const Eigen::VectorXd>& v, const Eigen::Vector3d& g_b) {
  return rnea(model, data, q, v, Eigen::VectorXd::Zero(6 + model.nq()), g_b);
}

Eigen::MatrixXd massMatrix(const RobotModel& model, DynamicsData& data, const Eigen::Ref<const Eigen::VectorXd>& q) {
  const int nq = model.nq(), nv = 6 + nq;
  if (q.size() != nq) throw std::invalid_argument("q: expected " + std::to_string(nq) + " joint angles");
  for (int j = 0; j < nq; ++j) data.R[j] = jointRotation<double>(model.joints()[j], q[j]);
  // composite inertias, each in its body's frame, accumulated from the leaves
  std::vector<Matrix6d> Ic(nq + 1);
  Ic[0] = bodyInertia(model.baseMass(), model.baseCom(), model.baseInertia()).matrix();
  std::vector<Matrix6d> X(nq);
  for (int j = 0; j < nq; ++j) {
    const Joint& joint = model.joints()[j];
    Ic[j + 1] = bodyInertia(joint.mass, joint.com, joint.inertia).matrix();
    X[j] = motionMatrix(data.R[j], joint.placement.translation());
  }
  for (int j = nq - 1; j >= 0; --j) Ic[model.joints()[j].parent + 1] += X[j].transpose() * Ic[j + 1] * X[j];
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(nv, nv);
  M.topLeftCorner<6, 6>() = Ic[0];
  for (int j = 0; j < nq; ++j) {
    Vector6d F = Ic[j + 1] * jointMotion(model.joints()[j]);   // the force that accelerates joint j alone
    M(6 + j, 6 + j) = model.joints()[j].axis.dot(F.tail<3>());
    int k = j;
    while (true) {   // up the ancestors: their columns feel the same force, moved to their frames
      F = X[k].transpose() * F;
      const int parent = model.joints()[k].parent;
      if (parent < 0) break;
      M(6 + parent, 6 + j) = M(6 + j, 6 + parent) = model.joints()[parent].axis.dot(F.tail<3>());
      k = parent;
    }
    M.block<6, 1>(0, 6 + j) = F;
    M.block<1, 6>(6 + j, 0) = F.transpose();
  }
  return M;
}

void validateMotion(const Motion& motion, int nq) {
  const Eigen::Index nv = 6 + nq;
  for (const auto& [x, name] : {std::pair{&motion.v, "v"}, std::pair{&motion.a, "a"}}) {
    if (x->size() != nv)
      throw std::invalid_argument(std::string(name) + ": expected " + std::to_string(nv) +
                                  " entries (base linear 3, angular 3, then the joints), got " + std::to_string(x->size()));
    if (!x->allFinite()) throw std::invalid_argument(std::string(name) + ": contains NaN or infinite values");
  }
}

Motion centroidalMotion(const RobotModel& model, DynamicsData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                        const Eigen::Vector3d& cdd, const Eigen::Vector3d& Ldot) {
  if (!cdd.allFinite() || !Ldot.allFinite())
    throw std::invalid_argument("com_acceleration and angular_momentum_rate: expected finite values");
  const int nv = 6 + model.nq();
  const Eigen::MatrixXd M = massMatrix(model, data, q);
  // The base block is the composite inertia about the base origin: [[m I, -m [c]x], [m [c]x, I_o]].
  const double m = M(0, 0);
  const Eigen::Matrix3d mc = M.block<3, 3>(3, 0);   // m [c]x
  const Eigen::Vector3d c(mc(2, 1) / m, mc(0, 2) / m, mc(1, 0) / m);
  const Eigen::Matrix3d Ic = M.block<3, 3>(3, 3) + mc * mc / m;   // I_o + m [c]x^2
  Motion motion{Eigen::VectorXd::Zero(nv), Eigen::VectorXd::Zero(nv)};
  const Eigen::Vector3d wd = Ic.ldlt().solve(Ldot);
  motion.a.head<3>() = cdd - wd.cross(c);
  motion.a.segment<3>(3) = wd;
  return motion;
}

}  // namespace latentctl
