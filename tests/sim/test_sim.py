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


def test_motion_in_the_core_convention_satisfies_free_flight_dynamics(sim):
    """In free flight (no contact, no torque) M a + h = 0: the recorded motion, in the core's convention, gives
    zero inverse dynamics by the core's RNEA; MuJoCo's classical linear acceleration (no ω × v_b) does not."""
    import mujoco

    from latentctl.sim.mujoco_sim import pinocchio_motion

    m, d, robot = sim.model, sim.data, sim.robot
    rng = np.random.default_rng(0)
    for _ in range(5):
        mujoco.mj_resetData(m, d)
        d.qpos[:3] = [0.0, 0.0, 3.0]
        quat = rng.normal(size=4)
        d.qpos[3:7] = quat / np.linalg.norm(quat)
        d.qpos[sim.qadr] = robot.standing + rng.uniform(-0.3, 0.3, robot.nq)
        d.qvel[:] = 2.0 * rng.normal(size=m.nv)
        mujoco.mj_forward(m, d)
        assert d.ncon == 0
        q, v, a, g_b = pinocchio_motion(d.qpos, d.qvel, d.qacc, sim.qadr, sim.dadr)
        scale = np.abs(robot.rnea(q, v, np.zeros_like(v), g_b)).max()          # the load the motion balances
        # (MuJoCo diagonalises each body's inertia: ANYmal C's base moments differ by 5e-5 of the load)
        assert np.abs(robot.rnea(q, v, a, g_b)).max() < 2e-4 * scale
        classical = a.copy()
        classical[:3] += np.cross(v[3:6], v[:3])
        assert np.abs(robot.rnea(q, v, classical, g_b)).max() > 1e-2 * scale


def test_recorded_motion_is_the_state_before_each_sample(sim):
    """SimulationResult.motion: one physics step before each sample, its velocity integrating to the sample's
    (semi-implicit Euler: v(t + dt) = v(t) + dt a(t)), its joint angles the sample's less one step."""
    robot = sim.robot
    res = sim.run(np.tile(robot.standing, (40, 1)), PDController())
    motion = res.motion
    dt = sim.model.opt.timestep
    assert motion["q"].shape == (40, robot.nq) and motion["v"].shape == motion["a"].shape == (40, 6 + robot.nq)
    np.testing.assert_allclose(motion["time"], res.time - dt, atol=1e-9)
    np.testing.assert_allclose(motion["g_b"][:, 2], -9.81, atol=0.01)
    # the joints' velocity integrates the acceleration over the step to the sample's: q(t + dt) = q + dt (v + dt a)
    qd_next = motion["v"][:, 6:] + dt * motion["a"][:, 6:]
    np.testing.assert_allclose(res.q, motion["q"] + dt * qd_next, atol=1e-9)
