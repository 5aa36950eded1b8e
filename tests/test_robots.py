"""Robot loading, model facts, limits and reference configurations."""

from __future__ import annotations

import numpy as np
import pytest

import latentctl


def test_unknown_robot_lists_available():
    with pytest.raises(ValueError, match=r"unknown robot 'spot'.*a1, anymal_b, anymal_c, go1, hyq, solo12"):
        latentctl.load_robot("spot")


def test_standing_configuration_from_srdf(anymal_b):
    np.testing.assert_array_equal(anymal_b.standing, [-0.1, 0.7, -1, -0.1, -0.7, 1, 0.1, 0.7, -1, 0.1, -0.7, 1])
    feet = anymal_b.foot_positions(anymal_b.standing)
    # docs/design.md#robots: standing feet at (+-0.3699, +-0.1986, -0.4792).
    np.testing.assert_allclose(np.abs(feet), np.tile([0.3699, 0.1986, 0.4792], (4, 1)), atol=1e-4)
    np.testing.assert_allclose(np.sign(feet[:, :2]), [[1, 1], [-1, 1], [1, -1], [-1, -1]])


def test_unknown_reference_configuration(anymal_b):
    with pytest.raises(ValueError, match="unknown reference configuration 'sitting'.*standing"):
        anymal_b.reference_configuration("sitting")


def test_urdf_limits(anymal_b):
    raw_b = latentctl.load_robot("anymal_b", limits="urdf")
    assert raw_b.limits_source == "urdf" and np.all(raw_b.upper_limits == pytest.approx(9.42))  # placeholders
    raw_c = latentctl.load_robot("anymal_c", limits="urdf")
    j = raw_c.joint_names
    assert raw_c.lower_limits[j.index("LF_HAA")] == pytest.approx(-0.72)
    assert raw_c.upper_limits[j.index("RF_HAA")] == pytest.approx(0.72)
    assert raw_c.velocity_limits[0] == pytest.approx(7.5)
    with pytest.raises(ValueError, match="limits must be 'profile' or 'urdf'"):
        latentctl.load_robot("anymal_b", limits="datasheet")


def test_joint_limit_profile(robot):
    assert robot.limits_source == "profile"
    j = robot.joint_names
    lo, up = robot.lower_limits, robot.upper_limits
    for leg in ("LF", "LH"):
        assert (lo[j.index(f"{leg}_HAA")], up[j.index(f"{leg}_HAA")]) == (-0.72, 0.49)
    for leg in ("RF", "RH"):
        assert (lo[j.index(f"{leg}_HAA")], up[j.index(f"{leg}_HAA")]) == (-0.49, 0.72)
    # Knees keep the standing sign: front knees bend backwards (<= 0), hind knees forwards (>= 0).
    assert up[j.index("LF_KFE")] == 0.0 and up[j.index("RF_KFE")] == 0.0
    assert lo[j.index("LH_KFE")] == 0.0 and lo[j.index("RH_KFE")] == 0.0
    assert np.all((robot.standing >= lo) & (robot.standing <= up))


def test_user_urdf_by_path(anymal_b):
    robot = latentctl.load_robot(anymal_b.urdf_path, srdf_path=anymal_b.srdf_path)
    assert robot.total_mass == pytest.approx(anymal_b.total_mass)
    np.testing.assert_array_equal(robot.standing, anymal_b.standing)
    no_srdf = latentctl.load_robot(str(anymal_b.urdf_path))
    assert no_srdf.reference_configurations == {}
    with pytest.raises(ValueError, match="unknown reference configuration 'standing'.*none"):
        no_srdf.standing


def test_feet_are_configurable(anymal_b):
    # Attaching the "feet" to the shanks gives the same chains, different points.
    robot = latentctl.load_robot(anymal_b.urdf_path, feet=("LF_SHANK", "LH_SHANK", "RF_SHANK", "RH_SHANK"))
    assert robot.foot_names == ["LF_SHANK", "LH_SHANK", "RF_SHANK", "RH_SHANK"]
    assert robot.has_leg_structure
    assert not np.allclose(robot.foot_positions(np.zeros(12)), anymal_b.foot_positions(np.zeros(12)))


def test_unknown_foot_name(anymal_b):
    with pytest.raises(ValueError, match="unknown foot link 'LF_TOE'.*LF_FOOT"):
        latentctl.load_robot(anymal_b.urdf_path, feet=("LF_TOE", "LH_FOOT", "RF_FOOT", "RH_FOOT"))
    with pytest.raises(ValueError, match="expected 4 foot link names"):
        latentctl.load_robot(anymal_b.urdf_path, feet=("LF_FOOT",))


def test_missing_files(tmp_path):
    with pytest.raises(ValueError, match="URDF file not found"):
        latentctl.Robot(tmp_path / "nope.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint name='j' type='prismatic'><parent link='a'/>"
                   "<child link='b'/><axis xyz='1 0 0'/><limit lower='0' upper='1' effort='1' velocity='1'/></joint>"
                   "<link name='b'/></robot>")
    with pytest.raises(ValueError, match="joint 'j' has an unsupported type"):
        latentctl.Robot(bad, feet=("b", "b", "b", "b"))


def test_leg_structure(robot):
    assert robot.has_leg_structure
    assert [robot.leg_joints(i) for i in range(4)] == [[0, 1, 2], [3, 4, 5], [6, 7, 8], [9, 10, 11]]


def test_position_limit_override(anymal_b):
    robot = latentctl.load_robot("anymal_b")
    lo, up = -np.ones(12), np.ones(12)
    robot.set_position_limits(lo, up)
    np.testing.assert_array_equal(robot.lower_limits, lo)
    assert anymal_b.upper_limits[1] == pytest.approx(9.42)  # other instances unaffected
    with pytest.raises(ValueError, match="lower limit above upper limit"):
        robot.set_position_limits(up, lo)


def test_repr(anymal_b):
    assert "30.4754 kg" in repr(anymal_b)


@pytest.mark.parametrize("name", latentctl.available_robots())
def test_oracle_takes_the_robots_own_torque_limit(name):
    """StabilityOracle(robot) judges each robot at its own limit (half its smallest effort), not ANYmal's 40 N m:
    the same labels as an oracle given that limit, and for robots whose limit differs, labels that 40 N m gets
    wrong on random states near standing (half on three feet)."""
    from latentctl.robots import default_torque_limit

    robot = latentctl.load_robot(name)
    own = default_torque_limit(robot)
    oracle = latentctl.StabilityOracle(robot)
    np.testing.assert_array_equal(oracle.torque_limits, np.full(robot.nq, own))
    assert robot.default_torque_limit == own
    rng = np.random.default_rng(3)
    q = robot.standing + rng.uniform(-0.3, 0.3, (2000, robot.nq))
    contacts = np.ones((2000, 4), dtype=bool)
    contacts[np.arange(1000), rng.integers(0, 4, 1000)] = False
    g = np.array([0.0, 0.0, -9.81])
    labels = oracle.check_batch(q, g, contacts, forces=False)["stable"]
    given = latentctl.StabilityOracle(robot, torque_limit=own).check_batch(q, g, contacts, forces=False)["stable"]
    np.testing.assert_array_equal(labels, given)
    at_anymal = latentctl.StabilityOracle(robot, torque_limit=40.0).check_batch(q, g, contacts, forces=False)["stable"]
    if own == 40.0:
        np.testing.assert_array_equal(labels, at_anymal)
    else:
        assert np.count_nonzero(labels != at_anymal) > 0, f"{name}: 40 N m and {own} N m agree on every state"


def test_oracle_on_a_bare_model_asks_for_its_torque_limit(anymal_b):
    bare = latentctl.RobotModel(str(anymal_b.urdf_path), list(anymal_b.foot_names), str(anymal_b.srdf_path))
    with pytest.raises(ValueError, match="bare RobotModel does not know its actuators"):
        latentctl.StabilityOracle(bare)
    assert latentctl.StabilityOracle(bare, torque_limit=40.0).torque_limits[0] == 40.0
