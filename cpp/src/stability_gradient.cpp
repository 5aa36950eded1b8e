/// \file stability_gradient.cpp
/// Gradients of the depth and of the feasible-region margin (stability_gradient.hpp).

#include "latentctl/stability_gradient.hpp"

#include <Eigen/LU>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>

namespace latentctl {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
/// A row is active when its residual is within this of zero, relative to the size of the forces (the dense
/// simplex recovers the optimum to about 1e-8 of it on ill-conditioned states).
constexpr double kActiveTolerance = 1e-7;
/// A multiplier of a depth row (they sum to 1) is taken as zero below this [-].
constexpr double kMultiplierTolerance = 1e-9;
/// Two polygon features are equally near (a kink of the margin) within this [m].
constexpr double kTieTolerance = 1e-9;

/// Derivatives of the ground frame (groundFrame) with respect to g_b: d n, d t1, d t2 (3 x 3 each).
struct FrameDerivative {
  Eigen::Matrix3d n, t1, t2;
};

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d S;
  S << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return S;
}

FrameDerivative frameDerivative(const GroundFrame& f, const Eigen::Vector3d& g_b) {
  FrameDerivative D;
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  D.n = -(I - f.n * f.n.transpose()) / g_b.norm();
  // t1 = w / |w| with w = e - (e . n) n, e the base x axis (or y when x is vertical, as groundFrame picks).
  Eigen::Vector3d e = Eigen::Vector3d::UnitX();
  if ((e - f.n.x() * f.n).norm() < 1e-9) e = Eigen::Vector3d::UnitY();
  const double en = e.dot(f.n);
  const Eigen::Vector3d w = e - en * f.n;
  const Eigen::Matrix3d Dw = -(f.n * (e.transpose() * D.n) + en * D.n);
  D.t1 = (I - f.t1 * f.t1.transpose()) * Dw / w.norm();
  D.t2 = -skew(f.t1) * D.n + skew(f.n) * D.t1;  // t2 = n x t1
  return D;
}

/// j is k or one of its ancestors.
bool ancestorOrSelf(const RobotModel& model, int j, int k) {
  for (int a = k; a >= 0; a = model.joints()[a].parent)
    if (a == j) return true;
  return false;
}

/// d J[:, k] / d q_j of a point's Jacobian J (3 x nq) on a chain of revolute joints.
Eigen::Vector3d jacobianColumnDerivative(const RobotModel& model, const KinematicsData& data,
                                         const Eigen::Matrix<double, 3, Eigen::Dynamic>& J, int k, int j) {
  if (ancestorOrSelf(model, j, k)) return data.axis_b[j].cross(J.col(k));  // joint j turns column k
  if (ancestorOrSelf(model, k, j)) return data.axis_b[k].cross(J.col(j));  // the point moves by column j
  return Eigen::Vector3d::Zero();
}

/// a_k x L_k, L_k the mass-weighted lever of joint k's subtree about the joint: G_k = -g_b . (a_k x L_k).
Eigen::Vector3d gravityLever(const KinematicsData& data, int k) {
  return data.axis_b[k].cross(data.subtree_mc[k] - data.subtree_mass[k] * data.oMi[k].translation());
}

/// d (a_k x L_k) / d q_j, so that d G_k / d q_j = -g_b . this.
Eigen::Vector3d gravityLeverDerivative(const RobotModel& model, const KinematicsData& data, int k, int j) {
  if (ancestorOrSelf(model, j, k)) return data.axis_b[j].cross(gravityLever(data, k));  // the subtree turns
  if (ancestorOrSelf(model, k, j)) return data.axis_b[k].cross(gravityLever(data, j));  // j's subtree moves
  return Eigen::Vector3d::Zero();
}

}  // namespace

StateGradient StateGradient::nan(int nq, bool moving) {
  StateGradient g;
  g.q = Eigen::VectorXd::Constant(nq, kNaN);
  if (moving) {
    g.v = Eigen::VectorXd::Constant(6 + nq, kNaN);
    g.a = Eigen::VectorXd::Constant(6 + nq, kNaN);
  }
  g.g_b.setConstant(kNaN);
  g.com.setConstant(kNaN);
  g.degenerate = true;
  return g;
}

namespace {

/// The derivatives of every row of one problem along theta, computed once and contracted with as many
/// (x, multiplier) pairs as needed: the gradient, and the checks that it is unique.
class RowDerivatives {
 public:
  RowDerivatives(const RobotModel& model, const KinematicsData& data, const StaticsProblem& p, const Eigen::Vector3d& g_b,
                 const RneaDerivatives* load)
      : model_(model), data_(data), p_(p), g_b_(g_b), D_(frameDerivative(p.frame, g_b)), load_(load) {
    const int nq = model.nq();
    for (int i = 0; i < kNumLegs; ++i)
      if (p.block[i] >= 0) J_[i] = footJacobian(model, data, i);
    if (p.cone_edges > 0 && !p.custom_surfaces) {  // given surfaces are fixed in the base frame: no derivative
      const auto faces = pyramidFaces(p.frame, p.friction, p.cone_edges);
      for (int j = 0; j < p.cone_edges; ++j) {  // faces are fixed in the ground frame: f_j = R(g_b) f_j0
        const Eigen::Vector3d f = faces.row(j).transpose();
        face_derivative_.push_back(f.dot(p.frame.t1) * D_.t1 + f.dot(p.frame.t2) * D_.t2 + f.dot(p.frame.n) * D_.n);
      }
    }
    // Per torque row pair: the joints j its row depends on, with d J_i[:, k] / d q_j and d G_k / d q_j.
    for (const int k : p.torque_joints) {
      TorqueJoint t;
      t.k = k;
      t.lever = gravityLever(data, k);
      for (int j = 0; j < nq; ++j) {
        if (!ancestorOrSelf(model, j, k) && !ancestorOrSelf(model, k, j)) continue;
        t.related.push_back(j);
        t.dG.push_back(-g_b.dot(gravityLeverDerivative(model, data, k, j)));
        std::array<Eigen::Vector3d, kNumLegs> dJ;
        for (int i = 0; i < kNumLegs; ++i)
          dJ[i] = p.block[i] >= 0 ? jacobianColumnDerivative(model, data, J_[i], k, j) : Eigen::Vector3d::Zero();
        t.dJ.push_back(dJ);
      }
      torque_.push_back(std::move(t));
    }
  }

  /// d/dtheta of  mu . (A_eq x - b_eq) + sum_r nu_r (A_r x - b_r) / s_r  at fixed x, with s_r = |A_r| when
  /// `normalised` and 1 otherwise. `q` holds the explicit dependence only (not through the CoM). A moving
  /// state's load d(q, v, a) enters b_eq's base rows and the torque rows' G: its part is -w . d(d)/dtheta, w
  /// the weight of each load entry (mu on the base rows, the torque rows' multipliers on the joints).
  StateGradient contract(const Eigen::VectorXd& x, const Eigen::VectorXd& mu, const Eigen::VectorXd& nu,
                         bool normalised) const {
    const StaticsProblem& p = p_;
    const double mass = model_.totalMass();
    StateGradient out;
    out.q = Eigen::VectorXd::Zero(model_.nq());
    out.g_b.setZero();
    out.com.setZero();
    out.degenerate = false;
    Eigen::VectorXd w;
    if (load_ != nullptr) {
      w = Eigen::VectorXd::Zero(6 + model_.nq());
      w.head<6>() = mu.head<6>();
    }
    std::array<Eigen::Vector3d, kNumLegs> lambda;
    for (int i = 0; i < kNumLegs; ++i)
      if (p.block[i] >= 0) lambda[i] = x.segment<3>(3 * p.block[i]);

    // Force balance sum lambda + m g_b, and moment balance sum p_i x lambda_i + (c + a t1 + b t2) x m g_b.
    const Eigen::Vector3d mu_f = mu.head<3>(), mu_m = mu.segment<3>(3);
    Eigen::Vector3d c = data_.com;
    if (p.com_free) c += x[p.nx - 2] * p.frame.t1 + x[p.nx - 1] * p.frame.t2;
    const Eigen::Vector3d mg_x_mu = mass * g_b_.cross(mu_m);
    out.g_b += mass * mu_f + mass * mu_m.cross(c);
    out.com += mg_x_mu;
    if (p.com_free) out.g_b += (x[p.nx - 2] * D_.t1 + x[p.nx - 1] * D_.t2).transpose() * mg_x_mu;
    for (int i = 0; i < kNumLegs; ++i)
      if (p.block[i] >= 0) out.q += J_[i].transpose() * lambda[i].cross(mu_m);

    // Friction rows -f_j . lambda_i <= 0 (unit faces: s_r = 1).
    Eigen::Index row = 0;
    for (int i = 0; i < kNumLegs && p.cone_edges > 0; ++i) {
      if (p.block[i] < 0) continue;
      for (int j = 0; j < p.cone_edges; ++j, ++row)
        if (nu[row] != 0.0 && !p.custom_surfaces) out.g_b -= nu[row] * face_derivative_[j].transpose() * lambda[i];
    }

    // Torque rows: sigma (u_k - G_k) - tau_max_k <= 0 with u_k = sum_i J_i[:, k] . lambda_i, sigma = -1, +1.
    for (const TorqueJoint& t : torque_) {
      double s2 = 0.0;
      for (int i = 0; i < kNumLegs; ++i)
        if (p.block[i] >= 0) s2 += J_[i].col(t.k).squaredNorm();
      const double s = normalised ? std::sqrt(s2) : 1.0;
      double along = 0.0, across = 0.0;  // coefficients of d(u_k - G_k) and of d s_k
      for (const double sigma : {-1.0, 1.0}) {
        const double w = nu[row];
        if (w != 0.0) {
          along += w * sigma / s;
          if (normalised) across -= w * (p.A_in.row(row).dot(x) - p.b_in[row]) / (s * s);
        }
        ++row;
      }
      if (load_ != nullptr) w[6 + t.k] = along;
      if (along == 0.0 && across == 0.0) continue;
      out.g_b += along * t.lever;  // -d G_k / d g_b
      for (size_t r = 0; r < t.related.size(); ++r) {
        double du = 0.0, ds = 0.0;
        for (int i = 0; i < kNumLegs; ++i) {
          if (p.block[i] < 0) continue;
          du += t.dJ[r][i].dot(lambda[i]);
          ds += J_[i].col(t.k).dot(t.dJ[r][i]);
        }
        out.q[t.related[r]] += along * (du - t.dG[r]) + (normalised ? across * ds / s : 0.0);
      }
    }
    if (load_ != nullptr) {
      out.q -= load_->dq.transpose() * w;
      out.v = -(load_->dv.transpose() * w);
      out.a = -(load_->da.transpose() * w);
    }
    return out;
  }

 private:
  struct TorqueJoint {
    int k = 0;
    Eigen::Vector3d lever;                                ///< a_k x L_k = -d G_k / d g_b
    std::vector<int> related;                             ///< joints j with d(row)/d q_j != 0
    std::vector<double> dG;                               ///< d G_k / d q_j
    std::vector<std::array<Eigen::Vector3d, kNumLegs>> dJ;  ///< d J_i[:, k] / d q_j per foot
  };
  const RobotModel& model_;
  const KinematicsData& data_;
  const StaticsProblem& p_;
  Eigen::Vector3d g_b_;
  FrameDerivative D_;
  std::array<Eigen::Matrix<double, 3, Eigen::Dynamic>, kNumLegs> J_;
  std::vector<Eigen::Matrix3d> face_derivative_;
  std::vector<TorqueJoint> torque_;
  const RneaDerivatives* load_;
};

}  // namespace

namespace {

/// Columns spanning the nullspace of A (rows x n), by a rank-revealing LU (pivots below tol * the largest
/// count as zero): empty when A has full column rank.
Eigen::MatrixXd nullspace(const Eigen::MatrixXd& A, double tol = 1e-9) {
  const Eigen::Index n = A.cols();
  if (n == 0) return Eigen::MatrixXd(0, 0);
  if (A.rows() == 0) return Eigen::MatrixXd::Identity(n, n);
  Eigen::FullPivLU<Eigen::MatrixXd> lu(A);
  lu.setThreshold(tol);
  if (lu.rank() == n) return Eigen::MatrixXd(n, 0);
  Eigen::MatrixXd K = lu.kernel();
  K.colwise().normalize();
  return K;
}

double norm(const StateGradient& g) {
  return std::sqrt(g.q.squaredNorm() + g.g_b.squaredNorm() + g.com.squaredNorm() + g.v.squaredNorm() +
                   g.a.squaredNorm());
}

double distance(const StateGradient& a, const StateGradient& b) {
  return std::sqrt((a.q - b.q).squaredNorm() + (a.g_b - b.g_b).squaredNorm() + (a.com - b.com).squaredNorm() +
                   (a.v - b.v).squaredNorm() + (a.a - b.a).squaredNorm());
}

/// Relative change of a gradient, across the optimal set, above which the point is a kink [-].
constexpr double kUniqueTolerance = 1e-7;

}  // namespace

StateGradient depthGradient(const RobotModel& model, const KinematicsData& data, const StaticsProblem& p,
                            const Eigen::Vector3d& g_b, const DepthSolution& sol, bool com_from_q,
                            const RneaDerivatives* load) {
  if (!sol.optimal) return StateGradient::nan(model.nq(), load != nullptr);
  const Eigen::Index m = p.A_in.rows();
  // Lagrangian of min t: t + mu . (A_eq x - b_eq) + sum_i nu_i ((A_i x - b_i) / s_i - t). Stationarity in
  // x gives mu; depth = -t*, so its gradient is minus the Lagrangian's partial derivative.
  Eigen::VectorXd scale(m), slack(m);
  for (Eigen::Index i = 0; i < m; ++i) {
    scale[i] = p.A_in.row(i).norm();
    slack[i] = (p.A_in.row(i).dot(sol.x) - p.b_in[i]) / scale[i] - sol.t;
  }
  const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(p.A_eq.transpose());
  auto equalityMultipliers = [&](const Eigen::VectorXd& nu) -> Eigen::VectorXd {
    return qr.solve(-(p.A_in.transpose() * nu.cwiseQuotient(scale)));
  };
  const Eigen::VectorXd mu = equalityMultipliers(sol.nu);
  const RowDerivatives rows_theta(model, data, p, g_b, load);
  auto lagrangianGradient = [&](const Eigen::VectorXd& x, const Eigen::VectorXd& eq, const Eigen::VectorXd& in) {
    return rows_theta.contract(x, eq, in, /*normalised=*/true);
  };
  const StateGradient L = lagrangianGradient(sol.x, mu, sol.nu);
  StateGradient g = L;
  g.q = -g.q;
  g.g_b = -g.g_b;
  g.com = -g.com;
  g.v = -g.v;
  g.a = -g.a;
  if (com_from_q) g.q += comJacobian(model, data).transpose() * g.com;
  if (sol.cap_active) {  // depth = kDepthCap, a constant
    g.q.setZero();
    g.g_b.setZero();
    g.com.setZero();
    g.v.setZero();
    g.a.setZero();
    g.degenerate = true;
    return g;
  }

  // The depth is differentiable where the Lagrangian's derivative is the same for every optimal primal x
  // and every optimal multiplier: a degenerate LP (more active rows than variables, zero multipliers on
  // active rows) is common and harmless when it is structural (the faces of a pyramid meet in one point),
  // a kink when the alternative optima differ. Check both optimal sets along their spans.
  std::vector<Eigen::Index> active, positive;
  bool complementary = true;  // every positive multiplier on an active row (else the solve is inaccurate)
  for (Eigen::Index i = 0; i < m; ++i) {
    const bool is_active = slack[i] > -kActiveTolerance * (1.0 + std::abs(sol.t) + sol.x.norm());
    if (is_active) active.push_back(i);
    if (sol.nu[i] > kMultiplierTolerance) positive.push_back(i);
    if (sol.nu[i] > kMultiplierTolerance && !is_active) complementary = false;
  }
  const Eigen::MatrixXd& N = sol.N;
  const double tol = kUniqueTolerance * (norm(L) + 1e-12);
  bool unique = complementary && (p.A_eq.transpose() * mu + p.A_in.transpose() * sol.nu.cwiseQuotient(scale)).norm() <=
                1e-8 * (1.0 + mu.norm());
  // Primal: moves dx = N dy that keep every row with a positive multiplier tight at the same t.
  Eigen::MatrixXd tight(positive.size(), N.cols());
  for (size_t k = 0; k < positive.size(); ++k) tight.row(k) = p.A_in.row(positive[k]) * N / scale[positive[k]];
  const Eigen::MatrixXd moves = N * nullspace(tight);
  const double x_scale = std::max(1.0, sol.x.norm());
  for (Eigen::Index k = 0; unique && k < moves.cols(); ++k)
    unique = distance(lagrangianGradient(sol.x + x_scale * moves.col(k), mu, sol.nu), L) <= tol;
  // Dual: multipliers on the active rows whose combination of rows vanishes (sum k_i (N^T A_i / s_i, -1) = 0).
  Eigen::MatrixXd rows(N.cols() + 1, active.size());
  for (size_t k = 0; k < active.size(); ++k) {
    rows.col(k).head(N.cols()) = N.transpose() * p.A_in.row(active[k]).transpose() / scale[active[k]];
    rows(N.cols(), k) = -1.0;
  }
  const Eigen::MatrixXd alternatives = nullspace(rows);
  for (Eigen::Index k = 0; unique && k < alternatives.cols(); ++k) {  // the contraction is linear in them
    Eigen::VectorXd nu = Eigen::VectorXd::Zero(m);
    for (size_t a = 0; a < active.size(); ++a) nu[active[a]] = alternatives(a, k);
    unique = norm(lagrangianGradient(sol.x, equalityMultipliers(nu), nu)) <= tol;
  }
  g.degenerate = !unique;
  return g;
}

namespace {

/// d margin / d v for one polygon vertex v (offset from the CoM projection) [-].
struct VertexWeight {
  int vertex;
  Eigen::Vector2d weight;
};

double cross2(const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return a.x() * b.y() - a.y() * b.x(); }

/// The polygon features that the margin (signedDistance) depends on, with its derivative by each vertex.
/// Returns false where two different features are equally near (a kink).
bool marginWeights(const std::vector<Eigen::Vector2d>& o, std::vector<VertexWeight>& weights) {
  const int n = static_cast<int>(o.size());
  auto vertex = [&](int i) {
    const double r = o[i].norm();
    weights.push_back({i, r > 0.0 ? Eigen::Vector2d(-o[i] / r) : Eigen::Vector2d::Zero()});
    return r > 0.0;
  };
  auto edge = [&](int i) {  // signed distance of the origin to the line through o_i, o_i+1: (a x b) / |b - a|
    const int j = (i + 1) % n;
    const Eigen::Vector2d a = o[i], b = o[j], ab = b - a;
    const double L = ab.norm(), c = cross2(a, b);
    weights.push_back({i, Eigen::Vector2d(b.y(), -b.x()) / L + c * ab / (L * L * L)});
    weights.push_back({j, Eigen::Vector2d(-a.y(), a.x()) / L - c * ab / (L * L * L)});
  };
  if (n == 1) return vertex(0);
  // Inside (all edges' signed distances >= 0): the nearest edge line. Outside: the nearest point.
  bool inside = n >= 3;
  int best = -1;
  double inner = std::numeric_limits<double>::infinity(), second = inner;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d ab = o[(i + 1) % n] - o[i];
    const double L = ab.norm();
    if (L == 0.0) continue;
    const double c = cross2(o[i], o[(i + 1) % n]) / L;
    inside = inside && c >= 0.0;
    if (c < inner) {
      second = inner;
      inner = c;
      best = i;
    } else {
      second = std::min(second, c);
    }
  }
  if (inside) {
    edge(best);
    return second - inner > kTieTolerance;
  }
  // Nearest feature: vertex i (feature 2 i) or the interior of edge i (feature 2 i + 1).
  int feature = -1;
  double nearest = std::numeric_limits<double>::infinity();
  bool tie = false;
  for (int i = 0; i < n; ++i) {
    const int j = (i + 1) % n;
    const Eigen::Vector2d ab = o[j] - o[i];
    const double len2 = ab.squaredNorm();
    if (len2 == 0.0) continue;
    const double t = -o[i].dot(ab) / len2;
    const int f = t <= 0.0 ? 2 * i : t >= 1.0 ? 2 * j : 2 * i + 1;
    const double dist = (o[i] + std::clamp(t, 0.0, 1.0) * ab).norm();
    if (dist < nearest - kTieTolerance) {
      tie = false;
      nearest = dist;
      feature = f;
    } else if (dist <= nearest + kTieTolerance && f != feature) {
      tie = true;
      if (dist < nearest) {
        nearest = dist;
        feature = f;
      }
    }
  }
  if (feature < 0) return vertex(0);  // every edge of zero length: one point
  if (feature % 2 == 0) return vertex(feature / 2) && !tie;
  edge(feature / 2);
  return !tie;
}

}  // namespace

StateGradient marginGradient(const RobotModel& model, const KinematicsData& data, const StaticsProblem& p,
                             const Eigen::Vector3d& g_b, const FeasibleRegion& region, bool com_from_q,
                             const RneaDerivatives* load) {
  const int nq = model.nq();
  const Eigen::Index nv = region.vertices.rows();
  if (nv == 0 || static_cast<Eigen::Index>(region.lifted.size()) != nv) return StateGradient::nan(nq, load != nullptr);
  std::vector<Eigen::Vector2d> offsets(nv);
  for (Eigen::Index i = 0; i < nv; ++i) offsets[i] = region.vertices.row(i).transpose() - region.com;
  std::vector<VertexWeight> weights;
  bool smooth = marginWeights(offsets, weights) && region.complete;

  StateGradient g;
  g.q = Eigen::VectorXd::Zero(nq);
  g.g_b.setZero();
  g.com.setZero();
  if (load != nullptr) {
    g.v = Eigen::VectorXd::Zero(6 + nq);
    g.a = Eigen::VectorXd::Zero(6 + nq);
  }
  const Eigen::Index m = p.A_in.rows(), neq = p.A_eq.rows();
  const RowDerivatives rows_theta(model, data, p, g_b, load);
  for (const VertexWeight& vw : weights) {
    if (vw.weight.isZero(0.0)) continue;
    // The vertex x solves M x = r (balance rows and the active inequality rows); the adjoint rho solves
    // M^T rho = P^T w, P the selection of the CoM offset (a, b).
    const Eigen::VectorXd& x = region.lifted[vw.vertex];
    std::vector<Eigen::Index> active;
    for (Eigen::Index r = 0; r < m; ++r) {
      const double residual = p.A_in.row(r).dot(x) - p.b_in[r];
      if (std::abs(residual) <= kActiveTolerance * (1.0 + std::abs(p.b_in[r]) + p.A_in.row(r).norm() * x.norm()))
        active.push_back(r);
    }
    const Eigen::Index na = static_cast<Eigen::Index>(active.size());
    Eigen::MatrixXd Mt(p.nx, neq + na);
    Mt.leftCols(neq) = p.A_eq.transpose();
    for (Eigen::Index k = 0; k < na; ++k) Mt.col(neq + k) = p.A_in.row(active[k]).transpose();
    Eigen::VectorXd rhs = Eigen::VectorXd::Zero(p.nx);
    rhs.tail<2>() = vw.weight;
    const Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod(Mt);
    const Eigen::VectorXd rho = cod.solve(rhs);
    auto contract = [&](const Eigen::VectorXd& xx, const Eigen::VectorXd& weights) {
      Eigen::VectorXd nu = Eigen::VectorXd::Zero(m);
      for (Eigen::Index k = 0; k < na; ++k) nu[active[k]] = weights[neq + k];
      return rows_theta.contract(xx, weights.head(neq), nu, /*normalised=*/false);
    };
    const StateGradient c = contract(x, rho);
    g.q -= c.q;
    g.g_b -= c.g_b;
    g.com -= c.com;
    if (load != nullptr) {
      g.v -= c.v;
      g.a -= c.a;
    }
    // As for the depth: unique where every choice of active rows (more than needed, e.g. the faces of an
    // unloaded foot's pyramid) and every x on the optimal face give the same derivative.
    smooth = smooth && (Mt * rho - rhs).norm() <= 1e-8 * (1.0 + rhs.norm());
    const double tol = kUniqueTolerance * (norm(c) + 1e-12);
    const Eigen::MatrixXd alternatives = nullspace(Mt);
    for (Eigen::Index k = 0; smooth && k < alternatives.cols(); ++k) smooth = norm(contract(x, alternatives.col(k))) <= tol;
    const Eigen::MatrixXd moves = nullspace(Mt.transpose());
    const double x_scale = std::max(1.0, x.norm());
    for (Eigen::Index k = 0; smooth && k < moves.cols(); ++k)
      smooth = moves.col(k).tail<2>().norm() <= 1e-9 && distance(contract(x + x_scale * moves.col(k), rho), c) <= tol;
  }
  if (com_from_q) g.q += comJacobian(model, data).transpose() * g.com;
  g.degenerate = !smooth;
  return g;
}

}  // namespace latentctl
