"""Shared fixtures: the two bundled robots, their Pinocchio references and seeded random states."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import latentctl  # noqa: E402
from reference.pinocchio_ref import PinocchioReference  # noqa: E402

ROBOT_NAMES = ("anymal_b", "anymal_c")


@pytest.fixture(scope="session", params=ROBOT_NAMES)
def robot(request) -> latentctl.Robot:
    return latentctl.load_robot(request.param)


@pytest.fixture(scope="session")
def anymal_b() -> latentctl.Robot:
    return latentctl.load_robot("anymal_b")


@pytest.fixture(scope="session")
def pin_ref(robot) -> PinocchioReference:
    return PinocchioReference(robot.urdf_path, tuple(robot.foot_names))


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
