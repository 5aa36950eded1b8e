/// \file stability.cpp
/// The oracle and its linearised (LP + QP) backend.

#include "latentctl/stability.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>


namespace latentctl {

StabilityOracle::StabilityOracle(const RobotModel& model, const StaticsParams& params, Backend backend)
    : model_(model), params_(params), backend_(backend) {
  if (!model.hasLegStructure()) throw std::invalid_argument("the stability oracle needs four legs of three joints");
  validateParams(params, model.nq());
  if (backend == Backend::kLp && params.cone == ConeModel::kExact)
    throw std::invalid_argument("the lp backend linearises the cone: use cone='pyramid' or backend='ipopt'");
}

NullspaceProblems nullspaceProblems(const StaticsProblem& p, const BalanceNullspace& e) {
  NullspaceProblems n;
  const Eigen::Index d = e.N.cols(), m = p.A_in.rows();
  n.A = p.A_in * e.N;
  n.b = p.b_in - p.A_in * e.x0;
  // Each row scaled by its norm in force space (so t is in newtons whatever the basis N).
  const Eigen::VectorXd inv_norm = p.A_in.rowwise().norm().cwiseInverse();
  n.depth_A.resize(m + 1, d + 1);
  n.depth_A.topLeftCorner(m, d) = inv_norm.asDiagonal() * n.A;
  n.depth_A.row(m).head(d).setZero();
  n.depth_A.col(d).setConstant(-1.0);
  n.depth_b.resize(m + 1);
  n.depth_b.head(m) = n.b.cwiseProduct(inv_norm);
  n.depth_b[m] = kDepthCap;
  n.depth_c = Eigen::VectorXd::Zero(d + 1);
  n.depth_c[d] = 1.0;
  return n;
}

QpProblem minNormQp(const Eigen::MatrixXd& A, const Eigen::VectorXd& b) {
  const Eigen::Index d = A.cols();
  return {Eigen::MatrixXd::Identity(d, d), Eigen::VectorXd::Zero(d), Eigen::MatrixXd(0, d), Eigen::VectorXd(0), -A, -b};
}

QpProblem slackQp(const Eigen::MatrixXd& A, const Eigen::VectorXd& b) {
  const Eigen::Index d = A.cols(), m = A.rows();
  QpProblem q;
  q.H = Eigen::MatrixXd::Zero(d + m, d + m);
  q.H.topLeftCorner(d, d).diagonal().setConstant(2.0);
  q.H.bottomRightCorner(m, m).diagonal().setConstant(2.0 * kSlackRegularisation);
  q.g = Eigen::VectorXd::Zero(d + m);
  q.g.tail(m).setConstant(kViolationWeight);
  q.CE = Eigen::MatrixXd(0, d + m);
  q.ce = Eigen::VectorXd(0);
  q.CI = Eigen::MatrixXd::Zero(2 * m, d + m);
  q.ci = Eigen::VectorXd::Zero(2 * m);
  q.CI.topLeftCorner(m, d) = -A;  // -A y + s >= -b
  q.CI.topRightCorner(m, m).setIdentity();
  q.ci.head(m) = -b;
  q.CI.bottomRightCorner(m, m).setIdentity();  // s >= 0
  return q;
}

QpResult solveFallback(const Eigen::MatrixXd& A, const Eigen::VectorXd& b) {
  // The slack QP with its slacks eliminated (d variables, not d + m); the full QP where that gives up.
  QpResult qp = solveL1Penalty(A, b, kViolationWeight, kSlackRegularisation);
  if (qp.status == SolverStatus::kOptimal) return qp;
  const int iterations = qp.iterations;
  qp = solveQp(slackQp(A, b));
  qp.iterations += iterations;
  if (qp.status == SolverStatus::kOptimal) qp.x.conservativeResize(A.cols());
  return qp;
}

namespace {
/// A_in x <= b_in, row by row (no temporary; stops at the first row broken).
bool holdsEveryRow(const StaticsProblem& p, const Eigen::VectorXd& x) {
  for (Eigen::Index i = 0; i < p.A_in.rows(); ++i)
    if (p.A_in.row(i).dot(x) > p.b_in[i]) return false;
  return true;
}
}  // namespace

StabilityResult solveLinearised(const StaticsProblem& p, bool with_forces, DepthSolution* depth_solution,
                                bool with_depth) {
  StabilityResult r;
  const bool label_only = !with_forces && !with_depth && depth_solution == nullptr;
  BalanceNullspace e = eliminateBalance(p, /*nullspace=*/!label_only);
  if (label_only && p.num_contacts > 0 && p.constant_violation == 0.0 &&
      e.residual <= 1e-9 * std::max(1.0, p.b_eq.norm()) && holdsEveryRow(p, e.x0)) {
    // The balance-only forces hold every row: a feasible point, so the depth is >= 0 and the LP's verdict is
    // stable (every stable state of the paper's datasets, half of random ones), and the nullspace is not needed.
    r.stable = true;
    r.depth = std::numeric_limits<double>::quiet_NaN();
    r.violation = 0.0;
    r.torques = p.G;
    return r;
  }
  if (label_only) e = eliminateBalance(p);
  const Eigen::Index d = e.N.cols(), m = p.A_in.rows();
  const NullspaceProblems n = nullspaceProblems(p, e);
  const Eigen::MatrixXd& At = n.A;
  const Eigen::VectorXd& bt = n.b;
  const bool balance_possible = p.num_contacts > 0 && e.residual <= 1e-9 * std::max(1.0, p.b_eq.norm());

  bool troubled = false;
  Eigen::VectorXd depth_y;
  if (balance_possible) {
    const LpResult lp = solveLp(n.depth_c, n.depth_A, n.depth_b, 1e-9, 500, kHeldRhs);
    r.iterations += lp.iterations;
    if (lp.status == SolverStatus::kOptimal) {
      r.depth = -lp.objective;
      depth_y = lp.y.head(d);
      if (depth_solution != nullptr) {
        depth_solution->optimal = true;
        depth_solution->x = e.x0 + e.N * depth_y;
        depth_solution->t = lp.y[d];
        depth_solution->nu = lp.dual.head(m);
        depth_solution->N = e.N;
        depth_solution->cap_active = lp.dual[m] > 0.0 || lp.y[d] <= -kDepthCap * (1.0 - 1e-12);
      }
    } else {
      troubled = true;  // decided below by the minimum total violation
      r.depth = std::numeric_limits<double>::quiet_NaN();
    }
  } else {
    r.depth = -std::numeric_limits<double>::infinity();
  }
  const bool feasible = balance_possible && !troubled && r.depth >= -kStableTolerance;
  if (!with_forces && !troubled) {
    r.stable = feasible && p.constant_violation == 0.0;
    r.violation = r.stable ? 0.0 : std::numeric_limits<double>::quiet_NaN();
    r.torques = p.G;
    return r;
  }

  Eigen::VectorXd y = Eigen::VectorXd::Zero(d);
  bool have_forces = false;
  if (feasible) {  // lambda* = argmin |lambda|^2 = |x0|^2 + |y|^2 (x0 orthogonal to N)
    const QpResult qp = solveQp(minNormQp(At, bt));
    r.iterations += qp.iterations;
    r.status = qp.status;
    if (qp.status == SolverStatus::kOptimal) {
      y = qp.x;
      have_forces = true;
    }
  }
  double slack = 0.0;
  if (!have_forces) {  // unstable (or a troubled solve): L1-penalised slacks
    // The objective at y = 0 bounds the optimum: a solution worse than that is numerically broken and is
    // replaced by the depth LP's point (least uniform violation), reported as troubled.
    auto objective = [&](const Eigen::VectorXd& yy) {
      const Eigen::VectorXd s = (At * yy - bt).cwiseMax(0.0);
      return yy.squaredNorm() + kViolationWeight * s.sum() + kSlackRegularisation * s.squaredNorm();
    };
    const QpResult qp = solveFallback(At, bt);
    r.iterations += qp.iterations;
    r.status = qp.status;
    const double bound = objective(Eigen::VectorXd::Zero(d));
    if (qp.status == SolverStatus::kOptimal && objective(qp.x.head(d)) <= bound * (1.0 + 1e-9) + 1e-9) {
      y = qp.x.head(d);
    } else {
      r.status = SolverStatus::kIterationLimit;
      y = depth_y.size() == d ? depth_y : Eigen::VectorXd::Zero(d);
    }
    slack = (At * y - bt).cwiseMax(0.0).sum();
  }
  r.violation = slack + p.constant_violation + (balance_possible ? 0.0 : e.residual);
  if (troubled) r.depth = -r.violation;
  // A troubled LP is decided by the minimum total violation (phase 1), never dropped.
  r.stable = (troubled ? r.violation <= 1e-7 : feasible) && p.constant_violation == 0.0;
  if (r.stable) r.violation = 0.0;
  const Eigen::VectorXd x = e.x0 + e.N * y;
  r.forces = p.forces(x);
  r.torques = p.torques(x);
  return r;
}

StabilityResult StabilityOracle::check(KinematicsData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                                       const Eigen::Vector3d& g_b,
                                       const std::array<bool, kNumLegs>& contacts, const CheckOptions& options) const {
  if (options.gradient && backend_ != Backend::kLp)
    throw std::invalid_argument("gradients are those of the lp backend's depth and margin: use backend='lp'");
  forwardKinematics(model_, data, q);
  centerOfMass(model_, data);
  if (options.com != nullptr) data.com = *options.com;  // G(q) keeps the legs' own masses: only the balance moves
  const bool com_from_q = options.com == nullptr;
  if (options.surfaces != nullptr) validateSurfaces(*options.surfaces, contacts);
  // A moving state: its inertial load d = rnea(q, v, a, 0), and with gradients d's derivatives (the same pass).
  InertialLoad load;
  RneaDerivatives load_derivatives;
  const RneaDerivatives* dload = nullptr;
  if (options.motion != nullptr) {
    const Motion& m = *options.motion;
    validateMotion(m, model_.nq());
    if (options.gradient) {
      load_derivatives = rneaDerivatives(model_, q, m.v, m.a, Eigen::Vector3d::Zero());
      load.force = load_derivatives.tau;
      dload = &load_derivatives;
    } else {
      load.force = rnea(model_, dynamicsScratch(model_), q, m.v, m.a, Eigen::Vector3d::Zero());
    }
  }
  const InertialLoad* moving = options.motion != nullptr ? &load : nullptr;
  const StaticsProblem problem = buildStaticsProblem(model_, data, g_b, contacts, params_, false, options.surfaces, moving);
  StabilityResult r;
  if (backend_ == Backend::kLp) {
    DepthSolution depth;
    r = solveLinearised(problem, options.forces, options.gradient ? &depth : nullptr, options.depth || options.gradient);
    if (options.gradient) r.depth_gradient = depthGradient(model_, data, problem, g_b, depth, com_from_q, dload);
  } else {
    r = solveIpopt(problem);
  }
  if (options.margin) {
    const StaticsProblem free_com = freeComProblem(data, g_b, contacts, options.surfaces, moving);
    const FeasibleRegion region = latentctl::feasibleRegion(free_com, data.com);
    r.margin = region.margin;
    if (options.gradient) r.margin_gradient = marginGradient(model_, data, free_com, g_b, region, com_from_q, dload);
  }
  return r;
}

StaticsProblem StabilityOracle::freeComProblem(const KinematicsData& data, const Eigen::Vector3d& g_b,
                                               const std::array<bool, kNumLegs>& contacts,
                                               const ContactSurfaces* surfaces, const InertialLoad* load) const {
  StaticsParams pyramid = params_;
  pyramid.cone = ConeModel::kPyramid;  // the region is a polygon of the linearised problem
  return buildStaticsProblem(model_, data, g_b, contacts, pyramid, /*com_free=*/true, surfaces, load);
}

FeasibleRegion StabilityOracle::accelerationRegion(KinematicsData& data, const Eigen::VectorXd& q,
                                                   const Eigen::Vector3d& g_b, const std::array<bool, kNumLegs>& contacts,
                                                   const Eigen::Vector3d& cdd, double tolerance,
                                                   const ContactSurfaces* surfaces) const {
  if (!(tolerance > 0.0)) throw std::invalid_argument("tolerance must be positive [m/s^2]");
  if (!cdd.allFinite()) throw std::invalid_argument("com_acceleration: expected finite values [m/s^2]");
  if (surfaces != nullptr) validateSurfaces(*surfaces, contacts);
  forwardKinematics(model_, data, q);
  centerOfMass(model_, data);
  // The rigid robot translating (a = (cdd, 0, 0), v = 0): its load is linear in cdd, M[:, 0:3] cdd, and the
  // region's two variables move cdd along the ground tangents.
  const Eigen::MatrixXd M = massMatrix(model_, dynamicsScratch(model_), q);
  const GroundFrame frame = groundFrame(g_b);
  InertialLoad load;
  load.force = M.leftCols<3>() * cdd;
  load.slope.resize(M.rows(), 2);
  load.slope.col(0) = M.leftCols<3>() * frame.t1;
  load.slope.col(1) = M.leftCols<3>() * frame.t2;
  StaticsParams pyramid = params_;
  pyramid.cone = ConeModel::kPyramid;
  const StaticsProblem problem = buildStaticsProblem(model_, data, g_b, contacts, pyramid, false, surfaces, &load);
  return latentctl::feasibleRegion(problem, cdd, tolerance);
}

FeasibleRegion StabilityOracle::feasibleRegion(KinematicsData& data, const Eigen::VectorXd& q, const Eigen::Vector3d& g_b,
                                               const std::array<bool, kNumLegs>& contacts, double tolerance,
                                               const ContactSurfaces* surfaces) const {
  if (!(tolerance > 0.0)) throw std::invalid_argument("tolerance must be positive [m]");
  if (surfaces != nullptr) validateSurfaces(*surfaces, contacts);
  forwardKinematics(model_, data, q);
  centerOfMass(model_, data);
  return latentctl::feasibleRegion(freeComProblem(data, g_b, contacts, surfaces), data.com, tolerance);
}

std::pair<Matrix43, Eigen::VectorXd> StabilityOracle::balanceForces(KinematicsData& data, const Eigen::VectorXd& q,
                                                                    const Eigen::Vector3d& g_b,
                                                                    const std::array<bool, kNumLegs>& contacts,
                                                                    const Motion* motion) const {
  forwardKinematics(model_, data, q);
  centerOfMass(model_, data);
  InertialLoad load;
  if (motion != nullptr) {
    validateMotion(*motion, model_.nq());
    load.force = rnea(model_, dynamicsScratch(model_), q, motion->v, motion->a, Eigen::Vector3d::Zero());
  }
  const StaticsProblem problem =
      buildStaticsProblem(model_, data, g_b, contacts, params_, false, nullptr, motion != nullptr ? &load : nullptr);
  const BalanceNullspace e = eliminateBalance(problem);
  return {problem.forces(e.x0), problem.torques(e.x0)};
}

}  // namespace latentctl
