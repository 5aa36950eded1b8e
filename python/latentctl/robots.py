"""Robot loading: the bundled quadrupeds (PyPI ``example-robot-data``: ANYmal B and C, Solo12, Unitree A1 and
Go1, HyQ) or a user's own URDF, with or without an SRDF.

``load_robot`` returns a :class:`Robot`, the C++ :class:`latentctl.RobotModel` (kinematics in the base
frame) plus what only Python provides: where the files are, each robot's own leg names mapped onto
latentctl's leg order, and self-collision checking with Pinocchio and coal (SRDF-disabled pairs removed).
"""

from __future__ import annotations

import functools
import importlib.metadata
import os
import re
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from latentctl import _core

#: latentctl's leg order: left front, left hind, right front, right hind (every (4, ...) array of feet)
LEG_NAMES: tuple[str, ...] = ("LF", "LH", "RF", "RH")
DEFAULT_FEET: tuple[str, ...] = ("LF_FOOT", "LH_FOOT", "RF_FOOT", "RH_FOOT")


@dataclass(frozen=True)
class RobotSpec:
    """A bundled robot: its files, relative to example-robot-data's ``robots/`` directory, and the facts its
    URDF does not hold."""

    urdf: str
    srdf: str
    #: [N m] the actuators' peak torque where the URDF's effort limits are placeholders (None: the URDF's)
    effort: float | None = None
    #: latentctl's joint-limit profile for ANYmal (joint_limit_profile); other robots keep their URDF limits
    anymal_profile: bool = False


ROBOTS: dict[str, RobotSpec] = {
    "anymal_b": RobotSpec("anymal_b_simple_description/robots/anymal.urdf", "anymal_b_simple_description/srdf/anymal.srdf",
                          anymal_profile=True),
    "anymal_c": RobotSpec("anymal_c_simple_description/urdf/anymal.urdf", "anymal_c_simple_description/srdf/anymal.srdf",
                          anymal_profile=True),
    # Solo12's URDF gives every joint 1000 N m; its ODRI actuators peak at 2.7 N m (0.025 N m/A x 12 A x 9:1)
    "solo12": RobotSpec("solo_description/robots/solo12.urdf", "solo_description/srdf/solo.srdf", effort=2.7),
    "a1": RobotSpec("a1_description/urdf/a1.urdf", "a1_description/srdf/a1.srdf"),
    "go1": RobotSpec("go1_description/urdf/go1.urdf", "go1_description/srdf/go1.srdf"),
    "hyq": RobotSpec("hyq_description/robots/hyq_no_sensors.urdf", "hyq_description/srdf/hyq.srdf"),
}


def leg_of(prefix: str) -> str | None:
    """latentctl's leg (LF, LH, RF, RH) of a two-letter leg prefix in any of the usual namings: LF/LH/RF/RH
    (ANYmal), lf/lh/rf/rh (HyQ), FL/HL/FR/HR (Solo), FL/RL/FR/RR (Unitree), with B (back) for hind too.
    None when `prefix` names no leg."""
    p = prefix.upper()
    if len(p) != 2:
        return None
    if "L" in p:
        side, other = "L", p.replace("L", "", 1)
    elif p == "RR":  # rear right
        side, other = "R", "R"
    elif "R" in p:
        side, other = "R", p.replace("R", "", 1)
    else:
        return None
    end = {"F": "F", "H": "H", "R": "H", "B": "H"}.get(other)
    return None if end is None else side + end


def _root_link(urdf_path: str | os.PathLike) -> str:
    """The name of the URDF's root link (no joint has it as child)."""
    root = ET.parse(urdf_path).getroot()
    children = {c.get("link") for c in root.iter("child")}
    roots = [e.get("name") for e in root.iter("link") if e.get("name") not in children]
    return roots[0] if len(roots) == 1 else "base"  # the core names the ambiguity itself


def find_feet(urdf_path: str | os.PathLike) -> dict[str, str]:
    """The foot links of a URDF by latentctl's leg: {"LF": link, "LH": ..., "RF": ..., "RH": ...}, from the
    links whose name contains "foot" (any case) and starts with a leg prefix (`leg_of`), like FL_foot or
    lf_foot. Raises ValueError, listing what was found, unless exactly one foot per leg is."""
    links = [e.get("name", "") for e in ET.parse(urdf_path).getroot().iter("link")]
    feet = [n for n in links if "foot" in n.lower()]
    by_leg: dict[str, list[str]] = {}
    for name in feet:
        leg = leg_of(re.split(r"[_\-.]", name)[0])
        if leg is not None:
            by_leg.setdefault(leg, []).append(name)
    if sorted(by_leg) != sorted(LEG_NAMES) or any(len(v) != 1 for v in by_leg.values()):
        raise ValueError(f"cannot tell the four feet of '{urdf_path}' by their names: foot links found {feet or 'none'}"
                         f" (by leg: {by_leg}); expected one link per leg named like LF_FOOT, FL_foot or lf_foot "
                         "(legs LF, LH, RF, RH; F/H/R/B for front/hind/rear/back): pass feet=[LF, LH, RF, RH] "
                         "link names")
    return {leg: by_leg[leg][0] for leg in LEG_NAMES}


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
    """A :class:`latentctl.RobotModel` that remembers its files, knows its own leg names, and can check
    self-collisions.

    Attributes:
        urdf_path: the URDF it was parsed from.
        srdf_path: the SRDF (reference configurations, disabled collision pairs), or None.
        leg_names: the robot's own name of each of latentctl's legs (LF, LH, RF, RH), e.g. ("FL", "RL", "FR",
            "RR") for a Unitree: the prefix of its foot link.
        limits_source: where the position limits come from: "urdf" or "profile".
    """

    def __init__(self, urdf_path: str | os.PathLike, srdf_path: str | os.PathLike | None = None,
                 feet: Sequence[str] | None = None, package_dirs: Sequence[str] = (),
                 standing: np.ndarray | Mapping[str, float] | None = None) -> None:
        urdf_path = Path(urdf_path)
        if not urdf_path.is_file():
            raise ValueError(f"URDF file not found: '{urdf_path}'")
        if srdf_path is not None and not Path(srdf_path).is_file():
            raise ValueError(f"SRDF file not found: '{srdf_path}'")
        feet = tuple(find_feet(urdf_path).values()) if feet is None else tuple(feet)
        if len(feet) != 4:
            raise ValueError(f"expected 4 foot link names (LF, LH, RF, RH), got {len(feet)}: {feet}")
        # a foot whose name says its leg must be in that leg's place (FL, FR, RL, RR is a Unitree's own order)
        named = [leg_of(re.split(r"[_\-.]", f)[0]) for f in feet]
        if any(leg is not None and leg != ours for leg, ours in zip(named, LEG_NAMES)):
            by_leg = dict(zip(named, feet))
            hint = f" ({[by_leg[leg] for leg in LEG_NAMES]})" if set(by_leg) == set(LEG_NAMES) else ""
            raise ValueError(f"feet must be given in latentctl's leg order LF, LH, RF, RH: {list(feet)} name the "
                             f"legs {named}; reorder them{hint}")
        super().__init__(str(urdf_path), list(feet), "" if srdf_path is None else str(srdf_path))
        self.urdf_path = urdf_path
        self.srdf_path = None if srdf_path is None else Path(srdf_path)
        self.package_dirs = list(package_dirs)
        self.leg_names = tuple(re.split(r"[_\-.]", f)[0] for f in feet)
        self.base_link = _root_link(urdf_path)  #: the URDF's root link, whose frame is the base frame
        self.limits_source = "urdf"
        self.effort_override: np.ndarray | None = None  #: (nq,) [N m] replaces the URDF's placeholder efforts
        self._collision = None
        if standing is not None:
            self.add_reference_configuration("standing", self._joint_vector(standing, "standing"))

    def _joint_vector(self, values: np.ndarray | Mapping[str, float], what: str) -> np.ndarray:
        """(nq,) joint angles from an array in the model's joint order or a {joint name: angle} mapping."""
        if isinstance(values, Mapping):
            unknown = sorted(set(values) - set(self.joint_names))
            missing = [j for j in self.joint_names if j not in values]
            if unknown or missing:
                raise ValueError(f"{what}: unknown joints {unknown}, missing joints {missing}; the model's joints: "
                                 f"{list(self.joint_names)}")
            return np.array([float(values[j]) for j in self.joint_names])
        return np.asarray(values, dtype=float)  # shape and values checked by the core

    def __repr__(self) -> str:
        return f"Robot('{self.name}', nq={self.nq}, mass={self.total_mass:.4f} kg, urdf='{self.urdf_path}')"

    @property
    def standing(self) -> np.ndarray:
        """The standing configuration (nq,) [rad]: the SRDF's, or the one given to the constructor."""
        try:
            return self.reference_configuration("standing")
        except ValueError as e:
            raise ValueError(f"{self.urdf_path.name}: {e}; give an SRDF with a 'standing' group_state, or "
                             "load_robot(..., standing=(nq,) joint angles [rad] or {joint name: angle}) "
                             "(--standing=A,B,... on the command line)") from None

    @property
    def effort_limits(self) -> np.ndarray:
        """(nq,) [N m]: the URDF's effort limits, or the actuators' peak torques where the URDF's are
        placeholders (RobotSpec.effort; Solo12)."""
        return super().effort_limits if self.effort_override is None else self.effort_override.copy()

    @property
    def default_torque_limit(self) -> float:
        """The oracle's |tau| limit for this robot unless told otherwise [N m] (`default_torque_limit`): what
        the oracle uses when it is given no limit."""
        return default_torque_limit(self)

    @property
    def leg_mapping(self) -> dict[str, str]:
        """latentctl's leg -> the robot's own leg name, in latentctl's order (LF, LH, RF, RH)."""
        return dict(zip(LEG_NAMES, self.leg_names))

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
               feet: Sequence[str] | None = None, limits: str = "profile",
               standing: np.ndarray | Mapping[str, float] | None = None) -> Robot:
    """Load a bundled robot by name (:func:`available_robots`) or a URDF by path.

    Args:
        robot: a name from :func:`available_robots`, or the path of a ``.urdf`` file.
        srdf_path: SRDF for a user URDF (reference configurations, disabled collision pairs). Without one,
            give `standing`; self-collision then leaves out the pairs of adjacent links and those touching
            at the standing pose.
        feet: the four foot link names in LF, LH, RF, RH order (default: found by name, `find_feet`).
        limits: ``"profile"`` (ANYmal: :func:`joint_limit_profile`; other robots keep their URDF limits) or
            ``"urdf"`` (the file's limits; always the case for a user URDF).
        standing: the standing configuration of a robot without an SRDF: (nq,) [rad] in the model's joint
            order, or {joint name: angle}.
    Raises:
        ValueError: unknown robot name (the message lists the available ones), missing files, feet that cannot
            be found (the message lists the foot links it saw), no standing configuration.
    """
    if limits not in ("profile", "urdf"):
        raise ValueError(f"limits must be 'profile' or 'urdf', got '{limits}'")
    name = os.fspath(robot)
    if name in ROBOTS:
        spec = ROBOTS[name]
        root = robot_data_dir()
        model = Robot(root / spec.urdf, root / spec.srdf if srdf_path is None else srdf_path, feet, package_dirs(),
                      standing)
        if spec.effort is not None:
            model.effort_override = np.full(model.nq, spec.effort)
        if limits == "profile" and spec.anymal_profile:
            model.set_position_limits(*joint_limit_profile(model))
            model.limits_source = "profile"
        return model
    if name.endswith(".urdf") or Path(name).is_file():
        return Robot(name, srdf_path, feet, standing=standing)
    raise ValueError(f"unknown robot '{name}'; available: {', '.join(available_robots())}, or a path to a .urdf file")


#: The default oracle torque limit is this fraction of a robot's smallest effort limit (ANYmal B: 0.5 x 80 =
#: the paper's 40 N m)
TORQUE_FRACTION = 0.5


def default_torque_limit(robot: Robot) -> float:
    """The oracle's default |tau| limit for `robot` [N m]: TORQUE_FRACTION of its smallest effort limit."""
    return TORQUE_FRACTION * float(np.min(robot.effort_limits))


def size_of(robot: Robot) -> dict[str, float]:
    """A robot's size at standing: "x" half the feet's fore-aft spread [m], "y" half their lateral spread [m],
    "z" the standing height of the base above the feet [m], "effort" the smallest effort limit [N m]."""
    feet = robot.foot_positions(robot.standing)
    return {"x": float(np.ptp(feet[:, 0]) / 2), "y": float(np.ptp(feet[:, 1]) / 2), "z": float(-feet[:, 2].mean()),
            "effort": float(np.min(robot.effort_limits))}


@functools.lru_cache(maxsize=1)
def _reference_size() -> dict[str, float]:
    return size_of(load_robot("anymal_b"))


def relative_size(robot: Robot) -> dict[str, float]:
    """`size_of(robot)` relative to ANYmal B's, the robot the paper's parameters are for: exactly 1 for every
    factor of ANYmal B. Dataset parameters, PD gains and the fall height scale by these."""
    ours, ref = size_of(robot), _reference_size()
    return {k: ours[k] / ref[k] for k in ours}


@functools.lru_cache(maxsize=None)
def scale_factors(robot: str, srdf_path: str | None = None, feet: tuple[str, ...] | None = None,
                  standing: tuple[float, ...] | None = None) -> dict[str, float]:
    """`relative_size` of the robot `load_robot(robot, srdf_path, feet, standing=standing)` (cached)."""
    return relative_size(load_robot(robot, srdf_path, feet, standing=None if standing is None else np.array(standing)))


def describe_robot(robot: Robot, friction: float = 0.5, torque_limit: float | None = None) -> str:
    """The model facts of `robot` as text (`latentctl info`): mass, joints with their limits, standing pose and
    gravity torques, feet and CoM at standing [m, base frame], self-collision, and the oracle's verdict at
    standing with all feet down and with each foot lifted (friction μ, |τ| <= torque_limit [N m]; None: the
    robot's `default_torque_limit`)."""
    from latentctl.constants import G_WORLD

    torque_limit = default_torque_limit(robot) if torque_limit is None else torque_limit
    q = robot.standing
    feet = robot.foot_positions(q)
    com = robot.center_of_mass(q)
    tau = robot.gravity_torques(q, G_WORLD)
    effort = "the URDF" if robot.effort_override is None else "the actuators' peak (the URDF's are placeholders)"
    lines = [f"robot      {robot.urdf_path}",
             f"mass       {robot.total_mass:.4f} kg (base {robot.base_mass:.4f} kg), {robot.nq} joints; "
             f"position limits from the {robot.limits_source}, efforts from {effort}",
             f"{'joint':14s} {'lower':>8s} {'upper':>8s} {'effort':>8s} {'vel':>7s} {'standing':>9s} {'G(q)':>8s}"]
    lines += [f"{name:14s} {robot.lower_limits[j]:8.3f} {robot.upper_limits[j]:8.3f} {robot.effort_limits[j]:8.1f} "
              f"{robot.velocity_limits[j]:7.2f} {q[j]:9.3f} {tau[j]:8.3f}" for j, name in enumerate(robot.joint_names)]
    lines.append("legs: latentctl's order <- the robot's names: " +
                 ", ".join(f"{ours} <- {theirs}" for ours, theirs in robot.leg_mapping.items()))
    lines.append("feet at standing, base frame [m]:")
    lines += [f"  {leg} {name:10s} {p[0]:+.4f} {p[1]:+.4f} {p[2]:+.4f}"
              for leg, name, p in zip(LEG_NAMES, robot.foot_names, feet)]
    lines.append(f"CoM at standing, base frame [m]: {com[0]:+.4f} {com[1]:+.4f} {com[2]:+.4f}")
    lines.append(f"standing base height {-feet[:, 2].mean():.4f} m; self-collision at standing: "
                 f"{bool(robot.self_collision(q))} ({robot.collision.num_pairs} pairs checked; left out: "
                 f"{robot.collision.exclusions})")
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
