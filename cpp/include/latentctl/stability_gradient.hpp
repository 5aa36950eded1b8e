#pragma once
/// \file stability_gradient.hpp
/// Exact gradients of the oracle's two continuous quantities (docs/oracle.md, "Gradients"):
///
/// - the depth of the stability LP, min t s.t. A_eq x = b_eq, (A_i x - b_i) / |A_i| <= t: by the envelope
///   theorem its derivative is that of the Lagrangian at the optimum, mu . d(A_eq x - b_eq) +
///   sum_i nu_i d((A_i x - b_i) / |A_i|), with nu the LP's dual and mu from stationarity in x;
/// - the feasible-region margin, the signed distance of the CoM projection to the polygon: a smooth function
///   of one or two polygon vertices, each the projection of a vertex x of the lifted polytope fixed by its
///   active rows M x = r; the adjoint rho = M^-T P^T dmargin/dv turns dx = -M^-1 (dM x - dr) into the same
///   contraction of row derivatives with weights rho.
///
/// Both contractions need only the derivatives of each row along the state theta = (q, g_b, c): foot
/// Jacobians and their derivatives (second-order kinematics), the derivative of G(q, g_b), and of the ground
/// frame (n, t1, t2) with respect to g_b. All are analytical.

#include "latentctl/dynamics.hpp"
#include "latentctl/feasible_region.hpp"
#include "latentctl/statics.hpp"

namespace latentctl {

/// Gradient of a scalar of one state.
struct StateGradient {
  Eigen::VectorXd q;        ///< d/dq (nq): through the kinematics, and through the CoM when it comes from q
  Eigen::Vector3d g_b;      ///< d/dg_b [per m/s^2]
  Eigen::Vector3d com;      ///< d/dc: the CoM of the balance (base frame) moved alone, G(q) unchanged [per m]
  /// d/dv and d/da (6 + nq each) of a moving state (CheckOptions::motion); empty at rest.
  Eigen::VectorXd v, a;
  /// The quantity is not differentiable here, or may not be: the derivative differs between optimal
  /// solutions of the LP (primal or dual: a change of active set; a merely degenerate LP, such as the four
  /// pyramid faces meeting at a foot on its cone's axis, is not flagged when every optimum gives the same
  /// derivative), an inaccurate solve, the depth at its cap, two polygon edges equally near, an incomplete
  /// region. The values are then those of the solver's active set, one of the smooth pieces that meet;
  /// NaN where there is no gradient at all (depth or margin -inf, a failed solve).
  bool degenerate = true;

  static StateGradient nan(int nq, bool moving = false);
};

/// The optimum of the depth LP in the full variables, as solveLinearised found it.
struct DepthSolution {
  bool optimal = false;
  Eigen::VectorXd x;        ///< forces (3 nc) at the optimum [N]
  double t = 0.0;           ///< -depth [N]
  Eigen::VectorXd nu;       ///< multipliers of the inequality rows (normalised rows minus t) [-]
  Eigen::MatrixXd N;        ///< the balance nullspace the LP was solved in (x = x0 + N y)
  bool cap_active = false;  ///< depth reached kDepthCap
};

/// Gradient of the depth [N per unit of theta] at the solution `sol` of `problem` (built at `data`, g_b).
/// `com_from_q`: the CoM of the balance is data.com computed from q (adds J_com^T d/dc to d/dq). `load`: the
/// derivatives of a moving state's inertial load (rnea with g = 0) the problem was built with; nullptr: at rest.
StateGradient depthGradient(const RobotModel& model, const KinematicsData& data, const StaticsProblem& problem,
                            const Eigen::Vector3d& g_b, const DepthSolution& sol, bool com_from_q,
                            const RneaDerivatives* load = nullptr);

/// Gradient of region.margin [m per unit of theta]; `problem` is the com_free problem the region was
/// computed from (its vertices' lifted solutions are region.lifted).
StateGradient marginGradient(const RobotModel& model, const KinematicsData& data, const StaticsProblem& problem,
                             const Eigen::Vector3d& g_b, const FeasibleRegion& region, bool com_from_q,
                             const RneaDerivatives* load = nullptr);

}  // namespace latentctl
