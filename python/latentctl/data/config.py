"""Parameters of dataset generation, with the defaults of docs/design.md#dataset and the paper.

Every parameter is recorded in the dataset's metadata; flags and a config file (JSON or TOML, keys as the
field names) override them; a preset changes several at once.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from latentctl.fieldtypes import check_field_types


@dataclass(frozen=True)
class GenerationConfig:
    """Dataset generation parameters (units in brackets)."""

    robot: str = "anymal_b"                 #: bundled robot name
    n: int = 88_000                         #: accepted states in the dataset
    seed: int = 0                           #: seeds every random choice (per shard: SeedSequence([seed, shard]))
    test_size: int | None = None            #: test-split size; default round(0.2 n) (17,600 of 88,000)
    shard_size: int = 2_000                 #: states per shard (one unit of work, written atomically)
    step_length: float = 0.12               #: L [m]
    com_range_x: float = 0.12               #: CoM offset from the footholds' centroid, uniform +- [m]
    com_range_y: float = 0.10               #: lateral CoM offset, uniform +- [m]
    swing_heights: tuple[float, ...] = (0.0, 0.04, 0.08, 0.12)  #: swing-foot heights [m]
    base_height_range: tuple[float, float] = (-0.03, 0.03)      #: base height around standing [m]
    tilt_range: float = 0.1                 #: roll and pitch uniform +- [rad]
    friction: float = 0.5                   #: mu of the oracle
    torque_limit: float = 40.0              #: |tau| limit of the oracle [N m]
    cone_edges: int = 4                     #: edges of the friction pyramid inscribed in the cone
    com_iterations: int = 3                 #: fixed-point passes placing the CoM (it moves with q)
    preset: str = "paper"                   #: "paper", "actuation" or "terrain" (see PRESETS)
    step_height: float = 0.0                #: terrain: each foot's ground raised by uniform [0, step_height] [m]
    slope: float = 0.0                      #: terrain: each contact's surface tilted by up to this, any direction [rad]

    def __post_init__(self) -> None:
        check_field_types(self, "generation parameter")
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
        return self.step_height > 0.0 or self.slope > 0.0

    def to_dict(self) -> dict[str, Any]:
        """The parameters, as dataset.json records them. The terrain fields appear only when set, so a flat
        dataset keeps the fingerprint it had before they existed."""
        values = dataclasses.asdict(self)
        return {k: v for k, v in values.items() if not (k in TERRAIN_FIELDS and v == 0.0)}

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "GenerationConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown generation parameter(s) {unknown}; known: {sorted(known)}")
        values = dict(values)
        for key in ("swing_heights", "base_height_range"):
            if isinstance(values.get(key), list):
                values[key] = tuple(values[key])
        return cls(**values)


#: The fields of uneven ground, absent from dataset.json (and the fingerprint) at their flat default 0
TERRAIN_FIELDS = ("step_height", "slope")

#: Shards are named shard-NNNNN.parquet
MAX_SHARDS = 100_000


#: Presets: the paper's setting, and the actuation-bound setting of docs/design.md#dataset (tau_max 20 N m,
#: near the actuators' continuous rating, and base heights down to -120 mm) under which the torque limits
#: decide labels.
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "actuation": {"torque_limit": 20.0, "base_height_range": (-0.12, 0.03)},
    # uneven ground: footholds on steps up to 8 cm, each contact on a surface tilted by up to 30 degrees
    "terrain": {"step_height": 0.08, "slope": 0.5236},
}


def make_config(preset: str = "paper", config_file: str | Path | None = None, **overrides: Any) -> GenerationConfig:
    """Defaults, then the preset, then a JSON/TOML file, then explicit overrides (None values ignored)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset '{preset}'; known: {', '.join(PRESETS)}")
    values: dict[str, Any] = {"preset": preset, **PRESETS[preset]}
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
    return GenerationConfig.from_dict(values)
