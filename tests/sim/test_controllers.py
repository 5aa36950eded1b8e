"""The tracking controllers of a planned walk (latentctl.sim.controllers): the plan's base motion is recovered
exactly from its held feet, the force distribution meets the wrench inside the friction pyramids, and the
balance controller holds a standing robot, returns it after a push and keeps its feet still."""

from __future__ import annotations

import numpy as np
import pytest

import latentctl

from latentctl.sim.controllers import TrackingConfig, distribute_wrench, kabsch, planned_base_motion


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
    from latentctl.sim import Push
    from latentctl.sim.controllers import BalanceController, PDController

    robot = anymal_b
    T = 400  # 2 s at 200 Hz
    q = np.tile(robot.standing, (T, 1))
    feet = np.repeat(robot.foot_positions(robot.standing)[None], T, axis=0)
    com = np.repeat(robot.center_of_mass(robot.standing)[None], T, axis=0)
    contacts = np.ones((T, 4), dtype=bool)
    oracle = latentctl.StabilityOracle(robot, friction=0.5, torque_limit=80.0)
    static = np.tile(oracle.check(robot.standing, [0.0, 0.0, -9.81], contacts[0])["torques"], (T, 1))

    def pushed(controller, feedforward=None):
        res = Simulation(robot, friction=0.5).run(q, controller=controller, feedforward=feedforward,
                                                  pushes=[Push(0.5, 60.0, "y", 0.2)])
        assert not res.fell and res.contacts.all()
        moved = res.base_position - res.base_position[0]
        return np.abs(moved[:, 1]).max(), np.abs(moved[-1]).max(), \
            np.linalg.norm(res.contact_slip()[:, :, :2], axis=2).sum(axis=0).max()

    balance = BalanceController(TrackingConfig(controller="balance"), feet, com, contacts, rate=200.0)
    peak, final, slip = pushed(balance)
    assert peak > 0.005 and final < 0.002 and slip < 0.002
    _, pd_final, pd_slip = pushed(PDController(), static)
    assert pd_slip > 0.005 and pd_final > 0.003


def test_pushes_and_payloads_are_what_they_say(anymal_b):
    pytest.importorskip("mujoco", reason="MuJoCo is the optional [sim] extra")
    import mujoco

    from latentctl.sim import Push, Simulation

    p = Push.parse("6:-80:x:0.25")
    assert (p.time, p.force, p.axis, p.duration) == (6.0, -80.0, "x", 0.25)
    np.testing.assert_array_equal(p.wrench(6.1), [-80.0, 0, 0])
    assert not p.wrench(6.25).any() and not p.wrench(5.99).any()
    assert Push.parse("1:50:z").duration == 0.1
    for bad, match in (("1:50", "T:NEWTONS:AXIS"), ("a:50:y", "must be numbers"), ("1:50:w", "axis must be"),
                       ("1:50:y:0", "positive duration")):
        with pytest.raises(ValueError, match=match):
            Push.parse(bad)
    # a payload of 5 kg at the base origin: the mass grows by 5 kg and the CoM moves towards the base origin
    plain, loaded = Simulation(anymal_b), Simulation(anymal_b, payload=5.0)
    assert loaded.model.body_mass.sum() == pytest.approx(anymal_b.total_mass + 5.0, abs=1e-9)
    for s in (plain, loaded):
        s.reset(anymal_b.standing)
    base = plain.model.body("base").id
    origin = plain.data.xpos[base]
    expected = (anymal_b.total_mass * plain.data.subtree_com[base] + 5.0 * origin) / (anymal_b.total_mass + 5.0)
    np.testing.assert_allclose(loaded.data.subtree_com[base], expected, atol=1e-9)
    assert mujoco.mj_getTotalmass(loaded.model) == pytest.approx(anymal_b.total_mass + 5.0)
    with pytest.raises(ValueError, match="payload"):
        Simulation(anymal_b, payload=-1.0)


def test_retimed_plan_keeps_its_path_and_its_flags():
    from latentctl.experiments.walk_sim import retime_plan

    T, horizon = 81, 20                                     # four windows of 20 samples
    t = np.arange(T, dtype=float)
    contacts = np.ones((T, 4), dtype=bool)
    contacts[30:50, 2] = False
    plan = {"q": np.stack([t, t ** 2], axis=1), "contacts": contacts, "stance": (t // 20).astype(int),
            "scalar": np.array(3.0)}
    fast = retime_plan(plan, horizon, 10)                   # twice the pace
    assert len(fast["q"]) == 41
    np.testing.assert_allclose(fast["q"][:, 0], t[::2])    # on the old samples exactly
    np.testing.assert_array_equal(fast["contacts"], contacts[::2])
    np.testing.assert_array_equal(fast["stance"], plan["stance"][::2])
    slow = retime_plan(plan, horizon, 40)                   # half the pace: midpoints interpolated
    assert len(slow["q"]) == 161
    np.testing.assert_allclose(slow["q"][1], [0.5, 0.5])   # linear in time between samples 0 and 1
    assert slow["contacts"][59, 2] and not slow["contacts"][60, 2]   # the nearest earlier flag (29.5 -> 29)
    assert fast["scalar"] == 3.0
    with pytest.raises(ValueError, match="at least 2 samples"):
        retime_plan(plan, horizon, 1.2)
    with pytest.raises(ValueError, match="at least 2 samples"):
        retime_plan(plan, horizon, float("nan"))
