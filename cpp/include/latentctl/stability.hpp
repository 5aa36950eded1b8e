#pragma once
/// \file stability.hpp
/// The static stability oracle: is there a contact force distribution that balances the robot within the
/// friction cones and the joint-torque limits? Plus the force distribution itself and the margin.
///
/// Backends share StaticsProblem:
/// - kLp: linearised cone. Label and depth by one dense LP; lambda* by a dense QP (Goldfarb-Idnani).
/// - kIpopt: the exact cone (or the pyramid, for cross-checks) as an NLP with Ipopt; the L1-slack problem
///   is solved directly and the label is "total slack <= tolerance".

#include <string>

#include "latentctl/dense_solvers.hpp"
#include "latentctl/dynamics.hpp"
#include "latentctl/feasible_region.hpp"
#include "latentctl/stability_gradient.hpp"
#include "latentctl/statics.hpp"

namespace latentctl {

enum class Backend { kLp, kIpopt };

/// Weight of the L1 penalty on constraint violation in the fallback force distribution [1/N]
/// (docs/design.md#statics-and-the-stability-lp).
inline constexpr double kViolationWeight = 1e4;
/// Quadratic weight on the slacks that makes the fallback strictly convex [1/N]; against the L1 weight its
/// effect on the solution is far below that of the |lambda|^2 term.
inline constexpr double kSlackRegularisation = 1e-2;
/// A state is stable when the LP depth is above -kStableTolerance [N].
inline constexpr double kStableTolerance = 1e-9;

/// Result for one static state.
struct StabilityResult {
  bool stable = false;
  /// Largest uniform tightening of every inequality row (rows scaled to unit norm in force space) that
  /// still admits a balanced force distribution [N]: > 0 strictly inside, < 0 the smallest uniform
  /// violation. Capped at kDepthCap. NaN for the Ipopt backend.
  double depth = 0.0;
  /// Total violation of the inequality rows (N for cone faces, N m for torques) by the L1-penalised force
  /// distribution, plus any balance residual: 0 when stable. The penalty trades a little violation for a
  /// smaller |lambda|^2, so this can lie a few per cent above the minimum total violation (up to 4.3 % on
  /// the ctest reference states; cpp/tests/test_statics.cpp bounds it by 5 %).
  double violation = 0.0;
  double margin = std::numeric_limits<double>::quiet_NaN();  ///< feasible-region margin [m] (if asked)
  Matrix43 forces = Matrix43::Zero();                         ///< lambda* [N], zero rows off contact
  Eigen::VectorXd torques;                                    ///< tau = G - sum J^T lambda* [N m]
  SolverStatus status = SolverStatus::kOptimal;               ///< of the force distribution solve
  int iterations = 0;
  StateGradient depth_gradient;   ///< of `depth` (with CheckOptions::gradient; lp backend)
  StateGradient margin_gradient;  ///< of `margin` (with CheckOptions::gradient and ::margin)
};

/// What StabilityOracle::check computes besides the label and depth.
struct CheckOptions {
  bool margin = false;    ///< the feasible region and its margin
  bool forces = true;     ///< lambda*, torques and violation (lp: without them, one LP decides)
  /// The depth too (lp, without forces). Without it, a state whose balance-only forces (x0, the least-norm
  /// balance) already satisfy every row is stable without the LP, and its depth is NaN.
  bool depth = true;
  bool gradient = false;  ///< exact gradients of the depth (and of the margin, with `margin`); lp backend
  /// The CoM of the balance (base frame) [m], in place of the one computed from q (a payload, a what-if
  /// query); gradients are then with respect to this CoM, and d/dq leaves it fixed.
  const Eigen::Vector3d* com = nullptr;
  /// The surface under each foot (normals and friction); nullptr: the ground normal to gravity, the oracle's mu.
  const ContactSurfaces* surfaces = nullptr;
  /// The state's motion (v, a): dynamic feasibility, the balance holding the inertial load M a + C v too, and
  /// gradients also with respect to v and a. nullptr: at rest (the static oracle; v = a = 0 gives its bits).
  const Motion* motion = nullptr;
};

inline constexpr double kDepthCap = 1e4;

class StabilityOracle {
 public:
  /// \throws std::invalid_argument for negative friction, bad limits, fewer than 3 cone edges, or an exact
  /// cone requested from the LP backend.
  StabilityOracle(const RobotModel& model, const StaticsParams& params, Backend backend);

  const RobotModel& model() const { return model_; }
  const StaticsParams& params() const { return params_; }
  Backend backend() const { return backend_; }

  /// Decide one state: joint angles q (nq) [rad], gravity in the base frame g_b [m/s^2], contact flags.
  /// `data` is scratch space (one per thread). Without `options.forces` the lp backend decides the label
  /// and depth only (one LP): forces stay zero, torques are G and `violation` is NaN for unstable states.
  /// \throws std::invalid_argument for gradients from the ipopt backend.
  StabilityResult check(KinematicsData& data, const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Vector3d& g_b,
                        const std::array<bool, kNumLegs>& contacts, const CheckOptions& options = {}) const;

  /// The feasible region of the CoM projection (linearised cone, Jacobians frozen at q) and the margin of
  /// the CoM computed from q; `surfaces` as in CheckOptions.
  FeasibleRegion feasibleRegion(KinematicsData& data, const Eigen::VectorXd& q, const Eigen::Vector3d& g_b,
                                const std::array<bool, kNumLegs>& contacts, double tolerance = 1e-4,
                                const ContactSurfaces* surfaces = nullptr) const;

  /// The acceleration region (docs/dynamics.md): at a state at rest (v = 0), the CoM accelerations in the
  /// ground plane of g_b (rigid-body translation: L_c-dot = 0, qdd = 0) for which it is feasible, as a polygon
  /// in (t1, t2) coordinates [m/s^2] about the commanded `cdd` (3) [m/s^2], whose component along the ground
  /// normal stays fixed. region.com is the commanded acceleration's (t1, t2) coordinates and region.margin its
  /// acceleration margin [m/s^2]. Linearised cone, as the feasible region.
  FeasibleRegion accelerationRegion(KinematicsData& data, const Eigen::VectorXd& q, const Eigen::Vector3d& g_b,
                                    const std::array<bool, kNumLegs>& contacts, const Eigen::Vector3d& cdd,
                                    double tolerance = 1e-4, const ContactSurfaces* surfaces = nullptr) const;

  /// Balance-only minimum-norm forces lambda_bal (the pseudo-inverse solution of the two balance equations,
  /// ignoring cones and limits) [N] and their torques tau_bal = G - sum J^T lambda_bal [N m]; with a motion,
  /// of the balance holding its inertial load too (G then includes the load's joint rows).
  std::pair<Matrix43, Eigen::VectorXd> balanceForces(KinematicsData& data, const Eigen::VectorXd& q,
                                                     const Eigen::Vector3d& g_b,
                                                     const std::array<bool, kNumLegs>& contacts,
                                                     const Motion* motion = nullptr) const;

 private:
  /// The problem of the feasible region: the pyramid, with the CoM offset along the ground tangents free.
  StaticsProblem freeComProblem(const KinematicsData& data, const Eigen::Vector3d& g_b,
                                const std::array<bool, kNumLegs>& contacts, const ContactSurfaces* surfaces,
                                const InertialLoad* load = nullptr) const;

  const RobotModel& model_;
  StaticsParams params_;
  Backend backend_;
};

/// The solves of the LP backend as problems (cpp/bench/bench_solvers.cpp gives them to other solvers too),
/// in the balance nullspace x = x0 + N y:
/// - the depth LP: min t over (y, t) s.t. (A_i y - b_i) / |A_i| <= t and t >= -kDepthCap;
/// - lambda* of a stable state: min |y|^2 s.t. A y <= b;
/// - the fallback of an unstable one: min |y|^2 + kViolationWeight sum s + kSlackRegularisation |s|^2 over
///   (y, s) s.t. s >= A y - b, s >= 0.
/// Here A = A_in N and b = b_in - A_in x0 (the inequality rows of `problem` in the nullspace).
struct NullspaceProblems {
  Eigen::MatrixXd A;
  Eigen::VectorXd b;
  Eigen::VectorXd depth_c;  ///< (d + 1): the cost of t
  Eigen::MatrixXd depth_A;  ///< (m + 1) x (d + 1)
  Eigen::VectorXd depth_b;
};
NullspaceProblems nullspaceProblems(const StaticsProblem& problem, const BalanceNullspace& e);
QpProblem minNormQp(const Eigen::MatrixXd& A, const Eigen::VectorXd& b);
QpProblem slackQp(const Eigen::MatrixXd& A, const Eigen::VectorXd& b);
/// The fallback's solve as the oracle does it: solveL1Penalty, and solveQp(slackQp) where that gives up (at
/// degenerate vertices, about 0.5 % of unstable states); x holds y alone (d).
QpResult solveFallback(const Eigen::MatrixXd& A, const Eigen::VectorXd& b);

/// Solve the problem with the LP backend (label, depth and, with `with_forces`, lambda*); the depth LP's
/// optimum is copied to `depth_solution` when given (for its gradient).
StabilityResult solveLinearised(const StaticsProblem& problem, bool with_forces = true,
                                DepthSolution* depth_solution = nullptr, bool with_depth = true);

/// Solve the problem with Ipopt (exact cone if problem.exact_cone). Defined in ipopt_backend.cpp.
StabilityResult solveIpopt(const StaticsProblem& problem);

}  // namespace latentctl
