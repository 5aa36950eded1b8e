"""Feasibility on a line of support (latentctl.support_line): the projection takes exactly the line's moment out
of the motion's load (by Pinocchio's RNEA), labels with contact patches against an independent reference LP with
a free bounded couple (tests/reference/support_line.py), states off a line are the oracle's bit for bit, and
point feet (ρ = 0) reject every two-feet motion with a moment about its line."""

from __future__ import annotations

import numpy as np
import pytest

import latentctl
from reference.dynamics import DynamicReference
from reference.support_line import patch_depth
from latentctl.support_line import check_dynamic, project_line_motion

DIAGONALS = np.array([[1, 0, 0, 1], [0, 1, 1, 0]], dtype=bool)   # LF + RH, LH + RF (a trot's)


def _two_feet_states(robot, n, seed, rho):
    """Moving states on a diagonal pair whose line moment is s ρ |F| (s uniform in [-2, 2]): half within the patch."""
    rng = np.random.default_rng(seed)
    q = robot.standing + rng.uniform(-0.15, 0.15, size=(n, robot.nq))
    tilt = rng.uniform(-0.2, 0.2, size=(n, 2))
    g = 9.81 * np.stack([np.sin(tilt[:, 1]), -np.sin(tilt[:, 0]) * np.cos(tilt[:, 1]),
                         -np.cos(tilt[:, 0]) * np.cos(tilt[:, 1])], axis=1)
    contacts = DIAGONALS[rng.integers(0, 2, size=n)]
    v = rng.uniform(-1, 1, size=(n, 6 + robot.nq)) * np.r_[np.full(6, 0.5), np.full(robot.nq, 3.0)]
    a = rng.uniform(-1, 1, size=(n, 6 + robot.nq)) * np.r_[np.full(6, 2.0), np.full(robot.nq, 20.0)]
    a, _, force, _ = project_line_motion(robot, q, g, contacts, v, a)
    feet = robot.foot_positions(q)
    for i in range(n):
        f0, f1 = feet[i][contacts[i]]
        axis = (f1 - f0) / np.linalg.norm(f1 - f0)
        couple = np.zeros(6 + robot.nq)
        couple[3:6] = rng.uniform(-2, 2) * rho * force[i] * axis
        a[i] += np.linalg.solve(robot.mass_matrix(q[i]), couple)
    return q, g, contacts, v, a


@pytest.mark.parametrize("name", ["anymal_b", "a1"])
def test_projection_removes_the_line_moment_and_nothing_else(name):
    robot = latentctl.load_robot(name)
    ref = DynamicReference(robot.urdf_path, tuple(robot.foot_names))
    q, g, contacts, v, a = _two_feet_states(robot, 30, seed=1, rho=0.01)
    projected, moment, force, on_line = project_line_motion(robot, q, g, contacts, v, a)
    assert on_line.all()
    feet = robot.foot_positions(q)
    for i in range(len(q)):
        before, after = ref.generalised_force(q[i], v[i], a[i], g[i]), ref.generalised_force(q[i], v[i], projected[i], g[i])
        f0, f1 = feet[i][contacts[i]]
        axis = (f1 - f0) / np.linalg.norm(f1 - f0)
        want = np.zeros_like(before)
        want[3:6] = -moment[i] * axis
        np.testing.assert_allclose(after - before, want, atol=1e-8 * np.abs(before).max())
        # what is left has no moment about the line
        assert abs((after[3:6] - np.cross(f0, after[:3])) @ axis) < 1e-8 * np.abs(before).max()
        assert force[i] == pytest.approx(np.linalg.norm(before[:3]), rel=1e-9)


@pytest.mark.parametrize("name", ["anymal_b", "a1"])
def test_patch_labels_match_the_reference_with_a_free_couple(name):
    robot = latentctl.load_robot(name)
    rho = 0.005
    oracle = latentctl.StabilityOracle(robot, torque_limit=np.minimum(robot.effort_limits, 1e6))
    q, g, contacts, v, a = _two_feet_states(robot, 200, seed=2, rho=rho)
    got = check_dynamic(oracle, robot, q, g, contacts, v, a, rho, forces=False)
    ref = DynamicReference(robot.urdf_path, tuple(robot.foot_names))
    feet = robot.foot_positions(q)
    want = np.array([patch_depth(ref.generalised_force(q[i], v[i], a[i], g[i]), ref.foot_jacobians(q[i]), feet[i],
                                 contacts[i], g[i], oracle.friction, oracle.torque_limits, oracle.cone_edges, rho)
                     for i in range(len(q))])
    clear = np.abs(want) > 1e-6
    assert clear.mean() > 0.98
    np.testing.assert_array_equal(got["stable"][clear], want[clear] > 0)
    assert 0.2 < got["stable"].mean() < 0.8               # both labels well represented
    # the depth is no more than the patch's slack, and beyond it the violation carries the excess
    _, moment, force, _ = project_line_motion(robot, q, g, contacts, v, a)
    slack = (rho * force - np.abs(moment)) / rho
    assert np.all(got["depth"] <= slack + 1e-9)
    beyond = slack < 0
    assert beyond.any() and np.all(got["violation"][beyond] >= -slack[beyond] * rho - 1e-9)


def test_off_a_line_it_is_the_oracle_and_point_feet_reject_a_line_moment(robot):
    from helpers import random_dynamic_states

    oracle = latentctl.StabilityOracle(robot)
    q, g, contacts, v, a = random_dynamic_states(robot, 100, seed=4)     # three or four feet down
    assert (contacts.sum(axis=1) >= 3).all()
    plain = oracle.check_batch(q, g, contacts, v=v, a=a, forces=False)
    patched = check_dynamic(oracle, robot, q, g, contacts, v, a, 0.005, forces=False)
    np.testing.assert_array_equal(patched["stable"], plain["stable"])
    np.testing.assert_array_equal(patched["depth"], plain["depth"])
    assert not patched["line_moment"].any()
    q2, g2, c2, v2, a2 = _two_feet_states(robot, 20, seed=5, rho=0.005)
    strict = check_dynamic(oracle, robot, q2, g2, c2, v2, a2, 0.0, forces=False)
    moved = np.abs(strict["line_moment"]) > 1e-9
    assert moved.all() and not strict["stable"].any() and np.isneginf(strict["depth"]).all()
    with pytest.raises(ValueError, match="patch_radius"):
        check_dynamic(oracle, robot, q2, g2, c2, v2, a2, -1.0)
    with pytest.raises(ValueError, match="project_line_motion"):
        project_line_motion(robot, q2, g2, c2[:, :3], v2, a2)
