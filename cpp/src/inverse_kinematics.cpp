/// \file inverse_kinematics.cpp
/// Leg inverse kinematics: Levenberg-Marquardt on each 3-joint leg, seeded to pick the knee branch.

#include <cmath>
#include <stdexcept>

#include "latentctl/kinematics.hpp"

namespace latentctl {

IkResult inverseKinematics(const RobotModel& model, const Matrix43& feet_b, const Eigen::VectorXd& q_seed,
                           const IkOptions& options) {
  if (!model.hasLegStructure())
    throw std::invalid_argument("inverse kinematics needs four legs of three joints each");
  if (q_seed.size() != model.nq()) throw std::invalid_argument("IK seed must have nq entries");
  IkResult result;
  result.q = q_seed;
  KinematicsData data(model);
  const Eigen::VectorXd lower = model.lowerLimits(), upper = model.upperLimits();
  for (int leg = 0; leg < kNumLegs; ++leg) {
    const auto& idx = model.legJoints(leg);
    const Eigen::Vector3d target = feet_b.row(leg).transpose();
    forwardKinematics(model, data, result.q);
    Eigen::Vector3d err = target - data.feet.row(leg).transpose();
    double cost = err.squaredNorm();
    double lambda = 1e-3;
    for (int it = 0; it < options.max_iterations && std::sqrt(cost) > options.tolerance; ++it) {
      const Eigen::Matrix<double, 3, Eigen::Dynamic> Jfull = footJacobian(model, data, leg);
      Eigen::Matrix3d J;
      for (int k = 0; k < kJointsPerLeg; ++k) J.col(k) = Jfull.col(idx[k]);
      // Damped step; the damping shrinks while steps succeed (Newton near the solution) and grows when they
      // fail (gradient descent towards the closest reachable point for targets out of reach).
      bool improved = false;
      while (!improved && lambda < 1e8) {
        const Eigen::Matrix3d H = J.transpose() * J + (lambda + options.damping) * Eigen::Matrix3d::Identity();
        const Eigen::Vector3d dq = H.ldlt().solve(J.transpose() * err);
        Eigen::VectorXd q_try = result.q;
        for (int k = 0; k < kJointsPerLeg; ++k) q_try[idx[k]] += dq[k];
        forwardKinematics(model, data, q_try);
        const Eigen::Vector3d err_try = target - data.feet.row(leg).transpose();
        if (err_try.squaredNorm() < cost) {
          result.q = q_try;
          err = err_try;
          cost = err.squaredNorm();
          lambda = std::max(lambda * 0.1, 1e-12);
          improved = true;
        } else {
          lambda *= 10.0;
        }
      }
      if (!improved) {
        forwardKinematics(model, data, result.q);
        break;
      }
    }
    result.residual[leg] = std::sqrt(cost);
    result.within_limits[leg] = true;
    for (const int k : idx)  // the same 1e-12 rad slack as the dataset's joint-limit test
      result.within_limits[leg] = result.within_limits[leg] && result.q[k] >= lower[k] - 1e-12 && result.q[k] <= upper[k] + 1e-12;
    result.converged[leg] = result.residual[leg] <= options.tolerance && result.within_limits[leg];
  }
  return result;
}

}  // namespace latentctl
