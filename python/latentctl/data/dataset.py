"""On-disk format of a dataset: a directory of Parquet shards plus ``dataset.json``, and its loader.

Each shard ``shard-NNNNN.parquet`` holds the states with indices [k * shard_size, ...) in index order and is
written to a temporary name, then renamed, so a shard either exists whole or not at all. Its Parquet
metadata names the dataset fingerprint (config and robot), so a shard from another dataset is refused, and
the sha256 of its content, so a flipped byte that still decodes is caught on every read. ``dataset.json``
is checked against its own fingerprint, so an edited config or robot is refused too.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from latentctl.data.config import is_dynamic, is_terrain
from latentctl.io import atomic_path

if TYPE_CHECKING:
    import latentctl
    from latentctl.gait import Gait

FORMAT = "latentctl-dataset"
FORMAT_VERSION = 1
META_KEY = b"latentctl"
FORCE_SOURCES = ("star", "bal", "none")

# name -> (width, pyarrow type); width 0 = scalar
COLUMNS: dict[str, tuple[int, pa.DataType]] = {
    "index": (0, pa.int64()),
    "stance": (0, pa.int8()),
    "stance_label": (4, pa.float32()),
    "contacts": (4, pa.bool_()),
    "q": (12, pa.float64()),
    "feet": (12, pa.float64()),
    "tau": (12, pa.float64()),
    "forces": (12, pa.float64()),
    "tau_bal": (12, pa.float64()),
    "forces_bal": (12, pa.float64()),
    "g_b": (3, pa.float64()),
    "com": (3, pa.float64()),
    "stable": (0, pa.bool_()),
    "margin": (0, pa.float64()),
    "support_margin": (0, pa.float64()),
    "depth": (0, pa.float64()),
    "violation": (0, pa.float64()),
    "status": (0, pa.int8()),
    "swing_height": (0, pa.float64()),
    "base_height": (0, pa.float64()),
    "roll": (0, pa.float64()),
    "pitch": (0, pa.float64()),
    "test": (0, pa.bool_()),
}


#: The extra columns of a terrain dataset: each foot's surface normal (base frame) and friction coefficient
TERRAIN_COLUMNS: dict[str, tuple[int, pa.DataType]] = {
    "normals": (12, pa.float64()),
    "friction": (4, pa.float64()),
}


#: The extra columns of a dynamic dataset: each state's generalised velocity v = (v_b, w_b, qd) and acceleration
#: a = (a_b, wd_b, qdd), base frame (docs/dynamics.md) [m/s, rad/s; m/s^2, rad/s^2]
DYNAMIC_COLUMNS: dict[str, tuple[int, pa.DataType]] = {
    "v": (18, pa.float64()),
    "a": (18, pa.float64()),
    "stable_at_rest": (0, pa.bool_()),   #: the static oracle's label of the same pose (v = a = 0)
}


def columns_of(terrain: bool, dynamic: bool = False) -> dict[str, tuple[int, pa.DataType]]:
    return {**COLUMNS, **(TERRAIN_COLUMNS if terrain else {}), **(DYNAMIC_COLUMNS if dynamic else {})}


def schema(terrain: bool = False, dynamic: bool = False) -> pa.Schema:
    return pa.schema([pa.field(name, pa.list_(t, width) if width else t)
                      for name, (width, t) in columns_of(terrain, dynamic).items()])


def shard_name(k: int) -> str:
    return f"shard-{k:05d}.parquet"


def fingerprint(config: dict[str, Any], robot: dict[str, Any]) -> str:
    """sha256 of the canonical JSON of the generation parameters and the robot description."""
    blob = json.dumps({"config": config, "robot": robot}, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()


def content_sha256(table: pa.Table) -> str:
    """sha256 of a shard's values: each column's name and its values' bytes, in the schema's order."""
    h = hashlib.sha256()
    for name in table.schema.names:
        col = table.column(name).combine_chunks()
        values = col.flatten() if pa.types.is_fixed_size_list(col.type) else col
        h.update(name.encode())
        h.update(np.ascontiguousarray(values.to_numpy(zero_copy_only=False)).tobytes())
    return h.hexdigest()


def write_shard(path: Path, columns: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    """Write one shard atomically (a temporary file, fsync, rename), with its content's sha256 in `meta`."""
    arrays = []
    terrain, dynamic = "normals" in columns, "v" in columns
    for name, (width, t) in columns_of(terrain, dynamic).items():
        values = np.asarray(columns[name])
        if width:
            flat = pa.array(values.reshape(len(values), width).ravel(), type=t)
            arrays.append(pa.FixedSizeListArray.from_arrays(flat, width))
        else:
            arrays.append(pa.array(values, type=t))
    table = pa.Table.from_arrays(arrays, schema=schema(terrain, dynamic))
    meta = {**meta, "sha256": content_sha256(table)}
    table = table.replace_schema_metadata({META_KEY: json.dumps(meta, sort_keys=True)})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")


@dataclass
class ShardProblem:
    name: str
    reason: str


def read_shard(path: Path, fingerprint_: str, expected_rows: int, shard: int, checksum: bool = True,
               terrain: bool = False, dynamic: bool = False) -> pa.Table:
    """Read and validate one shard. Raises ValueError naming the shard when it is corrupt, truncated or
    belongs to another dataset. `checksum`: its content must match the sha256 it stores (False only for
    datasets written before shards carried one)."""
    name = path.name
    try:
        table = pq.read_table(path)
    except Exception as e:  # pyarrow raises several types for damaged files
        raise ValueError(f"shard {name} is corrupt or truncated ({type(e).__name__}: {e})") from None
    raw = (table.schema.metadata or {}).get(META_KEY)
    if raw is None:
        raise ValueError(f"shard {name} is not a latentctl shard (no '{META_KEY.decode()}' metadata)")
    try:
        meta = json.loads(raw)
    except (UnicodeDecodeError, json.JSONDecodeError):
        meta = None
    if not isinstance(meta, dict):
        raise ValueError(f"shard {name} is corrupt: its '{META_KEY.decode()}' metadata is not a JSON object")
    if meta.get("fingerprint") != fingerprint_:
        raise ValueError(f"shard {name} belongs to another dataset (fingerprint {meta.get('fingerprint', '?')[:12]}, "
                         f"expected {fingerprint_[:12]})")
    if meta.get("shard") != shard:
        raise ValueError(f"shard {name} holds shard {meta.get('shard')}, expected {shard}")
    if table.num_rows != expected_rows or meta.get("rows") != expected_rows:
        raise ValueError(f"shard {name} has {table.num_rows} rows, expected {expected_rows}")
    if not table.schema.remove_metadata().equals(schema(terrain, dynamic)):
        raise ValueError(f"shard {name} has an unexpected schema")
    if checksum and meta.get("sha256") != content_sha256(table):
        raise ValueError(f"shard {name} is corrupt: its content does not match the sha256 it stores")
    return table


def load_metadata(path: Path) -> dict[str, Any]:
    """``dataset.json`` of the dataset at `path`, checked: a JSON object of this format and version, whose
    config is a complete, well-typed generation config and whose config and robot match its fingerprint.
    Raises ValueError naming the file and what is wrong."""
    from latentctl.data.config import GenerationConfig

    meta_path = path / "dataset.json"
    if not meta_path.exists():
        raise ValueError(f"'{path}' is not a latentctl dataset (no dataset.json)")
    try:
        meta = json.loads(meta_path.read_text())
    except IsADirectoryError:
        raise ValueError(f"'{meta_path}' is a directory, not a file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"'{meta_path}' cannot be read as JSON: {e}") from None
    if not isinstance(meta, dict):
        raise ValueError(f"'{meta_path}' must hold a JSON object, got a {type(meta).__name__}")
    if meta.get("format") != FORMAT:
        raise ValueError(f"'{path}' is not a latentctl dataset (format {meta.get('format')!r})")
    if meta.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"dataset format version {meta.get('format_version')!r} is not supported "
                         f"(this latentctl reads version {FORMAT_VERSION})")
    for key, kind in (("fingerprint", str), ("config", dict), ("robot", dict)):
        if not isinstance(meta.get(key), kind):
            raise ValueError(f"'{meta_path}': '{key}' is missing or not a JSON {'string' if kind is str else 'object'}")
    from latentctl.data.config import OPTIONAL_FIELDS

    missing = sorted({f.name for f in dataclasses.fields(GenerationConfig)} - set(meta["config"]) - set(OPTIONAL_FIELDS))
    if missing:
        raise ValueError(f"'{meta_path}': the config lacks {missing}")
    try:
        GenerationConfig.from_dict(meta["config"])
    except (ValueError, TypeError) as e:
        raise ValueError(f"'{meta_path}': {e}") from None
    if fingerprint(meta["config"], meta["robot"]) != meta["fingerprint"]:
        raise ValueError(f"'{meta_path}' was edited: its config and robot no longer match its fingerprint "
                         f"{meta['fingerprint'][:12]} (the shards were made with other parameters); restore the "
                         "file, or generate the dataset anew")
    return meta


class Dataset:
    """A generated dataset on disk. ``Dataset(path)`` validates ``dataset.json``; shards are validated as they
    are read (``validate()`` reads them all)."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.metadata: dict[str, Any] = load_metadata(self.path)
        self.config: dict[str, Any] = self.metadata["config"]
        self.fingerprint: str = self.metadata["fingerprint"]
        #: shards carry a content sha256 (every dataset written since; older ones are read unverified)
        self.checksums: bool = self.metadata.get("shard_checksums") is True
        #: uneven ground: the normals and friction columns (TERRAIN_COLUMNS)
        self.terrain: bool = is_terrain(self.config)
        #: moving states: the v and a columns (DYNAMIC_COLUMNS)
        self.dynamic: bool = is_dynamic(self.config)
        self._columns: dict[str, np.ndarray] | None = None  # all columns, read once (shards never change)

    def robot(self) -> "latentctl.Robot":
        """The robot that generated the dataset (a bundled one, or a user's URDF with its SRDF, feet and standing
        pose as recorded)."""
        from latentctl.data.config import robot_from

        return robot_from(self.config)

    def oracle(self, robot: "latentctl.Robot | None" = None, backend: str = "lp") -> "latentctl.StabilityOracle":
        """The stability oracle with the physical parameters that labelled the dataset (friction, torque limit,
        cone edges; the lp backend labelled it, 'ipopt' gives the exact cone): states labelled by it follow the
        dataset's physics."""
        import latentctl

        return latentctl.StabilityOracle(robot if robot is not None else self.robot(), friction=self.config["friction"],
                                         torque_limit=self.config["torque_limit"], cone_edges=self.config["cone_edges"],
                                         backend=backend)

    @property
    def gait(self) -> "Gait":
        """The gait whose stances the dataset samples: the paper's crawl. States along gaits (`gaits`) mix the
        trot's and the crawl's contact sets: their `stance` is a contact code (`stance_patterns`), not this gait's,
        and their models of motion are refused where a gait's stances are planned (Run.workspace)."""
        from latentctl.gait import CRAWL

        return CRAWL

    @property
    def gaits(self) -> bool:
        """States along the reference controller's gaits (experiments.gait_states): `stance` is the contact set's code."""
        return self.config.get("motion_source") == "gaits"

    def stance_patterns(self) -> np.ndarray:
        """(K, 4) the stance labels stance k has: the crawl's eight (one-/two-hot), or for states along gaits the
        contact flags of each of the 16 contact sets (stance = its code, experiments.gait_states.contact_code)."""
        if self.gaits:
            return ((np.arange(16)[:, None] >> np.arange(4)) & 1).astype(np.float32)
        return self.gait.stance_labels(np.arange(self.gait.num_stances)).astype(np.float32)

    @property
    def num_shards(self) -> int:
        return -(-self.config["n"] // self.config["shard_size"])

    def shard_rows(self, k: int) -> int:
        n, size = self.config["n"], self.config["shard_size"]
        return min(size, n - k * size)

    def shard_path(self, k: int) -> Path:
        return self.path / shard_name(k)

    def missing_shards(self) -> list[int]:
        return [k for k in range(self.num_shards) if not self.shard_path(k).is_file()]

    def read_shard(self, k: int) -> pa.Table:
        path = self.shard_path(k)
        if not path.is_file():
            raise ValueError(f"shard {path.name} is missing (the dataset is incomplete: rerun generate to finish it)")
        return read_shard(path, self.fingerprint, self.shard_rows(k), k, checksum=self.checksums, terrain=self.terrain,
                          dynamic=self.dynamic)

    def validate(self, keep_columns: bool = False) -> list[ShardProblem]:
        """Problems of every shard (empty when the dataset is complete and intact). keep_columns: when there
        are none, keep the columns of the shards just read, so that `columns()` does not read them again
        (the summary after `generate`); it holds the whole dataset in memory, as `columns()` does."""
        problems, tables = [], []
        for k in range(self.num_shards):
            try:
                tables.append(self.read_shard(k))
            except ValueError as e:
                problems.append(ShardProblem(shard_name(k), str(e)))
        if keep_columns and not problems and self._columns is None:
            self._columns = self._numpy_columns(pa.concat_tables(tables))
        return problems

    def table(self) -> pa.Table:
        return pa.concat_tables([self.read_shard(k) for k in range(self.num_shards)])

    def _numpy_columns(self, table: pa.Table) -> dict[str, np.ndarray]:
        columns = {}
        for name, (width, _) in columns_of(self.terrain, self.dynamic).items():
            col = table.column(name).combine_chunks()
            columns[name] = np.asarray(col.flatten()).reshape(-1, width) if width else np.asarray(col)
        return columns

    def columns(self, split: str | None = None) -> dict[str, np.ndarray]:
        """All columns as NumPy arrays (lists as (N, width)); split 'train', 'test' or None (all)."""
        if split not in (None, "train", "test"):
            raise ValueError(f"split must be 'train', 'test' or None, got '{split}'")
        if self._columns is None:
            self._columns = self._numpy_columns(self.table())
        out = dict(self._columns)
        if split is not None:
            keep = out["test"] if split == "test" else ~out["test"]
            out = {k: v[keep] for k, v in out.items()}
        return out

    def arrays(self, split: str = "train", forces: str = "star", locomotion: bool = False,
               motion: bool = False) -> dict[str, np.ndarray]:
        """Torch-ready float32 arrays: x (N, 51) = [q, feet, tau, lambda, g_b] with lambda* ('star') or the
        balance-only lambda_bal ('bal'), or x (N, 27) = [q, feet, g_b] ('none'); the locomotion variant appends
        the CoM (3), `motion` the velocity v and acceleration a (18 each) of a dynamic dataset. y (N,) stability
        label, s (N, 4) stance label, stance (N,) index (into `stance_patterns`)."""
        if forces not in FORCE_SOURCES:
            raise ValueError(f"forces must be one of {FORCE_SOURCES}, got '{forces}'")
        if motion and not self.dynamic:
            raise ValueError(f"'{self.path}' holds states at rest (no v, a columns): a model of motion needs a "
                             "dynamic dataset (latentctl generate --preset dynamic or gait)")
        c = self.columns(split)
        blocks = [c["q"], c["feet"]]
        if forces == "star":
            blocks += [c["tau"], c["forces"]]
        elif forces == "bal":
            blocks += [c["tau_bal"], c["forces_bal"]]
        blocks.append(c["g_b"])
        if locomotion:
            blocks.append(c["com"])
        if motion:
            blocks += [c["v"], c["a"]]
        return {
            "x": np.hstack(blocks).astype(np.float32),
            "y": c["stable"].astype(np.float32),
            "s": c["stance_label"].astype(np.float32),
            "stance": c["stance"].astype(np.int64),
            "index": c["index"],
        }
