"""Run directories: how a trained run is named, and how it is opened together with a dataset.

A run directory holds a model (`latentctl.models.checkpoint`: weights.pt, run.json) and what was made
with it (evaluation.json, figures/). Everything that uses a trained model (evaluation, stabilisation,
walking, figures, robustification) opens it here, so the checks that a dataset can feed the model are made
once: same robot, same x layout, x of the width the model expects.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from latentctl.data import Dataset
from latentctl.data.config import ROBOT_FILE_FIELDS
from latentctl.layout import x_layout
from latentctl.models.checkpoint import load_checkpoint
from latentctl.workspace import States, Workspace


def run_name(kind: str, beta: float | None, forces: str) -> str:
    """The directory name of a sweep's run: `latent-beta=B-forces=F` or `input-forces=F`."""
    return f"input-forces={forces}" if kind == "input" else f"latent-beta={beta:g}-forces={forces}"


@dataclass
class Run:
    """A trained run, opened: its model (eval mode), run.json (`info`) and the dataset it is used with.

    `dataset` is the one given to `open_run`, or else the dataset the run was trained on (its recorded path,
    opened on first use)."""

    path: Path
    model: torch.nn.Module
    info: dict[str, Any]
    _dataset: Dataset | None = field(default=None, repr=False)

    @property
    def config(self) -> dict[str, Any]:
        """The model's config (run.json "model"): kind, forces, locomotion, input_dim, ..."""
        return self.info["model"]

    @property
    def dataset(self) -> Dataset:
        if self._dataset is None:
            recorded = self.info.get("dataset", {}).get("path")
            if recorded is None:
                raise ValueError(f"run '{self.path}' records no dataset path; pass the dataset explicitly")
            self._dataset = Dataset(recorded)
            check_dataset_layout(self.info, self._dataset)
        return self._dataset

    def require_static(self, what: str) -> None:
        """A ValueError for a model of motion (x with v and a) where `what` plans or judges poses at rest."""
        if self.config.get("motion", False):
            raise ValueError(f"'{self.path}' is a model of motion (its x carries v and a): {what} plans and judges "
                             "poses at rest; its dynamic constraint predictor is `latentctl predictor "
                             f"{self.path}`")

    def workspace(self) -> Workspace:
        """The run's model with its world: the dataset's robot, its oracle (the dataset's friction, torque
        limit and cone edges), the model's x layout, the dataset's gait and step length; its provenance names
        the run, the robot, the dataset and the oracle's parameters. Refuses a model of motion."""
        self.require_static("a workspace (stabilisation, walking)")
        dataset, cfg = self.dataset, self.dataset.config
        robot = dataset.robot()
        weights = self.path / "weights.pt"
        digest = hashlib.sha256(weights.read_bytes()).hexdigest()[:16] if weights.is_file() else ""
        files = {k: cfg[k] for k in ROBOT_FILE_FIELDS if k in cfg}
        provenance = {"run": str(self.path), "robot": cfg["robot"], "dataset": str(dataset.path),
                      "dataset_fingerprint": dataset.fingerprint,
                      "oracle": {"friction": cfg["friction"], "torque_limit": cfg["torque_limit"]},
                      **({"robot_files": files} if files else {})}
        return Workspace(self.model, robot, dataset.oracle(robot), x_layout(self.config["forces"], self.config["locomotion"]),
                         dataset.gait, float(cfg["step_length"]), f"{digest}:{dataset.fingerprint}", provenance)

    def states(self, split: str, positions: np.ndarray) -> States:
        """The dataset's states at `positions` of `split`, in the model's x layout."""
        arrays, cols = self.arrays(split), self.dataset.columns(split)
        return States(arrays["x"][positions], cols["q"][positions], cols["g_b"][positions],
                      cols["contacts"][positions], cols["stance"][positions], cols["index"][positions])

    def arrays(self, split: str = "test") -> dict[str, np.ndarray]:
        """The dataset's arrays of `split` in the model's x layout (Dataset.arrays); x is (N, input_dim)."""
        arrays = self.dataset.arrays(split, forces=self.config["forces"], locomotion=self.config["locomotion"],
                                     motion=self.config.get("motion", False))
        if arrays["x"].shape[1] != self.config["input_dim"]:
            raise ValueError(f"the dataset gives x of width {arrays['x'].shape[1]}, the model of '{self.path}' "
                             f"expects {self.config['input_dim']}")
        return arrays


def open_run(run: str | os.PathLike, data: str | os.PathLike | Dataset | None = None,
             device: str = "cpu") -> Run:
    """Open run `run` with `data` (a Dataset or its path; None: the dataset recorded in the run).

    Raises ValueError for a missing or foreign run, weights that do not fit, or a dataset of another robot
    or x layout."""
    model, info = load_checkpoint(run, device=device)
    dataset = None
    if data is not None:
        dataset = data if isinstance(data, Dataset) else Dataset(data)
        check_dataset_layout(info, dataset)
    return Run(Path(run), model, info, dataset)


def open_workspace(run: str | os.PathLike, data: str | os.PathLike | Dataset | None = None) -> Workspace:
    """The workspace of run `run` with `data` (open_run, then Run.workspace): the one opening a runner makes."""
    return open_run(run, data).workspace()


def select_unstable(dataset: Dataset, split: str, episodes: int, seed: int) -> np.ndarray:
    """Positions (within the split's arrays) of `episodes` unstable states, seeded."""
    y = dataset.columns(split)["stable"]
    unstable = np.flatnonzero(~y)
    if len(unstable) < episodes:
        raise ValueError(f"the {split} split has {len(unstable)} unstable states, {episodes} episodes requested")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 6]))
    return np.sort(rng.choice(unstable, size=episodes, replace=False))


def check_dataset_layout(info: dict[str, Any], dataset: Dataset) -> None:
    """Raise ValueError when `dataset` cannot feed the model of run `info` (robot or x layout differ)."""
    trained = info.get("dataset", {})
    model = info["model"]
    if trained.get("robot") != dataset.config["robot"]:
        raise ValueError(f"the run was trained on robot '{trained.get('robot')}', the dataset is for "
                         f"'{dataset.config['robot']}'")
    if [list(b) for b in x_layout(model["forces"], model["locomotion"], model.get("motion", False))] \
            != trained.get("x_layout"):
        raise ValueError("the run's x layout does not match its recorded dataset layout")
