"""Inverse dynamics of the floating base (cpp/src/dynamics.cpp; docs/oracle.md, "Inverse dynamics"): RNEA and the
mass matrix against Pinocchio on every bundled robot, identities between them and with the static core, the
batch against single calls, bad input refused by name."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import latentctl

ROBOTS = latentctl.available_robots()


def _random_dynamic_states(robot: latentctl.Robot, n: int, seed: int):
    """q around standing (+-0.5 rad), |qd| <= 5 rad/s, |qdd| <= 50 rad/s^2, base velocities <= 2 m/s and rad/s,
    base accelerations <= 10 m/s^2 and rad/s^2, gravity of 9.81 m/s^2 in a random direction."""
    rng = np.random.default_rng(seed)
    q = robot.standing + rng.uniform(-0.5, 0.5, (n, robot.nq))
    v = np.hstack([rng.uniform(-2, 2, (n, 6)), rng.uniform(-5, 5, (n, robot.nq))])
    a = np.hstack([rng.uniform(-10, 10, (n, 6)), rng.uniform(-50, 50, (n, robot.nq))])
    g = rng.normal(size=(n, 3))
    g *= 9.81 / np.linalg.norm(g, axis=1, keepdims=True)
    return q, v, a, g


def _pinocchio(robot: latentctl.Robot):
    model = pin.buildModelFromUrdf(str(robot.urdf_path), pin.JointModelFreeFlyer())
    return model, model.createData()


@pytest.mark.parametrize("name", ROBOTS)
def test_rnea_and_mass_matrix_match_pinocchio(name):
    """10,000 random states per robot: tau within 1e-9 relative of Pinocchio's rnea (the base at the identity,
    its gravity g_b), M(q) of 2,000 of them within 1e-9 of its crba."""
    robot = latentctl.load_robot(name)
    model, data = _pinocchio(robot)
    q, v, a, g = _random_dynamic_states(robot, 10_000, seed=1)
    tau = robot.rnea(q, v, a, g)                                     # one batched call
    base = np.array([0, 0, 0, 0, 0, 0, 1.0])
    worst = 0.0
    for i in range(len(q)):
        model.gravity.linear = g[i]
        ref = pin.rnea(model, data, np.concatenate([base, q[i]]), v[i], a[i])
        worst = max(worst, np.abs(tau[i] - ref).max() / max(1.0, np.abs(ref).max()))
    assert worst <= 1e-9, worst
    M = robot.mass_matrix(q[:2000])
    worst = 0.0
    for i in range(2000):
        ref = pin.crba(model, data, np.concatenate([base, q[i]]))
        ref = np.triu(ref) + np.triu(ref, 1).T                       # crba fills the upper triangle
        worst = max(worst, np.abs(M[i] - ref).max() / max(1.0, np.abs(ref).max()))
    assert worst <= 1e-9, worst


@pytest.mark.parametrize("name", ["anymal_b", "anymal_c", "solo12"])
def test_identities_between_rnea_the_mass_matrix_and_statics(name):
    """rnea(q, v, a) = M(q) a + h(q, v); M symmetric positive definite with the total mass on its first block;
    at rest, the joint rows are the static core's gravity torques G(q, g_b) and the base rows the weight's
    force and moment, -m g_b and -m c x g_b."""
    robot = latentctl.load_robot(name)
    q, v, a, g = _random_dynamic_states(robot, 200, seed=2)
    M = robot.mass_matrix(q)
    h = robot.nonlinear_effects(q, v, g)
    np.testing.assert_allclose(robot.rnea(q, v, a, g), np.einsum("nij,nj->ni", M, a) + h, rtol=0, atol=1e-9)
    np.testing.assert_allclose(M, np.transpose(M, (0, 2, 1)), atol=1e-12)
    assert np.linalg.eigvalsh(M).min() > 0
    np.testing.assert_allclose(M[:, :3, :3], np.broadcast_to(robot.total_mass * np.eye(3), (200, 3, 3)), atol=1e-12)
    rest = robot.rnea(q, np.zeros_like(v), np.zeros_like(a), g)
    np.testing.assert_allclose(rest[:, 6:], robot.gravity_torques(q, g), atol=1e-10)
    m, c = robot.total_mass, robot.center_of_mass(q)
    np.testing.assert_allclose(rest[:, :3], -m * g, atol=1e-10)
    np.testing.assert_allclose(rest[:, 3:6], -m * np.cross(c, g), atol=1e-10)


def test_batches_equal_single_calls_and_shared_arguments(anymal_b):
    q, v, a, g = _random_dynamic_states(anymal_b, 50, seed=3)
    batch = anymal_b.rnea(q, v, a, g)
    for i in (0, 17, 49):
        np.testing.assert_array_equal(batch[i], anymal_b.rnea(q[i], v[i], a[i], g[i]))
        np.testing.assert_array_equal(anymal_b.mass_matrix(q)[i], anymal_b.mass_matrix(q[i]))
    # one gravity (or velocity) for every row
    np.testing.assert_array_equal(anymal_b.rnea(q, v, a, g[0]), np.stack([anymal_b.rnea(qi, vi, ai, g[0])
                                                                          for qi, vi, ai in zip(q, v, a)]))
    np.testing.assert_array_equal(anymal_b.nonlinear_effects(q, v[0], g[0])[3], anymal_b.rnea(q[3], v[0], 0 * v[0], g[0]))


def test_bad_input_is_refused_by_name(anymal_b):
    q, v, a, g = anymal_b.standing, np.zeros(18), np.zeros(18), np.array([0, 0, -9.81])
    with pytest.raises(ValueError, match=r"v: expected shape \(18,\)"):
        anymal_b.rnea(q, np.zeros(12), a, g)
    with pytest.raises(ValueError, match="a: contains NaN"):
        anymal_b.rnea(q, v, np.full(18, np.nan), g)
    with pytest.raises(ValueError, match="batch sizes differ"):
        anymal_b.rnea(np.tile(q, (3, 1)), np.zeros((2, 18)), a, g)
    with pytest.raises(ValueError, match=r"q: expected shape \(12,\)"):
        anymal_b.mass_matrix(np.zeros(11))
