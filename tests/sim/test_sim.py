"""The MuJoCo model of the same URDF: masses match the core, a standing trajectory keeps the robot standing
still, a trajectory that drops the robot is reported as a fall."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="MuJoCo is the optional [sim] extra")

import latentctl  # noqa: E402
from latentctl.sim import Simulation  # noqa: E402
from latentctl.sim.controllers import PDController  # noqa: E402


@pytest.fixture(scope="module", params=["anymal_b", "anymal_c"])
def sim(request):
    return Simulation(latentctl.load_robot(request.param))


def test_mass_matches_the_core(sim):
    assert sim.model.body_mass.sum() == pytest.approx(sim.robot.total_mass, abs=1e-9)


def test_standing_trajectory_stands_still(sim):
    robot = sim.robot
    res = sim.run(np.tile(robot.standing, (400, 1)), PDController())  # 2 s at 200 Hz
    assert len(res.time) == 400 and res.time[0] == 0.0  # row i is the state at time i / rate
    np.testing.assert_allclose(np.diff(res.time), 1 / 200, atol=1e-9)
    assert not res.fell
    assert res.contacts.all()
    assert np.abs(res.base_rpy[:, :2]).max() < 0.01
    standing_height = -robot.foot_positions(robot.standing)[:, 2].mean()
    assert np.abs(res.base_position[:, 2] - standing_height).max() < 0.01
    assert np.abs(res.feet_world - res.feet_world[0]).max() < 0.002  # no creep (elliptic cones)
    assert abs(res.forward_distance) < 0.002
    assert np.linalg.norm(res.contact_slip()[:, :, :2], axis=2).sum(axis=0).max() < 0.002  # no sliding
    # PD steady-state error under load: |tau| / Kp, about 14 N m / 300 N m/rad = 0.05 rad on the knees
    np.testing.assert_allclose(res.q, np.tile(robot.standing, (400, 1)), atol=0.07)


def test_dropping_the_robot_is_a_fall(sim):
    robot = sim.robot
    folded = robot.standing * np.array([1.0, 2.2, 2.6] * 4)  # knees fold: the body sinks to the floor
    traj = np.vstack([np.linspace(robot.standing, folded, 100), np.tile(folded, (200, 1))])
    res = sim.run(traj, PDController())
    assert res.fell and 0 < res.fall_time < 1.5
    assert res.base_position[-1, 2] < sim.min_height


def test_bad_trajectory_input(sim):
    with pytest.raises(ValueError, match=r"q_traj: expected shape \(T, 12\)"):
        sim.run(np.zeros((5, 11)), PDController())
    with pytest.raises(ValueError, match="NaN"):
        sim.run(np.full((5, 12), np.nan), PDController())


def test_static_torque_feedforward_carries_the_knees(sim):
    """The planned static torques (the oracle's force distribution) as feed-forward: the knees no longer need a
    PD error to carry the weight, and the torque enters with the right sign (reversed, it doubles the sag).
    On four feet the load split is statically indeterminate, so the other joints settle elsewhere."""
    robot = sim.robot
    oracle = latentctl.StabilityOracle(robot, friction=0.5, torque_limit=80.0)
    tau = oracle.check(robot.standing, [0.0, 0.0, -9.81], np.ones(4, dtype=bool))["torques"]
    q_ref = np.tile(robot.standing, (200, 1))
    knees = slice(2, None, 3)

    def knee_error(ff):
        res = sim.run(q_ref, PDController(), feedforward=None if ff is None else np.tile(ff, (200, 1)))
        assert not res.fell
        return np.abs(res.q[-1, knees] - robot.standing[knees]).max()

    plain, fed, reversed_ = knee_error(None), knee_error(tau), knee_error(-tau)
    assert fed < 0.8 * plain and reversed_ > 2 * plain
    with pytest.raises(ValueError, match="feedforward"):
        sim.run(q_ref, PDController(), feedforward=np.zeros((3, 12)))
