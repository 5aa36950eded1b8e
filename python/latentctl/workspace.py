"""What an algorithm works with, opened once at the edge (the command line, a runner) and handed in.

A :class:`Workspace` holds a trained model (eval mode), its robot, the stability oracle with the physics of the
model's data (friction, torque limits, cone edges), the layout of x, the gait of the stances and the gait's step
length. Planners, stabilisation and judges take it (or its parts) and open no file; the runner that opened it
(`latentctl.runs.open_workspace`) records its `provenance` in the files it writes. A workspace can also be built
in memory (`Workspace.in_memory`), for states from anywhere: a robot, a test, a notebook.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from latentctl.gait import CRAWL, Gait
from latentctl.layout import layout_slices, x_layout

if TYPE_CHECKING:
    import torch

    import latentctl


def weights_digest(model: "torch.nn.Module") -> str:
    """A digest of a model's weights (names, shapes, dtypes and bytes): the same weights, the same digest."""
    h = hashlib.sha256()
    for name, tensor in sorted(model.state_dict().items()):
        t = tensor.detach().cpu().contiguous()
        h.update(f"{name}:{tuple(t.shape)}:{t.dtype}".encode())
        h.update(t.numpy().tobytes())
    return h.hexdigest()[:16]


@dataclass(frozen=True)
class Workspace:
    """A model with the world it is used in (module docstring).

    model: a LatentModel or an InputClassifier, in eval mode; robot: its robot; oracle: the analytical oracle
    with the physics of the model's data; layout: x's blocks, (name, width) pairs; gait: the stances' gait;
    step_length: L [m] of the gait's nominal footholds (the dataset's); fingerprint: what results made with
    this workspace depend on beyond their own settings (the model's weights and its data): a resume key;
    provenance: what made it, recorded in every result file (run, robot, dataset and its fingerprint, the
    oracle's parameters, a user URDF's files)."""

    model: "torch.nn.Module"
    robot: "latentctl.Robot"
    oracle: "latentctl.StabilityOracle"
    layout: list[tuple[str, int]]
    gait: Gait = CRAWL
    step_length: float | None = None
    fingerprint: str = ""
    provenance: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def in_memory(cls, model: "torch.nn.Module", robot: "latentctl.Robot", oracle: "latentctl.StabilityOracle",
                  step_length: float | None = None, gait: Gait = CRAWL) -> "Workspace":
        """A workspace of objects already in memory (no run or dataset on disk); the layout from the model's
        config, the fingerprint from its weights and the oracle's parameters."""
        cfg = model.config
        layout = x_layout(cfg.forces, cfg.locomotion)
        if sum(w for _, w in layout) != cfg.input_dim:
            raise ValueError(f"the model expects x of width {cfg.input_dim}, its layout gives {sum(w for _, w in layout)}")
        physics = {"friction": float(oracle.friction), "torque_limit": oracle.torque_limits.tolist(),
                   "cone_edges": int(oracle.cone_edges)}
        key = hashlib.sha256(json.dumps([weights_digest(model), physics, step_length]).encode()).hexdigest()[:16]
        return cls(model, robot, oracle, layout, gait, step_length, key,
                   {"run": None, "robot": robot.name, "dataset": None, "dataset_fingerprint": None,
                    "oracle": physics})

    @property
    def slices(self) -> dict[str, slice]:
        """The column slice of each block of x (layout_slices)."""
        return layout_slices(self.layout)

    @property
    def model_config(self) -> dict[str, Any]:
        """The model's config as a dict (kind, forces, locomotion, input_dim, ...)."""
        return self.model.config.to_dict()

    def state_x(self, q: np.ndarray, g_b: np.ndarray, contacts: np.ndarray) -> np.ndarray:
        """x (d,) of the static state (q (nq,) [rad], g_b (3,) [m/s^2], contacts (4,)) in the model's layout,
        every block from the robot and the oracle as the dataset makes it: feet and CoM by forward kinematics,
        lambda* and its torques (the 'star' force source). What a robot would measure is q and g_b (its IMU)."""
        blocks = {"q": q, "feet": self.robot.foot_positions(q).ravel(), "g_b": g_b,
                  "com": self.robot.center_of_mass(q)}
        names = [name for name, _ in self.layout]
        if "forces" in names:
            res = self.oracle.check(q, g_b, contacts)
            blocks["tau"], blocks["forces"] = res["torques"], res["forces"].ravel()
        return np.concatenate([np.asarray(blocks[name], dtype=float).ravel() for name in names])


@dataclass(frozen=True)
class States:
    """A batch of N static states in a model's layout, wherever they come from (a dataset's split, a robot's
    measurement, a test): x (N, d) float32, q (N, nq) [rad], g_b (N, 3) [m/s^2], contacts (N, 4) bool, stance
    (N,) the gait's stance index and index (N,) an id per state (a dataset's state index)."""

    x: np.ndarray
    q: np.ndarray
    g_b: np.ndarray
    contacts: np.ndarray
    stance: np.ndarray
    index: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.x)
        shapes = {"q": (n, self.q.shape[-1]), "g_b": (n, 3), "contacts": (n, 4), "stance": (n,), "index": (n,)}
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"states: {name} of shape {shape} expected, got {np.shape(getattr(self, name))}")
        for name in ("x", "q", "g_b"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"states: {name} holds NaN or infinite values")

    def __len__(self) -> int:
        return len(self.x)

    def __getitem__(self, rows: np.ndarray | slice) -> "States":
        return States(*(np.asarray(getattr(self, f))[rows] for f in ("x", "q", "g_b", "contacts", "stance", "index")))

    @classmethod
    def from_poses(cls, workspace: Workspace, q: np.ndarray, g_b: np.ndarray, contacts: np.ndarray,
                   stance: np.ndarray | None = None) -> "States":
        """States of poses (q (N, nq), g_b (N, 3), contacts (N, 4)) with every other block of x made as the
        dataset makes it (Workspace.state_x); stance defaults to -1 (unknown), index to 0..N-1."""
        q, g_b, contacts = np.atleast_2d(q), np.atleast_2d(g_b), np.atleast_2d(contacts).astype(bool)
        x = np.stack([workspace.state_x(*row) for row in zip(q, g_b, contacts)]).astype(np.float32)
        n = len(q)
        return cls(x, q, g_b, contacts, np.full(n, -1) if stance is None else np.asarray(stance), np.arange(n))
