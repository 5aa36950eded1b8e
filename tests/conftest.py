"""Shared fixtures: the two bundled robots, their Pinocchio references and seeded random states."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
os.environ.setdefault("MUJOCO_GL", "egl")  # before any test imports MuJoCo: offscreen rendering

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
