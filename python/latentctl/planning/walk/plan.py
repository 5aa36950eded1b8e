"""The plan of a walk, before any optimisation: its parameters (WalkConfig) and what each window of one
stance transition asks for (plan_window), derived from the gait alone."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from latentctl import gait
from latentctl.constants import RATE_HZ

if TYPE_CHECKING:
    import latentctl


@dataclass(frozen=True)
class WalkConfig:
    """Parameters of one walking optimisation. The paper's: horizon 400, alpha 2e-4, lambda0 = lambda1 =
    100; the executability weights (0: off) and the rest were chosen on the trajectory itself
    (docs/walking.md)."""

    cycles: int = 2
    horizon: int = 400               #: new samples per window (one stance transition) at 200 Hz
    iterations: int = 300            #: gradient steps per window (2000: further, but the feet slide; docs/walking.md)
    alpha: float = 2e-4              #: step size
    lambda_stability: float = 100.0  #: lambda0
    lambda_stance: float = 100.0     #: lambda1
    smooth_weight: float = 100.0     #: multiplies |dq|^2 + |ddq|^2 (the paper: 1)
    speed_weight: float = 1e4        #: [sample^2/rad^2] hinge on joint speeds above `max_speed` (0: off)
    max_speed: float = 3.0           #: [rad/s] well below the judge's 12 rad/s: no lurch at window starts
    delta_decoding: bool = True      #: x_t = x_standing + dec(z_t) - dec(z_0): the walk starts exactly at standing
    contact_projection: bool = False  #: make the decoded trajectory contact-consistent by IK (project_contacts)
    contact: str = "project"         #: 'project': contact-consistent decoding inside the optimisation; 'free'
    base_motion: str = "translate"   #: with 'project': 'translate', 'yaw' (and translate) or 'tilt' (yaw, tilt by g_b)
    swing_weight: float = 0.0        #: [1/m^2] swing-foot height tracks clearance * sin(pi u), both ways ('project')
    support_weight: float | None = None  #: [1/m^2] CoM inside the shrunk support polygon (0: off); None:
                                         #: ANYmal B's 3e4 scaled to the robot (for_robot)
    support_margin: float | None = None  #: [m] distance the CoM keeps from the support polygon's edges; None:
                                         #: ANYmal B's 0.03 scaled to the robot (for_robot)
    shift_fraction: float = 0.4      #: of a lift-off window, to move the CoM over the coming support triangle
    contact_weight: float = 0.0      #: [1/m^2] contact feet rigid and level (ablation: 3e5)
    clearance_weight: float = 0.0    #: [1/m^2] swing-foot clearance (ablation: 3e4)
    clearance: float | None = None   #: [m] peak swing-foot height (clearance term; the least in the projection);
                                     #: None: ANYmal B's 0.06 scaled to the robot (for_robot)
    oracle_weight: float = 0.0       #: [1/m^2] the oracle's feasible-region margin of every planned pose kept above
    oracle_margin: float = 0.02      #: [m] ... this, with the core's exact gradient (planning/oracle_grad.py)
    swing_path: str = "step"         #: with 'project': 'step', the gait's step through the world, or 'decoded' legs
    hold_height: bool = False        #: with swing_path 'step': each window brings the base's height over the held
                                     #: feet back to the standing pose's (the closed loop's default)
    step_length: float | None = None  #: [m] the step of swing_path 'step'; None: the dataset's L
    gait: str = "crawl"              #: the gait walked: one whose stances alternate all feet down and one foot
                                     #: swinging (the crawl; dynamic gaits are tracked by latentctl locomote)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.cycles <= 0 or self.horizon < 4 or self.iterations < 0:
            raise ValueError("cycles must be positive, horizon at least 4 and iterations nonnegative")
        if not self.alpha > 0:
            raise ValueError("alpha must be positive")
        # every loss weight (a new term's field included) and the terms' other nonnegative parameters
        weights = [f.name for f in dataclasses.fields(self) if f.name.endswith("_weight")]
        for name in weights + ["max_speed", "lambda_stability", "lambda_stance", "support_margin", "clearance",
                               "oracle_margin"]:
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value >= 0):   # None: scaled (for_robot)
                raise ValueError(f"{name} must be finite and nonnegative")
        if not 0 < self.shift_fraction <= 0.5:
            raise ValueError("shift_fraction must lie in (0, 0.5]")
        if self.contact not in ("project", "free"):
            raise ValueError(f"contact must be 'project' or 'free', got '{self.contact}'")
        if self.base_motion not in ("translate", "yaw", "tilt"):
            raise ValueError(f"base_motion must be 'translate', 'yaw' or 'tilt', got '{self.base_motion}'")
        if self.step_length is not None and not (np.isfinite(self.step_length) and self.step_length > 0):
            raise ValueError(f"step_length must be positive [m] (or None: the dataset's), got {self.step_length}")
        if self.swing_path not in ("decoded", "step"):
            raise ValueError(f"swing_path must be 'decoded' or 'step', got '{self.swing_path}'")
        if self.hold_height and not self.stepped:
            raise ValueError("hold_height needs contact 'project' and swing_path 'step'")
        if self.gait not in gait.GAITS:
            raise ValueError(f"unknown gait '{self.gait}'; known: {', '.join(gait.GAITS)}")
        schedule = self.schedule
        if not schedule.alternating or any(len(schedule.swing_feet(s)) != 1 for s in range(1, schedule.num_stances, 2)):
            raise ValueError(f"gait '{self.gait}': the quasi-static walk plans gaits whose stances alternate all feet "
                             f"down and one foot swinging (the crawl)")
        if self.contact == "project" and self.contact_projection:
            raise ValueError("contact 'project' (the default) already keeps the feet in place; drop contact_projection, "
                             "or use it with contact 'free'")

    @property
    def schedule(self) -> gait.Gait:
        """The gait walked, at this config's pace: one stance transition per window of `horizon` samples."""
        stances = gait.GAITS[self.gait]().num_stances
        return gait.gait_from_name(self.gait, cycle=stances * self.horizon / RATE_HZ)

    @property
    def windows(self) -> int:
        """Windows (stance transitions) in the walk: the gait's stances times the cycles."""
        return self.schedule.num_stances * self.cycles

    @property
    def stepped(self) -> bool:
        """Whether the swing foot takes the gait's step: swing_path 'step' with contact-consistent decoding."""
        return self.swing_path == "step" and self.contact == "project"

    @property
    def resolved(self) -> bool:
        """Whether every robot-scaled field has its value (for_robot)."""
        return all(getattr(self, name) is not None for name in ROBOT_SCALED)

    def for_robot(self, robot: "latentctl.Robot") -> "WalkConfig":
        """This config with the fields left at None set to ANYmal B's values scaled to `robot` (ROBOT_SCALED):
        exactly ANYmal B's for ANYmal B."""
        from latentctl.robots import relative_size

        size = relative_size(robot)
        planar = min(size["x"], size["y"])   # the support polygon's smaller extent, relative to ANYmal B's
        factors = {"support_margin": planar, "support_weight": planar ** -4, "clearance": size["z"]}
        return dataclasses.replace(self, **{name: value * factors[name] for name, value in ROBOT_SCALED.items()
                                            if getattr(self, name) is None})


#: ANYmal B's values of the walk's robot-scaled fields. The margin scales with the support polygon's size
#: and the clearance with the standing height. The support weight scales as size^-4: measured on A1 (size 0.49),
#: size^-2, which keeps the term's gradient against the unitless heads', left the CoM 1.5 mm outside the
#: support triangle after a lift-off and the closed loop fell; size^-4 kept it inside and A1 walked
#: (docs/robots.md).
ROBOT_SCALED: dict[str, float] = {"support_margin": 0.03, "support_weight": 3e4, "clearance": 0.06}


@dataclass
class WindowPlan:
    """What one window asks for, per new sample (horizon,): stance target (H, 4), planned stance index and
    contacts (H, 4), the support polygon's feet (H, 4) and weight, the swing foot (-1: none) and its
    clearance [m], the constant-contact segments' first samples (window-relative), and the step length L [m]
    (the config's, else the dataset's)."""

    start: int
    end: int
    target: np.ndarray
    stance: np.ndarray
    contacts: np.ndarray
    support_feet: np.ndarray
    support_weight: np.ndarray
    swing_foot: int
    clearance: np.ndarray
    segments: list[int]
    step_length: float
    lift_off: bool      #: whether the window's switch lifts the swing foot (else it lands there)


def plan_window(start: int, horizon: int, config: WalkConfig, step_length: float) -> WindowPlan:
    """The plan of the window from stance `start` of the config's gait to the next one; `step_length` [m] is
    L of the nominal footholds (config.step_length when given, else the dataset's). `config` must be resolved
    (WalkConfig.for_robot)."""
    if not config.resolved:
        raise ValueError("plan_window: the config's robot-scaled fields are unset; use WalkConfig.for_robot(robot)")
    walked = config.schedule
    end = (start + 1) % walked.num_stances
    r = np.arange(1, horizon + 1) / horizon                  # ramp over the new samples, 1/H .. 1
    target = (1 - r)[:, None] * walked.stance_label(start) + r[:, None] * walked.stance_label(end)
    second = r >= 0.5                                        # the planned stance switches halfway
    stance = np.where(second, end, start)
    contacts = np.stack([walked.contacts(int(s)) for s in stance])
    lift_off = walked.is_swing_stance(end)
    foot = walked.swing_foot(end if lift_off else start)
    triangle = np.ones(4, dtype=bool)
    triangle[foot] = False
    support_feet = np.tile(triangle, (horizon, 1))
    weight = np.ones(horizon)
    clearance = np.zeros(horizon)
    if lift_off:   # lift-off window: shift the CoM over the triangle first, then lift
        weight = np.where(second, 1.0, np.minimum(1.0, r / config.shift_fraction))
        clearance = np.where(second, config.clearance * np.sin(np.pi * (r - 0.5)), 0.0)
    else:                           # touch-down window: on three feet, then on four
        support_feet[second] = True
        clearance = np.where(second, 0.0, config.clearance * np.sin(np.pi * (r + 0.5)))
    segments = [0, int(np.argmax(second))]
    L = config.step_length if config.step_length is not None else float(step_length)
    return WindowPlan(start, end, target, stance, contacts, support_feet, weight, foot, clearance, segments, L,
                      lift_off)


def plan_walk(config: WalkConfig, step_length: float) -> list[WindowPlan]:
    """The plans of every window of a walk (config.windows), from stance 0 of the config's gait."""
    stances = config.schedule.num_stances
    return [plan_window(w % stances, config.horizon, config, step_length) for w in range(config.windows)]


__all__ = ["ROBOT_SCALED", "WalkConfig", "WindowPlan", "plan_walk", "plan_window"]
