"""Every bundled quadruped (ANYmal B and C, Solo12, Unitree A1 and Go1, HyQ) through the core, and a user's
URDF without an SRDF: leg names mapped from the model, kinematics and gravity equal to Pinocchio, labels equal
to the SciPy/HiGHS reference, the standing pose stable, dataset parameters scaled from the robot's size with
ANYmal B's equal to the paper's."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import latentctl
from helpers import random_static_states
from latentctl.robots import ROBOTS, default_torque_limit, find_feet, leg_of, scale_factors, size_of
from reference import statics as ref
from reference.pinocchio_ref import PinocchioReference

TOY_URDF = Path(__file__).resolve().parents[1] / "cpp" / "tests" / "data" / "toy_quadruped.urdf"

#: each robot's own leg names in latentctl's order (LF, LH, RF, RH), and its total mass from the URDF [kg]
EXPECTED = {
    "anymal_b": (("LF", "LH", "RF", "RH"), 30.4754),
    "anymal_c": (("LF", "LH", "RF", "RH"), 52.1348),
    "solo12": (("FL", "HL", "FR", "HR"), 2.5000),
    "a1": (("FL", "RL", "FR", "RR"), 13.7410),
    "go1": (("FL", "RL", "FR", "RR"), 13.1005),
    "hyq": (("lf", "lh", "rf", "rh"), 86.7740),
}
NEW = ("solo12", "a1", "go1", "hyq")


@pytest.fixture(scope="module", params=sorted(EXPECTED))
def any_robot(request) -> latentctl.Robot:
    return latentctl.load_robot(request.param)


def test_bundled_robots():
    assert latentctl.available_robots() == sorted(EXPECTED) == sorted(ROBOTS)


def test_legs_mapped_from_the_robots_own_names(any_robot):
    name = next(k for k, spec in ROBOTS.items() if any_robot.urdf_path.as_posix().endswith(spec.urdf))
    legs, mass = EXPECTED[name]
    assert any_robot.leg_names == legs
    assert list(any_robot.leg_mapping) == list(latentctl.LEG_NAMES)
    assert any_robot.total_mass == pytest.approx(mass, abs=1e-4)
    # the mapping is geometric too: LF is front left (+x, +y) at standing, RH hind right
    feet = any_robot.foot_positions(any_robot.standing)
    np.testing.assert_array_equal(np.sign(feet[:, :2]), [[1, 1], [-1, 1], [1, -1], [-1, -1]])


@pytest.mark.parametrize("prefix,leg", [("LF", "LF"), ("lh", "LH"), ("FL", "LF"), ("HL", "LH"), ("RL", "LH"),
                                        ("FR", "RF"), ("HR", "RH"), ("RR", "RH"), ("rf", "RF"), ("BR", "RH"),
                                        ("XX", None), ("L", None), ("LFX", None), ("FF", None)])
def test_leg_prefixes(prefix, leg):
    assert leg_of(prefix) == leg


def test_self_collision_without_an_srdf(anymal_b):
    """ANYmal B's URDF without its SRDF: adjacent links and the pairs touching at standing are left out, so
    standing is free; the check is stricter than the SRDF's (more pairs), never blind where the SRDF sees."""
    from helpers import random_configurations

    bare = latentctl.load_robot(anymal_b.urdf_path, standing=anymal_b.standing)
    assert "adjacent links" in bare.collision.exclusions and "touching at the standing pose" in bare.collision.exclusions
    assert not bare.self_collision(anymal_b.standing)
    assert anymal_b.collision.num_pairs < bare.collision.num_pairs < 756  # 756: every pair of the URDF
    q = random_configurations(anymal_b, 300, seed=1)
    with_srdf, without = anymal_b.self_collision(q), bare.self_collision(q)
    assert with_srdf.sum() > 30 and not np.any(with_srdf & ~without)


def test_unknown_leg_naming_lists_what_was_found(tmp_path):
    text = TOY_URDF.read_text()
    for old, new in (("LF_FOOT", "paw_1"), ("LH_FOOT", "paw_2"), ("RF_FOOT", "FR_foot"), ("RH_FOOT", "foot_4")):
        text = text.replace(f'"{old}"', f'"{new}"')
    urdf = tmp_path / "odd.urdf"
    urdf.write_text(text)
    with pytest.raises(ValueError, match=r"cannot tell the four feet.*foot links found \['FR_foot', 'foot_4'\]"):
        find_feet(urdf)
    with pytest.raises(ValueError, match="cannot tell the four feet"):
        latentctl.load_robot(urdf, standing=np.zeros(12))


def test_a_urdf_without_srdf(tmp_path):
    """The toy quadruped has no SRDF: it needs a standing pose, and its self-collision leaves out adjacent
    links, saying so."""
    with pytest.raises(ValueError, match="unknown reference configuration 'standing'.*standing="):
        latentctl.load_robot(TOY_URDF).standing
    q = np.tile([0.0, 0.6, -1.2], 4)
    robot = latentctl.load_robot(TOY_URDF, standing=q)
    np.testing.assert_array_equal(robot.standing, q)
    assert robot.leg_names == ("LF", "LH", "RF", "RH") and robot.srdf_path is None
    by_name = latentctl.load_robot(TOY_URDF, standing=dict(zip(robot.joint_names, q)))
    np.testing.assert_array_equal(by_name.standing, q)
    with pytest.raises(ValueError, match=r"unknown joints \['knee'\], missing joints \['LF_HAA'\]"):
        latentctl.load_robot(TOY_URDF, standing={"knee": 0.0, **dict(zip(robot.joint_names[1:], q[1:]))})
    assert "adjacent links" in robot.collision.exclusions and robot.collision.num_pairs == 0  # no collision geometry
    text = latentctl.robots.describe_robot(robot, torque_limit=default_torque_limit(robot))
    assert "LF <- LF" in text and "adjacent links" in text


@pytest.mark.parametrize("name", NEW)
def test_kinematics_and_gravity_equal_pinocchio(name):
    robot = latentctl.load_robot(name)
    pin = PinocchioReference(robot.urdf_path, tuple(robot.foot_names))
    assert pin.joint_names == list(robot.joint_names)
    assert robot.total_mass == pytest.approx(pin.total_mass(), abs=1e-12)
    q, g, _ = random_static_states(robot, 40, seed=3, spread=0.4)
    feet, com = robot.foot_positions(q), robot.center_of_mass(q)
    J = robot.foot_jacobians(q)
    for i in range(len(q)):
        np.testing.assert_allclose(feet[i], pin.foot_positions(q[i]), atol=1e-9)
        np.testing.assert_allclose(com[i], pin.center_of_mass(q[i]), atol=1e-9)
        np.testing.assert_allclose(J[i], pin.foot_jacobians(q[i]), atol=1e-9)
        np.testing.assert_allclose(robot.gravity_torques(q[i], g[i]), pin.gravity_torques(q[i], g[i]), atol=1e-9)


@pytest.mark.parametrize("name", NEW)
def test_labels_equal_the_reference(name):
    """300 random states of each robot (its default torque limit), away from the boundary: the core's label
    and depth equal the SciPy/HiGHS reference's on Pinocchio's kinematics."""
    robot = latentctl.load_robot(name)
    tau = default_torque_limit(robot)
    oracle = latentctl.StabilityOracle(robot, torque_limit=tau)
    pin = PinocchioReference(robot.urdf_path, tuple(robot.foot_names))
    q, g, contacts = random_static_states(robot, 300, seed=11)
    got = oracle.check_batch(q, g, contacts)
    want = np.array([ref.depth_lp(pin.foot_positions(q[i]), contacts[i], pin.center_of_mass(q[i]), pin.total_mass(),
                                  g[i], pin.foot_jacobians(q[i]), pin.gravity_torques(q[i], g[i]), tau_max=tau,
                                  unilateral=False) for i in range(len(q))])
    clear = np.abs(want) > 1e-6
    assert clear.mean() > 0.99 and 0.1 < (want[clear] > 0).mean() < 0.95  # both labels, well represented
    np.testing.assert_array_equal(got["stable"][clear], want[clear] > 0)
    finite = np.isfinite(want)
    np.testing.assert_allclose(got["depth"][finite], want[finite], atol=1e-6)


def test_stands_stably_in_the_oracle(any_robot):
    tau = default_torque_limit(any_robot)
    r = latentctl.StabilityOracle(any_robot, torque_limit=tau).check(any_robot.standing, [0, 0, -9.81],
                                                                       np.ones(4, bool), margin=True)
    assert r["stable"] and r["margin"] > 0.05 * size_of(any_robot)["y"]
    assert np.abs(r["torques"]).max() < tau
    assert not any_robot.self_collision(any_robot.standing)


def test_scaled_parameters(any_robot):
    """ANYmal B keeps the paper's numbers exactly; every other robot gets them scaled by its own size."""
    from latentctl.data import make_config

    b = make_config()
    assert (b.step_length, b.com_range_x, b.com_range_y, b.swing_heights, b.base_height_range, b.torque_limit) == (
        0.12, 0.12, 0.10, (0.0, 0.04, 0.08, 0.12), (-0.03, 0.03), 40.0)
    a = make_config("actuation")
    assert (a.torque_limit, a.base_height_range) == (20.0, (-0.12, 0.03))
    assert make_config("terrain").step_height == 0.08
    assert scale_factors("anymal_b") == {"x": 1.0, "y": 1.0, "z": 1.0, "effort": 1.0}
    name = next(k for k, spec in ROBOTS.items() if any_robot.urdf_path.as_posix().endswith(spec.urdf))
    c, f = make_config(robot=name), scale_factors(name)
    size = size_of(any_robot)
    assert c.step_length == pytest.approx(0.12 * size["x"] / 0.36990, rel=1e-4)
    assert c.base_height_range == pytest.approx((-0.03 * f["z"], 0.03 * f["z"]))
    assert c.torque_limit == pytest.approx(0.5 * any_robot.effort_limits.min())
    # flags and files are taken as given, presets are scaled
    assert make_config(robot=name, step_length=0.5).step_length == 0.5
    assert make_config("actuation", robot=name).torque_limit == pytest.approx(0.25 * any_robot.effort_limits.min())


def test_solo12_efforts_are_the_actuators():
    solo = latentctl.load_robot("solo12")
    assert np.all(solo.effort_limits == 2.7)
    assert re.search(r"efforts from the actuators' peak", latentctl.robots.describe_robot(solo, torque_limit=1.35))


def test_stands_still_in_mujoco(any_robot):
    """2 s of the standing pose in MuJoCo (the robot's own PD gains and fall height, its static torques fed
    forward): no fall, every foot in contact throughout and within 1 mm of where it settled."""
    pytest.importorskip("mujoco", reason="MuJoCo is the optional [sim] extra")
    from latentctl.experiments.stand import stand_on_terrain
    from latentctl.sim.terrain import Terrain

    report = stand_on_terrain(any_robot, Terrain(), seconds=2.0, torque_limit=default_torque_limit(any_robot))
    assert report["oracle"]["stable"]
    sim = report["simulation"]
    assert not sim["fell"] and sim["all_feet_in_contact"] and sim["max_foot_drift_m"] < 1e-3


def test_leg_ik_follows_the_legs_not_the_joint_order():
    """A1's joints are ordered FL, FR, RL, RR (legs LF, RF, LH, RH): the differentiable leg IK of contact-
    consistent decoding reaches the targets of the contact legs, keeps the swing leg's seed, and its gradient
    equals finite differences."""
    import torch

    from latentctl.planning.contact import leg_ik

    a1 = latentctl.load_robot("a1")
    assert [a1.leg_joints(i) for i in range(4)] == [[0, 1, 2], [6, 7, 8], [3, 4, 5], [9, 10, 11]]
    rng = np.random.default_rng(5)
    q_true = a1.standing + rng.uniform(-0.2, 0.2, (3, 12))
    seed = torch.as_tensor(q_true + rng.uniform(-0.05, 0.05, (3, 12)), dtype=torch.float64)
    contacts = torch.tensor([[True, False, True, True]] * 3)  # LH (RL, joints 6-8) swings
    targets = torch.as_tensor(a1.foot_positions(q_true), dtype=torch.float64).requires_grad_(True)
    q = leg_ik(targets, seed, contacts, a1)
    held = [0, 2, 3]
    np.testing.assert_allclose(a1.foot_positions(q.detach().numpy())[:, held], a1.foot_positions(q_true)[:, held],
                               atol=1e-8)
    np.testing.assert_array_equal(q.detach().numpy()[:, 6:9], seed.numpy()[:, 6:9])  # RL's joints: the seed
    w = torch.as_tensor(rng.standard_normal((3, 12)))
    (q * w).sum().backward()
    eps, k = 1e-6, (1, 2, 2)  # RF's (FR's, joints 3-5) target z of episode 1
    plus, minus = targets.detach().clone(), targets.detach().clone()
    plus[k] += eps
    minus[k] -= eps
    fd = ((leg_ik(plus, seed, contacts, a1) - leg_ik(minus, seed, contacts, a1)) * w).sum() / (2 * eps)
    assert targets.grad[k].item() == pytest.approx(fd.item(), rel=1e-5, abs=1e-7)


def test_the_leg_ik_gradient_survives_a_straight_held_leg():
    """J^-T g of the leg IK's backward pass: the exact solve where a leg's Jacobian is regular; where it is
    singular (a straight leg, whose hip and knee columns are parallel), the damped inverse, finite and free of
    the lost direction, instead of torch's error that ended a walk."""
    import torch

    from latentctl.planning.contact import LEG_IK_DAMPING, inverse_transpose_times

    rng = np.random.default_rng(3)
    J = torch.as_tensor(rng.standard_normal((2, 4, 3, 3)))
    J[1, 2, :, 2] = 2.0 * J[1, 2, :, 1]   # the knee's column parallel to the hip's: singular
    g = torch.as_tensor(rng.standard_normal((2, 4, 3, 1)))
    x = inverse_transpose_times(J, g)
    assert torch.isfinite(x).all()
    regular = torch.ones(2, 4, dtype=torch.bool)
    regular[1, 2] = False
    torch.testing.assert_close(x[regular], torch.linalg.solve(J[regular].transpose(-1, -2), g[regular]),
                               rtol=0, atol=0)
    Js, gs, xs = J[1, 2], g[1, 2], x[1, 2]
    u, s, vh = torch.linalg.svd(Js)
    assert s[-1] < 1e-12
    # the damped solution's components along U: s_i / (s_i^2 + d^2) (V^T g)_i, none along the lost direction
    expected = u @ ((s / (s**2 + LEG_IK_DAMPING**2))[:, None] * (vh @ gs))
    torch.testing.assert_close(xs, expected, rtol=1e-9, atol=1e-12)
    assert abs((u[:, -1] @ xs).item()) < 1e-9


@pytest.mark.slow
def test_a_users_urdf_from_info_to_stabilise(tmp_path, capsys):
    """A generated toy quadruped with Unitree-style leg names and no SRDF runs `info`, `generate`, `train` and
    `stabilise` from the command line: its standing pose is given once, recorded in the dataset, and used by
    every later step."""
    from latentctl.cli import main
    from latentctl.data import Dataset

    text = TOY_URDF.read_text()
    for ours, theirs in (("LF", "FL"), ("LH", "RL"), ("RF", "FR"), ("RH", "RR")):
        text = text.replace(f'"{ours}_', f'"{theirs}_')
    urdf = tmp_path / "my_dog.urdf"
    urdf.write_text(text.replace("_FOOT", "_foot"))
    standing = "--standing=" + ",".join(["0", "0.6", "-1.2"] * 4)
    assert main(["info", "--robot", str(urdf), standing]) == 0
    out = capsys.readouterr().out
    assert "LF <- FL, LH <- RL, RF <- FR, RH <- RR" in out and "adjacent links" in out
    assert main(["info", "--robot", str(urdf)]) == 2
    assert "--standing" in capsys.readouterr().err
    data, run, stab = tmp_path / "data", tmp_path / "run", tmp_path / "stab"
    assert main(["generate", "--robot", str(urdf), standing, "--n", "480", "--shard-size", "240", "--workers", "1",
                 "--out", str(data), "--quiet"]) == 0
    ds = Dataset(data)
    assert ds.config["robot"] == str(urdf) and ds.config["standing"] == [0.0, 0.6, -1.2] * 4
    assert ds.robot().leg_names == ("FL", "RL", "FR", "RR")
    assert 0.3 < ds.columns()["stable"].mean() < 0.95
    assert main(["train", "--data", str(data), "--out", str(run), "--epochs", "2", "--no-pose-head",
                 "--oracle-rounds", "0", "--quiet"]) == 0
    assert main(["stabilise", str(run), "--data", str(data), "--out", str(stab), "--episodes", "6", "--steps", "20",
                 "--split", "train"]) == 0
    assert "latent-AM" in capsys.readouterr().out


def test_feet_given_out_of_leg_order_are_refused():
    with pytest.raises(ValueError, match=r"leg order LF, LH, RF, RH.*reorder them \(\['FL_foot', 'RL_foot', "
                                         r"'FR_foot', 'RR_foot'\]\)"):
        latentctl.load_robot("a1", feet=["FL_foot", "FR_foot", "RL_foot", "RR_foot"])  # a Unitree's own order
    assert latentctl.load_robot("a1", feet=["FL_foot", "RL_foot", "FR_foot", "RR_foot"]).leg_names == EXPECTED["a1"][0]


def test_a_users_pose_in_the_dataset_config():
    from latentctl.data import GenerationConfig

    q = np.tile([0.0, 0.6, -1.2], 4)
    c = GenerationConfig(robot=str(TOY_URDF), standing=q, n=100, shard_size=100)
    assert c.standing == tuple(q) and Path(c.robot).is_absolute()
    assert "standing" in c.to_dict() and "srdf" not in c.to_dict()
    with pytest.raises(ValueError, match="standing must be"):
        GenerationConfig(robot=str(TOY_URDF), standing={"LF_HAA": 0.0})
