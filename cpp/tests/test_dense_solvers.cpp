/// ctest of the dense solvers (dense_solvers.hpp): solveLp and solveQp against closed-form optima, against
/// optimality certificates (KKT conditions checked here, with multipliers recovered independently), and
/// against a brute-force enumeration of active sets solved by Eigen's LU on the KKT system.

#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/QR>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "latentctl/dense_solvers.hpp"

using namespace latentctl;
using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

/// The status by name: doctest prints strings (latentctl::toString, found by ADL, hides its own).
std::string name(SolverStatus s) { return toString(s); }

MatrixXd randomMatrix(std::mt19937& rng, int rows, int cols) {
  std::normal_distribution<double> n(0.0, 1.0);
  MatrixXd M(rows, cols);
  for (int i = 0; i < rows; ++i)
    for (int j = 0; j < cols; ++j) M(i, j) = n(rng);
  return M;
}

VectorXd randomVector(std::mt19937& rng, int n) { return randomMatrix(rng, n, 1).col(0); }

/// Rows l <= y <= u as A y <= b.
void boxRows(const VectorXd& l, const VectorXd& u, MatrixXd& A, VectorXd& b) {
  const int n = static_cast<int>(l.size());
  A = MatrixXd::Zero(2 * n, n);
  b.resize(2 * n);
  for (int i = 0; i < n; ++i) {
    A(2 * i, i) = 1.0;
    b[2 * i] = u[i];
    A(2 * i + 1, i) = -1.0;
    b[2 * i + 1] = -l[i];
  }
}

/// The KKT conditions of min c^T y s.t. A y <= b with the solver's multipliers w: primal feasibility,
/// w >= 0, stationarity c + A^T w = 0, complementary slackness, and strong duality c^T y = -b^T w.
void checkLpKkt(const VectorXd& c, const MatrixXd& A, const VectorXd& b, const LpResult& r, double tol) {
  REQUIRE(name(r.status) == "optimal");
  REQUIRE(r.y.size() == A.cols());
  REQUIRE(r.dual.size() == A.rows());
  const VectorXd slack = A * r.y - b;
  const double scale = std::max(1.0, b.cwiseAbs().maxCoeff());
  INFO("max violation ", slack.maxCoeff(), ", min multiplier ", r.dual.minCoeff());
  CHECK(slack.maxCoeff() <= tol * scale);
  CHECK(r.dual.minCoeff() >= 0.0);
  CHECK((c + A.transpose() * r.dual).cwiseAbs().maxCoeff() <= tol * std::max(1.0, c.norm()));
  for (int i = 0; i < A.rows(); ++i) {
    INFO("row ", i, ": w = ", r.dual[i], ", A y - b = ", slack[i]);
    CHECK(std::abs(r.dual[i] * slack[i]) <= tol * scale * std::max(1.0, r.dual.cwiseAbs().maxCoeff()));
  }
  CHECK(std::abs(c.dot(r.y) - r.objective) <= 1e-12 * std::max(1.0, std::abs(r.objective)));
  CHECK(std::abs(r.objective + b.dot(r.dual)) <= tol * scale * std::max(1.0, r.dual.lpNorm<1>()));
}

/// The strictly convex QP min 1/2 x^T H x + g^T x s.t. CE x = ce, CI x >= ci by brute force: every subset
/// of the inequalities taken as equalities, its KKT system solved with Eigen's full-pivot LU, the feasible
/// subsets with nonnegative multipliers kept; the optimum is unique, so any of them is it.
bool bruteForceQp(const MatrixXd& H, const VectorXd& g, const MatrixXd& CE, const VectorXd& ce, const MatrixXd& CI,
                  const VectorXd& ci, VectorXd& x_best) {
  const int n = static_cast<int>(H.rows()), me = static_cast<int>(CE.rows()), mi = static_cast<int>(CI.rows());
  double best = std::numeric_limits<double>::infinity();
  for (unsigned mask = 0; mask < (1u << mi); ++mask) {
    std::vector<int> act;
    for (int k = 0; k < mi; ++k)
      if (mask & (1u << k)) act.push_back(k);
    const int m = me + static_cast<int>(act.size());
    if (m > n) continue;
    MatrixXd N(m, n);
    VectorXd rhs(m);
    N.topRows(me) = CE;
    rhs.head(me) = ce;
    for (size_t a = 0; a < act.size(); ++a) {
      N.row(me + a) = CI.row(act[a]);
      rhs[me + a] = ci[act[a]];
    }
    MatrixXd K = MatrixXd::Zero(n + m, n + m);
    K.topLeftCorner(n, n) = H;
    K.topRightCorner(n, m) = -N.transpose();
    K.bottomLeftCorner(m, n) = N;
    VectorXd r(n + m);
    r << -g, rhs;
    const Eigen::FullPivLU<MatrixXd> lu(K);
    if (lu.rank() < n + m) continue;
    const VectorXd sol = lu.solve(r);
    const VectorXd x = sol.head(n), u = sol.tail(m);
    if (((CI * x - ci).array() < -1e-9).any()) continue;
    if (me < m && (u.tail(m - me).array() < -1e-9).any()) continue;
    const double f = 0.5 * x.dot(H * x) + g.dot(x);
    if (f < best) {
      best = f;
      x_best = x;
    }
  }
  return std::isfinite(best);
}

}  // namespace

TEST_CASE("LP: a box, optimum at the corner given by the signs of c") {
  std::mt19937 rng(1);
  for (int trial = 0; trial < 20; ++trial) {
    const int n = 1 + trial % 7;
    const VectorXd c = randomVector(rng, n);
    const VectorXd l = -VectorXd::Random(n).cwiseAbs() - VectorXd::Constant(n, 0.1);
    const VectorXd u = VectorXd::Random(n).cwiseAbs() + VectorXd::Constant(n, 0.1);
    MatrixXd A;
    VectorXd b;
    boxRows(l, u, A, b);
    const LpResult r = solveLp(c, A, b);
    REQUIRE(name(r.status) == "optimal");
    for (int i = 0; i < n; ++i) {
      CAPTURE(i);
      CHECK(r.y[i] == doctest::Approx(c[i] > 0 ? l[i] : u[i]).epsilon(1e-12));
      // Multipliers: w_upper = max(0, -c_i), w_lower = max(0, c_i).
      CHECK(r.dual[2 * i] == doctest::Approx(std::max(0.0, -c[i])).epsilon(1e-12));
      CHECK(r.dual[2 * i + 1] == doctest::Approx(std::max(0.0, c[i])).epsilon(1e-12));
    }
    double f = 0.0;
    for (int i = 0; i < n; ++i) f += c[i] * (c[i] > 0 ? l[i] : u[i]);
    CHECK(r.objective == doctest::Approx(f).epsilon(1e-12));
  }
}

TEST_CASE("LP: a vertex of two rows, with its multipliers") {
  // min -x - y s.t. x + 2y <= 4, 3x + y <= 6, x, y >= 0: the optimum (8/5, 6/5) is where the first two rows
  // meet; c + A^T w = 0 gives w = (2/5, 1/5, 0, 0) and the value -14/5.
  MatrixXd A(4, 2);
  A << 1, 2, 3, 1, -1, 0, 0, -1;
  const VectorXd b = (VectorXd(4) << 4, 6, 0, 0).finished();
  const VectorXd c = (VectorXd(2) << -1, -1).finished();
  const LpResult r = solveLp(c, A, b);
  REQUIRE(name(r.status) == "optimal");
  CHECK(r.y[0] == doctest::Approx(1.6).epsilon(1e-12));
  CHECK(r.y[1] == doctest::Approx(1.2).epsilon(1e-12));
  CHECK(r.objective == doctest::Approx(-2.8).epsilon(1e-12));
  CHECK(r.dual[0] == doctest::Approx(0.4).epsilon(1e-12));
  CHECK(r.dual[1] == doctest::Approx(0.2).epsilon(1e-12));
  CHECK(std::abs(r.dual[2]) < 1e-12);
  CHECK(std::abs(r.dual[3]) < 1e-12);
  // Row scaling must not change the answer, only the multipliers (inversely).
  MatrixXd As = A;
  VectorXd bs = b;
  As.row(0) *= 1e3;
  bs[0] *= 1e3;
  As.row(1) *= 1e-3;
  bs[1] *= 1e-3;
  const LpResult s = solveLp(c, As, bs);
  REQUIRE(name(s.status) == "optimal");
  CHECK(s.y[0] == doctest::Approx(1.6).epsilon(1e-10));
  CHECK(s.y[1] == doctest::Approx(1.2).epsilon(1e-10));
  CHECK(s.dual[0] == doctest::Approx(0.4e-3).epsilon(1e-10));
  CHECK(s.dual[1] == doctest::Approx(0.2e3).epsilon(1e-10));
}

TEST_CASE("LP: a degenerate vertex (many rows through the optimum)") {
  // max y s.t. y - k x <= 1 for k = -3..3 and -1 <= x <= 1: seven rows meet at the unique optimum (0, 1).
  std::vector<double> ks = {-3, -2, -1, 0, 1, 2, 3};
  MatrixXd A(ks.size() + 2, 2);
  VectorXd b(ks.size() + 2);
  for (size_t i = 0; i < ks.size(); ++i) {
    A.row(i) << -ks[i], 1.0;
    b[i] = 1.0;
  }
  A.row(ks.size()) << 1, 0;
  b[ks.size()] = 1;
  A.row(ks.size() + 1) << -1, 0;
  b[ks.size() + 1] = 1;
  const VectorXd c = (VectorXd(2) << 0, -1).finished();
  const LpResult r = solveLp(c, A, b);
  REQUIRE(name(r.status) == "optimal");
  CHECK(std::abs(r.y[0]) < 1e-12);
  CHECK(r.y[1] == doctest::Approx(1.0).epsilon(1e-12));
  CHECK(r.objective == doctest::Approx(-1.0).epsilon(1e-12));
  checkLpKkt(c, A, b, r, 1e-9);
  // The redundant row x + y <= 2.8 through the optimum of the two-row vertex problem above.
  MatrixXd A2(5, 2);
  A2 << 1, 2, 3, 1, -1, 0, 0, -1, 1, 1;
  const VectorXd b2 = (VectorXd(5) << 4, 6, 0, 0, 2.8).finished();
  const VectorXd c2 = (VectorXd(2) << -1, -1).finished();
  const LpResult r2 = solveLp(c2, A2, b2);
  REQUIRE(name(r2.status) == "optimal");
  CHECK(r2.y[0] == doctest::Approx(1.6).epsilon(1e-12));
  CHECK(r2.y[1] == doctest::Approx(1.2).epsilon(1e-12));
  checkLpKkt(c2, A2, b2, r2, 1e-9);
}

TEST_CASE("LP: infeasible and unbounded problems are reported as such") {
  // x <= -1 and x >= 1.
  MatrixXd A(2, 1);
  A << 1, -1;
  const VectorXd b = (VectorXd(2) << -1, -1).finished();
  CHECK(name(solveLp(VectorXd::Ones(1), A, b).status) == "infeasible");
  // With c = 0 the dual is always feasible: this is how a caller asks "feasible at all?".
  CHECK(name(solveLp(VectorXd::Zero(1), A, b).status) == "infeasible");
  // A zero row with a negative right-hand side can never hold.
  MatrixXd Z = MatrixXd::Zero(1, 2);
  CHECK(name(solveLp(VectorXd::Ones(2), Z, VectorXd::Constant(1, -1.0)).status) == "infeasible");
  // ... with a nonnegative one it is no constraint at all: min x0 s.t. 0 <= 0, x0 >= -1 (x1 free, no cost).
  MatrixXd Z2(2, 2);
  Z2 << 0, 0, -1, 0;
  const LpResult z2 = solveLp((VectorXd(2) << 1, 0).finished(), Z2, (VectorXd(2) << 0, 1).finished());
  REQUIRE(name(z2.status) == "optimal");
  CHECK(z2.y[0] == doctest::Approx(-1.0).epsilon(1e-12));
  // min -x s.t. x >= 0: unbounded.
  MatrixXd U(1, 1);
  U << -1;
  CHECK(name(solveLp(VectorXd::Constant(1, -1.0), U, VectorXd::Zero(1)).status) == "unbounded");
  // min -x - y s.t. x - y <= 1, -x + y <= 1 (a strip): unbounded along (1, 1).
  MatrixXd S(2, 2);
  S << 1, -1, -1, 1;
  CHECK(name(solveLp((VectorXd(2) << -1, -1).finished(), S, VectorXd::Ones(2)).status) == "unbounded");
}

TEST_CASE("LP: random feasible problems satisfy the KKT conditions") {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    const int n = 2 + trial % 12, m = n + 1 + static_cast<int>(U(rng) * 3 * n);
    CAPTURE(trial);
    // Rows around an interior point y0, bounded by a box of half-width 10 about y0; a quarter of the rows
    // pass through y0 (degenerate when they are active).
    const MatrixXd G = randomMatrix(rng, m, n);
    const VectorXd y0 = randomVector(rng, n);
    VectorXd b = G * y0;
    for (int i = 0; i < m; ++i) b[i] += (i % 4 == 0) ? 0.0 : U(rng);
    MatrixXd Ab;
    VectorXd bb;
    boxRows(y0 - VectorXd::Constant(n, 10.0), y0 + VectorXd::Constant(n, 10.0), Ab, bb);
    MatrixXd A(m + 2 * n, n);
    A << G, Ab;
    VectorXd bv(m + 2 * n);
    bv << b, bb;
    const VectorXd c = randomVector(rng, n);
    const LpResult r = solveLp(c, A, bv);
    checkLpKkt(c, A, bv, r, 1e-9);
  }
}

TEST_CASE("LP: rows with a huge right-hand side held back give the same optimum") {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 50; ++trial) {
    const int n = 3 + trial % 6;
    CAPTURE(trial);
    MatrixXd Ab;
    VectorXd bb;
    boxRows(VectorXd::Constant(n, -1.0), VectorXd::Constant(n, 1.0), Ab, bb);
    // Rows a^T y <= 1e7, slack inside the box: held back, the optimum is that of the box.
    const MatrixXd H = randomMatrix(rng, 6, n);
    MatrixXd A(2 * n + 6, n);
    A << Ab, H;
    VectorXd b(2 * n + 6);
    b << bb, VectorXd::Constant(6, 1e7);
    const VectorXd c = randomVector(rng, n);
    const LpResult plain = solveLp(c, A, b);
    const LpResult held = solveLp(c, A, b, 1e-9, 500, 1e5);
    REQUIRE(name(plain.status) == "optimal");
    REQUIRE(name(held.status) == "optimal");
    CHECK((plain.y - held.y).cwiseAbs().maxCoeff() < 1e-9);
    checkLpKkt(c, A, b, held, 1e-9);
    // Only held rows bound it: |H y| <= 1e5 (bounded when H spans R^n, else unbounded), against the same
    // problem scaled to a small right-hand side (nothing held).
    const VectorXd big = VectorXd::Constant(6, 1e5);
    MatrixXd HH(12, n);
    HH << H, -H;
    VectorXd bh(12);
    bh << big, big;
    const LpResult only_held = solveLp(c, HH, bh, 1e-9, 500, 1e3);
    const LpResult reference = solveLp(c, HH / 1e5, bh / 1e5);
    REQUIRE(name(reference.status) == name(only_held.status));
    if (reference.status == SolverStatus::kOptimal)
      CHECK((only_held.y - reference.y).cwiseAbs().maxCoeff() < 1e-6 * std::max(1.0, reference.y.norm()));
  }
}

TEST_CASE("QP: equality constraints only, against the KKT system solved by LU") {
  std::mt19937 rng(3);
  for (int trial = 0; trial < 50; ++trial) {
    const int n = 2 + trial % 8, me = 1 + trial % (n - 1 > 0 ? n - 1 : 1);
    CAPTURE(trial);
    const MatrixXd R = randomMatrix(rng, n, n);
    const bool diagonal = trial % 3 == 0;  // the solver has a separate path for diagonal H
    MatrixXd H = diagonal ? MatrixXd((R.rowwise().norm().array() + 0.5).matrix().asDiagonal())
                          : MatrixXd(R * R.transpose() + MatrixXd::Identity(n, n));
    const VectorXd g = randomVector(rng, n);
    const MatrixXd CE = randomMatrix(rng, me, n);
    const VectorXd ce = randomVector(rng, me);
    MatrixXd K = MatrixXd::Zero(n + me, n + me);
    K.topLeftCorner(n, n) = H;
    K.topRightCorner(n, me) = CE.transpose();
    K.bottomLeftCorner(me, n) = CE;
    VectorXd rhs(n + me);
    rhs << -g, ce;
    const VectorXd x_ref = Eigen::FullPivLU<MatrixXd>(K).solve(rhs).head(n);
    const QpResult r = solveQp(H, g, CE, ce, MatrixXd(0, n), VectorXd(0));
    REQUIRE(name(r.status) == "optimal");
    CHECK((r.x - x_ref).cwiseAbs().maxCoeff() < 1e-9 * std::max(1.0, x_ref.cwiseAbs().maxCoeff()));
    CHECK(r.objective == doctest::Approx(0.5 * x_ref.dot(H * x_ref) + g.dot(x_ref)).epsilon(1e-9));
  }
}

TEST_CASE("QP: a box with diagonal H, optimum clamped coordinate-wise") {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> U(0.1, 3.0);
  for (int trial = 0; trial < 30; ++trial) {
    const int n = 1 + trial % 9;
    VectorXd h(n), g = 3.0 * randomVector(rng, n), l(n), u(n);
    for (int i = 0; i < n; ++i) {
      h[i] = U(rng);
      l[i] = -U(rng);
      u[i] = U(rng);
    }
    MatrixXd CI(2 * n, n);
    VectorXd ci(2 * n);
    CI.setZero();
    for (int i = 0; i < n; ++i) {  // x >= l, -x >= -u
      CI(2 * i, i) = 1.0;
      ci[2 * i] = l[i];
      CI(2 * i + 1, i) = -1.0;
      ci[2 * i + 1] = -u[i];
    }
    const QpResult r = solveQp(MatrixXd(h.asDiagonal()), g, MatrixXd(0, n), VectorXd(0), CI, ci);
    REQUIRE(name(r.status) == "optimal");
    for (int i = 0; i < n; ++i) CHECK(r.x[i] == doctest::Approx(std::clamp(-g[i] / h[i], l[i], u[i])).epsilon(1e-12));
  }
}

TEST_CASE("QP: random inequality problems against brute-force active sets") {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  int active_total = 0;
  for (int trial = 0; trial < 150; ++trial) {
    const int n = 2 + trial % 4, me = trial % 3 == 0 ? 1 : 0, mi = 3 + trial % 6;
    CAPTURE(trial);
    const MatrixXd R = randomMatrix(rng, n, n);
    const bool diagonal = trial % 4 == 0;
    MatrixXd H = diagonal ? MatrixXd((R.rowwise().norm().array() + 0.3).matrix().asDiagonal())
                          : MatrixXd(R * R.transpose() + 0.1 * MatrixXd::Identity(n, n));
    const VectorXd g = 3.0 * randomVector(rng, n);
    const MatrixXd CE = randomMatrix(rng, me, n);
    // Feasible by construction: every row holds at x0, with slack or exactly.
    const VectorXd x0 = randomVector(rng, n);
    const VectorXd ce = CE * x0;
    const MatrixXd CI = randomMatrix(rng, mi, n);
    VectorXd ci = CI * x0;
    for (int k = 0; k < mi; ++k) ci[k] -= U(rng);
    VectorXd x_ref;
    REQUIRE(bruteForceQp(H, g, CE, ce, CI, ci, x_ref));
    const QpResult r = solveQp(H, g, CE, ce, CI, ci);
    REQUIRE(name(r.status) == "optimal");
    INFO("x = ", r.x.transpose(), ", reference ", x_ref.transpose());
    CHECK((r.x - x_ref).cwiseAbs().maxCoeff() < 1e-8 * std::max(1.0, x_ref.cwiseAbs().maxCoeff()));
    active_total += static_cast<int>(((CI * x_ref - ci).array().abs() < 1e-9).count());
  }
  CHECK(active_total > 50);  // the sample exercises active inequalities, not only interior optima
}

TEST_CASE("QP: infeasible constraints and an indefinite H are not reported optimal") {
  const MatrixXd H = MatrixXd::Identity(2, 2);
  const VectorXd g = VectorXd::Zero(2);
  // x0 >= 1 and -x0 >= 0.
  MatrixXd CI(2, 2);
  CI << 1, 0, -1, 0;
  CHECK(name(solveQp(H, g, MatrixXd(0, 2), VectorXd(0), CI, (VectorXd(2) << 1, 0).finished()).status) == "infeasible");
  // Inconsistent equalities x0 + x1 = 1 and x0 + x1 = 2.
  MatrixXd CE(2, 2);
  CE << 1, 1, 1, 1;
  CHECK(name(solveQp(H, g, CE, (VectorXd(2) << 1, 2).finished(), MatrixXd(0, 2), VectorXd(0)).status) == "infeasible");
  // An equality against an inequality: x0 = 2 with x0 <= 1 (dense H this time).
  MatrixXd Hd(2, 2);
  Hd << 2, 1, 1, 2;
  MatrixXd CE1(1, 2);
  CE1 << 1, 0;
  MatrixXd CI1(1, 2);
  CI1 << -1, 0;
  CHECK(name(solveQp(Hd, g, CE1, VectorXd::Constant(1, 2.0), CI1, VectorXd::Constant(1, -1.0)).status) == "infeasible");
  // Redundant but consistent equalities are fine: x0 + x1 = 1 twice, min |x|^2 -> (1/2, 1/2).
  const QpResult ok = solveQp(H, g, CE, (VectorXd(2) << 1, 1).finished(), MatrixXd(0, 2), VectorXd(0));
  REQUIRE(name(ok.status) == "optimal");
  CHECK(ok.x[0] == doctest::Approx(0.5).epsilon(1e-12));
  CHECK(ok.x[1] == doctest::Approx(0.5).epsilon(1e-12));
  // H not positive definite (dense and diagonal).
  MatrixXd Hi(2, 2);
  Hi << 1, 2, 2, 1;
  CHECK(name(solveQp(Hi, g, MatrixXd(0, 2), VectorXd(0), MatrixXd(0, 2), VectorXd(0)).status) != "optimal");
  const MatrixXd Hn = (VectorXd(2) << 1, -1).finished().asDiagonal();
  CHECK(name(solveQp(Hn, g, MatrixXd(0, 2), VectorXd(0), MatrixXd(0, 2), VectorXd(0)).status) != "optimal");
}

/// The L1-penalised least-norm point by brute force over its slack QP: solveQp on (y, s).
VectorXd l1ByTheSlackQp(const MatrixXd& A, const VectorXd& b, double w, double reg) {
  const int d = static_cast<int>(A.cols()), m = static_cast<int>(A.rows());
  MatrixXd H = MatrixXd::Zero(d + m, d + m);
  H.topLeftCorner(d, d).diagonal().setConstant(2.0);
  H.bottomRightCorner(m, m).diagonal().setConstant(2.0 * reg);
  VectorXd g = VectorXd::Zero(d + m);
  g.tail(m).setConstant(w);
  MatrixXd CI = MatrixXd::Zero(2 * m, d + m);
  VectorXd ci = VectorXd::Zero(2 * m);
  CI.topLeftCorner(m, d) = -A;
  CI.topRightCorner(m, m).setIdentity();
  ci.head(m) = -b;
  CI.bottomRightCorner(m, m).setIdentity();
  const QpResult r = solveQp(H, g, MatrixXd(0, d + m), VectorXd(0), CI, ci);
  REQUIRE(name(r.status) == "optimal");
  return r.x.head(d);
}

TEST_CASE("L1 penalty: one variable, closed form") {
  // min y^2 + phi(1 - y) with phi(r) = w r + reg r^2 (r > 0): the row y >= 1 violated below y = 1. For w > 2
  // the kink holds, y = 1 (multiplier 2 in [0, w]); for w < 2 the optimum is inside: 2 y = w + 2 reg (1 - y).
  const MatrixXd A = MatrixXd::Constant(1, 1, -1.0);
  const VectorXd b = VectorXd::Constant(1, -1.0);
  const QpResult held = solveL1Penalty(A, b, 10.0, 0.01);
  REQUIRE(name(held.status) == "optimal");
  CHECK(held.x[0] == doctest::Approx(1.0).epsilon(1e-14));
  const QpResult inside = solveL1Penalty(A, b, 1.0, 0.5);
  REQUIRE(name(inside.status) == "optimal");
  CHECK(inside.x[0] == doctest::Approx((1.0 + 2.0 * 0.5) / (2.0 + 2.0 * 0.5)).epsilon(1e-14));
  CHECK(inside.objective == doctest::Approx(inside.x[0] * inside.x[0] + 1.0 * (1 - inside.x[0]) +
                                            0.5 * (1 - inside.x[0]) * (1 - inside.x[0])).epsilon(1e-14));
}

TEST_CASE("L1 penalty: random problems against the slack QP, infeasible systems included") {
  // Rows A y <= b with b of both signs: a few hundred systems of which most cannot all hold, in the sizes of
  // the oracle's (d up to 6, m up to 40) and with the oracle's weights (1e4, 1e-2).
  std::mt19937 rng(21);
  int solved = 0;
  for (int trial = 0; trial < 300; ++trial) {
    CAPTURE(trial);
    const int d = 1 + trial % 6, m = 2 + (7 * trial) % 39;
    const MatrixXd A = randomMatrix(rng, m, d);
    const VectorXd b = randomVector(rng, m) - 0.3 * VectorXd::Ones(m);
    const QpResult r = solveL1Penalty(A, b, 1e4, 1e-2);
    if (name(r.status) != "optimal") continue;  // gave up at a degenerate vertex: the oracle falls back
    ++solved;
    const VectorXd ref = l1ByTheSlackQp(A, b, 1e4, 1e-2);
    CHECK((r.x - ref).cwiseAbs().maxCoeff() < 1e-7 * std::max(1.0, ref.cwiseAbs().maxCoeff()));
  }
  CHECK(solved >= 290);
}

TEST_CASE("L1 penalty: a degenerate vertex (four rows through one point in 3-D) is solved or given up") {
  // The pyramid of an unloaded foot: four faces f_j . y <= 0 meet at y = 0, and a pull c . y <= -1 away
  // from them that cannot hold with them. Whatever the solver does, it must not return a wrong optimum.
  MatrixXd A(5, 3);
  A << -0.7, 0.0, -0.7, 0.0, -0.7, -0.7, 0.7, 0.0, -0.7, 0.0, 0.7, -0.7, 0.0, 0.0, 1.0;
  VectorXd b(5);
  b << 0.0, 0.0, 0.0, 0.0, -1.0;
  const QpResult r = solveL1Penalty(A, b, 1e4, 1e-2);
  if (name(r.status) == "optimal") {
    const VectorXd ref = l1ByTheSlackQp(A, b, 1e4, 1e-2);
    CHECK((r.x - ref).cwiseAbs().maxCoeff() < 1e-9);
  } else {
    CHECK(name(r.status) == "iteration_limit");
  }
}
