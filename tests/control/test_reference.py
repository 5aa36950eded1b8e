"""The MotionReference a planned motion gives the gait controller: its CoM velocity, height, attitude and feet
from the robot's kinematics of a known motion, its interpolation and the CoM travel between any two times (against
quadrature, across cycles), the tilt rotation, and clear errors for bad arrays."""

from __future__ import annotations

import numpy as np
import pytest

from latentctl.constants import G_WORLD
from latentctl.control.reference import MotionReference, tilt_rotation


def _motion(robot, n: int, v_base: np.ndarray, g_b: np.ndarray = G_WORLD):
    q = np.tile(robot.standing, (n, 1))
    v = np.zeros((n, 6 + robot.nq))
    v[:, :3] = v_base
    return q, np.tile(g_b, (n, 1)), v, np.ones((n, 4), dtype=bool)


def test_a_standing_pose_moving_straight_gives_its_velocity_height_and_feet(anymal_b):
    q, g, v, c = _motion(anymal_b, 20, np.array([0.4, -0.1, 0.0]))
    ref = MotionReference.from_motion(anymal_b, q, g, v, c, rate=100.0)
    com, feet = anymal_b.center_of_mass(anymal_b.standing), anymal_b.foot_positions(anymal_b.standing)
    np.testing.assert_allclose(ref.velocity, np.tile([0.4, -0.1, 0.0], (20, 1)), atol=1e-12)
    np.testing.assert_allclose(ref.height, com[2] - feet[:, 2].mean(), atol=1e-12)
    np.testing.assert_allclose(ref.feet, np.tile(feet - com, (20, 1, 1)), atol=1e-12)
    np.testing.assert_allclose(ref.attitude, 0.0, atol=1e-12)
    assert ref.cycle == pytest.approx(0.2)
    np.testing.assert_allclose(ref.mean_velocity, [0.4, -0.1, 0.0], atol=1e-12)
    np.testing.assert_allclose(ref.displacement(0.05, 0.73), 0.68 * np.array([0.4, -0.1, 0.0]), atol=1e-12)


def test_the_com_velocity_includes_the_rotation_and_a_pitch_is_recovered(anymal_b):
    pitch = 0.1
    g = np.array([np.sin(pitch), 0.0, -np.cos(pitch)]) * 9.81   # g_b of a base pitched nose-down by 0.1 rad
    q, g_b, v, c = _motion(anymal_b, 10, np.zeros(3), g)
    v[:, 3:6] = [0.0, 0.0, 0.5]                                  # yawing at 0.5 rad/s
    ref = MotionReference.from_motion(anymal_b, q, g_b, v, c, rate=50.0)
    com = anymal_b.center_of_mass(anymal_b.standing)
    R = tilt_rotation(g_b[:1])[0]
    np.testing.assert_allclose(ref.velocity, np.tile(R @ np.cross([0.0, 0.0, 0.5], com), (10, 1)), atol=1e-12)
    np.testing.assert_allclose(ref.attitude[:, 1], pitch, atol=1e-12)
    np.testing.assert_allclose(ref.attitude[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(ref.yaw_rate, 0.5 * np.cos(pitch), atol=1e-12)


def test_the_tilt_rotation_takes_gravity_down_and_is_a_rotation():
    rng = np.random.default_rng(0)
    g = rng.normal(size=(50, 3)) + [0.0, 0.0, -2.0]
    R = tilt_rotation(g)
    down = np.einsum("nij,nj->ni", R, g / np.linalg.norm(g, axis=1, keepdims=True))
    np.testing.assert_allclose(down, np.tile([0.0, 0.0, -1.0], (50, 1)), atol=1e-12)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.tile(np.eye(3), (50, 1, 1)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(tilt_rotation(np.array([[0.0, 0.0, -9.81]]))[0], np.eye(3), atol=1e-15)


def test_the_travel_between_two_times_is_the_integral_of_the_interpolated_velocity():
    n, rate = 16, 40.0
    rng = np.random.default_rng(1)
    ref = MotionReference(velocity=rng.normal(size=(n, 3)), yaw_rate=np.zeros(n), height=np.full(n, 0.45),
                          attitude=np.zeros((n, 2)), feet=np.zeros((n, 4, 3)), contacts=np.ones((n, 4), dtype=bool),
                          rate=rate)
    for t0, t1 in ((0.0, 0.4), (0.013, 0.29), (0.31, 1.47), (0.2, 0.2)):
        s = np.linspace(t0, t1, 200001)
        quadrature = np.trapezoid(ref.velocity_at(s), s, axis=0)
        np.testing.assert_allclose(ref.displacement(t0, t1), quadrature, atol=1e-8)
    # periodic: sample k's value again a cycle later, halfway between samples the mean of the two
    np.testing.assert_allclose(ref.velocity_at(ref.cycle + 3 / rate), ref.velocity[3], atol=1e-12)
    np.testing.assert_allclose(ref.velocity_at(2.5 / rate), 0.5 * (ref.velocity[2] + ref.velocity[3]), atol=1e-12)
    np.testing.assert_allclose(ref.velocity_at((n - 0.5) / rate), 0.5 * (ref.velocity[-1] + ref.velocity[0]),
                               atol=1e-12)


def test_bad_arrays_are_refused(anymal_b):
    q, g, v, c = _motion(anymal_b, 10, np.zeros(3))
    with pytest.raises(ValueError, match="from_motion"):
        MotionReference.from_motion(anymal_b, q[:, :6], g, v, c, 100.0)
    ref = MotionReference.from_motion(anymal_b, q, g, v, c, 100.0)
    fields = dict(velocity=ref.velocity, yaw_rate=ref.yaw_rate, height=ref.height, attitude=ref.attitude,
                  feet=ref.feet, contacts=ref.contacts, rate=100.0)
    bad = ref.velocity.copy()
    bad[3, 0] = np.nan
    with pytest.raises(ValueError, match="velocity"):
        MotionReference(**{**fields, "velocity": bad})
    with pytest.raises(ValueError, match="height"):
        MotionReference(**{**fields, "height": ref.height[:5]})
    with pytest.raises(ValueError, match="rate"):
        MotionReference(**{**fields, "rate": -1.0})


def test_a_horizon_starts_at_its_time_and_holds_its_ends():
    n, rate, start = 10, 50.0, 3.27
    velocity = np.column_stack([np.linspace(0.2, 0.6, n), np.zeros(n), np.zeros(n)])
    ref = MotionReference(velocity=velocity, yaw_rate=np.zeros(n), height=np.full(n, 0.45), attitude=np.zeros((n, 2)),
                          feet=np.zeros((n, 4, 3)), contacts=np.ones((n, 4), dtype=bool), rate=rate, periodic=False,
                          start=start)
    np.testing.assert_allclose(ref.velocity_at(start + 4 / rate), velocity[4], atol=1e-12)
    np.testing.assert_allclose(ref.velocity_at([start - 1.0, start + 5.0]), velocity[[0, -1]], atol=1e-12)
    end = start + (n - 1) / rate
    s = np.linspace(start, end, 100001)
    inside = np.trapezoid(ref.velocity_at(s), s, axis=0)
    np.testing.assert_allclose(ref.displacement(start, end), inside, atol=1e-9)
    # beyond the end at the last velocity, before the start at the first
    np.testing.assert_allclose(ref.displacement(start - 0.1, end + 0.3), inside + 0.1 * velocity[0] + 0.3 * velocity[-1],
                               atol=1e-9)
    np.testing.assert_allclose(ref.displacement(end, end + 1e-13), 0.0, atol=1e-12)
