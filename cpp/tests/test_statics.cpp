/// ctest of the statics and the stability oracle (statics.hpp, stability.hpp, feasible_region.hpp, batch.hpp)
/// against independent references:
/// - closed forms on the toy quadruped (cpp/tests/data/toy_quadruped.urdf): the forces and torques of the
///   symmetric stance by hand, the depth of that stance, the friction limit of a tilted base on fixed
///   ground, the support margin by plane geometry, the CoM-in-polygon rule of flat ground;
/// - statics_reference.csv: states of the toy and of ANYmal C labelled by Pinocchio kinematics and the
///   SciPy/HiGHS reference of tests/reference/statics.py (see make_statics_reference.py there): label,
///   depth, minimum total violation, minimum-norm forces, and the exact-cone label bracketed by pyramids;
/// - the physics of every balanced answer: force balance, moments about the CoM, the friction pyramid (in
///   its box form), tau = G - sum J^T lambda within the limits.
/// The ANYmal cases need the example-robot-data directory in the environment variable
/// LATENTCTL_ROBOT_DATA_DIR (ctest sets it); without it they are skipped.

#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "latentctl/batch.hpp"
#include "latentctl/stability.hpp"

using namespace latentctl;
using Eigen::Vector3d;
using Eigen::VectorXd;

namespace {

/// The status by name: doctest prints strings (latentctl::toString, found by ADL, hides its own).
std::string name(SolverStatus s) { return toString(s); }

const std::vector<std::string> kFeet = {"LF_FOOT", "LH_FOOT", "RF_FOOT", "RH_FOOT"};
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kG = 9.81;
constexpr std::array<bool, 4> kAll = {true, true, true, true};

const RobotModel& toy() {
  static const RobotModel model(std::string(LATENTCTL_TEST_DATA_DIR) + "/toy_quadruped.urdf", kFeet);
  return model;
}

const char* robotDataDir() { return std::getenv("LATENTCTL_ROBOT_DATA_DIR"); }
const bool kNoRobots = robotDataDir() == nullptr || *robotDataDir() == '\0';

const RobotModel& anymalC() {
  static const RobotModel model(std::string(robotDataDir()) + "/anymal_c_simple_description/urdf/anymal.urdf", kFeet,
                                std::string(robotDataDir()) + "/anymal_c_simple_description/srdf/anymal.srdf");
  return model;
}

StaticsParams params(const RobotModel& m, double mu, double tau_max, ConeModel cone = ConeModel::kPyramid,
                     int edges = 4) {
  StaticsParams p;
  p.friction = mu;
  p.torque_limits = VectorXd::Constant(m.nq(), tau_max);
  p.cone = cone;
  p.cone_edges = edges;
  return p;
}

/// The frame of a unit normal n, written out: t1 = base x projected on the tangent plane, t2 = n x t1.
struct Frame {
  Vector3d n, t1, t2;
};
Frame frameOf(const Vector3d& n) {
  Frame f{n, Vector3d::UnitX() - n.x() * n, Vector3d::Zero()};
  f.t1.normalize();
  f.t2 = n.cross(f.t1);
  return f;
}

/// Gravity in the base frame of a base pitched by `tilt` about the axis at `azimuth` from base y
/// (azimuth 0: the gravity vector leans towards +x).
Vector3d tiltedGravity(double tilt, double azimuth = 0.0) {
  return kG * Vector3d(std::sin(tilt) * std::cos(azimuth), std::sin(tilt) * std::sin(azimuth), -std::cos(tilt));
}

/// The physics of a balanced answer, recomputed here: sum lambda + m g = 0, sum (p - c) x lambda = 0, each
/// lambda in the 4-edge pyramid in its box form |lambda . t_k| <= mu cos(pi/4) lambda . n, tau = G - sum J^T
/// lambda, |tau| <= tau_max; no force on a foot off the ground.
void checkBalanced(const RobotModel& m, const VectorXd& q, const Vector3d& g, const std::array<bool, 4>& contacts,
                   const StabilityResult& r, const std::vector<Vector3d>& normals, const std::vector<double>& mus,
                   const VectorXd& tau_max, double tol = 1e-7) {
  KinematicsData d(m);
  forwardKinematics(m, d, q);
  const Vector3d c = centerOfMass(m, d);
  Vector3d force = m.totalMass() * g, moment = Vector3d::Zero();
  VectorXd tau = gravityTorques(m, d, g);
  for (int i = 0; i < 4; ++i) {
    const Vector3d l = r.forces.row(i).transpose();
    CAPTURE(i);
    if (!contacts[i]) {
      CHECK(l.norm() == 0.0);
      continue;
    }
    force += l;
    moment += (d.feet.row(i).transpose() - c).cross(l);
    tau -= footJacobian(m, d, i).transpose() * l;
    const Frame f = frameOf(normals[i]);
    const double ln = l.dot(f.n), bound = mus[i] * std::cos(M_PI / 4) * ln;
    INFO("lambda = ", l.transpose(), ", normal part ", ln);
    CHECK(std::abs(l.dot(f.t1)) <= bound + tol);
    CHECK(std::abs(l.dot(f.t2)) <= bound + tol);
  }
  const double weight = m.totalMass() * kG;
  INFO("force residual ", force.transpose(), ", moment residual about the CoM ", moment.transpose());
  CHECK(force.norm() <= 1e-9 * weight);
  CHECK(moment.norm() <= 1e-9 * weight);
  CHECK((tau - r.torques).cwiseAbs().maxCoeff() <= 1e-9 * std::max(1.0, tau.cwiseAbs().maxCoeff()));
  for (int k = 0; k < m.nq(); ++k) {
    INFO("joint ", k, ": tau ", tau[k], ", limit ", tau_max[k]);
    CHECK(std::abs(tau[k]) <= tau_max[k] + tol);
  }
}

void checkBalanced(const RobotModel& m, const VectorXd& q, const Vector3d& g, const std::array<bool, 4>& contacts,
                   const StabilityResult& r, double mu, double tau_max) {
  const Vector3d n = -g.normalized();
  checkBalanced(m, q, g, contacts, r, {n, n, n, n}, {mu, mu, mu, mu}, VectorXd::Constant(m.nq(), tau_max));
}

/// One state of statics_reference.csv.
struct ReferenceState {
  std::string robot;
  VectorXd q;
  Vector3d g;
  std::array<bool, 4> contacts{};
  double mu = 0, tau_max = 0, depth = 0, violation = 0;
  bool stable = false;
  Matrix43 forces;
  int exact_stable = -1;
};

std::vector<ReferenceState> referenceStates(const std::string& robot) {
  const std::string path = std::string(LATENTCTL_TEST_DATA_DIR) + "/statics_reference.csv";
  std::ifstream in(path);
  REQUIRE_MESSAGE(in.good(), "cannot read ", path);
  std::string line;
  std::map<std::string, int> col;
  std::vector<ReferenceState> out;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string cell; std::getline(ss, cell, ',');) cells.push_back(cell);
    if (col.empty()) {
      for (size_t k = 0; k < cells.size(); ++k) col[cells[k]] = static_cast<int>(k);
      continue;
    }
    REQUIRE(cells.size() == col.size());
    if (cells[0] != robot) continue;
    auto v = [&](const std::string& name) { return std::strtod(cells.at(col.at(name)).c_str(), nullptr); };
    ReferenceState s;
    s.robot = robot;
    s.q.resize(12);
    for (int k = 0; k < 12; ++k) s.q[k] = v("q" + std::to_string(k));
    s.g = Vector3d(v("gx"), v("gy"), v("gz"));
    for (int i = 0; i < 4; ++i) s.contacts[i] = v("c" + std::to_string(i)) != 0.0;
    s.mu = v("mu");
    s.tau_max = v("tau_max");
    s.stable = v("stable") != 0.0;
    s.depth = v("depth");
    s.violation = v("violation");
    for (int k = 0; k < 12; ++k) s.forces(k / 3, k % 3) = v("f" + std::to_string(k));
    s.exact_stable = static_cast<int>(v("exact_stable"));
    out.push_back(s);
  }
  return out;
}

/// The LP backend (label, depth, violation, lambda*) and the Ipopt backend with the pyramid (lambda*) on
/// the reference states of one robot.
void checkReferenceLp(const RobotModel& m, const std::string& robot) {
  REQUIRE(m.jointNames() == std::vector<std::string>{"LF_HAA", "LF_HFE", "LF_KFE", "LH_HAA", "LH_HFE", "LH_KFE",
                                                     "RF_HAA", "RF_HFE", "RF_KFE", "RH_HAA", "RH_HFE", "RH_KFE"});
  const std::vector<ReferenceState> states = referenceStates(robot);
  REQUIRE(states.size() >= 30);
  int stable = 0, lifted = 0;
  double worst_ratio = 1.0;
  KinematicsData data(m);
  for (size_t k = 0; k < states.size(); ++k) {
    const ReferenceState& s = states[k];
    CAPTURE(k);
    const StabilityOracle lp(m, params(m, s.mu, s.tau_max), Backend::kLp);
    const StabilityResult r = lp.check(data, s.q, s.g, s.contacts);
    CHECK(name(r.status) == "optimal");
    CHECK(r.stable == s.stable);
    INFO("depth ", r.depth, ", reference ", s.depth);
    CHECK(std::abs(r.depth - s.depth) <= 1e-6 * std::max(1.0, std::abs(s.depth)));
    CheckOptions label_only;
    label_only.forces = false;
    const StabilityResult r1 = lp.check(data, s.q, s.g, s.contacts, label_only);
    CHECK(r1.stable == s.stable);
    CHECK(r1.depth == doctest::Approx(r.depth).epsilon(1e-12));
    stable += s.stable;
    lifted += !(s.contacts[0] && s.contacts[1] && s.contacts[2] && s.contacts[3]);
    if (s.stable) {
      INFO("forces\n", r.forces, "\nreference (NNLS)\n", s.forces);
      CHECK(r.violation == 0.0);
      CHECK((r.forces - s.forces).cwiseAbs().maxCoeff() <= 1e-6 * std::max(1.0, s.forces.cwiseAbs().maxCoeff()));
      checkBalanced(m, s.q, s.g, s.contacts, r, s.mu, s.tau_max);
      // The Ipopt backend with the same pyramid finds the same minimum-norm forces.
      const StabilityOracle ipopt(m, params(m, s.mu, s.tau_max), Backend::kIpopt);
      const StabilityResult ri = ipopt.check(data, s.q, s.g, s.contacts);
      CHECK(ri.stable);
      CHECK((ri.forces - s.forces).cwiseAbs().maxCoeff() <= 1e-4 * std::max(1.0, s.forces.cwiseAbs().maxCoeff()));
    } else {
      // The L1-penalised distribution trades a little violation for a smaller |lambda|^2: never below the
      // minimum total violation, and near it (up to 4.3 % above on ANYmal C's reference states).
      INFO("violation ", r.violation, ", reference minimum ", s.violation);
      CHECK(r.violation >= s.violation - 1e-6 * std::max(1.0, s.violation));
      CHECK(r.violation <= 1.05 * s.violation + 1e-6);
      worst_ratio = std::max(worst_ratio, r.violation / s.violation);
    }
  }
  MESSAGE(robot, ": largest violation / minimum violation ", worst_ratio);
  // The sample covers both labels and lifted legs.
  CHECK(stable >= 5);
  CHECK(static_cast<int>(states.size()) - stable >= 5);
  CHECK(lifted >= 5);
}

/// The exact cone (Ipopt): its label where the reference brackets it; a pyramid-stable state is cone-stable;
/// the forces in the exact cone (smoothed at the apex by 0.01 N).
void checkReferenceExact(const RobotModel& m, const std::string& robot) {
  const std::vector<ReferenceState> states = referenceStates(robot);
  KinematicsData data(m);
  int compared = 0;
  for (size_t k = 0; k < states.size(); ++k) {
    const ReferenceState& s = states[k];
    if (s.exact_stable < 0) continue;
    CAPTURE(k);
    const StabilityOracle exact(m, params(m, s.mu, s.tau_max, ConeModel::kExact), Backend::kIpopt);
    const StabilityResult r = exact.check(data, s.q, s.g, s.contacts);
    CHECK(r.stable == (s.exact_stable == 1));
    if (s.stable) CHECK(r.stable);  // the pyramid is inscribed in the cone
    ++compared;
    if (!r.stable) continue;
    const Vector3d n = -s.g.normalized();
    const Frame f = frameOf(n);
    for (int i = 0; i < 4; ++i) {
      const Vector3d l = r.forces.row(i).transpose();
      CHECK(std::hypot(l.dot(f.t1), l.dot(f.t2)) <= s.mu * l.dot(n) + 1e-2 + 1e-3);
    }
    // Ipopt's constraint tolerance (1e-4 absolute) bounds the residuals.
    const Vector3d residual = r.forces.colwise().sum().transpose() + m.totalMass() * s.g;
    CHECK(residual.norm() <= 1e-3);
    for (int j = 0; j < m.nq(); ++j) CHECK(std::abs(r.torques[j]) <= s.tau_max + 1e-3);
  }
  CHECK(compared >= 30);
}

}  // namespace

TEST_CASE("toy: standing on flat ground, forces and torques by hand") {
  // q = 0: feet at (+-0.3, +-0.15, -0.4), CoM at (0, 0, -0.075), 20 kg. The vertical forces mg/4 balance
  // (the moments of the four feet cancel) and lie in the row space of the balance equations, so they are
  // the minimum-norm forces; they are inside every cone. Torques tau = G - J^T lambda: HAA (axis x through
  // y = +-0.1): G = 9.81 (1 + 1) kg x (+-0.05 m) = +-0.981, J^T lambda = +-0.05 m x 49.05 N; HFE and KFE
  // (axis y, straight above the foot and the link CoMs): 0.
  const VectorXd q = VectorXd::Zero(12);
  const Vector3d g(0, 0, -kG);
  const double f = 20.0 * kG / 4;
  KinematicsData data(toy());
  for (const Backend backend : {Backend::kLp, Backend::kIpopt}) {
    for (const ConeModel cone : {ConeModel::kPyramid, ConeModel::kExact}) {
      if (backend == Backend::kLp && cone == ConeModel::kExact) continue;
      CAPTURE(static_cast<int>(backend));
      CAPTURE(static_cast<int>(cone));
      const StabilityOracle oracle(toy(), params(toy(), 0.5, 40.0, cone), backend);
      const StabilityResult r = oracle.check(data, q, g, kAll);
      REQUIRE(r.stable);
      CHECK(r.violation == 0.0);
      const double tol = backend == Backend::kLp ? 1e-9 : 1e-5;
      for (int i = 0; i < 4; ++i) {
        CAPTURE(i);
        CHECK((r.forces.row(i) - Eigen::RowVector3d(0, 0, f)).norm() <= tol * f);
      }
      const double haa = 0.981 - 0.05 * f;  // LF and LH: their hips' HFE offsets are +0.05 in y
      const VectorXd expected = (VectorXd(12) << haa, 0, 0, haa, 0, 0, -haa, 0, 0, -haa, 0, 0).finished();
      INFO("torques ", r.torques.transpose());
      CHECK((r.torques - expected).cwiseAbs().maxCoeff() <= tol * f);
    }
  }
  const StabilityOracle oracle(toy(), params(toy(), 0.5, kInf), Backend::kLp);
  const auto [forces, torques] = oracle.balanceForces(data, q, g, kAll);
  CHECK((forces.col(2).array() - f).abs().maxCoeff() <= 1e-9 * f);
  CHECK(forces.leftCols(2).cwiseAbs().maxCoeff() <= 1e-9 * f);
  CHECK(torques[0] == doctest::Approx(0.981 - 0.05 * f).epsilon(1e-12));
}

TEST_CASE("toy: depth of the symmetric stance, the normal share of mg/4 on a pyramid face") {
  // The stance is symmetric under x -> -x and y -> -y, and so are the rows of the 4- and 8-edge pyramids:
  // an optimum of the (concave) depth is symmetric, its forces (a, b, mg/4) with signs mirrored, and the
  // tangential part (a, b) only lowers the smallest face. So the depth is that of the vertical forces mg/4:
  // their distance to a unit face normal (mu cos(pi/k) n - w) / sqrt(1 + mu^2 cos^2(pi/k)), with w . n = 0.
  // The torque rows (limits 40 N m, rows of norm <= 0.41 m) stay far from binding.
  KinematicsData data(toy());
  const double f = 20.0 * kG / 4;
  for (const int k : {4, 8}) {
    for (const double mu : {0.1, 0.3, 0.5, 1.0, 2.0}) {
      for (const double tau : {kInf, 40.0}) {
        CAPTURE(k);
        CAPTURE(mu);
        CAPTURE(tau);
        const double a = mu * std::cos(M_PI / k);
        const StabilityOracle oracle(toy(), params(toy(), mu, tau, ConeModel::kPyramid, k), Backend::kLp);
        const StabilityResult r = oracle.check(data, VectorXd::Zero(12), Vector3d(0, 0, -kG), kAll);
        CHECK(r.stable);
        CHECK(r.depth == doctest::Approx(f * a / std::sqrt(1 + a * a)).epsilon(1e-9));
      }
    }
  }
  // mu = 0.5, k = 4: a / sqrt(1 + a^2) = 1/3 exactly.
  const StabilityOracle oracle(toy(), params(toy(), 0.5, kInf), Backend::kLp);
  CHECK(oracle.check(data, VectorXd::Zero(12), Vector3d(0, 0, -kG), kAll).depth == doctest::Approx(f / 3).epsilon(1e-12));
}

TEST_CASE("toy: a tilted base on fixed ground slips beyond atan(mu cos(pi/4)) (pyramid) and atan(mu) (cone)") {
  // Ground normal base z under every foot, gravity tilted by theta. The total force -m g must lie in the
  // sum of the cones, the cone itself: |tan theta| <= mu, and for the 4-edge pyramid, whose faces face base
  // x and y, <= mu cos(pi/4) along x, <= mu along its edge (the diagonal). Below the limit forces parallel to
  // -g balance: their centre of pressure, 0.325 tan(theta) m from the foot centre, stays inside the feet.
  ContactSurfaces ground;
  ground.normals.rowwise() = Eigen::RowVector3d(0, 0, 1);
  const double mu = 0.5;
  ground.friction.setConstant(mu);
  CheckOptions options;
  options.surfaces = &ground;
  const std::vector<Vector3d> normals(4, Vector3d::UnitZ());
  const std::vector<double> mus(4, mu);
  KinematicsData data(toy());
  const VectorXd q = VectorXd::Zero(12);
  const StabilityOracle lp(toy(), params(toy(), mu, kInf), Backend::kLp);
  const StabilityOracle cone(toy(), params(toy(), mu, kInf, ConeModel::kExact), Backend::kIpopt);
  const double pyramid_x = std::atan(mu * std::cos(M_PI / 4)), cone_limit = std::atan(mu);
  const double eps = 0.01;
  for (const double azimuth : {0.0, M_PI / 2, M_PI, -M_PI / 2}) {  // along +-x and +-y: the pyramid's faces
    CAPTURE(azimuth);
    const bool along_x = std::abs(std::sin(azimuth)) < 0.5;
    StabilityResult r = lp.check(data, q, tiltedGravity(pyramid_x - eps, azimuth), kAll, options);
    CHECK(r.stable);
    CHECK(r.depth > 0.0);
    checkBalanced(toy(), q, tiltedGravity(pyramid_x - eps, azimuth), kAll, r, normals, mus, VectorXd::Constant(12, kInf));
    r = lp.check(data, q, tiltedGravity(pyramid_x + eps, azimuth), kAll, options);
    CHECK_FALSE(r.stable);
    CHECK(r.depth < 0.0);
    CHECK(r.violation > 0.0);
    // Between the two limits only the exact cone holds the robot.
    CHECK(cone.check(data, q, tiltedGravity(pyramid_x + eps, azimuth), kAll, options).stable);
    // Along y the centre of pressure leaves the feet first (0.325 tan > 0.15 m beyond tan = 0.46 < mu).
    if (!along_x) continue;
    CHECK(cone.check(data, q, tiltedGravity(cone_limit - eps, azimuth), kAll, options).stable);
    CHECK_FALSE(cone.check(data, q, tiltedGravity(cone_limit + eps, azimuth), kAll, options).stable);
  }
  // Along the diagonals, the pyramid's edges (pi/4 + j pi/2 from t1 = base x): both limits are atan(mu); the
  // centre of pressure moves 0.325 tan / sqrt(2) = 0.11 m along x and y, inside the feet.
  for (const double azimuth : {M_PI / 4, 3 * M_PI / 4, -M_PI / 4, -3 * M_PI / 4}) {
    CAPTURE(azimuth);
    const StabilityResult r = lp.check(data, q, tiltedGravity(cone_limit - eps, azimuth), kAll, options);
    CHECK(r.stable);
    checkBalanced(toy(), q, tiltedGravity(cone_limit - eps, azimuth), kAll, r, normals, mus, VectorXd::Constant(12, kInf));
    CHECK_FALSE(lp.check(data, q, tiltedGravity(cone_limit + eps, azimuth), kAll, options).stable);
    CHECK(cone.check(data, q, tiltedGravity(cone_limit - eps, azimuth), kAll, options).stable);
    CHECK_FALSE(cone.check(data, q, tiltedGravity(cone_limit + eps, azimuth), kAll, options).stable);
  }
  // Without surfaces the ground is normal to gravity: the same tilts do not slip.
  CHECK(lp.check(data, q, tiltedGravity(pyramid_x + eps), kAll).stable);
}

TEST_CASE("toy: flat ground, coplanar feet: stable iff the CoM projects inside the support polygon") {
  // With the ground normal to gravity and every foot in one plane normal to it, the tangential forces sum to
  // zero and have no moment arm out of the plane: the normal forces alone must put their centre of pressure
  // at the CoM's projection. Any mu, no torque limits.
  KinematicsData data(toy());
  const VectorXd q = VectorXd::Zero(12);
  const Vector3d g(0, 0, -kG);
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> ux(-0.5, 0.5), uy(-0.3, 0.3);
  int inside = 0, total = 0;
  for (const double mu : {1e-3, 0.5, 100.0}) {
    const StabilityOracle oracle(toy(), params(toy(), mu, kInf), Backend::kLp);
    for (int trial = 0; trial < 60; ++trial) {
      const Vector3d com(ux(rng), uy(rng), -0.075);
      std::array<bool, 4> contacts = kAll;
      if (trial % 3 == 1) contacts[trial % 4] = false;
      // Signed distance to the polygon (rectangle, or triangle of the three feet), by plane geometry.
      std::vector<Eigen::Vector2d> feet;
      const double px[4] = {0.3, -0.3, 0.3, -0.3}, py[4] = {0.15, 0.15, -0.15, -0.15};
      for (int i = 0; i < 4; ++i)
        if (contacts[i]) feet.emplace_back(px[i], py[i]);
      bool in = true;
      double dmin = kInf;
      for (size_t a = 0; a < feet.size(); ++a)
        for (size_t b = a + 1; b < feet.size(); ++b) {  // an edge iff the other feet are on one side
          const Eigen::Vector2d e = feet[b] - feet[a];
          double side = 0.0;
          bool edge = true;
          for (size_t o = 0; o < feet.size(); ++o) {
            if (o == a || o == b) continue;
            const double s = e.x() * (feet[o] - feet[a]).y() - e.y() * (feet[o] - feet[a]).x();
            if (side * s < 0) edge = false;
            side = s;
          }
          if (!edge) continue;
          const double s = (e.x() * (com.y() - feet[a].y()) - e.y() * (com.x() - feet[a].x())) / e.norm();
          if (s * side < 0) in = false;
          dmin = std::min(dmin, std::abs(s));
        }
      if (dmin < 1e-3) continue;
      CAPTURE(mu);
      CAPTURE(com.transpose());
      CAPTURE(contacts[0] + 2 * contacts[1] + 4 * contacts[2] + 8 * contacts[3]);
      CheckOptions options;
      options.com = &com;
      CHECK(oracle.check(data, q, g, contacts, options).stable == in);
      inside += in;
      ++total;
    }
  }
  CHECK(inside >= 20);
  CHECK(total - inside >= 20);
}

TEST_CASE("toy: fewer than three feet, or two on one side, cannot balance") {
  KinematicsData data(toy());
  const VectorXd q = VectorXd::Zero(12);
  const Vector3d g(0, 0, -kG);
  const StabilityOracle lp(toy(), params(toy(), 0.5, 40.0), Backend::kLp);
  const StabilityOracle ipopt(toy(), params(toy(), 0.5, 40.0, ConeModel::kExact), Backend::kIpopt);
  // No foot at all (the Python binding refuses such states; the core answers them): nothing holds the robot.
  CHECK_FALSE(ipopt.check(data, q, g, {false, false, false, false}).stable);
  const StabilityResult none = lp.check(data, q, g, {false, false, false, false});
  CHECK_FALSE(none.stable);
  CHECK(none.depth == -kInf);
  CHECK(none.violation >= toy().totalMass() * kG * (1 - 1e-12));  // at least the unbalanced weight [N]
  CHECK(lp.balanceForces(data, q, g, {false, false, false, false}).first.isZero());
  for (const std::array<bool, 4> contacts : {std::array<bool, 4>{true, false, false, false},
                                             std::array<bool, 4>{true, true, false, false},     // left side
                                             std::array<bool, 4>{true, false, true, false}}) {  // front
    CAPTURE(contacts[0] + 2 * contacts[1] + 4 * contacts[2] + 8 * contacts[3]);
    const StabilityResult r = lp.check(data, q, g, contacts);
    CHECK_FALSE(r.stable);
    CHECK(r.violation > 0.0);
    CHECK_FALSE(ipopt.check(data, q, g, contacts).stable);
  }
  // One foot: the balance equations themselves have no solution.
  CHECK(lp.check(data, q, g, {true, false, false, false}).depth == -kInf);
}

TEST_CASE("toy: support margin by plane geometry, and the feasible region of flat ground") {
  KinematicsData data(toy());
  const VectorXd q = VectorXd::Zero(12);
  const Vector3d g(0, 0, -kG);
  auto margin = [&](const Vector3d& gb, const std::array<bool, 4>& contacts, double shrink, const Vector3d* com) {
    StateRows s;
    s.n = 1;
    s.q = {q.data(), 0};
    s.g_b = {gb.data(), 0};
    s.contacts = contacts.data();
    double out = 0.0;
    supportMarginBatch(toy(), s, shrink, com ? Rows{com->data(), 0} : Rows{}, &out);
    return out;
  };
  // The rectangle |x| <= 0.3, |y| <= 0.15 about the CoM projection (0, 0).
  CHECK(margin(g, kAll, 0.0, nullptr) == doctest::Approx(0.15).epsilon(1e-12));
  // Shrunk to 64 % of its area about its centroid: scaled by 0.8.
  CHECK(margin(g, kAll, 0.36, nullptr) == doctest::Approx(0.12).epsilon(1e-12));
  const Vector3d c1(0.1, 0.05, -0.2), c2(0.5, 0.3, 0.0);
  CHECK(margin(g, kAll, 0.0, &c1) == doctest::Approx(0.1).epsilon(1e-12));
  CHECK(margin(g, kAll, 0.0, &c2) == doctest::Approx(-std::hypot(0.2, 0.15)).epsilon(1e-12));
  // LH lifted: the triangle (0.3, 0.15), (0.3, -0.15), (-0.3, -0.15); a CoM at (0.1, -0.02) is nearest to
  // the hypotenuse y = x / 2: distance |0.1 / 2 - (-0.02)| / sqrt(1 + 1/4).
  const Vector3d c3(0.1, -0.02, 0.0);
  CHECK(margin(g, {true, false, true, true}, 0.0, &c3) == doctest::Approx(0.07 / std::sqrt(1.25)).epsilon(1e-12));
  // Pitched base (gravity leaning to +x by theta): projected along g, the feet 0.4 m below and the CoM
  // 0.075 m below the base move by -0.4 tan and -0.075 tan in the ground's t1 = (cos, 0, sin): the front
  // edge is 0.3 cos - 0.325 sin away.
  for (const double theta : {0.2, 0.5}) {
    CAPTURE(theta);
    const double front = 0.3 * std::cos(theta) - 0.325 * std::sin(theta);
    CHECK(margin(tiltedGravity(theta), kAll, 0.0, nullptr) == doctest::Approx(std::min(0.15, front)).epsilon(1e-12));
  }
  // Flat ground, coplanar feet, no torque limits: the feasible region is the support polygon (previous
  // case), its margin that of the polygon, approximated from inside to the region's tolerance 1e-4.
  const StabilityOracle oracle(toy(), params(toy(), 0.5, kInf), Backend::kLp);
  CheckOptions options;
  options.margin = true;
  const StabilityResult r = oracle.check(data, q, g, kAll, options);
  INFO("feasible-region margin ", r.margin);
  CHECK(r.margin <= 0.15 + 1e-9);
  CHECK(r.margin >= 0.15 - 2e-4);
  const FeasibleRegion region = oracle.feasibleRegion(data, q, g, kAll);
  CHECK(region.complete);
  for (Eigen::Index v = 0; v < region.vertices.rows(); ++v) {  // every vertex inside the rectangle
    CHECK(std::abs(region.vertices(v, 0)) <= 0.3 + 1e-7);
    CHECK(std::abs(region.vertices(v, 1)) <= 0.15 + 1e-7);
  }
}

TEST_CASE("toy: the oracle rejects parameters outside their ranges") {
  CHECK_THROWS_AS(StabilityOracle(toy(), params(toy(), -0.5, 40.0), Backend::kLp), std::invalid_argument);
  CHECK_THROWS_AS(StabilityOracle(toy(), params(toy(), 0.5, -1.0), Backend::kLp), std::invalid_argument);
  CHECK_THROWS_AS(StabilityOracle(toy(), params(toy(), 0.5, 40.0, ConeModel::kPyramid, 2), Backend::kLp),
                  std::invalid_argument);
  CHECK_THROWS_AS(StabilityOracle(toy(), params(toy(), 0.5, 40.0, ConeModel::kExact), Backend::kLp),
                  std::invalid_argument);
  StaticsParams short_limits = params(toy(), 0.5, 40.0);
  short_limits.torque_limits.resize(11);
  CHECK_THROWS_AS(StabilityOracle(toy(), short_limits, Backend::kLp), std::invalid_argument);
}

TEST_CASE("toy: reference states (Pinocchio + SciPy/HiGHS), LP and Ipopt-pyramid backends") {
  checkReferenceLp(toy(), "toy");
}

TEST_CASE("toy: reference states, exact cone (Ipopt)") { checkReferenceExact(toy(), "toy"); }

TEST_CASE("toy: the batch call on threads gives the single calls' answers") {
  const std::vector<ReferenceState> states = referenceStates("toy");
  const long n = static_cast<long>(states.size());
  std::vector<double> q(12 * n), g(3 * n);
  std::unique_ptr<bool[]> contacts_storage(new bool[4 * n]);
  bool* contacts = contacts_storage.get();
  for (long i = 0; i < n; ++i) {
    Eigen::Map<VectorXd>(&q[12 * i], 12) = states[i].q;
    Eigen::Map<Vector3d> gi(&g[3 * i]);
    gi = states[i].g;
    for (int f = 0; f < 4; ++f) contacts[4 * i + f] = states[i].contacts[f];
  }
  const StabilityOracle oracle(toy(), params(toy(), 0.6, 20.0), Backend::kLp);
  StateRows s;
  s.n = n;
  s.q = {q.data(), 12};
  s.g_b = {g.data(), 3};
  s.contacts = contacts;
  s.contacts_stride = 4;
  std::unique_ptr<bool[]> stable_storage(new bool[n]);
  std::vector<int> status(n), iterations(n);
  std::vector<double> margin(n), depth(n), violation(n), forces(12 * n), torques(12 * n);
  CheckRows out;
  out.stable = stable_storage.get();
  out.status = status.data();
  out.iterations = iterations.data();
  out.margin = margin.data();
  out.depth = depth.data();
  out.violation = violation.data();
  out.forces = forces.data();
  out.torques = torques.data();
  const int threads_before = numThreads();
  setNumThreads(3);
  checkBatch(oracle, s, CheckOptions{}, out);
  setNumThreads(threads_before);
  KinematicsData data(toy());
  for (long i = 0; i < n; ++i) {
    CAPTURE(i);
    const StabilityResult r = oracle.check(data, states[i].q, states[i].g, states[i].contacts);
    CHECK(out.stable[i] == r.stable);
    CHECK(depth[i] == r.depth);
    // forces: 12 per row, (foot, axis) row-major as Matrix43
    CHECK((Eigen::Map<const Matrix43>(&forces[12 * i]) - r.forces).cwiseAbs().maxCoeff() == 0.0);
    CHECK((Eigen::Map<const VectorXd>(&torques[12 * i], 12) - r.torques).cwiseAbs().maxCoeff() == 0.0);
  }
}

TEST_CASE("toy: the balance elimination, x0 alone (Cholesky) and with its nullspace (QR reflectors)") {
  // On every reference state: x0 alone equals the one computed beside N, both solve the balance rows, and N
  // is orthonormal and spans the balance rows' nullspace.
  KinematicsData data(toy());
  const StaticsParams p = params(toy(), 0.6, 20.0);
  int full_rank = 0;
  for (const ReferenceState& s : referenceStates("toy")) {
    forwardKinematics(toy(), data, s.q);
    centerOfMass(toy(), data);
    const StaticsProblem problem = buildStaticsProblem(toy(), data, s.g, s.contacts, p);
    const BalanceNullspace alone = eliminateBalance(problem, /*nullspace=*/false);
    const BalanceNullspace both = eliminateBalance(problem);
    REQUIRE(alone.x0.size() == problem.nx);
    CHECK((alone.x0 - both.x0).cwiseAbs().maxCoeff() <= 1e-9 * std::max(1.0, both.x0.norm()));
    CHECK(alone.residual == doctest::Approx(both.residual).epsilon(1e-6).scale(1.0));
    const Eigen::Index d = both.N.cols();
    CHECK((both.N.transpose() * both.N - Eigen::MatrixXd::Identity(d, d)).cwiseAbs().maxCoeff() <= 1e-12);
    CHECK((problem.A_eq * both.N).cwiseAbs().maxCoeff() <= 1e-9 * std::max(1.0, problem.A_eq.norm()));
    if (both.residual <= 1e-9 * std::max(1.0, problem.b_eq.norm())) {
      ++full_rank;
      if (problem.nx > 6) CHECK(d == problem.nx - 6);
      // x0 is the least-norm solution: orthogonal to the nullspace
      CHECK((both.N.transpose() * both.x0).cwiseAbs().maxCoeff() <= 1e-9 * std::max(1.0, both.x0.norm()));
    }
  }
  CHECK(full_rank > 10);
}

TEST_CASE("ANYmal C: reference states (Pinocchio + SciPy/HiGHS), LP and Ipopt-pyramid backends" *
          doctest::skip(kNoRobots)) {
  checkReferenceLp(anymalC(), "anymal_c");
}

TEST_CASE("ANYmal C: reference states, exact cone (Ipopt)" * doctest::skip(kNoRobots)) {
  checkReferenceExact(anymalC(), "anymal_c");
}

TEST_CASE("ANYmal C: the SRDF standing pose on flat ground is stable, with margin" * doctest::skip(kNoRobots)) {
  const RobotModel& m = anymalC();
  const VectorXd q = m.referenceConfiguration("standing");
  KinematicsData data(m);
  const StabilityOracle oracle(m, params(m, 0.5, 80.0), Backend::kLp);
  CheckOptions options;
  options.margin = true;
  const StabilityResult r = oracle.check(data, q, Vector3d(0, 0, -kG), kAll, options);
  CHECK(r.stable);
  CHECK(r.depth > 1.0);
  CHECK(r.margin > 0.1);
  checkBalanced(m, q, Vector3d(0, 0, -kG), kAll, r, 0.5, 80.0);
}
