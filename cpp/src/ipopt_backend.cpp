/// \file ipopt_backend.cpp
/// The only file that touches Ipopt: the statics problem as an NLP, with the exact friction cone (or the
/// pyramid rows, for cross-checks against the LP backend).
///
/// Two stages, as the LP backend: (1) min |lambda|^2 over lambda (3 nc) subject to balance, the linear rows
/// and, for the exact cone, per contact foot the cone and the unilateral row: success = stable, with
/// lambda*; Ipopt's infeasibility certificate = unstable. (2) For unstable (or troubled) states, the same
/// with one slack per inequality and objective |lambda|^2 + w sum s + eps |s|^2 (the L1-slack distribution
/// of docs/design.md#statics-and-the-stability-lp); a troubled stage 1 is then decided by its total slack
/// <= kIpoptSlackTolerance.

#include <IpIpoptApplication.hpp>
#include <IpSolveStatistics.hpp>
#include <IpTNLP.hpp>

#include <cmath>
#include <mutex>

#include "latentctl/stability.hpp"

namespace latentctl {

namespace {

/// Smoothing of the cone's apex: sqrt(|lambda_t|^2 + eps^2) - eps <= mu lambda_n, looser than the exact
/// cone by at most eps [N] (0.01 N beside forces of ~100 N). Smaller values leave the Hessian so curved at
/// the apex that Ipopt needs hundreds of iterations on unstable states (measured with 1e-6 and 1e-3).
constexpr double kConeSmoothing = 1e-2;
constexpr double kIpoptSlackTolerance = 1e-6;

class StaticsNlp : public Ipopt::TNLP {
 public:
  StaticsNlp(const StaticsProblem& p, bool with_slacks) : p_(p), slack_(with_slacks ? 1 : 0) {
    nl_ = 3 * p.num_contacts;
    ml_ = static_cast<int>(p.A_in.rows());
    mc_ = p.exact_cone ? 2 * p.num_contacts : 0;
    ns_ = with_slacks ? ml_ + mc_ : 0;
    x_ = Eigen::VectorXd::Zero(nl_ + ns_);
  }

  const Eigen::VectorXd& solution() const { return x_; }
  int numForces() const { return nl_; }

  bool get_nlp_info(Ipopt::Index& n, Ipopt::Index& m, Ipopt::Index& nnz_jac, Ipopt::Index& nnz_h,
                    IndexStyleEnum& style) override {
    n = nl_ + ns_;
    m = 6 + ml_ + mc_;
    nnz_jac = 6 * nl_ + ml_ * (nl_ + slack_) + mc_ * (3 + slack_);
    nnz_h = 6 * p_.num_contacts + ns_;  // lower triangle of each contact's 3x3 block, slack diagonal
    style = C_STYLE;
    return true;
  }

  bool get_bounds_info(Ipopt::Index n, Ipopt::Number* xl, Ipopt::Number* xu, Ipopt::Index m, Ipopt::Number* gl,
                       Ipopt::Number* gu) override {
    const double inf = 2e19;
    for (int i = 0; i < n; ++i) {
      xl[i] = i < nl_ ? -inf : 0.0;
      xu[i] = inf;
    }
    for (int r = 0; r < 6; ++r) gl[r] = gu[r] = p_.b_eq[r];
    for (int r = 0; r < ml_; ++r) {
      gl[6 + r] = -inf;
      gu[6 + r] = p_.b_in[r];
    }
    for (int c = 0; c < p_.num_contacts && mc_ > 0; ++c) {
      gl[6 + ml_ + 2 * c] = -kConeSmoothing;  // cone
      gl[6 + ml_ + 2 * c + 1] = 0.0;          // unilateral
      gu[6 + ml_ + 2 * c] = gu[6 + ml_ + 2 * c + 1] = inf;
    }
    (void)m;
    return true;
  }

  bool get_starting_point(Ipopt::Index n, bool init_x, Ipopt::Number* x, bool, Ipopt::Number*, Ipopt::Number*,
                          Ipopt::Index, bool, Ipopt::Number*) override {
    if (!init_x) return true;
    // Weight shared equally along the normal; slacks zero.
    const double share = p_.num_contacts > 0 ? -p_.b_eq.head<3>().dot(p_.frame.n) / p_.num_contacts : 0.0;
    for (int i = 0; i < n; ++i) x[i] = 0.0;
    for (int c = 0; c < p_.num_contacts; ++c)
      for (int k = 0; k < 3; ++k) x[3 * c + k] = share * p_.frame.n[k];
    for (int i = nl_; i < n; ++i) x[i] = 1e-3;
    return true;
  }

  bool eval_f(Ipopt::Index n, const Ipopt::Number* x, bool, Ipopt::Number& f) override {
    f = 0.0;
    for (int i = 0; i < nl_; ++i) f += x[i] * x[i];
    for (int i = nl_; i < n; ++i) f += kViolationWeight * x[i] + kSlackRegularisation * x[i] * x[i];
    return true;
  }

  bool eval_grad_f(Ipopt::Index n, const Ipopt::Number* x, bool, Ipopt::Number* g) override {
    for (int i = 0; i < nl_; ++i) g[i] = 2.0 * x[i];
    for (int i = nl_; i < n; ++i) g[i] = kViolationWeight + 2.0 * kSlackRegularisation * x[i];
    return true;
  }

  bool eval_g(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Index, Ipopt::Number* g) override {
    const Eigen::Map<const Eigen::VectorXd> lam(x, nl_);
    const Eigen::VectorXd eq = p_.A_eq * lam;
    for (int r = 0; r < 6; ++r) g[r] = eq[r];
    const Eigen::VectorXd in = p_.A_in * lam;
    for (int r = 0; r < ml_; ++r) g[6 + r] = in[r] - slack(x, r);
    for (int c = 0; c < p_.num_contacts && mc_ > 0; ++c) {
      const Eigen::Vector3d l = lam.segment<3>(3 * c);
      const GroundFrame& f = p_.contact_frames[c];
      const double ln = l.dot(f.n), a = l.dot(f.t1), b = l.dot(f.t2);
      g[6 + ml_ + 2 * c] = p_.contact_friction[c] * ln - std::sqrt(a * a + b * b + kConeSmoothing * kConeSmoothing) +
                           slack(x, ml_ + 2 * c);
      g[6 + ml_ + 2 * c + 1] = ln + slack(x, ml_ + 2 * c + 1);
    }
    return true;
  }

  bool eval_jac_g(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Index, Ipopt::Index, Ipopt::Index* iRow,
                  Ipopt::Index* jCol, Ipopt::Number* values) override {
    int k = 0;
    if (values == nullptr) {
      for (int r = 0; r < 6; ++r)
        for (int j = 0; j < nl_; ++j) iRow[k] = r, jCol[k++] = j;
      for (int r = 0; r < ml_; ++r) {
        for (int j = 0; j < nl_; ++j) iRow[k] = 6 + r, jCol[k++] = j;
        if (slack_) iRow[k] = 6 + r, jCol[k++] = nl_ + r;
      }
      for (int c = 0; c < p_.num_contacts && mc_ > 0; ++c) {
        for (int j = 0; j < 3; ++j) iRow[k] = 6 + ml_ + 2 * c, jCol[k++] = 3 * c + j;
        if (slack_) iRow[k] = 6 + ml_ + 2 * c, jCol[k++] = nl_ + ml_ + 2 * c;
        for (int j = 0; j < 3; ++j) iRow[k] = 6 + ml_ + 2 * c + 1, jCol[k++] = 3 * c + j;
        if (slack_) iRow[k] = 6 + ml_ + 2 * c + 1, jCol[k++] = nl_ + ml_ + 2 * c + 1;
      }
      return true;
    }
    for (int r = 0; r < 6; ++r)
      for (int j = 0; j < nl_; ++j) values[k++] = p_.A_eq(r, j);
    for (int r = 0; r < ml_; ++r) {
      for (int j = 0; j < nl_; ++j) values[k++] = p_.A_in(r, j);
      if (slack_) values[k++] = -1.0;
    }
    for (int c = 0; c < p_.num_contacts && mc_ > 0; ++c) {
      const Eigen::Map<const Eigen::Vector3d> l(x + 3 * c);
      const GroundFrame& f = p_.contact_frames[c];
      const double a = l.dot(f.t1), b = l.dot(f.t2);
      const double s = std::sqrt(a * a + b * b + kConeSmoothing * kConeSmoothing);
      const Eigen::Vector3d grad = p_.contact_friction[c] * f.n - (a * f.t1 + b * f.t2) / s;
      for (int j = 0; j < 3; ++j) values[k++] = grad[j];
      if (slack_) values[k++] = 1.0;
      for (int j = 0; j < 3; ++j) values[k++] = f.n[j];
      if (slack_) values[k++] = 1.0;
    }
    return true;
  }

  bool eval_h(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Number obj_factor, Ipopt::Index, const Ipopt::Number* lambda,
              bool, Ipopt::Index, Ipopt::Index* iRow, Ipopt::Index* jCol, Ipopt::Number* values) override {
    int k = 0;
    if (values == nullptr) {
      for (int c = 0; c < p_.num_contacts; ++c)
        for (int i = 0; i < 3; ++i)
          for (int j = 0; j <= i; ++j) iRow[k] = 3 * c + i, jCol[k++] = 3 * c + j;
      for (int i = 0; i < ns_; ++i) iRow[k] = nl_ + i, jCol[k++] = nl_ + i;
      return true;
    }
    for (int c = 0; c < p_.num_contacts; ++c) {
      Eigen::Matrix3d Hc = 2.0 * obj_factor * Eigen::Matrix3d::Identity();
      if (mc_ > 0) {  // - d^2 sqrt(a^2 + b^2 + eps^2), a = t1.l, b = t2.l
        const Eigen::Map<const Eigen::Vector3d> l(x + 3 * c);
        Eigen::Matrix<double, 2, 3> T;
        T.row(0) = p_.contact_frames[c].t1.transpose();
        T.row(1) = p_.contact_frames[c].t2.transpose();
        const Eigen::Vector2d v = T * l;
        const double s = std::sqrt(v.squaredNorm() + kConeSmoothing * kConeSmoothing);
        const Eigen::Matrix2d d2 = (Eigen::Matrix2d::Identity() * s * s - v * v.transpose()) / (s * s * s);
        Hc -= lambda[6 + ml_ + 2 * c] * T.transpose() * d2 * T;
      }
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j <= i; ++j) values[k++] = Hc(i, j);
    }
    for (int i = 0; i < ns_; ++i) values[k++] = 2.0 * obj_factor * kSlackRegularisation;
    return true;
  }

  void finalize_solution(Ipopt::SolverReturn, Ipopt::Index n, const Ipopt::Number* x, const Ipopt::Number*,
                         const Ipopt::Number*, Ipopt::Index, const Ipopt::Number*, const Ipopt::Number*, Ipopt::Number,
                         const Ipopt::IpoptData*, Ipopt::IpoptCalculatedQuantities*) override {
    x_ = Eigen::Map<const Eigen::VectorXd>(x, n);
  }

 private:
  double slack(const Ipopt::Number* x, int row) const { return slack_ ? x[nl_ + row] : 0.0; }

  const StaticsProblem& p_;
  int slack_;
  int nl_, ml_, mc_, ns_;
  Eigen::VectorXd x_;
};

/// Debian's Ipopt solves with sequential MUMPS, whose Fortran state is global: two solves at once, from
/// any two threads, corrupt each other (crashes, allocation errors). Every solve holds this lock.
std::mutex g_mumps_mutex;

/// A thread's Ipopt application, released under the lock: the application keeps its last algorithm, whose
/// MUMPS instance ends (MUMPS's JOB_END, global Fortran state again) when the thread exits, while another
/// thread may be solving. A thread exits without the GIL, so only this lock orders the two.
struct ThreadApplication {
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app;
  ~ThreadApplication() {
    const std::lock_guard<std::mutex> lock(g_mumps_mutex);
    app = nullptr;
  }
};

/// One Ipopt application per thread, configured once (creating one costs more than a solve). Call with
/// g_mumps_mutex held.
Ipopt::SmartPtr<Ipopt::IpoptApplication> threadApplication() {
  thread_local ThreadApplication holder;
  Ipopt::SmartPtr<Ipopt::IpoptApplication>& app = holder.app;
  if (Ipopt::IsNull(app)) {
    app = IpoptApplicationFactory();
    app->Options()->SetIntegerValue("print_level", 0);
    app->Options()->SetStringValue("sb", "yes");
    app->Options()->SetNumericValue("tol", 1e-9);
    app->Options()->SetNumericValue("bound_relax_factor", 0.0);
    app->Options()->SetIntegerValue("max_iter", 500);
    app->Options()->SetStringValue("mu_strategy", "monotone");  // measured: fewer iterations here
    app->Initialize();
  }
  return app;
}

/// Edges of the outer pyramid: its faces touch the cone, and it exceeds the cone by 1/cos(pi/16) - 1 = 2 %.
constexpr int kOuterEdges = 16;

/// Whether the state is unstable for the linearised cone that circumscribes each contact's exact cone (the
/// inscribed pyramid of mu / cos(pi/k)): then it is unstable for the exact cone too.
bool unstableForOuterPyramid(const StaticsProblem& p) {
  StaticsProblem outer = p;
  outer.exact_cone = false;
  for (int c = 0; c < outer.num_contacts; ++c) outer.contact_friction[c] /= std::cos(M_PI / kOuterEdges);
  addFrictionPyramid(outer, kOuterEdges);
  return !solveLinearised(outer, /*with_forces=*/false).stable;
}

}  // namespace

StabilityResult solveIpopt(const StaticsProblem& p) {
  StabilityResult r;
  r.depth = std::numeric_limits<double>::quiet_NaN();
  if (p.num_contacts == 0) {
    r.stable = false;
    r.violation = p.b_eq.norm() + p.constant_violation;
    r.torques = p.G;
    return r;
  }
  const std::lock_guard<std::mutex> lock(g_mumps_mutex);
  const Ipopt::SmartPtr<Ipopt::IpoptApplication> app = threadApplication();
  auto solve = [&](bool with_slacks, Ipopt::SmartPtr<StaticsNlp>& nlp) {
    nlp = new StaticsNlp(p, with_slacks);
    const Ipopt::ApplicationReturnStatus status = app->OptimizeTNLP(Ipopt::SmartPtr<Ipopt::TNLP>(nlp));
    if (Ipopt::IsValid(app->Statistics())) r.iterations += app->Statistics()->IterationCount();
    return status;
  };
  Ipopt::SmartPtr<StaticsNlp> nlp;
  // Stage 1 on a state that is unstable even for the pyramid circumscribing every cone (an outer bound) would
  // only end in Ipopt's infeasibility detection, its slowest outcome: such states go to stage 2 directly.
  const bool outer_unstable = p.exact_cone && unstableForOuterPyramid(p);
  const Ipopt::ApplicationReturnStatus first = outer_unstable ? Ipopt::Infeasible_Problem_Detected : solve(false, nlp);
  const bool solved = first == Ipopt::Solve_Succeeded || first == Ipopt::Solved_To_Acceptable_Level;
  if (solved && p.constant_violation == 0.0) {
    r.stable = true;
    r.status = SolverStatus::kOptimal;
  } else {
    const bool certified_infeasible = first == Ipopt::Infeasible_Problem_Detected;
    const Ipopt::ApplicationReturnStatus second = solve(true, nlp);
    const bool ok = second == Ipopt::Solve_Succeeded || second == Ipopt::Solved_To_Acceptable_Level;
    r.status = ok ? SolverStatus::kOptimal : SolverStatus::kIterationLimit;
    const Eigen::VectorXd& x = nlp->solution();
    const int nl = nlp->numForces();
    const double residual = (p.A_eq * x.head(nl) - p.b_eq).norm();
    r.violation = x.tail(x.size() - nl).sum() + p.constant_violation +
                  (residual > 1e-6 * std::max(1.0, p.b_eq.norm()) ? residual : 0.0);
    // A troubled first stage is decided by the minimum total violation, never dropped.
    r.stable = !certified_infeasible && !solved && r.violation <= kIpoptSlackTolerance;
    if (r.stable) r.violation = 0.0;
  }
  const Eigen::VectorXd& x = nlp->solution();
  r.forces = p.forces(x);
  r.torques = p.torques(x);
  return r;
}

}  // namespace latentctl
