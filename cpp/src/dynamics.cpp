/// \file dynamics.cpp
/// Recursive Newton-Euler and composite rigid-body algorithms on spatial vectors (linear part first, as
/// Pinocchio's), each body's quantities in its own frame.

#include "latentctl/dynamics.hpp"

#include <Eigen/Geometry>

namespace latentctl {
namespace {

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

  /// The momentum (m v - h x w, I w + h x v) of a body moving with V = (v, w).
  Vector6d operator*(const Vector6d& V) const {
    const auto v = V.head<3>(), w = V.tail<3>();
    Vector6d out;
    out.head<3>() = m * v - h.cross(w);
    out.tail<3>() = I * w + h.cross(v);
    return out;
  }
  Matrix6d matrix() const {
    Matrix6d M;
    M << m * Eigen::Matrix3d::Identity(), -skew(h), skew(h), I;
    return M;
  }
};

Inertia bodyInertia(double mass, const Eigen::Vector3d& com, const Eigen::Matrix3d& I_origin) {
  return Inertia{mass, mass * com, I_origin};
}

/// V x W for motion vectors.
Vector6d crossMotion(const Vector6d& V, const Vector6d& W) {
  Vector6d out;
  out.head<3>() = V.tail<3>().cross(W.head<3>()) + V.head<3>().cross(W.tail<3>());
  out.tail<3>() = V.tail<3>().cross(W.tail<3>());
  return out;
}

/// V x* F for a force F = (f, n).
Vector6d crossForce(const Vector6d& V, const Vector6d& F) {
  Vector6d out;
  out.head<3>() = V.tail<3>().cross(F.head<3>());
  out.tail<3>() = V.tail<3>().cross(F.tail<3>()) + V.head<3>().cross(F.head<3>());
  return out;
}

/// A motion vector of the parent's frame in the child's (E: child axes in the parent, r: child origin).
Vector6d motionToChild(const Eigen::Matrix3d& E, const Eigen::Vector3d& r, const Vector6d& V) {
  Vector6d out;
  out.head<3>() = E.transpose() * (V.head<3>() + V.tail<3>().cross(r));
  out.tail<3>() = E.transpose() * V.tail<3>();
  return out;
}

/// A force of the child's frame in the parent's.
Vector6d forceToParent(const Eigen::Matrix3d& E, const Eigen::Vector3d& r, const Vector6d& F) {
  Vector6d out;
  out.head<3>() = E * F.head<3>();
  out.tail<3>() = E * F.tail<3>() + r.cross(out.head<3>());
  return out;
}

/// The 6 x 6 matrix of motionToChild.
Matrix6d motionMatrix(const Eigen::Matrix3d& E, const Eigen::Vector3d& r) {
  Matrix6d X = Matrix6d::Zero();
  X.topLeftCorner<3, 3>() = E.transpose();
  X.topRightCorner<3, 3>() = -E.transpose() * skew(r);
  X.bottomRightCorner<3, 3>() = E.transpose();
  return X;
}

void placeJoints(const RobotModel& model, DynamicsData& data, const Eigen::Ref<const Eigen::VectorXd>& q) {
  if (q.size() != model.nq()) throw std::invalid_argument("q: expected " + std::to_string(model.nq()) + " joint angles");
  for (int j = 0; j < model.nq(); ++j) {
    const Joint& joint = model.joints()[j];
    data.R[j] = joint.placement.linear() * Eigen::AngleAxisd(q[j], joint.axis).toRotationMatrix();
    data.p[j] = joint.placement.translation();
  }
}

Vector6d jointMotion(const Joint& joint) {
  Vector6d S;
  S << Eigen::Vector3d::Zero(), joint.axis;
  return S;
}

}  // namespace

DynamicsData::DynamicsData(const RobotModel& model)
    : R(model.nq()), p(model.nq()), V(model.nq() + 1), A(model.nq() + 1), F(model.nq() + 1),
      tau(Eigen::VectorXd::Zero(6 + model.nq())) {}

const Eigen::VectorXd& rnea(const RobotModel& model, DynamicsData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                            const Eigen::Ref<const Eigen::VectorXd>& v, const Eigen::Ref<const Eigen::VectorXd>& a,
                            const Eigen::Vector3d& g_b) {
  const int nq = model.nq(), nv = 6 + nq;
  if (v.size() != nv || a.size() != nv)
    throw std::invalid_argument("v and a: expected " + std::to_string(nv) + " entries (base 6, then the joints)");
  placeJoints(model, data, q);
  // the base: its velocity, and its acceleration with gravity folded in (a - g: the supports hold it up)
  data.V[0] = v.head<6>();
  data.A[0] = a.head<6>();
  data.A[0].head<3>() -= g_b;
  const Inertia base = bodyInertia(model.baseMass(), model.baseCom(), model.baseInertia());
  data.F[0] = base * data.A[0] + crossForce(data.V[0], base * data.V[0]);
  for (int j = 0; j < nq; ++j) {   // parents precede children
    const Joint& joint = model.joints()[j];
    const int parent = joint.parent + 1, body = j + 1;
    const Vector6d S = jointMotion(joint);
    const Vector6d vj = S * v[6 + j];
    data.V[body] = motionToChild(data.R[j], data.p[j], data.V[parent]) + vj;
    data.A[body] = motionToChild(data.R[j], data.p[j], data.A[parent]) + S * a[6 + j] + crossMotion(data.V[body], vj);
    const Inertia I = bodyInertia(joint.mass, joint.com, joint.inertia);
    data.F[body] = I * data.A[body] + crossForce(data.V[body], I * data.V[body]);
  }
  for (int j = nq - 1; j >= 0; --j) {
    const Joint& joint = model.joints()[j];
    data.tau[6 + j] = joint.axis.dot(data.F[j + 1].tail<3>());
    data.F[joint.parent + 1] += forceToParent(data.R[j], data.p[j], data.F[j + 1]);
  }
  data.tau.head<6>() = data.F[0];
  return data.tau;
}

Eigen::VectorXd nonlinearEffects(const RobotModel& model, DynamicsData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                                 const Eigen::Ref<const Eigen::VectorXd>& v, const Eigen::Vector3d& g_b) {
  return rnea(model, data, q, v, Eigen::VectorXd::Zero(6 + model.nq()), g_b);
}

Eigen::MatrixXd massMatrix(const RobotModel& model, DynamicsData& data, const Eigen::Ref<const Eigen::VectorXd>& q) {
  const int nq = model.nq(), nv = 6 + nq;
  placeJoints(model, data, q);
  // composite inertias, each in its body's frame, accumulated from the leaves
  std::vector<Matrix6d> Ic(nq + 1);
  Ic[0] = bodyInertia(model.baseMass(), model.baseCom(), model.baseInertia()).matrix();
  std::vector<Matrix6d> X(nq);
  for (int j = 0; j < nq; ++j) {
    const Joint& joint = model.joints()[j];
    Ic[j + 1] = bodyInertia(joint.mass, joint.com, joint.inertia).matrix();
    X[j] = motionMatrix(data.R[j], data.p[j]);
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

}  // namespace latentctl
