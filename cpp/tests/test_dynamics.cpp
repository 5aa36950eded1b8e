/// ctest for the core's inverse dynamics alone (dynamics.hpp), on the toy quadruped: the weight's wrench and the
/// static core's gravity torques at rest, M(q) symmetric positive definite with the total mass on its first
/// block, rnea = M a + h, and the joint rows of h against Lagrange's equations by finite differences of M.
/// (Python's tests/core/test_dynamics.py holds every bundled robot to Pinocchio.)

#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <random>

#include <Eigen/Eigenvalues>

#include "latentctl/dynamics.hpp"
#include "latentctl/kinematics.hpp"

using namespace latentctl;

namespace {

RobotModel toy() {
  return RobotModel(LATENTCTL_TEST_DATA_DIR "/toy_quadruped.urdf", {"LF_FOOT", "LH_FOOT", "RF_FOOT", "RH_FOOT"});
}

struct State {
  Eigen::VectorXd q, v, a;
  Eigen::Vector3d g;
};

State randomState(const RobotModel& model, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  State s{Eigen::VectorXd(model.nq()), Eigen::VectorXd(6 + model.nq()), Eigen::VectorXd(6 + model.nq()), {}};
  for (int i = 0; i < model.nq(); ++i) s.q[i] = 0.5 * u(rng);
  for (int i = 0; i < 6 + model.nq(); ++i) s.v[i] = 3.0 * u(rng), s.a[i] = 20.0 * u(rng);
  s.g = Eigen::Vector3d(u(rng), u(rng), -1.0).normalized() * 9.81;
  return s;
}

}  // namespace

TEST_CASE("toy: at rest the base carries the weight and the joints the static gravity torques") {
  const RobotModel model = toy();
  DynamicsData d(model);
  KinematicsData k(model);
  std::mt19937 rng(1);
  for (int trial = 0; trial < 20; ++trial) {
    const State s = randomState(model, rng);
    const Eigen::VectorXd zero = Eigen::VectorXd::Zero(6 + model.nq());
    const Eigen::VectorXd tau = rnea(model, d, s.q, zero, zero, s.g);
    forwardKinematics(model, k, s.q);
    const Eigen::Vector3d c = centerOfMass(model, k);
    const double m = model.totalMass();
    CHECK((tau.head<3>() + m * s.g).norm() < 1e-10);
    CHECK((tau.segment<3>(3) + m * c.cross(s.g)).norm() < 1e-10);
    CHECK((tau.tail(model.nq()) - gravityTorques(model, k, s.g)).norm() < 1e-10);
  }
}

TEST_CASE("toy: M is symmetric positive definite and rnea = M a + h") {
  const RobotModel model = toy();
  DynamicsData d(model);
  std::mt19937 rng(2);
  for (int trial = 0; trial < 20; ++trial) {
    const State s = randomState(model, rng);
    const Eigen::MatrixXd M = massMatrix(model, d, s.q);
    CHECK((M - M.transpose()).norm() < 1e-12);
    CHECK(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(M).eigenvalues().minCoeff() > 0.0);
    CHECK((M.topLeftCorner<3, 3>() - model.totalMass() * Eigen::Matrix3d::Identity()).norm() < 1e-12);
    const Eigen::VectorXd h = nonlinearEffects(model, d, s.q, s.v, s.g);
    const Eigen::VectorXd tau = rnea(model, d, s.q, s.v, s.a, s.g);
    CHECK((tau - (M * s.a + h)).norm() < 1e-9 * (1.0 + tau.norm()));
  }
}

TEST_CASE("toy: the joint rows of h obey Lagrange's equations (finite differences of M)") {
  // Joint angles are true coordinates, so for them d/dt (M v)_j - dT/dq_j = h_j with a = 0, g = 0, where
  // T = v^T M v / 2: h_j = sum_k (dM/dq_k v)_j qd_k - v^T (dM/dq_j) v / 2.
  const RobotModel model = toy();
  DynamicsData d(model);
  std::mt19937 rng(3);
  const int nq = model.nq();
  const double eps = 1e-6;
  for (int trial = 0; trial < 10; ++trial) {
    const State s = randomState(model, rng);
    std::vector<Eigen::MatrixXd> dM(nq);
    for (int k = 0; k < nq; ++k) {
      Eigen::VectorXd dq = Eigen::VectorXd::Zero(nq);
      dq[k] = eps;
      dM[k] = (massMatrix(model, d, s.q + dq) - massMatrix(model, d, s.q - dq)) / (2 * eps);
    }
    const Eigen::VectorXd h = nonlinearEffects(model, d, s.q, s.v, Eigen::Vector3d::Zero());
    for (int j = 0; j < nq; ++j) {
      double expected = -0.5 * s.v.dot(dM[j] * s.v);
      for (int k = 0; k < nq; ++k) expected += (dM[k] * s.v)[6 + j] * s.v[6 + k];
      CHECK(h[6 + j] == doctest::Approx(expected).epsilon(1e-6).scale(1.0));
    }
  }
}

TEST_CASE("toy: wrong sizes are refused") {
  const RobotModel model = toy();
  DynamicsData d(model);
  const Eigen::VectorXd q = Eigen::VectorXd::Zero(model.nq()), v = Eigen::VectorXd::Zero(6 + model.nq());
  CHECK_THROWS_AS(rnea(model, d, q, Eigen::VectorXd::Zero(model.nq()), v, Eigen::Vector3d::Zero()), std::invalid_argument);
  CHECK_THROWS_AS(massMatrix(model, d, Eigen::VectorXd::Zero(3)), std::invalid_argument);
}
