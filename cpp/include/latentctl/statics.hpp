#pragma once
/// \file statics.hpp
/// The static-equilibrium problem of one state (docs/design.md#statics-and-the-stability-lp), assembled
/// once from small pieces and shared by every backend:
///
///   sum_i lambda_i + m g_b = 0                 force balance (3 rows)       addForceBalance
///   sum_i p_i x lambda_i + c x m g_b = 0       moment balance (3 rows)      addMomentBalance
///   F lambda_i >= 0                            friction pyramid (k rows)    addFrictionPyramid
///   |G - sum_i J_i^T lambda_i| <= tau_max      actuation (2 nq rows)        addTorqueLimits
///
/// A moving state (dynamic feasibility) adds its inertial load, the generalised force d = M(q) a + C(q, v) v
/// (InertialLoad): the balance rows' right-hand sides gain its base rows (sum lambda = d_f - m g_b, the
/// moment likewise) and the joints must supply G + d_j; at rest d = 0 and the problem is the static one.
///
/// The exact friction cone ||lambda_t|| <= mu lambda_n is not linear; it is described by the ground frame
/// and mu, and only the Ipopt backend imposes it (in place of the pyramid rows).
/// Variables: x = [lambda of each contact foot (3 per foot, foot order LF, LH, RF, RH)], optionally
/// followed by the CoM offset (a, b) [m] along the ground tangents t1, t2 (used by the feasible region).

#include <array>

#include "latentctl/kinematics.hpp"

namespace latentctl {

enum class ConeModel { kPyramid, kExact };

/// The accepted range of the friction coefficient. Beyond it the answers are decided by tolerances, not
/// by physics: at mu = 1e-6 a stable state's depth is already only ~mu times its smallest normal force.
inline constexpr double kMinFriction = 1e-6;
inline constexpr double kMaxFriction = 1e6;
/// The most pyramid edges accepted: 64 edges are within 0.12 % of the cone (cos(pi/64)), and the rows of
/// every contact grow with k.
inline constexpr int kMaxConeEdges = 64;
/// Rows of the statics LPs whose unit-norm right-hand side exceeds this are held back while slack
/// (solveLp's `held_rhs`; a torque limit of 1e9 N m gives such rows) [N]: far above any force a balance of
/// a legged robot needs.
inline constexpr double kHeldRhs = 1e5;

/// Parameters of the stability test; defaults are the paper's setting (docs/design.md#statics-and-the-stability-lp).
struct StaticsParams {
  double friction = 0.5;            ///< Coulomb coefficient mu [-], in [kMinFriction, kMaxFriction]
  /// |tau_k| <= torque_limits[k] [N m], size nq; +inf: joint k is not limited
  Eigen::VectorXd torque_limits;
  int cone_edges = 4;               ///< edges of the inscribed friction pyramid, in [3, kMaxConeEdges]
  ConeModel cone = ConeModel::kPyramid;
};

/// The surface under each foot, for slopes, steps and uneven ground: a unit normal in the base frame and a
/// friction coefficient per contact. Without it every contact stands on the ground normal to gravity,
/// n = -g_b/|g_b|, with the oracle's mu. (Only the rows of feet in contact are used.)
struct ContactSurfaces {
  Matrix43 normals;          ///< unit surface normals n_i (rows, pointing out of the surface) [-], base frame
  Eigen::Vector4d friction;  ///< mu_i [-]: 0 (frictionless) or in [kMinFriction, kMaxFriction]
};

/// \throws std::invalid_argument naming the foot when a normal is not a unit vector or a friction
/// coefficient is outside {0} and [kMinFriction, kMaxFriction].
void validateSurfaces(const ContactSurfaces& surfaces, const std::array<bool, kNumLegs>& contacts);

/// The one check of the parameters against a model with nq joints.
/// \throws std::invalid_argument naming the parameter, its value and the accepted range.
void validateParams(const StaticsParams& params, int nq);

/// Ground normal n = -g_b/|g_b| and tangents: t1 = base x projected on the ground plane, t2 = n x t1.
struct GroundFrame {
  Eigen::Vector3d n, t1, t2;
};
GroundFrame groundFrame(const Eigen::Vector3d& g_b);
/// The frame of a surface with unit normal n: t1 = base x projected on its tangent plane (base y where
/// the normal is base x), t2 = n x t1.
GroundFrame surfaceFrame(const Eigen::Vector3d& n);

/// Unit inward normals (k x 3) of the pyramid with k edges inscribed in the cone (edges at pi/4 + 2 pi j/k
/// from t1): lambda is inside iff faces * lambda >= 0.
/// At most kMaxConeEdges rows, in fixed-capacity storage (no heap allocation).
using PyramidFaces = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::ColMajor, kMaxConeEdges, 3>;
PyramidFaces pyramidFaces(const GroundFrame& frame, double mu, int k);

/// The inertial side of a moving state's balance (docs/dynamics.md): the generalised force
/// d = rnea(q, v, a, 0) = M(q) a + C(q, v) v (6 + nq) that contacts and motors supply besides gravity, and, for
/// the acceleration region, its slope in two free variables appended to x: d(x) = force + slope * x.tail(2).
struct InertialLoad {
  Eigen::VectorXd force;                           ///< (6 + nq): base force [N] and moment [N m], joint torques [N m]
  Eigen::Matrix<double, Eigen::Dynamic, 2> slope;  ///< (6 + nq) x 2 per unit of the free variables; empty: none
  bool freeVariables() const { return slope.rows() > 0; }
};

enum class RowKind : unsigned char { kFriction, kTorque };

/// Linear part of the problem: A_eq x = b_eq, A_in x <= b_in.
struct StaticsProblem {
  int num_contacts = 0;
  std::array<int, kNumLegs> block{};  ///< variable block of each foot (-1: not in contact)
  bool com_free = false;              ///< two CoM-offset variables appended
  /// Two variables appended on which the inertial load depends (InertialLoad::slope): the acceleration region.
  bool load_free = false;
  int nx = 0;
  Eigen::MatrixXd A_eq;
  Eigen::VectorXd b_eq;
  Eigen::MatrixXd A_in;
  Eigen::VectorXd b_in;
  Eigen::Index eq_rows = 0, in_rows = 0;  ///< rows the pieces have filled (all of them once built)
  std::vector<RowKind> kinds;         ///< one per row of A_in
  int cone_edges = 0;                 ///< friction rows per contact (block b, face j at row b * cone_edges + j)
  std::vector<int> torque_joints;     ///< joint of each pair of torque rows (-tau_max <= tau, tau <= tau_max)
  double constant_violation = 0.0;    ///< torque excess of joints that carry no contact force [N m]
  GroundFrame frame;                  ///< of gravity: the feasible region is the CoM projected along it
  double friction = 0.0;              ///< the oracle's mu
  /// Per contact block: the frame of its surface (n, and t1 = base x projected on its tangent plane) and its
  /// mu; `frame` and `friction` unless ContactSurfaces were given (`custom_surfaces`).
  std::array<GroundFrame, kNumLegs> contact_frames{};  ///< entries [0, num_contacts) are used
  std::array<double, kNumLegs> contact_friction{};
  bool custom_surfaces = false;
  bool exact_cone = false;            ///< friction rows omitted; impose ||lambda_t|| <= mu lambda_n instead
  /// Joint torques at zero contact force [N m]: gravity's, plus the inertial load's joint rows when moving.
  Eigen::VectorXd G;
  Eigen::MatrixXd JT;                 ///< tau = G - JT * lambda (+ load_slope x.tail(2)) (nq x 3 nc)
  Eigen::Matrix<double, Eigen::Dynamic, 2> load_slope;  ///< joint rows of InertialLoad::slope (nq x 2) with load_free

  /// Torques (nq) for forces x (the first 3 nc entries are used) [N m].
  Eigen::VectorXd torques(const Eigen::VectorXd& x) const {
    Eigen::VectorXd tau = G - JT * x.head(3 * num_contacts);
    if (load_free) tau += load_slope * x.tail<2>();
    return tau;
  }
  /// Forces of x as a 4 x 3 array, zero rows for feet not in contact [N].
  Matrix43 forces(const Eigen::VectorXd& x) const;
};

/// Assemble the problem at a state; `data` must hold forwardKinematics and centerOfMass of q. `load`: the
/// inertial load of a moving state (nullptr: at rest); its free variables exclude com_free.
StaticsProblem buildStaticsProblem(const RobotModel& model, const KinematicsData& data, const Eigen::Vector3d& g_b,
                                   const std::array<bool, kNumLegs>& contacts, const StaticsParams& params,
                                   bool com_free = false, const ContactSurfaces* surfaces = nullptr,
                                   const InertialLoad* load = nullptr);

// The pieces (each fills the next rows, growing the matrices if needed).
void addForceBalance(StaticsProblem& p, double mass, const Eigen::Vector3d& g_b);
void addMomentBalance(StaticsProblem& p, const Matrix43& feet, const Eigen::Vector3d& com, double mass,
                      const Eigen::Vector3d& g_b);
void addFrictionPyramid(StaticsProblem& p, int edges);  ///< about each contact's frame, with its mu
void addTorqueLimits(StaticsProblem& p, const Eigen::VectorXd& tau_max);

/// The balance equations eliminated: x = x0 + N y with N (nx x d) orthonormal and x0 the least-norm
/// (least-squares) solution; `residual` = |A_eq x0 - b_eq| is nonzero when balance is impossible (fewer
/// than three contacts, generically) [N, N m].
struct BalanceNullspace {
  Eigen::VectorXd x0;
  Eigen::MatrixXd N;
  double residual = 0.0;
};
/// With `nullspace` false, x0 and the residual only (N may be left empty): the label's test of the
/// balance-only forces needs no more.
BalanceNullspace eliminateBalance(const StaticsProblem& p, bool nullspace = true);

}  // namespace latentctl
