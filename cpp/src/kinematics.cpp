/// \file kinematics.cpp
/// Forward kinematics, CoM, Jacobians and gravity torques by one forward and one backward pass.

#include "latentctl/kinematics.hpp"

namespace latentctl {

KinematicsData::KinematicsData(const RobotModel& model)
    : oMi(model.nq(), Eigen::Isometry3d::Identity()),
      axis_b(model.nq(), Eigen::Vector3d::Zero()),
      subtree_mass(model.nq(), 0.0),
      subtree_mc(model.nq(), Eigen::Vector3d::Zero()),
      feet(Matrix43::Zero()),
      com(Eigen::Vector3d::Zero()) {}

void forwardKinematics(const RobotModel& model, KinematicsData& data, const Eigen::Ref<const Eigen::VectorXd>& q) {
  const auto& joints = model.joints();
  for (int j = 0; j < model.nq(); ++j) {
    const Joint& joint = joints[j];
    const Eigen::Isometry3d& parent = joint.parent < 0 ? Eigen::Isometry3d::Identity() : data.oMi[joint.parent];
    data.oMi[j] = parent * joint.placement * Eigen::AngleAxisd(q[j], joint.axis);
    data.axis_b[j] = data.oMi[j].linear() * joint.axis;
  }
  for (int f = 0; f < kNumLegs; ++f) {
    const Frame& foot = model.feet()[f];
    const Eigen::Vector3d p = foot.parent < 0 ? foot.placement.translation()
                                              : Eigen::Vector3d(data.oMi[foot.parent] * foot.placement.translation());
    data.feet.row(f) = p.transpose();
  }
}

const Eigen::Vector3d& centerOfMass(const RobotModel& model, KinematicsData& data) {
  const auto& joints = model.joints();
  for (int j = 0; j < model.nq(); ++j) {
    data.subtree_mass[j] = joints[j].mass;
    data.subtree_mc[j] = joints[j].mass * (data.oMi[j] * joints[j].com);
  }
  // Parents precede children in the depth-first order, so one reverse sweep accumulates every subtree.
  Eigen::Vector3d mc = model.baseMass() * model.baseCom();
  for (int j = model.nq() - 1; j >= 0; --j) {
    const int parent = joints[j].parent;
    if (parent >= 0) {
      data.subtree_mass[parent] += data.subtree_mass[j];
      data.subtree_mc[parent] += data.subtree_mc[j];
    } else {
      mc += data.subtree_mc[j];
    }
  }
  data.com = mc / model.totalMass();
  return data.com;
}

Eigen::Matrix<double, 3, Eigen::Dynamic> footJacobian(const RobotModel& model, const KinematicsData& data, int foot) {
  Eigen::Matrix<double, 3, Eigen::Dynamic> J = Eigen::Matrix<double, 3, Eigen::Dynamic>::Zero(3, model.nq());
  const Eigen::Vector3d p = data.feet.row(foot).transpose();
  for (int j = model.feet()[foot].parent; j >= 0; j = model.joints()[j].parent)
    J.col(j) = data.axis_b[j].cross(p - data.oMi[j].translation());
  return J;
}

Eigen::Matrix<double, 3, Eigen::Dynamic> comJacobian(const RobotModel& model, const KinematicsData& data) {
  Eigen::Matrix<double, 3, Eigen::Dynamic> J(3, model.nq());
  for (int j = 0; j < model.nq(); ++j)
    J.col(j) = data.axis_b[j].cross(data.subtree_mc[j] - data.subtree_mass[j] * data.oMi[j].translation()) /
               model.totalMass();
  return J;
}

Eigen::VectorXd gravityTorques(const RobotModel& model, const KinematicsData& data, const Eigen::Vector3d& g_b) {
  // Holding torque about joint j: minus the moment of the subtree's weight about the joint axis.
  Eigen::VectorXd tau(model.nq());
  for (int j = 0; j < model.nq(); ++j) {
    const Eigen::Vector3d lever_m = data.subtree_mc[j] - data.subtree_mass[j] * data.oMi[j].translation();
    tau[j] = -data.axis_b[j].dot(lever_m.cross(g_b));
  }
  return tau;
}

}  // namespace latentctl
