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
