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
