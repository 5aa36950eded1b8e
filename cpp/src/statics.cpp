/// \file statics.cpp
/// Assembly of the static-equilibrium problem from its pieces, and the elimination of the balance rows.

#include "latentctl/statics.hpp"

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <type_traits>

namespace latentctl {

namespace {
/// The QR path of eliminateBalance is taken when every |R_ii| exceeds this times the largest: far from rank
/// deficiency, where the non-pivoted QR and the SVD span the same spaces to rounding.
constexpr double kQrRankTolerance = 1e-6;
/// Variables of the statics problems: three per contact, and the two CoM offsets of the feasible region.
constexpr int kMaxVariables = 3 * kNumLegs + 2;

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d S;
  S << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return S;
}

/// The next `count` rows of A (and b) after the `used` ones, zeroed: buildStaticsProblem sizes the matrices
/// once, up front; a piece added on its own grows them.
/// `rhs`: any Eigen expression of `count` entries, or a scalar for all of them (no temporary vector).
template <typename Rhs>
Eigen::Block<Eigen::MatrixXd> appendRows(Eigen::MatrixXd& A, Eigen::VectorXd& b, Eigen::Index& used, Eigen::Index count,
                                         const Rhs& rhs, Eigen::Index cols) {
  if (used + count > A.rows()) {
    A.conservativeResize(used + count, cols);
    b.conservativeResize(used + count);
  }
  if constexpr (std::is_arithmetic_v<Rhs>)
    b.segment(used, count).setConstant(rhs);
  else
    b.segment(used, count) = rhs;
  auto block = A.middleRows(used, count);
  block.setZero();
  used += count;
  return block;
}
}  // namespace

void validateParams(const StaticsParams& params, int nq) {
  auto fail = [](auto... parts) {
    std::ostringstream s;
    (s << ... << parts);
    throw std::invalid_argument(s.str());
  };
  if (!(params.friction >= kMinFriction && params.friction <= kMaxFriction))
    fail("friction must be a Coulomb coefficient in [", kMinFriction, ", ", kMaxFriction, "], got ", params.friction);
  if (params.cone_edges < 3 || params.cone_edges > kMaxConeEdges)
    fail("cone_edges must be in [3, ", kMaxConeEdges, "], got ", params.cone_edges);
  if (params.torque_limits.size() != nq)
    fail("torque_limit must have ", nq, " entries (one per joint), got ", params.torque_limits.size());
  for (int k = 0; k < nq; ++k)
    if (!(params.torque_limits[k] >= 0.0))  // NaN fails too; +inf is "no limit"
      fail("torque_limit must be nonnegative (inf: no limit) [N m], got ", params.torque_limits[k], " for joint ", k);
}

void validateSurfaces(const ContactSurfaces& surfaces, const std::array<bool, kNumLegs>& contacts) {
  for (int i = 0; i < kNumLegs; ++i) {
    if (!contacts[i]) continue;
    const double norm = surfaces.normals.row(i).norm(), mu = surfaces.friction[i];
    if (!(std::abs(norm - 1.0) <= 1e-6)) {
      std::ostringstream s;
      s << "normals: the normal of foot " << i << " must be a unit vector, got norm " << norm;
      throw std::invalid_argument(s.str());
    }
    if (!(mu == 0.0 || (mu >= kMinFriction && mu <= kMaxFriction))) {
      std::ostringstream s;
      s << "friction: the coefficient of foot " << i << " must be 0 or in [" << kMinFriction << ", " << kMaxFriction
        << "], got " << mu;
      throw std::invalid_argument(s.str());
    }
  }
}

GroundFrame groundFrame(const Eigen::Vector3d& g_b) { return surfaceFrame(-g_b.normalized()); }

GroundFrame surfaceFrame(const Eigen::Vector3d& n) {
  GroundFrame f;
  f.n = n;
  Eigen::Vector3d t1 = Eigen::Vector3d::UnitX() - f.n.x() * f.n;
  if (t1.norm() < 1e-9) t1 = Eigen::Vector3d::UnitY() - f.n.y() * f.n;  // base x vertical: never when standing
  f.t1 = t1.normalized();
  f.t2 = f.n.cross(f.t1);
  return f;
}

PyramidFaces pyramidFaces(const GroundFrame& frame, double mu, int k) {
  // The face between edges j and j+1 faces the mid direction w = cos(a) t1 + sin(a) t2, a = a_j + pi/k; both
  // edges project onto w by mu cos(pi/k), so f = (mu cos(pi/k) n - w) / |.| is orthogonal to both and points
  // inward. In closed form, not as a cross product of edges: for mu -> 0 the edges become parallel and the
  // cross product loses the normal component (at mu = 1e-9 entirely), for mu -> inf the normal itself.
  PyramidFaces faces(k, 3);
  const double a_n = mu * std::cos(M_PI / k), scale = 1.0 / std::hypot(1.0, a_n);
  for (int j = 0; j < k; ++j) {
    const double a = M_PI / 4.0 + M_PI * (2 * j + 1) / k;
    const Eigen::Vector3d w = std::cos(a) * frame.t1 + std::sin(a) * frame.t2;
    faces.row(j) = ((a_n * scale) * frame.n - scale * w).transpose();
  }
  return faces;
}

Matrix43 StaticsProblem::forces(const Eigen::VectorXd& x) const {
  Matrix43 F = Matrix43::Zero();
  for (int i = 0; i < kNumLegs; ++i)
    if (block[i] >= 0) F.row(i) = x.segment<3>(3 * block[i]).transpose();
  return F;
}

void addForceBalance(StaticsProblem& p, double mass, const Eigen::Vector3d& g_b) {
  auto rows = appendRows(p.A_eq, p.b_eq, p.eq_rows, 3, -mass * g_b, p.nx);
  for (int b = 0; b < p.num_contacts; ++b) rows.block<3, 3>(0, 3 * b).setIdentity();
}

void addMomentBalance(StaticsProblem& p, const Matrix43& feet, const Eigen::Vector3d& com, double mass,
                      const Eigen::Vector3d& g_b) {
  const Eigen::Vector3d mg = mass * g_b;
  auto rows = appendRows(p.A_eq, p.b_eq, p.eq_rows, 3, -com.cross(mg), p.nx);
  for (int i = 0; i < kNumLegs; ++i)
    if (p.block[i] >= 0) rows.block<3, 3>(0, 3 * p.block[i]) = skew(feet.row(i).transpose());
  if (p.com_free) {  // c = com + a t1 + b t2
    rows.col(p.nx - 2) = p.frame.t1.cross(mg);
    rows.col(p.nx - 1) = p.frame.t2.cross(mg);
  }
}

void addFrictionPyramid(StaticsProblem& p, int edges) {
  const Eigen::Index count = edges * p.num_contacts;
  auto rows = appendRows(p.A_in, p.b_in, p.in_rows, count, 0.0, p.nx);
  for (int b = 0; b < p.num_contacts; ++b)  // -F lambda <= 0
    rows.block(edges * b, 3 * b, edges, 3) = -pyramidFaces(p.contact_frames[b], p.contact_friction[b], edges);
  p.kinds.insert(p.kinds.end(), count, RowKind::kFriction);
  p.cone_edges = edges;
}

namespace {
/// Joint k's torque does not depend on the variables: no contact force acts on it, nor a free variable.
bool constantTorque(const StaticsProblem& p, Eigen::Index k) {
  return p.JT.row(k).isZero(0.0) && !(p.load_free && !p.load_slope.row(k).isZero(0.0));
}

/// The joints whose torque rows enter the LP: a finite limit and a torque that the variables change.
std::vector<int> limitedJoints(const StaticsProblem& p, const Eigen::VectorXd& tau_max) {
  std::vector<int> joints;
  joints.reserve(p.JT.rows());
  for (Eigen::Index k = 0; k < p.JT.rows(); ++k)
    if (!std::isinf(tau_max[k]) && !constantTorque(p, k)) joints.push_back(static_cast<int>(k));
  return joints;
}

void addTorqueRows(StaticsProblem& p, const Eigen::VectorXd& tau_max, std::vector<int> free_rows) {
  for (Eigen::Index k = 0; k < p.G.size(); ++k)
    if (!std::isinf(tau_max[k]) && constantTorque(p, k))
      p.constant_violation += std::max(0.0, std::abs(p.G[k]) - tau_max[k]);
  const Eigen::Index r = static_cast<Eigen::Index>(free_rows.size()), first = p.in_rows;
  auto rows = appendRows(p.A_in, p.b_in, p.in_rows, 2 * r, 0.0, p.nx);
  for (Eigen::Index i = 0; i < r; ++i) {
    const int k = free_rows[i];
    p.b_in[first + 2 * i] = tau_max[k] - p.G[k];
    p.b_in[first + 2 * i + 1] = tau_max[k] + p.G[k];
    rows.row(2 * i).head(3 * p.num_contacts) = -p.JT.row(k);
    rows.row(2 * i + 1).head(3 * p.num_contacts) = p.JT.row(k);
    if (p.load_free) {  // tau_k = G_k - JT_k lambda + slope_k (alpha, beta)
      rows.row(2 * i).tail<2>() = p.load_slope.row(k);
      rows.row(2 * i + 1).tail<2>() = -p.load_slope.row(k);
    }
  }
  p.kinds.insert(p.kinds.end(), 2 * r, RowKind::kTorque);
  p.torque_joints = std::move(free_rows);
}
}  // namespace

void addTorqueLimits(StaticsProblem& p, const Eigen::VectorXd& tau_max) {
  // -tau_max <= G - JT lambda <= tau_max. Joints no contact force acts on give constant rows: their excess
  // is recorded instead of adding rows an LP could not satisfy anyway. An infinite limit adds nothing; a
  // large finite one gives rows with a large right-hand side, which solveLp holds back while they are slack.
  addTorqueRows(p, tau_max, limitedJoints(p, tau_max));
}

StaticsProblem buildStaticsProblem(const RobotModel& model, const KinematicsData& data, const Eigen::Vector3d& g_b,
                                   const std::array<bool, kNumLegs>& contacts, const StaticsParams& params,
                                   bool com_free, const ContactSurfaces* surfaces, const InertialLoad* load) {
  StaticsProblem p;
  for (int i = 0; i < kNumLegs; ++i) p.block[i] = contacts[i] ? p.num_contacts++ : -1;
  p.com_free = com_free;
  p.load_free = load != nullptr && load->freeVariables();
  if (p.com_free && p.load_free) throw std::invalid_argument("a free CoM and a free inertial load exclude each other");
  if (load != nullptr && load->force.size() != 6 + model.nq())
    throw std::invalid_argument("inertial load: expected " + std::to_string(6 + model.nq()) + " entries");
  p.nx = 3 * p.num_contacts + (com_free || p.load_free ? 2 : 0);
  p.frame = groundFrame(g_b);
  p.friction = params.friction;
  p.custom_surfaces = surfaces != nullptr;
  for (int i = 0; i < kNumLegs; ++i) {
    if (p.block[i] < 0) continue;
    p.contact_frames[p.block[i]] = surfaces ? surfaceFrame(surfaces->normals.row(i).transpose().normalized()) : p.frame;
    p.contact_friction[p.block[i]] = surfaces ? surfaces->friction[i] : params.friction;
  }
  p.exact_cone = params.cone == ConeModel::kExact;
  p.G = gravityTorques(model, data, g_b);
  if (load != nullptr) p.G += load->force.tail(model.nq());
  if (p.load_free) p.load_slope = load->slope.bottomRows(model.nq());
  // J^T of each contact foot, written in place: row j of foot i's block is (axis_j x (p_i - o_j))^T along
  // the joints of its chain (footJacobian's columns), zero elsewhere.
  p.JT = Eigen::MatrixXd::Zero(model.nq(), 3 * p.num_contacts);
  for (int i = 0; i < kNumLegs; ++i) {
    if (p.block[i] < 0) continue;
    const Eigen::Vector3d foot = data.feet.row(i).transpose();
    for (int j = model.feet()[i].parent; j >= 0; j = model.joints()[j].parent)
      p.JT.block<1, 3>(j, 3 * p.block[i]) = data.axis_b[j].cross(foot - data.oMi[j].translation()).transpose();
  }

  // Every row's matrix allocated once, at its final size (the pieces fill it).
  const int friction_rows = p.exact_cone ? 0 : params.cone_edges * p.num_contacts;
  std::vector<int> limited = limitedJoints(p, params.torque_limits);
  const auto torque_rows = static_cast<Eigen::Index>(2 * limited.size());
  p.A_eq.resize(6, p.nx);
  p.b_eq.resize(6);
  p.A_in.resize(friction_rows + torque_rows, p.nx);
  p.b_in.resize(friction_rows + torque_rows);
  p.kinds.reserve(friction_rows + torque_rows);
  addForceBalance(p, model.totalMass(), g_b);
  addMomentBalance(p, data.feet, data.com, model.totalMass(), g_b);
  if (load != nullptr) {  // sum J_i^T lambda_i = d + the weight's wrench: the base rows carry the load too
    p.b_eq.head<6>() += load->force.head<6>();
    if (p.load_free) p.A_eq.rightCols<2>() = -load->slope.topRows<6>();
  }
  if (!p.exact_cone) addFrictionPyramid(p, params.cone_edges);
  addTorqueRows(p, params.torque_limits, std::move(limited));  // addTorqueLimits, its joints found once
  return p;
}

namespace {
/// |A_eq x - b_eq| of the six balance rows, without a heap temporary [N, N m].
double balanceResidual(const StaticsProblem& p, const Eigen::VectorXd& x) {
  Eigen::Matrix<double, 6, 1> r;
  r.noalias() = p.A_eq * x;
  return (r - p.b_eq).norm();
}
}  // namespace

BalanceNullspace eliminateBalance(const StaticsProblem& p, bool nullspace) {
  BalanceNullspace e;
  if (p.nx == 0) {  // no foot in contact: nothing to solve for (Eigen's SVD of a 6 x 0 matrix is undefined)
    e.x0 = Eigen::VectorXd::Zero(0);
    e.N = Eigen::MatrixXd::Zero(0, 0);
    e.residual = p.b_eq.norm();
    return e;
  }
  // Full row rank (three or more contacts, not collinear: nearly every state): the QR factorisation of
  // A_eq^T = Q R gives both pieces at a fraction of the SVD's cost. N = the trailing columns of Q (orthonormal,
  // orthogonal to the rows of A_eq) and x0 = Q_1 R^-T b_eq, the least-norm solution. Q is never formed: its
  // six reflectors are applied to (w, 0) and to the trailing columns of the identity only, which costs about
  // half as much, and nothing where the nullspace is not asked for.
  const Eigen::Index me = p.A_eq.rows();
  if (!nullspace && p.nx > me && me == 6) {
    // x0 alone: x0 = A^T (A A^T)^-1 b by the Cholesky factor L of A A^T, which is R^T of the QR below (the
    // same rank test on its diagonal), fixed-size and unrolled. Squaring the condition number costs digits
    // far below the tolerances of the rows x0 is checked against.
    const Eigen::Matrix<double, 6, 6> M = p.A_eq.lazyProduct(p.A_eq.transpose());
    const Eigen::LLT<Eigen::Matrix<double, 6, 6>> llt(M);
    const Eigen::Matrix<double, 6, 1> diag = llt.matrixLLT().diagonal().cwiseAbs();
    if (llt.info() == Eigen::Success && diag.minCoeff() > kQrRankTolerance * diag.maxCoeff()) {
      e.x0.noalias() = p.A_eq.transpose() * llt.solve(p.b_eq);
      e.residual = balanceResidual(p, e.x0);
      return e;
    }
  }
  if (p.nx > me && p.nx <= kMaxVariables && me == 6) {
    // Fixed-capacity storage: no heap allocation in the factorisation.
    using Tall = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, kMaxVariables, 6>;
    const Eigen::HouseholderQR<Tall> qr(Tall(p.A_eq.transpose()));
    const auto R = qr.matrixQR().topLeftCorner(me, me);
    const Eigen::Matrix<double, 6, 1> diag = R.diagonal().cwiseAbs();
    if (diag.minCoeff() > kQrRankTolerance * diag.maxCoeff()) {
      e.x0 = Eigen::VectorXd::Zero(p.nx);
      e.x0.head(me) = R.transpose().triangularView<Eigen::Lower>().solve(p.b_eq);
      e.x0.applyOnTheLeft(qr.householderQ());
      if (nullspace) {
        const Eigen::Index d = p.nx - me;
        e.N = Eigen::MatrixXd::Zero(p.nx, d);
        e.N.bottomRows(d).setIdentity();
        e.N.applyOnTheLeft(qr.householderQ());
      }
      e.residual = balanceResidual(p, e.x0);
      return e;
    }
  }
  // Rank-deficient (two contacts, collinear feet): the rank-revealing SVD.
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(p.A_eq, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::VectorXd& s = svd.singularValues();
  const double tol = 1e-10 * std::max(1.0, s.size() ? s[0] : 1.0);
  int rank = 0;
  while (rank < s.size() && s[rank] > tol) ++rank;
  const Eigen::MatrixXd& V = svd.matrixV();
  // Least-norm least-squares solution from the rank-revealing SVD.
  e.x0 = Eigen::VectorXd::Zero(p.nx);
  if (rank > 0) {
    const Eigen::VectorXd utb = svd.matrixU().leftCols(rank).transpose() * p.b_eq;
    e.x0 = V.leftCols(rank) * utb.cwiseQuotient(s.head(rank));
  }
  e.N = V.rightCols(p.nx - rank);
  e.residual = (p.A_eq * e.x0 - p.b_eq).norm();
  return e;
}

}  // namespace latentctl
