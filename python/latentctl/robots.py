"""Robot loading: the bundled ANYmal descriptions (PyPI ``example-robot-data``) or a user's own URDF.

``load_robot`` returns a :class:`Robot`, the C++ :class:`latentctl.RobotModel` (kinematics in the base
frame) plus what only Python provides: where the files are, and self-collision checking with Pinocchio and
coal (SRDF-disabled pairs removed).
"""

from __future__ import annotations

import functools
import importlib.metadata
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from latentctl import _core

DEFAULT_FEET: tuple[str, ...] = ("LF_FOOT", "LH_FOOT", "RF_FOOT", "RH_FOOT")
LEG_NAMES: tuple[str, ...] = ("LF", "LH", "RF", "RH")


@dataclass(frozen=True)
class RobotSpec:
    """Where a bundled robot's files live, relative to example-robot-data's ``robots/`` directory."""

    urdf: str
    srdf: str
    feet: tuple[str, ...] = DEFAULT_FEET


ROBOTS: dict[str, RobotSpec] = {
    "anymal_b": RobotSpec("anymal_b_simple_description/robots/anymal.urdf", "anymal_b_simple_description/srdf/anymal.srdf"),
    "anymal_c": RobotSpec("anymal_c_simple_description/urdf/anymal.urdf", "anymal_c_simple_description/srdf/anymal.srdf"),
}


def joint_limit_profile(robot: "Robot") -> tuple[np.ndarray, np.ndarray]:
    """latentctl's joint position limits for ANYmal (lower, upper), (nq,) each [rad].

    ANYmal B's URDF limits (+-9.42 rad) are placeholders. The profile takes
    - the hip abduction (HAA) range from ANYmal C's URDF (example-robot-data, anymal_c_simple_description):
      LF/LH -0.72..0.49 rad, RF/RH -0.49..0.72 rad;
    - knees that do not cross straight: the sign of each KFE at the SRDF's standing configuration is kept
      (front knees <= 0, hind knees >= 0 for ANYmal's X stance);
    - otherwise the URDF's own limits.
    """
    lower, upper = robot.lower_limits.copy(), robot.upper_limits.copy()
    standing = robot.standing
    for j, name in enumerate(robot.joint_names):
        leg, joint = name.split("_", 1)
        if joint == "HAA":
            lo, up = (-0.72, 0.49) if leg.startswith("L") else (-0.49, 0.72)
            lower[j], upper[j] = max(lower[j], lo), min(upper[j], up)
        elif joint == "KFE":
            if standing[j] < 0:
                upper[j] = min(upper[j], 0.0)
            else:
                lower[j] = max(lower[j], 0.0)
    return lower, upper


def available_robots() -> list[str]:
    """Names accepted by :func:`load_robot`."""
    return sorted(ROBOTS)


@functools.lru_cache(maxsize=None)
def robot_data_dir() -> Path:
    """The ``robots/`` directory of the installed ``example-robot-data`` (it ships files, no module).

    ``LATENTCTL_ROBOT_DATA`` overrides the search. Raises FileNotFoundError when it cannot be found.
    """
    env = os.environ.get("LATENTCTL_ROBOT_DATA")
    candidates: list[Path] = [Path(env)] if env else []
    rel = Path("cmeel.prefix/share/example-robot-data/robots")
    try:
        candidates.append(Path(str(importlib.metadata.distribution("example-robot-data").locate_file(rel))))
    except importlib.metadata.PackageNotFoundError:
        pass
    candidates += [Path(p) / rel for p in sys.path if p]
    for c in candidates:
        if (c / ROBOTS["anymal_b"].urdf).is_file():
            return c.resolve()
    raise FileNotFoundError(
        "example-robot-data not found: `pip install example-robot-data` or set LATENTCTL_ROBOT_DATA to its robots/ directory"
    )


def package_dirs() -> list[str]:
    """Directories that resolve ``package://example-robot-data/...`` URIs (for Pinocchio mesh loading)."""
    return [str(robot_data_dir().parent.parent)]


class Robot(_core.RobotModel):
    """A :class:`latentctl.RobotModel` that remembers its files and can check self-collisions.

    Attributes:
        urdf_path: the URDF it was parsed from.
        srdf_path: the SRDF (reference configurations, disabled collision pairs), or None.
    """

    def __init__(self, urdf_path: str | os.PathLike, srdf_path: str | os.PathLike | None = None,
                 feet: Sequence[str] = DEFAULT_FEET, package_dirs: Sequence[str] = ()) -> None:
        urdf_path = Path(urdf_path)
        if not urdf_path.is_file():
            raise ValueError(f"URDF file not found: '{urdf_path}'")
        if srdf_path is not None and not Path(srdf_path).is_file():
            raise ValueError(f"SRDF file not found: '{srdf_path}'")
        feet = tuple(feet)
        if len(feet) != 4:
            raise ValueError(f"expected 4 foot link names (LF, LH, RF, RH), got {len(feet)}: {feet}")
        super().__init__(str(urdf_path), list(feet), "" if srdf_path is None else str(srdf_path))
        self.urdf_path = urdf_path
        self.srdf_path = None if srdf_path is None else Path(srdf_path)
        self.package_dirs = list(package_dirs)
        self.limits_source = "urdf"  #: where the position limits come from: "urdf" or "profile"
        self._collision = None

    def __repr__(self) -> str:
        return f"Robot('{self.name}', nq={self.nq}, mass={self.total_mass:.4f} kg, urdf='{self.urdf_path}')"

    @property
    def standing(self) -> np.ndarray:
        """The SRDF's ``standing`` configuration (nq,) [rad]."""
        return self.reference_configuration("standing")

    @property
    def collision(self):
        """The Pinocchio/coal self-collision checker (built on first use)."""
        if self._collision is None:
            from latentctl.collision import SelfCollision

            self._collision = SelfCollision(self)
        return self._collision

    def self_collision(self, q: np.ndarray) -> np.ndarray | bool:
        """True where the configuration collides with itself: q (nq,) -> bool, (N, nq) -> (N,) bool."""
        return self.collision.check(q)


def load_robot(robot: str | os.PathLike = "anymal_b", srdf_path: str | os.PathLike | None = None,
               feet: Sequence[str] | None = None, limits: str = "profile") -> Robot:
    """Load a bundled robot by name (``anymal_b``, ``anymal_c``) or a URDF by path.

    Args:
        robot: a name from :func:`available_robots`, or the path of a ``.urdf`` file.
        srdf_path: SRDF for a user URDF (reference configurations, disabled collision pairs).
        feet: the four foot link names in LF, LH, RF, RH order (default ``*_FOOT``).
        limits: ``"profile"`` (bundled robots: :func:`joint_limit_profile`) or ``"urdf"`` (the file's limits;
            always the case for a user URDF).
    Raises:
        ValueError: unknown robot name (the message lists the available ones), missing files, unknown feet.
    """
    if limits not in ("profile", "urdf"):
        raise ValueError(f"limits must be 'profile' or 'urdf', got '{limits}'")
    name = os.fspath(robot)
    if name in ROBOTS:
        spec = ROBOTS[name]
        root = robot_data_dir()
        model = Robot(root / spec.urdf, root / spec.srdf if srdf_path is None else srdf_path,
                      spec.feet if feet is None else feet, package_dirs())
        model.limits_source = "urdf"
        if limits == "profile":
            model.set_position_limits(*joint_limit_profile(model))
            model.limits_source = "profile"
        return model
    if name.endswith(".urdf") or Path(name).is_file():
        return Robot(name, srdf_path, DEFAULT_FEET if feet is None else feet)
    raise ValueError(f"unknown robot '{name}'; available: {', '.join(available_robots())}, or a path to a .urdf file")


def describe_robot(robot: Robot, friction: float = 0.5, torque_limit: float = 40.0) -> str:
    """The model facts of `robot` as text (`latentctl info`): mass, joints with their limits, standing pose and
    gravity torques, feet and CoM at standing [m, base frame], self-collision, and the oracle's verdict at
    standing with all feet down and with each foot lifted (friction μ, |τ| <= torque_limit [N m])."""
    from latentctl.constants import G_WORLD

    q = robot.standing
    feet = robot.foot_positions(q)
    com = robot.center_of_mass(q)
    tau = robot.gravity_torques(q, G_WORLD)
    lines = [f"robot      {robot.urdf_path}",
             f"mass       {robot.total_mass:.4f} kg (base {robot.base_mass:.4f} kg), {robot.nq} joints",
             f"{'joint':8s} {'lower':>8s} {'upper':>8s} {'effort':>8s} {'vel':>7s} {'standing':>9s} {'G(q)':>8s}"]
    lines += [f"{name:8s} {robot.lower_limits[j]:8.3f} {robot.upper_limits[j]:8.3f} {robot.effort_limits[j]:8.1f} "
              f"{robot.velocity_limits[j]:7.2f} {q[j]:9.3f} {tau[j]:8.3f}" for j, name in enumerate(robot.joint_names)]
    lines.append("feet at standing, base frame [m]:")
    lines += [f"  {name:8s} {p[0]:+.4f} {p[1]:+.4f} {p[2]:+.4f}" for name, p in zip(robot.foot_names, feet)]
    lines.append(f"CoM at standing, base frame [m]: {com[0]:+.4f} {com[1]:+.4f} {com[2]:+.4f}")
    lines.append(f"standing base height {-feet[:, 2].mean():.4f} m; self-collision at standing: "
                 f"{bool(robot.self_collision(q))} ({robot.collision.num_pairs} pairs checked)")
    oracle = _core.StabilityOracle(robot, friction=friction, torque_limit=torque_limit)
    lines.append(f"static stability at standing (mu {oracle.friction}, |tau| <= {torque_limit} N m, "
                 f"{oracle.cone_edges}-edge pyramid):")
    for lifted in (None, 0, 1, 2, 3):
        contacts = np.ones(4, dtype=bool)
        if lifted is not None:
            contacts[lifted] = False
        r = oracle.check(q, G_WORLD, contacts, margin=True)
        stance = "all feet down" if lifted is None else f"{robot.foot_names[lifted]} lifted"
        normal = "  ".join(f"{f:6.1f}" for f in r["forces"][:, 2])
        lines.append(f"  {stance:16s} stable={str(r['stable']):5s} margin {r['margin'] * 1e3:+7.1f} mm  "
                     f"normal forces [N] {normal}  max |tau| {np.abs(r['torques']).max():5.1f} N m")
    return "\n".join(lines)
