#pragma once
/// \file kinematics.hpp
/// Forward kinematics, centre of mass, foot Jacobians and gravity torques of a RobotModel, in the base
/// frame. Pinocchio-style: the model is constant, a KinematicsData holds the buffers of one evaluation, so
/// batches run on threads with one data object each.

#include "latentctl/robot_model.hpp"

namespace latentctl {

using Matrix43 = Eigen::Matrix<double, kNumLegs, 3, Eigen::RowMajor>;  ///< one row per foot [m]

/// Buffers of one kinematic evaluation.
struct KinematicsData {
  explicit KinematicsData(const RobotModel& model);
  std::vector<Eigen::Isometry3d> oMi;        ///< base -> joint frame, per joint
  std::vector<Eigen::Vector3d> axis_b;       ///< joint axis in the base frame
  std::vector<double> subtree_mass;          ///< mass of the joint's subtree [kg]
  std::vector<Eigen::Vector3d> subtree_mc;   ///< mass-weighted CoM of the subtree [kg m]
  Matrix43 feet;                             ///< foot positions [m]
  Eigen::Vector3d com;                       ///< whole-body centre of mass [m]
};

/// Joint placements and foot positions for joint angles `q` (nq) [rad]. Fills data.oMi, axis_b, feet.
void forwardKinematics(const RobotModel& model, KinematicsData& data, const Eigen::Ref<const Eigen::VectorXd>& q);

/// Whole-body CoM (base + legs) [m]; needs forwardKinematics. Also fills the subtree masses.
const Eigen::Vector3d& centerOfMass(const RobotModel& model, KinematicsData& data);

/// Jacobian d p_foot / d q (3 x nq) of foot `foot`; needs forwardKinematics.
Eigen::Matrix<double, 3, Eigen::Dynamic> footJacobian(const RobotModel& model, const KinematicsData& data, int foot);

/// Jacobian d com / d q (3 x nq); needs centerOfMass.
Eigen::Matrix<double, 3, Eigen::Dynamic> comJacobian(const RobotModel& model, const KinematicsData& data);

/// Joint torques that hold the legs' own weight under gravity `g_b` (base frame, m/s^2): the generalized
/// gravity G(q) of a base-fixed model, tau = -sum_k J_ck^T m_k g_b [N m]; needs centerOfMass.
Eigen::VectorXd gravityTorques(const RobotModel& model, const KinematicsData& data, const Eigen::Vector3d& g_b);

/// Result of the leg inverse kinematics.
struct IkResult {
  Eigen::VectorXd q;                         ///< joint angles (nq) [rad]
  /// per leg: foot reached within tolerance by joint angles within the model's position limits
  std::array<bool, kNumLegs> converged{};
  std::array<double, kNumLegs> residual{};   ///< per leg: final foot position error [m]
  std::array<bool, kNumLegs> within_limits{};  ///< per leg: its joint angles within the position limits
  bool success() const { return converged[0] && converged[1] && converged[2] && converged[3]; }
};

/// Options of the leg inverse kinematics (damped Newton on each 3-joint leg).
struct IkOptions {
  double tolerance = 1e-12;  ///< foot position error accepted as converged [m]
  int max_iterations = 100;
  double damping = 1e-9;     ///< Levenberg-Marquardt damping floor [m^2]
};

/// Joint angles placing each foot at `feet_b` (4 x 3, base frame) [m], starting from `q_seed` (which picks
/// the knee branch). A leg that cannot reach its target, or reaches it only outside its joint limits, is
/// flagged in `converged` (the iteration itself is not bounded: its angles are the best reach found, and
/// `residual` and `within_limits` tell which test failed). Needs RobotModel::hasLegStructure().
IkResult inverseKinematics(const RobotModel& model, const Matrix43& feet_b, const Eigen::VectorXd& q_seed,
                           const IkOptions& options = IkOptions());

}  // namespace latentctl
