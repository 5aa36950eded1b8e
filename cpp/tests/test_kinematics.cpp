/// ctest for the C++ core alone: known answers on a toy quadruped, finite differences for the Jacobians and
/// for gravity torques (G = dV/dq with V = -m g . c), and the IK round trip.
/// Usage: test_kinematics URDF [SRDF EXPECTED_MASS] [doctest options]
/// With the URDF alone (the toy) the known-answer case runs; with an SRDF and a mass the SRDF case does.

#define DOCTEST_CONFIG_IMPLEMENT
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "latentctl/kinematics.hpp"

using namespace latentctl;

namespace {
std::unique_ptr<RobotModel> g_model;
double g_expected_mass = 0.0;
bool g_toy = true;

const RobotModel& model() { return *g_model; }

Eigen::MatrixXd centralDifference(const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& f, const Eigen::VectorXd& q) {
  const double eps = 1e-6;
  Eigen::MatrixXd J(f(q).size(), q.size());
  for (int j = 0; j < q.size(); ++j) {
    Eigen::VectorXd dq = Eigen::VectorXd::Zero(q.size());
    dq[j] = eps;
    J.col(j) = (f(q + dq) - f(q - dq)) / (2 * eps);
  }
  return J;
}

/// The IK seed: the SRDF's standing pose, or the toy with bent knees (away from the straight-leg singularity).
Eigen::VectorXd seedBent() {
  if (!g_toy) return model().referenceConfiguration("standing");
  Eigen::VectorXd seed = Eigen::VectorXd::Zero(model().nq());
  for (int leg = 0; leg < kNumLegs; ++leg) {
    seed[model().legJoints(leg)[1]] = 0.6;
    seed[model().legJoints(leg)[2]] = -1.2;
  }
  return seed;
}
}  // namespace

TEST_CASE("structure: 12 joints in four legs") {
  CHECK(model().nq() == 12);
  CHECK(model().hasLegStructure());
}

TEST_CASE("toy: known answers") {
  const int nq = model().nq();
  KinematicsData data(model());
  // Known answers: 10 + 4 * 2.5 kg; at q = 0 the LF foot hangs 0.4 m below its HFE joint at (0.3, 0.15, 0).
  CHECK(std::abs(model().totalMass() - 20.0) < 1e-12);
  forwardKinematics(model(), data, Eigen::VectorXd::Zero(nq));
  CHECK((data.feet.row(0) - Eigen::RowVector3d(0.3, 0.15, -0.4)).norm() < 1e-12);
  const Eigen::Vector3d com = centerOfMass(model(), data);
  // Legs: hip 0.5 kg at z 0, thigh 1 kg at z -0.1, shank 1 kg at z -0.3; base 10 kg at z 0.01.
  CHECK(std::abs(com.z() - (10 * 0.01 + 4 * (-0.1 - 0.3)) / 20.0) < 1e-12);
  // Holding the LF leg stretched horizontally forward (HFE = -pi/2 swings the foot to +x): the HFE torque is
  // the weight moment of thigh (0.1 m) and shank (0.3 m), with sign fixed by G = dV/dq.
  Eigen::VectorXd q = Eigen::VectorXd::Zero(nq);
  q[1] = -M_PI / 2;
  forwardKinematics(model(), data, q);
  centerOfMass(model(), data);
  const Eigen::VectorXd tau = gravityTorques(model(), data, Eigen::Vector3d(0, 0, -9.81));
  INFO("tau_HFE = ", tau[1]);
  CHECK(std::abs(std::abs(tau[1]) - 9.81 * (1.0 * 0.1 + 1.0 * 0.3)) < 1e-12);
}

TEST_CASE("SRDF model: total mass and standing configuration") {
  INFO("total mass ", model().totalMass(), " expected ", g_expected_mass);
  CHECK(std::abs(model().totalMass() - g_expected_mass) < 1e-6);
  CHECK(model().referenceConfigurations().count("standing") == 1);
}

TEST_CASE("Jacobians and gravity torques vs finite differences") {
  const int nq = model().nq();
  KinematicsData data(model());
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Eigen::Vector3d g_b(0.5, -0.8, -9.74);
  auto feet_of = [&](const Eigen::VectorXd& x) {
    KinematicsData d(model());
    forwardKinematics(model(), d, x);
    return Eigen::VectorXd(Eigen::Map<const Eigen::VectorXd>(d.feet.data(), 3 * kNumLegs));
  };
  auto com_of = [&](const Eigen::VectorXd& x) {
    KinematicsData d(model());
    forwardKinematics(model(), d, x);
    return Eigen::VectorXd(centerOfMass(model(), d));
  };
  for (int trial = 0; trial < 50; ++trial) {
    Eigen::VectorXd q(nq);
    for (int j = 0; j < nq; ++j) q[j] = u(rng);
    CAPTURE(trial);
    forwardKinematics(model(), data, q);
    centerOfMass(model(), data);
    const Eigen::MatrixXd Jfd = centralDifference(feet_of, q);  // row-major feet: rows f*3 + k
    for (int f = 0; f < kNumLegs; ++f) {
      const Eigen::MatrixXd J = footJacobian(model(), data, f);
      Eigen::MatrixXd Jf(3, nq);
      for (int k = 0; k < 3; ++k) Jf.row(k) = Jfd.row(f * 3 + k);
      const double err = (J - Jf).cwiseAbs().maxCoeff();
      INFO("foot ", f, " Jacobian error ", err);
      CHECK(err < 1e-8);
    }
    const Eigen::MatrixXd Jc = comJacobian(model(), data);
    const Eigen::MatrixXd Jcfd = centralDifference(com_of, q);
    const double com_err = (Jc - Jcfd).cwiseAbs().maxCoeff();
    INFO("CoM Jacobian error ", com_err);
    CHECK(com_err < 1e-8);
    // G(q) is the gradient of the potential V(q) = -m g . c(q).
    const Eigen::VectorXd G = gravityTorques(model(), data, g_b);
    const Eigen::VectorXd Gfd = -model().totalMass() * Jcfd.transpose() * g_b;
    const double g_err = (G - Gfd).cwiseAbs().maxCoeff();
    INFO("gravity torque error vs dV/dq ", g_err);
    CHECK(g_err < 1e-6);
  }
}

TEST_CASE("IK round trip, and an unreachable foot flagged") {
  const int nq = model().nq();
  KinematicsData data(model());
  std::mt19937 rng(43);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  // IK round trip from states near the seed's knee branch.
  const Eigen::VectorXd seed_bent = seedBent();
  for (int trial = 0; trial < 200; ++trial) {
    Eigen::VectorXd q = seed_bent;
    for (int j = 0; j < nq; ++j) q[j] += 0.3 * u(rng);
    forwardKinematics(model(), data, q);
    const Matrix43 target = data.feet;
    const IkResult r = inverseKinematics(model(), target, seed_bent);
    forwardKinematics(model(), data, r.q);
    const double err = (data.feet - target).cwiseAbs().maxCoeff();
    INFO("trial ", trial, " IK error ", err);
    CHECK(r.success());
    CHECK(err < 1e-9);
  }
  Matrix43 far = data.feet;
  far(2, 2) -= 5.0;
  const IkResult r = inverseKinematics(model(), far, seed_bent);
  INFO("residual of the unreachable foot ", r.residual[2]);
  CHECK_FALSE(r.converged[2]);
  CHECK(r.converged[0]);
  CHECK(r.residual[2] > 1.0);
}

int main(int argc, char** argv) {
  // Positional arguments are the robot; options (starting with '-') go to doctest.
  std::vector<std::string> robot;
  std::vector<const char*> options{argv[0]};
  for (int i = 1; i < argc; ++i) {
    if (argv[i][0] == '-') options.push_back(argv[i]);
    else robot.emplace_back(argv[i]);
  }
  if (robot.size() != 1 && robot.size() != 3) {
    std::printf("usage: %s URDF [SRDF EXPECTED_MASS] [doctest options]\n", argv[0]);
    return 2;
  }
  g_toy = robot.size() == 1;
  g_model = std::make_unique<RobotModel>(robot[0], std::vector<std::string>{"LF_FOOT", "LH_FOOT", "RF_FOOT", "RH_FOOT"},
                                         g_toy ? "" : robot[1]);
  if (!g_toy) g_expected_mass = std::atof(robot[2].c_str());

  doctest::Context context;
  context.applyCommandLine(static_cast<int>(options.size()), options.data());
  context.addFilter("test-case-exclude", g_toy ? "SRDF model:*" : "toy:*");
  return context.run();
}
