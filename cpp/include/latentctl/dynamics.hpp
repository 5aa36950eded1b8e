#pragma once
/// \file dynamics.hpp
/// Inverse dynamics of the floating-base robot (docs/design.md, "Dynamic feasibility and dynamic gaits"): the
/// base placed at the identity, gravity g_b, everything in the base frame; Pinocchio's free-flyer convention.
///
/// The generalised velocity is v = (v_b, w_b, qd) in R^{6+nq}: the base's linear and angular velocity in its own
/// frame, then the joint rates; the acceleration a = (a_b, wd_b, qdd) is its time derivative in the same frame
/// (the spatial acceleration of the base, as Pinocchio's). The generalised force tau = M(q) a + h(q, v) is
/// (f_b, n_b, tau_j): the force and moment on the base (at its origin, base frame) [N, N m], then the joint
/// torques [N m]. Bodies are the base and one per revolute joint, with their lumped spatial inertias.

#include "latentctl/robot_model.hpp"

#include <Eigen/Core>

namespace latentctl {

using Vector6d = Eigen::Matrix<double, 6, 1>;

/// Buffers of one dynamics evaluation (one per thread); only their sizes depend on the model.
struct DynamicsData {
  explicit DynamicsData(const RobotModel& model);
  std::vector<Eigen::Matrix3d> R;        ///< parent -> joint frame rotation, per joint (joint axes in the parent)
  std::vector<Vector6d> V, A, F;         ///< per body (0: base, 1 + j: joint j): velocity, acceleration, force
  Eigen::VectorXd tau;                   ///< (6 + nq) generalised force of the last rnea
};

/// This thread's buffers for `model` (made once per thread and model size; overwritten by every call).
DynamicsData& dynamicsScratch(const RobotModel& model);

/// tau = M(q) a + h(q, v) (6 + nq) by the recursive Newton-Euler algorithm: q (nq) [rad], v, a (6 + nq),
/// gravity g_b (3) [m/s^2] in the base frame. Writes data.tau and returns it.
const Eigen::VectorXd& rnea(const RobotModel& model, DynamicsData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                            const Eigen::Ref<const Eigen::VectorXd>& v, const Eigen::Ref<const Eigen::VectorXd>& a,
                            const Eigen::Vector3d& g_b);

/// The most derivative directions of rneaDerivatives (nq + 6 + nq: q and v), in fixed-capacity storage.
inline constexpr int kMaxDerivatives = 48;

/// tau = rnea(q, v, a, g_b) and its exact partial derivatives (forward-mode automatic differentiation through
/// the same recursion): d tau / d q ((6 + nq) x nq), d tau / d v ((6 + nq) x (6 + nq)), d tau / d a = M(q).
struct RneaDerivatives {
  Eigen::VectorXd tau;
  Eigen::MatrixXd dq, dv, da;
};
RneaDerivatives rneaDerivatives(const RobotModel& model, const Eigen::Ref<const Eigen::VectorXd>& q,
                                const Eigen::Ref<const Eigen::VectorXd>& v, const Eigen::Ref<const Eigen::VectorXd>& a,
                                const Eigen::Vector3d& g_b);

/// h(q, v) = rnea(q, v, 0, g_b) (6 + nq): Coriolis, centrifugal and gravity terms.
Eigen::VectorXd nonlinearEffects(const RobotModel& model, DynamicsData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                                 const Eigen::Ref<const Eigen::VectorXd>& v, const Eigen::Vector3d& g_b);

/// The motion of a state: generalised velocity v and acceleration a (6 + nq each, the convention above).
struct Motion {
  Eigen::VectorXd v, a;
};

/// The one check of a motion's inputs. \throws std::invalid_argument naming the input when v or a has the wrong
/// size or a NaN or infinite entry.
void validateMotion(const Motion& motion, int nq);

/// The centroidal form (docs/oracle.md): the robot moving as one rigid body from rest (v = 0, qdd = 0) with CoM
/// acceleration cdd [m/s^2] and rate of angular momentum about the CoM Ldot [N m], both in the base frame. Its
/// angular acceleration is I_c^-1 Ldot (I_c the composite inertia about the CoM) and the base origin's
/// acceleration cdd - wd x c. Returns that motion.
Motion centroidalMotion(const RobotModel& model, DynamicsData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                        const Eigen::Vector3d& cdd, const Eigen::Vector3d& Ldot);

/// The joint-space inertia matrix M(q) ((6 + nq) x (6 + nq), symmetric positive definite) by the composite
/// rigid-body algorithm.
Eigen::MatrixXd massMatrix(const RobotModel& model, DynamicsData& data, const Eigen::Ref<const Eigen::VectorXd>& q);

}  // namespace latentctl
