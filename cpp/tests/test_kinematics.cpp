/// ctest for the C++ core alone: known answers on a toy quadruped, finite differences for the Jacobians and
/// for gravity torques (G = dV/dq with V = -m g . c), and the IK round trip.
/// Usage: test_kinematics URDF [SRDF EXPECTED_MASS]

#include <cmath>
#include <cstdio>
#include <functional>
#include <random>

#include "latentctl/kinematics.hpp"

using namespace latentctl;

namespace {
int g_failures = 0;
int g_checks = 0;

void check(bool ok, const char* what, double value = 0.0) {
  ++g_checks;
  if (!ok) {
    ++g_failures;
    std::printf("FAIL: %s (%.3g)\n", what, value);
  }
}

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
}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::printf("usage: %s URDF [SRDF EXPECTED_MASS]\n", argv[0]);
    return 2;
  }
  const RobotModel model(argv[1], {"LF_FOOT", "LH_FOOT", "RF_FOOT", "RH_FOOT"}, argc > 2 ? argv[2] : "");
  const bool toy = argc == 2;
  const int nq = model.nq();
  check(nq == 12, "12 joints");
  check(model.hasLegStructure(), "leg structure");
  KinematicsData data(model);

  if (toy) {
    // Known answers: 10 + 4 * 2.5 kg; at q = 0 the LF foot hangs 0.4 m below its HFE joint at (0.3, 0.15, 0).
    check(std::abs(model.totalMass() - 20.0) < 1e-12, "toy mass", model.totalMass());
    forwardKinematics(model, data, Eigen::VectorXd::Zero(nq));
    check((data.feet.row(0) - Eigen::RowVector3d(0.3, 0.15, -0.4)).norm() < 1e-12, "toy LF foot at q=0");
    const Eigen::Vector3d com = centerOfMass(model, data);
    // Legs: hip 0.5 kg at z 0, thigh 1 kg at z -0.1, shank 1 kg at z -0.3; base 10 kg at z 0.01.
    check(std::abs(com.z() - (10 * 0.01 + 4 * (-0.1 - 0.3)) / 20.0) < 1e-12, "toy CoM height", com.z());
    // Holding the LF leg stretched horizontally forward (HFE = -pi/2 swings the foot to +x): the HFE torque is
    // the weight moment of thigh (0.1 m) and shank (0.3 m), with sign fixed by G = dV/dq.
    Eigen::VectorXd q = Eigen::VectorXd::Zero(nq);
    q[1] = -M_PI / 2;
    forwardKinematics(model, data, q);
    centerOfMass(model, data);
    const Eigen::VectorXd tau = gravityTorques(model, data, Eigen::Vector3d(0, 0, -9.81));
    check(std::abs(std::abs(tau[1]) - 9.81 * (1.0 * 0.1 + 1.0 * 0.3)) < 1e-12, "toy HFE holding torque", tau[1]);
  } else {
    check(std::abs(model.totalMass() - std::atof(argv[3])) < 1e-6, "total mass", model.totalMass());
    check(model.referenceConfigurations().count("standing") == 1, "SRDF standing configuration");
  }

  std::mt19937 rng(42);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Eigen::Vector3d g_b(0.5, -0.8, -9.74);
  for (int trial = 0; trial < 50; ++trial) {
    Eigen::VectorXd q(nq);
    for (int j = 0; j < nq; ++j) q[j] = u(rng);

    auto feet_of = [&](const Eigen::VectorXd& x) {
      KinematicsData d(model);
      forwardKinematics(model, d, x);
      return Eigen::VectorXd(Eigen::Map<const Eigen::VectorXd>(d.feet.data(), 3 * kNumLegs));
    };
    auto com_of = [&](const Eigen::VectorXd& x) {
      KinematicsData d(model);
      forwardKinematics(model, d, x);
      return Eigen::VectorXd(centerOfMass(model, d));
    };
    forwardKinematics(model, data, q);
    centerOfMass(model, data);
    const Eigen::MatrixXd Jfd = centralDifference(feet_of, q);  // row-major feet: rows f*3 + k
    for (int f = 0; f < kNumLegs; ++f) {
      const Eigen::MatrixXd J = footJacobian(model, data, f);
      Eigen::MatrixXd Jf(3, nq);
      for (int k = 0; k < 3; ++k) Jf.row(k) = Jfd.row(f * 3 + k);
      check((J - Jf).cwiseAbs().maxCoeff() < 1e-8, "foot Jacobian vs finite differences", (J - Jf).cwiseAbs().maxCoeff());
    }
    const Eigen::MatrixXd Jc = comJacobian(model, data);
    const Eigen::MatrixXd Jcfd = centralDifference(com_of, q);
    check((Jc - Jcfd).cwiseAbs().maxCoeff() < 1e-8, "CoM Jacobian vs finite differences", (Jc - Jcfd).cwiseAbs().maxCoeff());
    // G(q) is the gradient of the potential V(q) = -m g . c(q).
    const Eigen::VectorXd G = gravityTorques(model, data, g_b);
    const Eigen::VectorXd Gfd = -model.totalMass() * Jcfd.transpose() * g_b;
    check((G - Gfd).cwiseAbs().maxCoeff() < 1e-6, "gravity torques vs dV/dq", (G - Gfd).cwiseAbs().maxCoeff());
  }

  // IK round trip from states near the seed's knee branch.
  Eigen::VectorXd seed_bent = toy ? Eigen::VectorXd(Eigen::VectorXd::Zero(nq)) : model.referenceConfiguration("standing");
  if (toy)  // bend the toy's knees so that IK starts away from the straight-leg singularity
    for (int leg = 0; leg < kNumLegs; ++leg) {
      seed_bent[model.legJoints(leg)[1]] = 0.6;
      seed_bent[model.legJoints(leg)[2]] = -1.2;
    }
  for (int trial = 0; trial < 200; ++trial) {
    Eigen::VectorXd q = seed_bent;
    for (int j = 0; j < nq; ++j) q[j] += 0.3 * u(rng);
    forwardKinematics(model, data, q);
    const Matrix43 target = data.feet;
    const IkResult r = inverseKinematics(model, target, seed_bent);
    forwardKinematics(model, data, r.q);
    const double err = (data.feet - target).cwiseAbs().maxCoeff();
    check(r.success() && err < 1e-9, "IK round trip", err);
  }
  Matrix43 far = data.feet;
  far(2, 2) -= 5.0;
  const IkResult r = inverseKinematics(model, far, seed_bent);
  check(!r.converged[2] && r.converged[0] && r.residual[2] > 1.0, "IK flags an unreachable foot", r.residual[2]);

  std::printf("%d checks, %d failures\n", g_checks, g_failures);
  return g_failures == 0 ? 0 : 1;
}
