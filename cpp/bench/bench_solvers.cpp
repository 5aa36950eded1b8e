/// \file bench_solvers.cpp
/// The core's dense LP and QP against maintained solvers on the problems the oracle solves (docs/performance.md):
/// - the depth LP of every state: solveLp against Clp (COIN-OR, Debian coinor-libclp-dev), dual simplex;
/// - lambda* of the stable states (min |y|^2 s.t. A y <= b) and the L1 fallback of the unstable ones: solveQp
///   against eiquadprog (Goldfarb-Idnani with incremental factorisations; PyPI eiquadprog) and ProxQP
///   (proxsuite's dense solver, eps_abs 1e-9).
///
/// Usage: bench_solvers URDF SRDF STATES.csv [repeats]. STATES.csv rows: 12 joint angles, gravity (3), contact
/// flags (4), written by scripts/solver_bench.py, which also prints the table. Times are per problem, the best of
/// `repeats` passes over all problems, each solver setting up its problem from the dense matrices as the core
/// does; agreement is the largest difference from the core's solution.

#include <ClpSimplex.hpp>
#include <CoinPackedMatrix.hpp>
#include <chrono>
#include <cstdio>
#include <eiquadprog/eiquadprog-fast.hpp>
#include <fstream>
#include <functional>
#include <limits>
#include <proxsuite/proxqp/dense/dense.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "latentctl/stability.hpp"

using namespace latentctl;

namespace {

struct State {
  Eigen::VectorXd q;
  Eigen::Vector3d g;
  std::array<bool, kNumLegs> contacts;
};

std::vector<State> readStates(const std::string& path) {
  std::ifstream in(path);
  std::vector<State> out;
  std::string line;
  while (std::getline(in, line)) {
    std::stringstream s(line);
    std::vector<double> v;
    for (std::string cell; std::getline(s, cell, ',');) v.push_back(std::stod(cell));
    if (v.size() != 19) continue;
    State st{Eigen::Map<Eigen::VectorXd>(v.data(), 12), Eigen::Vector3d(v[12], v[13], v[14]), {}};
    for (int i = 0; i < kNumLegs; ++i) st.contacts[i] = v[15 + i] != 0.0;
    out.push_back(st);
  }
  return out;
}

/// Best of `repeats` passes: seconds per call of f(i) over i in [0, n).
double timePerCall(size_t n, int repeats, const std::function<void(size_t)>& f) {
  double best = 1e300;
  for (int r = 0; r < repeats; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    for (size_t i = 0; i < n; ++i) f(i);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    best = std::min(best, s / static_cast<double>(n));
  }
  return best;
}

Eigen::VectorXd clpSolve(const Eigen::VectorXd& c, const Eigen::MatrixXd& A, const Eigen::VectorXd& b) {
  const int m = static_cast<int>(A.rows()), n = static_cast<int>(A.cols());
  std::vector<int> rows, cols;
  std::vector<double> vals;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < m; ++i)
      if (A(i, j) != 0.0) {
        rows.push_back(i);
        cols.push_back(j);
        vals.push_back(A(i, j));
      }
  const CoinPackedMatrix M(true, rows.data(), cols.data(), vals.data(), static_cast<int>(vals.size()));
  const std::vector<double> col_lb(n, -COIN_DBL_MAX), col_ub(n, COIN_DBL_MAX), row_lb(m, -COIN_DBL_MAX);
  ClpSimplex model;
  model.setLogLevel(0);
  model.loadProblem(M, col_lb.data(), col_ub.data(), c.data(), row_lb.data(), b.data());
  model.dual();
  return Eigen::Map<const Eigen::VectorXd>(model.primalColumnSolution(), n);
}

Eigen::VectorXd eiquadprogSolve(const QpProblem& p) {
  eiquadprog::solvers::EiquadprogFast qp;
  const auto n = p.H.rows();
  qp.reset(n, p.CE.rows(), p.CI.rows());
  Eigen::VectorXd x(n);
  const Eigen::VectorXd ce0 = -p.ce, ci0 = -p.ci;  // CE x + ce0 = 0, CI x + ci0 >= 0
  qp.solve_quadprog(p.H, p.g, p.CE, ce0, p.CI, ci0, x);
  return x;
}

Eigen::VectorXd proxqpSolve(const QpProblem& p) {
  namespace dense = proxsuite::proxqp::dense;
  const auto n = p.H.rows(), mi = p.CI.rows();
  dense::QP<double> qp(n, 0, mi);
  qp.settings.eps_abs = 1e-9;
  qp.settings.eps_rel = 0.0;
  qp.settings.verbose = false;
  const Eigen::VectorXd upper = Eigen::VectorXd::Constant(mi, 1e20);
  qp.init(p.H, p.g, proxsuite::nullopt, proxsuite::nullopt, p.CI, p.ci, upper);
  qp.solve();
  return qp.results.x;
}

void row(const char* problem, size_t count, const char* solver, double seconds, double core_seconds, double diff) {
  std::printf("%s\t%zu\t%s\t%.3f\t%.2f\t%.1e\n", problem, count, solver, 1e6 * seconds, seconds / core_seconds, diff);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s URDF SRDF STATES.csv [repeats]\n", argv[0]);
    return 2;
  }
  const int repeats = argc > 4 ? std::stoi(argv[4]) : 5;
  const RobotModel model(argv[1], {"LF_FOOT", "LH_FOOT", "RF_FOOT", "RH_FOOT"}, argv[2]);
  StaticsParams params;
  params.torque_limits = Eigen::VectorXd::Constant(model.nq(), 40.0);
  KinematicsData data(model);
  std::vector<NullspaceProblems> lps;
  std::vector<QpProblem> stable, unstable;
  std::vector<size_t> unstable_lp;  // the index in lps of each unstable problem (its A y <= b, for solveL1Penalty)
  for (const State& s : readStates(argv[3])) {
    forwardKinematics(model, data, s.q);
    centerOfMass(model, data);
    const StaticsProblem p = buildStaticsProblem(model, data, s.g, s.contacts, params);
    const BalanceNullspace e = eliminateBalance(p);
    if (e.residual > 1e-9 * std::max(1.0, p.b_eq.norm())) continue;
    NullspaceProblems n = nullspaceProblems(p, e);
    const LpResult lp = solveLp(n.depth_c, n.depth_A, n.depth_b, 1e-9, 500, kHeldRhs);
    if (lp.objective <= kStableTolerance) {
      stable.push_back(minNormQp(n.A, n.b));
    } else {
      unstable.push_back(slackQp(n.A, n.b));
      unstable_lp.push_back(lps.size());
    }
    lps.push_back(std::move(n));
  }
  std::printf("problem\tcount\tsolver\tus_per_problem\tvs_core\tmax_difference\n");
  // The depth LP: the core against Clp's dual simplex; the difference is in the optimal depth t [N].
  std::vector<double> t_core(lps.size());
  const double lp_core = timePerCall(lps.size(), repeats, [&](size_t i) {
    const NullspaceProblems& n = lps[i];
    t_core[i] = solveLp(n.depth_c, n.depth_A, n.depth_b, 1e-9, 500, kHeldRhs).objective;
  });
  double lp_diff = 0.0;
  const double lp_clp = timePerCall(lps.size(), repeats, [&](size_t i) {
    const NullspaceProblems& n = lps[i];
    const Eigen::VectorXd y = clpSolve(n.depth_c, n.depth_A, n.depth_b);
    lp_diff = std::max(lp_diff, std::abs(y[y.size() - 1] - t_core[i]));
  });
  row("depth LP", lps.size(), "latentctl solveLp", lp_core, lp_core, 0.0);
  row("depth LP", lps.size(), "Clp dual simplex", lp_clp, lp_core, lp_diff);
  // The QPs: the difference is in the forces (|N dy| = |dy|, N orthonormal) [N].
  for (const auto& [name, qps] : {std::pair<const char*, const std::vector<QpProblem>*>{"lambda* QP (stable)", &stable},
                                  {"L1 fallback QP (unstable)", &unstable}}) {
    std::vector<Eigen::VectorXd> x_core(qps->size());
    const double core = timePerCall(qps->size(), repeats, [&](size_t i) { x_core[i] = solveQp((*qps)[i]).x; });
    row(name, qps->size(), "latentctl solveQp (Goldfarb-Idnani)", core, core, 0.0);
    if (qps == &unstable) {  // the slacks eliminated: what the oracle now uses for unstable states
      double diff = 0.0;
      const double t = timePerCall(qps->size(), repeats, [&](size_t i) {
        const NullspaceProblems& n = lps[unstable_lp[i]];
        const QpResult r = solveFallback(n.A, n.b);
        diff = std::max(diff, (r.x - x_core[i].head(r.x.size())).cwiseAbs().maxCoeff());
      });
      size_t fell_back = 0;
      for (const size_t k : unstable_lp)
        fell_back += solveL1Penalty(lps[k].A, lps[k].b, kViolationWeight, kSlackRegularisation).status != SolverStatus::kOptimal;
      const std::string label = "latentctl solveL1Penalty, slacks eliminated (" + std::to_string(fell_back) +
                                " fell back to solveQp)";
      row(name, qps->size(), label.c_str(), t, core, diff);
    }
    for (const auto& [solver, solve] :
         {std::pair<const char*, Eigen::VectorXd (*)(const QpProblem&)>{"eiquadprog", &eiquadprogSolve},
          {"ProxQP dense", &proxqpSolve}}) {
      double diff = 0.0;
      const double t = timePerCall(qps->size(), repeats, [&](size_t i) {
        const Eigen::VectorXd x = solve((*qps)[i]);
        const Eigen::Index d = (*qps)[i].H.rows() - ((*qps)[i].CI.rows() / 2) * (qps == &unstable);
        diff = std::max(diff, (x.head(d) - x_core[i].head(d)).cwiseAbs().maxCoeff());
      });
      row(name, qps->size(), solver, t, core, diff);
    }
  }
  return 0;
}
