"""Parameters of dataset generation, with the defaults of docs/design-learning.md#dataset and the paper.

Every parameter is recorded in the dataset's metadata; flags and a config file (JSON or TOML, keys as the
field names) override them; a preset changes several at once.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from latentctl.fieldtypes import check_field_types

if TYPE_CHECKING:
    import latentctl


@dataclass(frozen=True)
class GenerationConfig:
    """Dataset generation parameters (units in brackets)."""

    robot: str = "anymal_b"                 #: a bundled robot's name, or the path of a URDF (stored absolute)
    n: int = 88_000                         #: accepted states in the dataset
    seed: int = 0                           #: seeds every random choice (per shard: SeedSequence([seed, shard]))
    test_size: int | None = None            #: test-split size; default round(0.2 n) (17,600 of 88,000)
    shard_size: int = 2_000                 #: states per shard (one unit of work, written atomically)
    # None: the paper's value for ANYmal B scaled to the robot (SCALED, robots.scale_factors)
    step_length: float | None = None        #: L [m] (ANYmal B: 0.12)
    com_range_x: float | None = None        #: CoM offset from the footholds' centroid, uniform +- [m] (ANYmal B: 0.12)
    com_range_y: float | None = None        #: lateral CoM offset, uniform +- [m] (ANYmal B: 0.10)
    swing_heights: tuple[float, ...] | None = None     #: swing-foot heights [m] (ANYmal B: 0, 0.04, 0.08, 0.12)
    base_height_range: tuple[float, float] | None = None  #: base height around standing [m] (ANYmal B: +-0.03)
    tilt_range: float = 0.1                 #: roll and pitch uniform +- [rad]
    friction: float = 0.5                   #: mu of the oracle
    torque_limit: float | None = None       #: |tau| limit of the oracle [N m] (half the smallest URDF effort: ANYmal B 40)
    cone_edges: int = 4                     #: edges of the friction pyramid inscribed in the cone
    com_iterations: int = 3                 #: fixed-point passes placing the CoM (it moves with q)
    preset: str = "paper"                   #: "paper", "actuation", "terrain" or "dynamic" (see PRESETS)
    step_height: float = 0.0                #: terrain: each foot's ground raised by uniform [0, step_height] [m]
    slope: float = 0.0                      #: terrain: each contact's surface tilted by up to this, any direction [rad]
    # a moving state (the `dynamic` preset): each component of v and a uniform +- its bound
    base_velocity: float = 0.0              #: dynamic: base linear [m/s] and angular [rad/s] velocity bound
    base_acceleration: float = 0.0          #: dynamic: base linear acceleration bound [m/s^2]
    base_angular_acceleration: float = 0.0  #: dynamic: base angular acceleration bound [rad/s^2]
    joint_velocity: float = 0.0             #: dynamic: joint rate bound [rad/s]
    joint_acceleration: float = 0.0         #: dynamic: joint acceleration bound [rad/s^2]
    # states along the reference controller's gaits (the `gait` preset; latentctl.experiments.gait_states): the bounds
    # above perturb their motion
    motion_source: str = "sampler"          #: "sampler" (poses drawn, motions uniform) or "gaits" (simulated runs)
    gait_seconds: float = 4.0               #: gaits: each shard's run [s]
    gait_speed: float = 1.2                 #: gaits: the trots' largest forward command [m/s]
    push_delta_v: float = 0.6               #: gaits: the pushes' largest change of the base's velocity [m/s]
    #: [m] moving states on two feet: the feet's contact patch resists a moment about their line up to this times
    #: the contact force (latentctl.support_line; 0: point feet, the strict oracle)
    patch_radius: float = 0.0
    # a user's URDF (absent from dataset.json when unset, so bundled robots keep their fingerprints)
    srdf: str | None = None                 #: a URDF's SRDF (standing pose, disabled collision pairs)
    feet: tuple[str, ...] | None = None     #: a URDF's foot links, LF, LH, RF, RH (None: found by name)
    standing: tuple[float, ...] | None = None  #: [rad] a URDF's standing pose without an SRDF, the model's joint order

    def __post_init__(self) -> None:
        if isinstance(self.standing, np.ndarray):
            object.__setattr__(self, "standing", tuple(float(v) for v in self.standing))
        check_field_types(self, "generation parameter")
        # files found again from anywhere: a user URDF and any SRDF are stored absolute
        if self.robot not in _bundled():
            object.__setattr__(self, "robot", str(Path(self.robot).absolute()))
        if self.srdf is not None:
            object.__setattr__(self, "srdf", str(Path(self.srdf).absolute()))
        if any(getattr(self, k) is None for k in SCALED):
            for key, value in scaled_to(self.robot_spec(), {k: v for k, (v, _) in SCALED.items()
                                                            if getattr(self, k) is None}).items():
                object.__setattr__(self, key, value)
        checks = [
            (self.n > 0, f"n must be positive, got {self.n}"),
            (self.shard_size > 0, f"shard_size must be positive, got {self.shard_size}"),
            (self.step_length >= 0, "step_length must be nonnegative [m]"),
            (self.com_range_x >= 0 and self.com_range_y >= 0, "CoM ranges must be nonnegative [m]"),
            (len(self.swing_heights) > 0 and min(self.swing_heights) >= 0, "swing_heights must be >= 0 [m]"),
            (self.base_height_range[0] <= self.base_height_range[1], "base_height_range must be (low, high)"),
            (self.tilt_range >= 0, "tilt_range must be nonnegative [rad]"),
            (self.friction > 0, f"friction must be positive, got {self.friction}"),
            (self.torque_limit >= 0, "torque_limit must be nonnegative [N m]"),
            (self.cone_edges >= 3, "cone_edges must be at least 3"),
            (self.com_iterations >= 1, "com_iterations must be at least 1"),
            (self.preset in PRESETS, f"unknown preset '{self.preset}'; known: {', '.join(PRESETS)}"),
            (self.test_size is None or 0 <= self.test_size <= self.n, "test_size must be in [0, n]"),
            (0.0 <= self.step_height <= 0.3, f"step_height must be in [0, 0.3] m, got {self.step_height}"),
            (0.0 <= self.slope <= 0.6, f"slope must be in [0, 0.6] rad, got {self.slope}"),
            *[(0.0 <= getattr(self, k) <= bound, f"{k} must be in [0, {bound}], got {getattr(self, k)}")
              for k, bound in DYNAMIC_BOUNDS.items()],
            (self.motion_source in ("sampler", "gaits"),
             f"motion_source must be 'sampler' or 'gaits', got '{self.motion_source}'"),
            (1.0 <= self.gait_seconds <= 60.0, f"gait_seconds must be in [1, 60] s, got {self.gait_seconds}"),
            (0.0 <= self.gait_speed <= 2.0, f"gait_speed must be in [0, 2] m/s, got {self.gait_speed}"),
            (0.0 <= self.push_delta_v <= 2.0, f"push_delta_v must be in [0, 2] m/s, got {self.push_delta_v}"),
            (0.0 <= self.patch_radius <= 0.05, f"patch_radius must be in [0, 0.05] m, got {self.patch_radius}"),
            (self.patch_radius == 0.0 or self.dynamic,
             "patch_radius applies to moving states only (a dynamic dataset: --preset dynamic or gait)"),
        ]
        for ok, message in checks:
            if not ok:
                raise ValueError(message)
        if self.num_shards > MAX_SHARDS:  # --n 10**20 hung after writing dataset.json
            raise ValueError(f"n / shard_size gives {self.num_shards} shards, at most {MAX_SHARDS} are supported: "
                             "raise shard_size")

    @property
    def num_test(self) -> int:
        return round(0.2 * self.n) if self.test_size is None else self.test_size

    @property
    def num_shards(self) -> int:
        return -(-self.n // self.shard_size)

    @property
    def terrain(self) -> bool:
        """Feet on uneven ground: the states carry per-contact surface normals and friction."""
        return is_terrain(dataclasses.asdict(self))

    @property
    def dynamic(self) -> bool:
        """Moving states: they carry a generalised velocity v and acceleration a, labelled by the dynamic oracle."""
        return is_dynamic(dataclasses.asdict(self))

    def robot_spec(self) -> dict[str, Any]:
        """The robot's loading arguments: `load_robot(**spec)` (`robot_from`)."""
        return robot_spec(dataclasses.asdict(self))

    def to_dict(self) -> dict[str, Any]:
        """The parameters, as dataset.json records them. The terrain and user-URDF fields appear only when set,
        so a flat dataset of a bundled robot keeps the fingerprint it had before they existed."""
        values = dataclasses.asdict(self)
        gaits = values["motion_source"] == "gaits"
        return {k: v for k, v in values.items() if not (k in TERRAIN_FIELDS + DYNAMIC_FIELDS and v == 0.0)
                and not (k in ROBOT_FILE_FIELDS and v is None) and (gaits or k not in GAIT_FIELDS)
                and not (k == "patch_radius" and v == 0.0)}

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "GenerationConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown generation parameter(s) {unknown}; known: {sorted(known)}")
        values = dict(values)
        for key in ("swing_heights", "base_height_range", "feet", "standing"):
            if isinstance(values.get(key), list):
                values[key] = tuple(values[key])
        return cls(**values)


#: The fields of uneven ground, absent from dataset.json (and the fingerprint) at their flat default 0
TERRAIN_FIELDS = ("step_height", "slope")
#: The fields of states along gaits, absent from dataset.json unless motion_source is "gaits"
GAIT_FIELDS = ("motion_source", "gait_seconds", "gait_speed", "push_delta_v")

#: The bounds of a moving state's motion (GenerationConfig), each absent from dataset.json (and the fingerprint) at
#: 0: a dataset at rest keeps its bytes. The upper end of each: a physical motion of a legged robot.
DYNAMIC_BOUNDS: dict[str, float] = {"base_velocity": 10.0, "base_acceleration": 50.0,
                                    "base_angular_acceleration": 100.0, "joint_velocity": 50.0,
                                    "joint_acceleration": 1000.0}
DYNAMIC_FIELDS = tuple(DYNAMIC_BOUNDS)


def is_terrain(config: dict[str, Any]) -> bool:
    """A generation config (GenerationConfig's dict or dataset.json's) of feet on uneven ground."""
    return any(config.get(k, 0.0) > 0.0 for k in TERRAIN_FIELDS)


def is_dynamic(config: dict[str, Any]) -> bool:
    """A generation config of moving states (the v and a columns)."""
    return config.get("motion_source") == "gaits" or any(config.get(k, 0.0) > 0.0 for k in DYNAMIC_FIELDS)


#: The fields of a user's URDF, absent from dataset.json (and the fingerprint) when unset
ROBOT_FILE_FIELDS = ("srdf", "feet", "standing")
#: The fields dataset.json may leave out (at their defaults): older datasets keep their files and fingerprints
OPTIONAL_FIELDS = TERRAIN_FIELDS + DYNAMIC_FIELDS + ROBOT_FILE_FIELDS + GAIT_FIELDS + ("patch_radius",)


def _bundled() -> dict:
    from latentctl.robots import ROBOTS

    return ROBOTS


def robot_spec(config: dict[str, Any]) -> dict[str, Any]:
    """`load_robot` keyword arguments from a generation config (a GenerationConfig's dict or dataset.json's);
    the paths of a user URDF and an SRDF absolute (one cache key per file, wherever it is named from)."""
    robot, srdf = config.get("robot", "anymal_b"), config.get("srdf")
    spec = {"robot": robot if robot in _bundled() else str(Path(robot).absolute()),
            "srdf_path": None if srdf is None else str(Path(srdf).absolute()), "feet": config.get("feet"),
            "standing": config.get("standing")}
    return {k: (tuple(v) if isinstance(v, (list, np.ndarray)) else v) for k, v in spec.items()}


def robot_from(config: dict[str, Any]) -> "latentctl.Robot":
    """The robot of a generation config (a GenerationConfig's dict or dataset.json's): one way to load it."""
    import latentctl

    return latentctl.load_robot(**robot_spec(config))

#: Shards are named shard-NNNNN.parquet
MAX_SHARDS = 100_000


#: The parameters that scale with the robot: the paper's value (for ANYmal B) and the size it scales with
#: (latentctl.robots.size_of): "x" the feet's fore-aft spread, "y" their lateral spread, "z" the standing
#: height, "effort" the smallest URDF effort limit. ANYmal B's factors are exactly 1: its datasets keep the
#: paper's numbers to the bit.
SCALED: dict[str, tuple[Any, str]] = {
    "step_length": (0.12, "x"),
    "com_range_x": (0.12, "x"),
    "com_range_y": (0.10, "y"),
    "swing_heights": ((0.0, 0.04, 0.08, 0.12), "z"),
    "base_height_range": ((-0.03, 0.03), "z"),
    "torque_limit": (40.0, "effort"),
    "step_height": (0.0, "z"),
    "patch_radius": (0.0, "z"),
}


def scaled_to(robot: str | dict[str, Any], anymal_b_values: dict[str, Any]) -> dict[str, Any]:
    """ANYmal B's values of SCALED parameters scaled to `robot` (a bundled name, or `robot_spec`'s arguments)."""
    from latentctl.robots import scale_factors

    spec = robot if isinstance(robot, dict) else {"robot": robot}
    factors = scale_factors(**{k: v for k, v in spec.items() if v is not None})

    def scale(value: Any, f: float) -> Any:
        return tuple(v * f for v in value) if isinstance(value, (tuple, list)) else value * f

    return {k: scale(v, factors[SCALED[k][1]]) for k, v in anymal_b_values.items()}


#: Presets, as ANYmal B's values (those in SCALED are scaled to the robot): the paper's setting, and the
#: actuation-bound setting of docs/design-learning.md#dataset (tau_max 20 N m, near the actuators' continuous
#: rating, and base heights down to -120 mm) under which the torque limits decide labels.
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "actuation": {"torque_limit": 20.0, "base_height_range": (-0.12, 0.03)},
    # uneven ground: footholds on steps up to 8 cm, each contact on a surface tilted by up to 30 degrees
    "terrain": {"step_height": 0.08, "slope": 0.5236},
    # moving states, sized for a trot (the anchor of the dynamic gaits: 1.4 Hz, duty 0.65, up to about 1 m/s):
    # the base bobbing +-1 cm at the step rate 2.8 Hz accelerates by (2 pi 2.8)^2 0.01 = 3.1 m/s^2, pitching and
    # rolling a few degrees by ~6 rad/s^2; swing legs reach ~5 rad/s and turn around within ~0.15 s (30 rad/s^2)
    "dynamic": {"base_velocity": 1.0, "base_acceleration": 3.0, "base_angular_acceleration": 6.0,
                "joint_velocity": 5.0, "joint_acceleration": 30.0},
    # states along the reference controller's trots and fast crawls in MuJoCo, their motion perturbed within the
    # dynamic preset's bounds; the motors' whole effort (the controller's limit; ANYmal B: 80 N m), not half
    # patch_radius: 5 mm of ANYmal's rubber foot resist the moment about a trot's diagonal (latentctl.support_line)
    # shards of 500 states, each one 3 s run (2.5 s of states at 200 Hz): 176 runs, the held-out fifth whole ones
    "gait": {"motion_source": "gaits", "shard_size": 500, "gait_seconds": 3.0, "torque_limit": 80.0,
             "patch_radius": 0.005, "base_velocity": 1.0, "base_acceleration": 3.0,
             "base_angular_acceleration": 6.0, "joint_velocity": 5.0, "joint_acceleration": 30.0},
}


def make_config(preset: str = "paper", config_file: str | Path | None = None, **overrides: Any) -> GenerationConfig:
    """Defaults (scaled to the robot), then the preset (scaled to the robot), then a JSON/TOML file, then explicit
    overrides (None values ignored); the file's and the overrides' values are taken as given."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset '{preset}'; known: {', '.join(PRESETS)}")
    values: dict[str, Any] = {"preset": preset}
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise ValueError(f"config file not found: '{path}'")
        try:
            loaded = tomllib.loads(path.read_text()) if path.suffix == ".toml" else json.loads(path.read_text())
        except (json.JSONDecodeError, tomllib.TOMLDecodeError) as e:
            raise ValueError(f"config file '{path}' is not valid {'TOML' if path.suffix == '.toml' else 'JSON'}: {e}")
        if not isinstance(loaded, dict):
            raise ValueError(f"config file '{path}' must hold a table of parameters, got a {type(loaded).__name__}")
        values.update(loaded)
    values.update({k: v for k, v in overrides.items() if v is not None})
    # the preset under the file and the flags; its values of SCALED parameters are ANYmal B's, scaled
    preset_values = {k: v for k, v in PRESETS[preset].items() if k not in values}
    preset_values.update(scaled_to(robot_spec(values), {k: v for k, v in preset_values.items() if k in SCALED}))
    return GenerationConfig.from_dict({**preset_values, **values})
