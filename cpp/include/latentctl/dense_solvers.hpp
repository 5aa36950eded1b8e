#pragma once
/// \file dense_solvers.hpp
/// Small dense solvers for the statics problems (a dozen variables, a few dozen rows), written for speed on
/// problems of that size: no allocation-heavy sparse machinery, no per-call set-up of an external solver.
///
/// - solveLp: min c^T y  s.t.  A y <= b, y free. Solved as its dual, min b^T w s.t. A^T w = -c, w >= 0, by a
///   two-phase tableau simplex (Dantzig pricing, Bland's rule after repeated degenerate pivots); the
///   tableau has only dim(y) rows, so pivots are cheap. y is read from the dual's simplex multipliers.
/// - solveQp: min 1/2 x^T H x + g^T x  s.t.  CE x = ce, CI x >= ci, H positive definite: the dual active-set
///   method of Goldfarb and Idnani (1983), which detects infeasibility directly.
/// - solveL1Penalty: the L1-penalised least-norm point of A y <= b (the unstable states' force distribution),
///   by a primal active-set method in y alone.

#include <Eigen/Core>
#include <limits>

namespace latentctl {

enum class SolverStatus : int {
  kOptimal = 0,
  kInfeasible = 1,      ///< no point satisfies the constraints
  kUnbounded = 2,       ///< the objective decreases without bound (LP only)
  kIterationLimit = 3,  ///< gave up: numerically troubled (the caller falls back, never guesses)
};

const char* toString(SolverStatus s);

struct LpResult {
  SolverStatus status = SolverStatus::kIterationLimit;
  Eigen::VectorXd y;       ///< minimiser (when optimal)
  double objective = 0.0;  ///< c^T y (when optimal)
  /// Optimal multipliers w >= 0 of the rows A y <= b as given (when optimal): c + A^T w = 0 and
  /// w_i (A_i y - b_i) = 0. They are the sensitivities of the optimal value to the right-hand side.
  Eigen::VectorXd dual;
  int iterations = 0;
};

/// min c^T y s.t. A y <= b (y free). Rows of A are scaled internally; `tol` is the feasibility tolerance
/// relative to unit-norm rows. Rows whose right-hand side, so scaled, exceeds `held_rhs` are held back and
/// added only if the solution without them violates them (the optimum is the same; the simplex's rounding
/// is not swamped by their size). Solved through the dual: a primal that is infeasible is reported as
/// kInfeasible when its dual is unbounded, but as kUnbounded when the dual is infeasible too (possible only
/// for c != 0; the depth LP never is: its cap row t >= -cap makes its dual feasible).
LpResult solveLp(const Eigen::VectorXd& c, const Eigen::MatrixXd& A, const Eigen::VectorXd& b, double tol = 1e-9,
                 int max_iterations = 500, double held_rhs = std::numeric_limits<double>::infinity());

struct QpResult {
  SolverStatus status = SolverStatus::kIterationLimit;
  Eigen::VectorXd x;       ///< minimiser (when optimal)
  double objective = 0.0;  ///< 1/2 x^T H x + g^T x
  int iterations = 0;
};

/// min_y |y|^2 + sum_i phi(a_i^T y - b_i), phi(r) = weight r + reg r^2 for r > 0 and 0 otherwise (reg > 0):
/// the L1-penalised least-norm point, which is the slack QP min |y|^2 + weight sum s + reg |s|^2 s.t.
/// s >= A y - b, s >= 0 with the slacks eliminated. A primal active-set method on y alone (d variables, not
/// d + m): each iteration solves the smooth model of the current pieces with the rows at their kink held at
/// zero, steps to it or to the first row that reaches its kink, and frees a held row whose multiplier leaves
/// [0, weight]. x is y; kIterationLimit when it did not converge (the caller falls back to solveQp).
QpResult solveL1Penalty(const Eigen::MatrixXd& A, const Eigen::VectorXd& b, double weight, double reg,
                        int max_iterations = 500);

/// A QP in the form solveQp takes.
struct QpProblem {
  Eigen::MatrixXd H;
  Eigen::VectorXd g;
  Eigen::MatrixXd CE;
  Eigen::VectorXd ce;
  Eigen::MatrixXd CI;
  Eigen::VectorXd ci;
};

/// min 1/2 x^T H x + g^T x s.t. CE x = ce, CI x >= ci (H symmetric positive definite).
QpResult solveQp(const Eigen::MatrixXd& H, const Eigen::VectorXd& g, const Eigen::MatrixXd& CE, const Eigen::VectorXd& ce,
                 const Eigen::MatrixXd& CI, const Eigen::VectorXd& ci, double tol = 1e-9, int max_iterations = 500);
inline QpResult solveQp(const QpProblem& p, double tol = 1e-9, int max_iterations = 500) {
  return solveQp(p.H, p.g, p.CE, p.ce, p.CI, p.ci, tol, max_iterations);
}

}  // namespace latentctl
