"""C++ kinematics against Pinocchio and finite differences, and the leg IK round trip."""

from __future__ import annotations

import numpy as np
import pytest

import latentctl
from helpers import random_configurations, random_gravity

N_STATES = 1000
TOL = 1e-9


@pytest.fixture(scope="module")
def states(robot):
    return random_configurations(robot, N_STATES, seed=1)


def test_joint_order_matches_pinocchio(robot, pin_ref):
    assert robot.joint_names == pin_ref.joint_names
    assert robot.joint_names[:3] == ["LF_HAA", "LF_HFE", "LF_KFE"]


def test_total_mass(robot, pin_ref):
    assert robot.total_mass == pytest.approx(pin_ref.total_mass(), abs=TOL)


@pytest.mark.parametrize("robot_name,mass", [("anymal_b", 30.4754), ("anymal_c", 52.1348)])
def test_known_masses(robot_name, mass):
    assert latentctl.load_robot(robot_name).total_mass == pytest.approx(mass, abs=1e-4)


def test_foot_positions(robot, pin_ref, states):
    got = robot.foot_positions(states)
    assert got.shape == (N_STATES, 4, 3)
    want = np.array([pin_ref.foot_positions(q) for q in states])
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)


def test_center_of_mass(robot, pin_ref, states):
    got = robot.center_of_mass(states)
    want = np.array([pin_ref.center_of_mass(q) for q in states])
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)


def test_foot_jacobians(robot, pin_ref, states):
    got = robot.foot_jacobians(states)
    assert got.shape == (N_STATES, 4, 3, robot.nq)
    want = np.array([pin_ref.foot_jacobians(q) for q in states])
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)


def test_com_jacobian(robot, pin_ref, states):
    got = robot.com_jacobian(states[:200])
    want = np.array([pin_ref.com_jacobian(q) for q in states[:200]])
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)


def test_gravity_torques(robot, pin_ref, states):
    g = random_gravity(N_STATES, seed=2)
    got = robot.gravity_torques(states, g)
    want = np.array([pin_ref.gravity_torques(q, gi) for q, gi in zip(states, g)])
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)
    # A single gravity vector broadcasts over the batch.
    np.testing.assert_allclose(robot.gravity_torques(states[:5], g[0]),
                               [robot.gravity_torques(q, g[0]) for q in states[:5]], rtol=0, atol=1e-12)


def test_gravity_torques_are_linear_in_gravity(robot, states):
    q = states[0]
    g1, g2 = np.array([1.0, -2.0, -9.0]), np.array([0.5, 3.0, 1.0])
    np.testing.assert_allclose(robot.gravity_torques(q, g1 + 2 * g2),
                               robot.gravity_torques(q, g1) + 2 * robot.gravity_torques(q, g2), atol=1e-12)


def _central_difference(f, q: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    cols = []
    for j in range(q.size):
        dq = np.zeros_like(q)
        dq[j] = eps
        cols.append((f(q + dq) - f(q - dq)) / (2 * eps))
    return np.stack(cols, axis=-1)


def test_jacobians_match_finite_differences(robot, states):
    for q in states[:20]:
        np.testing.assert_allclose(robot.foot_jacobians(q), _central_difference(robot.foot_positions, q), atol=1e-8)
        np.testing.assert_allclose(robot.com_jacobian(q), _central_difference(robot.center_of_mass, q), atol=1e-8)


def test_batch_equals_single_and_is_thread_count_independent(robot, states):
    single = np.array([robot.foot_positions(q) for q in states[:100]])
    try:
        latentctl.set_num_threads(1)
        one = robot.foot_jacobians(states)
        latentctl.set_num_threads(2)
        two = robot.foot_jacobians(states)
    finally:
        latentctl.set_num_threads(0)
    np.testing.assert_array_equal(robot.foot_positions(states[:100]), single)
    np.testing.assert_array_equal(one, two)


def test_ik_round_trips_forward_kinematics(robot):
    # Targets from configurations on the standing knee branch (within +-0.4 rad), seeded from standing.
    q_true = random_configurations(robot, N_STATES, seed=3, spread=0.4)
    feet = robot.foot_positions(q_true)
    q, converged, residual = robot.inverse_kinematics(feet)
    assert q.shape == (N_STATES, robot.nq) and converged.shape == (N_STATES, 4)
    assert converged.all(), f"{(~converged).sum()} legs did not converge; worst residual {residual.max():.3g} m"
    np.testing.assert_allclose(robot.foot_positions(q), feet, rtol=0, atol=1e-9)
    assert residual.max() < 1e-9


def test_ik_flags_unreachable_targets(robot):
    feet = robot.foot_positions(robot.standing)
    feet[1] = [-0.4, 0.2, -2.0]  # 2 m below the base: beyond any leg
    q, converged, residual = robot.inverse_kinematics(feet)
    assert converged.tolist() == [True, False, True, True]
    assert residual[1] > 1.0
    np.testing.assert_allclose(robot.foot_positions(q)[[0, 2, 3]], feet[[0, 2, 3]], atol=1e-9)


def test_ik_seed_selects_the_knee_branch(anymal_b):
    robot = anymal_b
    feet = robot.foot_positions(robot.standing)
    flipped = robot.standing.copy()
    flipped[[1, 2]] *= -1  # LF leg with its knee bent the other way
    q, converged, residual = robot.inverse_kinematics(feet, q_seed=flipped)
    assert residual.max() < 1e-10
    # converged also asks for the joint limits, which the flipped knee leaves
    within = (q[:3] >= robot.lower_limits[:3]) & (q[:3] <= robot.upper_limits[:3])
    assert not within.all() and converged.tolist() == [False, True, True, True]
    np.testing.assert_allclose(robot.foot_positions(q), feet, atol=1e-9)
    assert np.sign(q[2]) != np.sign(robot.standing[2])  # LF knee stayed on the seed's branch
    np.testing.assert_allclose(q[3:], robot.standing[3:], atol=1e-9)
