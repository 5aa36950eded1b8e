"""The tracking controllers of a planned walk (latentctl.sim.tracking): the plan's base motion is recovered
exactly from its held feet, the force distribution meets the wrench inside the friction pyramids, and the
balance controller holds a standing robot, returns it after a push and keeps its feet still."""

from __future__ import annotations

import numpy as np
import pytest

import latentctl

from latentctl.sim.tracking import TrackingConfig, distribute_wrench, kabsch, planned_base_motion


def _rotation(rotvec: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(rotvec).as_matrix()


def test_kabsch_recovers_a_rigid_motion():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(4, 3))
    rot, t = _rotation(rng.normal(size=3)), rng.normal(size=3)
    r_fit, t_fit = kabsch(a, a @ rot.T + t)
    np.testing.assert_allclose(r_fit, rot, atol=1e-12)
    np.testing.assert_allclose(t_fit, t, atol=1e-12)


def test_planned_base_motion_recovers_the_motion_that_holds_the_feet(anymal_b):
    """Feet fixed in the world, a base that translates, yaws and tilts, one foot swinging at a time: the base
    frame's feet alone give back the motion, and the swing foot is anchored where it lands."""
    T = 300
    world = anymal_b.foot_positions(anymal_b.standing) + np.array([0.0, 0.0, 0.5])      # (4, 3) at rest
    s = np.linspace(0, 1, T)
    rots = np.array([_rotation(np.array([0.05 * np.sin(3 * u), 0.03 * u, 0.2 * u])) for u in s])
    trans = np.stack([0.1 * s, 0.02 * np.sin(4 * s), 0.5 + 0.01 * s], axis=1)
    contacts = np.ones((T, 4), dtype=bool)
    contacts[100:150, 1] = False                                                      # LH swings
    feet_world = np.repeat(world[None], T, axis=0)
    landed = world[1] + np.array([0.08, 0.0, 0.0])
    feet_world[100:150, 1] += np.linspace(0, 1, 50)[:, None] * (landed - world[1]) + [0, 0, 0.05]
    feet_world[150:, 1] = landed
    feet = np.einsum("tji,tfj->tfi", rots, feet_world - trans[:, None])               # R^T (w - t)
    r_fit, t_fit = planned_base_motion(feet, contacts, rots[0], trans[0])
    np.testing.assert_allclose(r_fit, rots, atol=1e-9)
    np.testing.assert_allclose(t_fit, trans, atol=1e-9)
    with pytest.raises(ValueError, match=r"feet \(T, 4, 3\)"):
        planned_base_motion(feet[:, :3], contacts)


def test_force_distribution_meets_the_wrench_inside_the_pyramids():
    rng = np.random.default_rng(1)
    points = np.array([[0.35, 0.2, 0.0], [-0.35, 0.2, 0.0], [0.35, -0.2, 0.0], [-0.35, -0.2, 0.0]])
    com = np.array([0.02, -0.01, 0.45])
    mu = 0.1
    edges = np.array([[mu, 0, 1], [0, mu, 1], [-mu, 0, 1], [0, -mu, 1]])
    for n in (4, 3):
        for _ in range(20):  # wrenches made by forces inside the pyramids: feasible by construction
            made = rng.uniform(0, 100, (n, 4)) @ edges
            wrench = np.concatenate([made.sum(0), np.cross(points[:n] - com, made).sum(0)])
            f = distribute_wrench(points[:n], com, wrench, mu, regularisation=1e-12)
            total = np.concatenate([f.sum(0), np.cross(points[:n] - com, f).sum(0)])
            np.testing.assert_allclose(total, wrench, atol=1e-6 * np.abs(wrench).max())
            assert (np.abs(f[:, :2]).max(axis=1) <= mu * f[:, 2] + 1e-9).all() and (f[:, 2] >= 0).all()
    # a pull that the ground cannot give (upwards force on the robot from below is all it can) gives nothing
    np.testing.assert_allclose(distribute_wrench(points, com, np.array([0, 0, -100.0, 0, 0, 0]), mu), 0.0)
    assert distribute_wrench(np.zeros((0, 3)), com, np.zeros(6), mu).shape == (0, 3)


def test_tracking_config_refuses_bad_values():
    with pytest.raises(ValueError, match="controller must be one of"):
        TrackingConfig(controller="mpc")
    with pytest.raises(ValueError, match="com_kp must be finite"):
        TrackingConfig(com_kp=float("nan"))
    with pytest.raises(ValueError, match="friction_fraction"):
        TrackingConfig(friction_fraction=0.0)


def test_balance_controller_returns_after_a_push_without_sliding(anymal_b):
    """Standing, pushed sideways by 60 N for 0.2 s on mu = 0.5 ground: the balance controller brings the body
    back within 2 mm and its feet slide less than 2 mm; joint PD with the planned static torques, pushed the
    same way, slides its feet by more than 5 mm and stays displaced."""
    pytest.importorskip("mujoco", reason="MuJoCo is the optional [sim] extra")
    from latentctl.sim import Simulation
    from latentctl.sim.tracking import BalanceController, PDController

    robot = anymal_b
    T = 400  # 2 s at 200 Hz
    q = np.tile(robot.standing, (T, 1))
    feet = np.repeat(robot.foot_positions(robot.standing)[None], T, axis=0)
    com = np.repeat(robot.center_of_mass(robot.standing)[None], T, axis=0)
    contacts = np.ones((T, 4), dtype=bool)
    oracle = latentctl.StabilityOracle(robot, friction=0.5, torque_limit=80.0)
    static = np.tile(oracle.check(robot.standing, [0.0, 0.0, -9.81], contacts[0])["torques"], (T, 1))

    class Pushed:  # a controller, with a lateral push on the base from 0.5 s to 0.7 s
        def __init__(self, inner):
            self.inner = inner

        def reset(self, s):
            self.inner.reset(s)

        def torque(self, s, k, q_ref, tau_ff):
            s.data.xfrc_applied[s.model.body("base").id, :3] = [0, 60.0, 0] if 100 <= k < 140 else 0.0
            return self.inner.torque(s, k, q_ref, tau_ff)

    def pushed(controller, feedforward=None):
        res = Simulation(robot, friction=0.5).run(q, controller=Pushed(controller), feedforward=feedforward)
        assert not res.fell and res.contacts.all()
        moved = res.base_position - res.base_position[0]
        return np.abs(moved[:, 1]).max(), np.abs(moved[-1]).max(), \
            np.linalg.norm(res.contact_slip()[:, :, :2], axis=2).sum(axis=0).max()

    balance = BalanceController(TrackingConfig(controller="balance"), feet, com, contacts, rate=200.0)
    peak, final, slip = pushed(balance)
    assert peak > 0.005 and final < 0.002 and slip < 0.002
    _, pd_final, pd_slip = pushed(PDController(), static)
    assert pd_slip > 0.005 and pd_final > 0.003
