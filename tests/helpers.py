"""Seeded random states shared by the tests (imported as `helpers`; conftest modules are not importable)."""

from __future__ import annotations

import numpy as np

import latentctl


def random_configurations(robot: latentctl.Robot, n: int, seed: int, spread: float = np.pi) -> np.ndarray:
    """n joint configurations (n, nq): uniform within +-spread of standing, clipped to the URDF limits."""
    rng = np.random.default_rng(seed)
    q = robot.standing + rng.uniform(-spread, spread, size=(n, robot.nq))
    return np.clip(q, robot.lower_limits, robot.upper_limits)


def random_gravity(n: int, seed: int, max_tilt: float = 0.5) -> np.ndarray:
    """n gravity vectors (n, 3) of norm 9.81 for base roll/pitch within +-max_tilt rad."""
    rng = np.random.default_rng(seed)
    roll, pitch = rng.uniform(-max_tilt, max_tilt, size=(2, n))
    g = np.stack([9.81 * np.sin(pitch), -9.81 * np.sin(roll) * np.cos(pitch), -9.81 * np.cos(roll) * np.cos(pitch)], axis=1)
    return g


def random_static_states(robot: latentctl.Robot, n: int, seed: int, spread: float = 0.25, max_tilt: float = 0.3,
                         three_contact_fraction: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n static states: q (n, nq) around standing, g_b (n, 3) for roll/pitch within +-max_tilt, and contacts
    (n, 4) with all four feet down or (with probability three_contact_fraction) one random foot lifted."""
    rng = np.random.default_rng(seed)
    q = robot.standing + rng.uniform(-spread, spread, size=(n, robot.nq))
    g = random_gravity(n, seed + 1, max_tilt)
    contacts = np.ones((n, 4), dtype=bool)
    lifted = rng.random(n) < three_contact_fraction
    contacts[np.flatnonzero(lifted), rng.integers(0, 4, size=lifted.sum())] = False
    return q, g, contacts


def random_dynamic_states(robot: latentctl.Robot, n: int, seed: int, **static: float
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """n moving states (q, g_b, contacts as random_static_states; v, a (n, 6 + nq)): each state's motion is a
    random direction scaled by a random fraction of the issue's bounds (|qd| <= 5 rad/s, |qdd| <= 50 rad/s^2,
    base velocities <= 1 m/s and rad/s, base accelerations <= 10 m/s^2 and rad/s^2), so that both labels and
    every size of motion are represented."""
    q, g, contacts = random_static_states(robot, n, seed, **static)
    rng = np.random.default_rng(seed + 2)
    nq = robot.nq
    v_max = np.r_[np.full(6, 1.0), np.full(nq, 5.0)]
    a_max = np.r_[np.full(6, 10.0), np.full(nq, 50.0)]
    scale = rng.uniform(0.0, 1.0, (n, 1)) ** 2   # most states mildly moving, a few at the bounds
    v = rng.uniform(-1, 1, (n, 6 + nq)) * v_max * scale
    a = rng.uniform(-1, 1, (n, 6 + nq)) * a_max * scale
    return q, g, contacts, v, a
