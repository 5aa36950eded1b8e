/// \file dense_solvers.cpp
/// The dense simplex (via the dual) and the Goldfarb-Idnani QP of dense_solvers.hpp.

#include "latentctl/dense_solvers.hpp"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace latentctl {

const char* toString(SolverStatus s) {
  switch (s) {
    case SolverStatus::kOptimal: return "optimal";
    case SolverStatus::kInfeasible: return "infeasible";
    case SolverStatus::kUnbounded: return "unbounded";
    case SolverStatus::kIterationLimit: return "iteration_limit";
  }
  return "unknown";
}

namespace {

/// Standard-form tableau: rows 0..m-1 constraints, row m the reduced costs; last column the right-hand side.
struct Tableau {
  // Row-major: a pivot updates whole rows.
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> T;
  std::vector<int> basis;
  int m, n;  // constraint rows, columns (without rhs)

  void pivot(int r, int c) {
    T.row(r) /= T(r, c);
    for (int i = 0; i <= m; ++i) {
      if (i == r) continue;
      const double f = T(i, c);
      if (f != 0.0) T.row(i) -= f * T.row(r);
    }
    basis[r] = c;
  }

  /// Minimise the cost whose reduced costs are in row m, over the columns j < `entering` (the others may be
  /// basic but never enter). Returns kOptimal, kUnbounded or kIterationLimit.
  SolverStatus run(int entering, double tol, int max_iterations, int& iterations) {
    int degenerate = 0;
    for (; iterations < max_iterations; ++iterations) {
      const bool bland = degenerate > 20;
      int c = -1;
      if (bland) {  // the lowest index with a negative reduced cost
        for (int j = 0; j < entering && c < 0; ++j)
          if (T(m, j) < -tol) c = j;
      } else {  // Dantzig: the most negative reduced cost, the first such column. The minimum by a vectorised
        // reduction, then its index: a scan that tracks the index carries a dependency through every column.
        const auto costs = T.row(m).head(entering);
        const double best = costs.minCoeff();
        if (best < -tol)
          for (int j = 0; c < 0; ++j)
            if (costs[j] == best) c = j;
      }
      if (c < 0) return SolverStatus::kOptimal;
      // Harris's two-pass ratio test. Pass 1: the largest step that keeps every basic value above -tol.
      // Pass 2: of the rows whose own ratio is within that step, the largest pivot element (Bland: the
      // lowest basis index). Taking the plain minimum ratio picked pivots of ~1e-8 on degenerate vertices
      // (ratios of -1e-9 from rounding), whose amplified rounding then ended at a wrong "optimum".
      double bound = std::numeric_limits<double>::infinity();
      for (int i = 0; i < m; ++i)
        if (T(i, c) > tol) bound = std::min(bound, (std::max(T(i, n), 0.0) + tol) / T(i, c));
      if (!std::isfinite(bound)) return SolverStatus::kUnbounded;
      int r = -1;
      double ratio = 0.0;
      for (int i = 0; i < m; ++i) {
        if (T(i, c) <= tol) continue;
        const double q = std::max(T(i, n), 0.0) / T(i, c);
        if (q > bound) continue;
        if (r < 0 || (bland ? basis[i] < basis[r] : T(i, c) > T(r, c))) {
          r = i;
          ratio = q;
        }
      }
      degenerate = ratio <= tol ? degenerate + 1 : 0;
      pivot(r, c);
    }
    return SolverStatus::kIterationLimit;
  }
};


/// solveLp on rows already scaled to unit norm (zero rows allowed, with b >= 0); `dual` is that of these rows.
LpResult solveScaled(const Eigen::VectorXd& c, const Eigen::MatrixXd& A, const Eigen::VectorXd& b, double tol,
                     int max_iterations) {
  const int d = static_cast<int>(A.cols());  // primal variables = dual equality rows
  const int m = static_cast<int>(A.rows());  // primal rows = dual variables
  LpResult result;
  // Dual: min b^T w, A^T w = -c, w >= 0. Columns: w (m), artificials (d); rows flipped to rhs >= 0.
  Tableau tab{Eigen::MatrixXd::Zero(d + 1, m + d + 1), std::vector<int>(d), d, m + d};
  Eigen::VectorXd sign(d);
  for (int i = 0; i < d; ++i) {
    sign[i] = -c[i] >= 0.0 ? 1.0 : -1.0;
    tab.T.block(i, 0, 1, m) = sign[i] * A.col(i).transpose();
    tab.T(i, m + i) = 1.0;
    tab.T(i, m + d) = sign[i] * -c[i];
    tab.basis[i] = m + i;
  }
  // Phase 1: minimise the sum of artificials.
  for (int i = 0; i < d; ++i) tab.T.row(d) -= tab.T.row(i);
  for (int i = 0; i < d; ++i) tab.T(d, m + i) = 0.0;
  SolverStatus s = tab.run(m + d, tol, max_iterations, result.iterations);
  if (s == SolverStatus::kIterationLimit) return result;
  if (-tab.T(d, m + d) > tol * std::max(1.0, c.norm())) {
    // The dual is infeasible: the primal is unbounded or infeasible. With c = 0 the dual is always
    // feasible, so a caller that first checks feasibility with c = 0 reads this as unbounded.
    result.status = SolverStatus::kUnbounded;
    return result;
  }
  // Drive zero-level artificials out of the basis where a structural column can replace them.
  for (int i = 0; i < d; ++i) {
    if (tab.basis[i] < m) continue;
    for (int j = 0; j < m; ++j)
      if (std::abs(tab.T(i, j)) > 1e-9) {
        tab.pivot(i, j);
        break;
      }
  }
  // Phase 2: costs b on w, artificials (the last d columns) barred from entering; they stay in the tableau
  // to read B^-1.
  tab.T.row(d).setZero();
  tab.T.block(d, 0, 1, m) = b.transpose();
  for (int i = 0; i < d; ++i) {
    const int bj = tab.basis[i];
    if (bj < m) tab.T.row(d) -= b[bj] * tab.T.row(i);
  }
  s = tab.run(m, tol, max_iterations, result.iterations);
  if (s == SolverStatus::kIterationLimit) return result;
  if (s == SolverStatus::kUnbounded) {  // dual unbounded: primal infeasible
    result.status = SolverStatus::kInfeasible;
    return result;
  }
  // Simplex multipliers of the (row-flipped) dual: pi_i = -reduced cost of artificial i; undo the flip.
  result.y.resize(d);
  for (int i = 0; i < d; ++i) result.y[i] = -sign[i] * tab.T(d, m + i);
  result.objective = c.dot(result.y);
  // The dual's basic values are the multipliers of the rows.
  result.dual = Eigen::VectorXd::Zero(m);
  for (int i = 0; i < d; ++i) {
    const int j = tab.basis[i];
    if (j < m) result.dual[j] = std::max(0.0, tab.T(i, m + d));
  }
  result.status = SolverStatus::kOptimal;
  return result;
}

}  // namespace

LpResult solveLp(const Eigen::VectorXd& c, const Eigen::MatrixXd& A_in, const Eigen::VectorXd& b_in, double tol,
                 int max_iterations, double held_rhs) {
  const int m = static_cast<int>(A_in.rows());
  // Scale rows to unit norm so that tolerances mean the same on every row (vectorised over the column-major
  // matrix: a row at a time was a strided loop).
  const Eigen::VectorXd scale = A_in.rowwise().norm();
  const Eigen::VectorXd inv = (scale.array() > 0.0).select(scale.cwiseInverse(), 1.0);
  const Eigen::MatrixXd A = inv.asDiagonal() * A_in;
  const Eigen::VectorXd b = b_in.cwiseProduct(inv);
  std::vector<int> rows, held;
  rows.reserve(m);
  for (int i = 0; i < m; ++i) {
    const double s = scale[i];
    if (s == 0.0 && b[i] < -tol) {  // 0 <= b with b < 0: a constant row that can never hold
      LpResult infeasible;
      infeasible.status = SolverStatus::kInfeasible;
      return infeasible;
    }
    (s > 0.0 && b[i] > held_rhs ? held : rows).push_back(i);
  }
  // Rows with a huge right-hand side (a torque limit of 1e9 N m) put costs of that size into the dual's
  // reduced costs, whose rounding then swamps the others: they are held back while the solution satisfies
  // them, which leaves the optimum unchanged, and added where it does not.
  if (held.empty()) {  // the usual case: every row at once, no copy
    LpResult r = solveScaled(c, A, b, tol, max_iterations);
    if (r.status == SolverStatus::kOptimal) r.dual = r.dual.cwiseQuotient(scale);  // undo the scaling
    return r;
  }
  int iterations = 0;
  for (;;) {
    Eigen::MatrixXd As(rows.size(), A.cols());
    Eigen::VectorXd bs(rows.size());
    for (size_t k = 0; k < rows.size(); ++k) {
      As.row(k) = A.row(rows[k]);
      bs[k] = b[rows[k]];
    }
    LpResult r = solveScaled(c, As, bs, tol, max_iterations);
    iterations += r.iterations;
    r.iterations = iterations;
    std::vector<int> violated;
    if (r.status == SolverStatus::kOptimal) {
      for (const int i : held)
        if (A.row(i).dot(r.y) > b[i]) violated.push_back(i);
    } else if (r.status == SolverStatus::kUnbounded && !held.empty()) {
      violated = held;  // the held rows may be what bounds it
    }
    if (violated.empty()) {
      if (r.status == SolverStatus::kOptimal) {  // undo the scaling for the caller's rows
        Eigen::VectorXd dual = Eigen::VectorXd::Zero(m);
        for (size_t k = 0; k < rows.size(); ++k) dual[rows[k]] = r.dual[k] / scale[rows[k]];
        r.dual = std::move(dual);
      }
      return r;
    }
    for (const int i : violated) {
      rows.push_back(i);
      held.erase(std::find(held.begin(), held.end(), i));
    }
  }
}

QpResult solveQp(const Eigen::MatrixXd& H, const Eigen::VectorXd& g, const Eigen::MatrixXd& CE, const Eigen::VectorXd& ce,
                 const Eigen::MatrixXd& CI, const Eigen::VectorXd& ci, double tol, int max_iterations) {
  const int n = static_cast<int>(H.rows());
  const int me = static_cast<int>(CE.rows());
  const int mi = static_cast<int>(CI.rows());
  QpResult result;
  // Work in the metric of H = L L^T: with J = L^-T, the step for adding constraint np is
  // z = J (I - Q Q^T) J^T np and the dual step r = R^-1 Q^T J^T np, where Q R is the QR factorisation of
  // J^T N (N = active normals). QR keeps the conditioning of N, unlike the normal equations N^T H^-1 N,
  // which square it (that produced wild steps on nearly dependent constraints).
  const bool diagonal = H.isDiagonal(0.0);
  Eigen::MatrixXd Jt;       // J^T = L^-1 (dense case)
  Eigen::VectorXd jdiag;    // diagonal of J (diagonal case)
  if (diagonal) {
    if ((H.diagonal().array() <= 0.0).any()) return result;
    jdiag = H.diagonal().cwiseSqrt().cwiseInverse();
  } else {
    const Eigen::LLT<Eigen::MatrixXd> llt(H);
    if (llt.info() != Eigen::Success) return result;
    Jt = llt.matrixL().solve(Eigen::MatrixXd::Identity(n, n));
  }
  auto applyJt = [&](const auto& M) -> Eigen::MatrixXd {
    return diagonal ? Eigen::MatrixXd(jdiag.asDiagonal() * M) : Eigen::MatrixXd(Jt * M);
  };
  auto applyJ = [&](const auto& M) -> Eigen::MatrixXd {
    return diagonal ? Eigen::MatrixXd(jdiag.asDiagonal() * M) : Eigen::MatrixXd(Jt.transpose() * M);
  };

  Eigen::VectorXd x = -applyJ(applyJt(g));  // unconstrained minimum -H^-1 g
  struct Active {
    int k;               // < 0 for equalities, else the inequality row
    Eigen::VectorXd nrm; // normal as added (equalities possibly negated)
    double u;            // multiplier
  };
  std::vector<Active> act;
  const double inf = std::numeric_limits<double>::infinity();

  // Make constraint np^T x >= bp (or == bp) active: the primal-dual step of Goldfarb-Idnani, dropping
  // inequalities whose multipliers would turn negative. Returns false when the problem is infeasible.
  auto add = [&](int k, Eigen::VectorXd np, double bp, bool equality) -> bool {
    double sp = np.dot(x) - bp;
    if (equality && sp > 0.0) {  // an equality may be approached from either side: flip it
      np = -np;
      bp = -bp;
      sp = -sp;
    }
    double up = 0.0;
    for (; result.iterations < max_iterations; ++result.iterations) {
      const int p = static_cast<int>(act.size());
      Eigen::VectorXd z, r;
      const Eigen::VectorXd d = applyJt(np);
      if (p == 0) {
        z = applyJ(d);
      } else {
        Eigen::MatrixXd N(n, p);
        for (int a = 0; a < p; ++a) N.col(a) = act[a].nrm;
        const Eigen::HouseholderQR<Eigen::MatrixXd> qr(applyJt(N));
        const Eigen::MatrixXd Q = qr.householderQ() * Eigen::MatrixXd::Identity(n, p);
        const Eigen::VectorXd qd = Q.transpose() * d;
        r = qr.matrixQR().topLeftCorner(p, p).triangularView<Eigen::Upper>().solve(qd);
        z = applyJ(Eigen::VectorXd(d - Q * qd));
      }
      double t1 = inf;
      int drop = -1;
      for (int a = 0; a < p; ++a) {
        if (act[a].k < 0 || r[a] <= 1e-12) continue;
        if (act[a].u / r[a] < t1) {
          t1 = act[a].u / r[a];
          drop = a;
        }
      }
      // z^T np >= 0 in exact arithmetic; a tiny value means np depends on the active normals numerically.
      const double zn = z.dot(np);
      const bool no_primal_step = z.norm() <= 1e-12 * std::max(1.0, np.norm()) || !(zn > 1e-14 * np.squaredNorm());
      const double t2 = no_primal_step ? inf : -sp / zn;
      // np depends on the active normals: the constraint can only hold if it already does.
      if (no_primal_step && drop < 0) return equality ? std::abs(sp) <= tol : sp >= -tol;
      const double t = std::min(t1, t2);
      if (!std::isfinite(t)) return false;  // numerically troubled: reported, never a crash
      if (!no_primal_step) x += t * z;
      for (int a = 0; a < p; ++a) act[a].u -= t * r[a];
      up += t;
      sp = np.dot(x) - bp;
      if (t == t2 || drop < 0) {
        act.push_back({k, np, up});
        return true;
      }
      act.erase(act.begin() + drop);
    }
    return false;
  };

  for (int k = 0; k < me; ++k) {
    if (!add(-1, CE.row(k).transpose(), ce[k], true)) {
      result.status = result.iterations >= max_iterations ? SolverStatus::kIterationLimit : SolverStatus::kInfeasible;
      return result;
    }
  }
  while (result.iterations < max_iterations) {
    int worst = -1;
    double worst_s = -tol;
    for (int k = 0; k < mi; ++k) {
      const double s = CI.row(k).dot(x) - ci[k];
      if (s >= worst_s) continue;
      bool is_active = false;
      for (const auto& a : act) is_active = is_active || a.k == k;
      if (!is_active) {
        worst_s = s;
        worst = k;
      }
    }
    if (worst < 0) {
      result.status = SolverStatus::kOptimal;
      result.x = x;
      result.objective = 0.5 * x.dot(H * x) + g.dot(x);
      return result;
    }
    if (!add(worst, CI.row(worst).transpose(), ci[worst], false)) {
      result.status = result.iterations >= max_iterations ? SolverStatus::kIterationLimit : SolverStatus::kInfeasible;
      return result;
    }
  }
  return result;
}

QpResult solveL1Penalty(const Eigen::MatrixXd& A, const Eigen::VectorXd& b, double weight, double reg,
                        int max_iterations) {
  const Eigen::Index d = A.cols(), m = A.rows();
  enum class Piece : unsigned char { kSatisfied, kViolated, kKink };  // r < 0, r > 0, r = 0 held
  QpResult result;
  Eigen::VectorXd y = Eigen::VectorXd::Zero(d);
  Eigen::VectorXd r = -b;
  std::vector<Piece> piece(m);
  for (Eigen::Index i = 0; i < m; ++i) piece[i] = r[i] > 0.0 ? Piece::kViolated : Piece::kSatisfied;
  std::vector<int> kinks;
  const double mu_tol = 1e-9 * weight;
  Eigen::MatrixXd M(d, d), AZ, MinvAZt;
  Eigen::VectorXd h(d), mu;
  int skip = -1;  // a row the line search ignores once: just freed, or dependent on the held rows
  int zero_steps = 0;  // iterations in a row that did not lower the objective
  double f_last = std::numeric_limits<double>::infinity();
  const int kMaxZeroSteps = static_cast<int>(2 * d + 4);
  for (; result.iterations < max_iterations; ++result.iterations) {
    // The smooth model of the current pieces: y^T M y + h^T y, M = I + reg A_V^T A_V, h = A_V^T (weight - 2 reg b_V).
    M.setIdentity();
    h.setZero();
    for (Eigen::Index i = 0; i < m; ++i) {
      if (piece[i] != Piece::kViolated) continue;
      M.selfadjointView<Eigen::Lower>().rankUpdate(A.row(i).transpose(), reg);
      h += (weight - 2.0 * reg * b[i]) * A.row(i).transpose();
    }
    const Eigen::LLT<Eigen::MatrixXd> llt(M.selfadjointView<Eigen::Lower>());
    const Eigen::VectorXd Minv_h = llt.solve(h);
    Eigen::VectorXd target = -0.5 * Minv_h;
    const Eigen::Index z = static_cast<Eigen::Index>(kinks.size());
    if (z > 0) {  // held rows: A_Z y = b_Z, multipliers mu from (A_Z M^-1 A_Z^T) mu = -2 b_Z - A_Z M^-1 h
      AZ.resize(z, d);
      Eigen::VectorXd bZ(z);
      for (Eigen::Index k = 0; k < z; ++k) {
        AZ.row(k) = A.row(kinks[k]);
        bZ[k] = b[kinks[k]];
      }
      MinvAZt = llt.solve(AZ.transpose());
      const Eigen::LDLT<Eigen::MatrixXd> schur(AZ * MinvAZt);
      if (schur.info() != Eigen::Success) return result;
      mu = schur.solve(-2.0 * bZ - AZ * Minv_h);
      if (!mu.allFinite()) return result;
      target -= 0.5 * MinvAZt * mu;
    }
    // Step towards the model's minimiser, stopping where a free row first reaches its kink.
    const Eigen::VectorXd p = target - y;
    const int skipped = skip;
    skip = -1;
    const Eigen::VectorXd Ap = A * p;
    double alpha = 1.0;
    int hit = -1;
    const double p_norm = p.norm();
    for (Eigen::Index j = 0; j < m; ++j) {
      if (piece[j] == Piece::kKink || j == skipped) continue;
      const double rate = Ap[j];
      if (std::abs(rate) <= 1e-13 * A.row(j).norm() * p_norm) continue;  // parallel to the kink
      const bool towards = piece[j] == Piece::kSatisfied ? rate > 0.0 : rate < 0.0;
      if (!towards) continue;
      const double a = std::max(0.0, -r[j] / rate);
      if (a < alpha) {
        alpha = a;
        hit = static_cast<int>(j);
      }
    }
    y += alpha * p;
    r += alpha * Ap;
    // Degenerate vertices (an unloaded foot: its four pyramid faces at zero at once) can make the held set
    // cycle without moving; give up after a run of zero steps, for the caller's fallback.
    const Eigen::VectorXd viol = r.cwiseMax(0.0);
    const double f = y.squaredNorm() + weight * viol.sum() + reg * viol.squaredNorm();
    zero_steps = f >= f_last - 1e-13 * std::abs(f_last) ? zero_steps + 1 : 0;
    f_last = std::min(f, f_last);
    if (zero_steps > kMaxZeroSteps) return result;
    if (hit >= 0) {
      r[hit] = 0.0;
      // A row in the span of the held ones (the faces of an unloaded foot's pyramid, four rows in 3-D) stays
      // at its kink with them; holding it too would make the multipliers singular. It stays free, satisfied.
      bool dependent = false;
      if (z > 0) {
        const Eigen::VectorXd a = A.row(hit).transpose();
        const Eigen::VectorXd coeffs = AZ.transpose().colPivHouseholderQr().solve(a);
        dependent = (AZ.transpose() * coeffs - a).norm() <= 1e-9 * a.norm();
      }
      if (dependent) {
        piece[hit] = Piece::kSatisfied;
        skip = hit;
      } else {
        piece[hit] = Piece::kKink;
        kinks.push_back(hit);
      }
      continue;
    }
    // At the model's minimiser: optimal unless a held row's multiplier leaves the subgradient [0, weight].
    int release = -1;
    double worst = mu_tol;
    for (Eigen::Index k = 0; k < z; ++k) {
      const double excess = std::max(-mu[k], mu[k] - weight);
      if (excess > worst) {
        worst = excess;
        release = static_cast<int>(k);
      }
    }
    if (release < 0) {
      result.status = SolverStatus::kOptimal;
      result.x = y;
      const Eigen::VectorXd s = r.cwiseMax(0.0);
      result.objective = y.squaredNorm() + weight * s.sum() + reg * s.squaredNorm();
      return result;
    }
    piece[kinks[release]] = mu[release] < 0.0 ? Piece::kSatisfied : Piece::kViolated;
    skip = kinks[release];  // not caught again at its kink by the very next step (it leaves it)
    kinks.erase(kinks.begin() + release);
  }
  return result;
}

}  // namespace latentctl
