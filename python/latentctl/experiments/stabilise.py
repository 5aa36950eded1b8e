"""The stabilisation experiment (`latentctl stabilise RUN --data D --out S`): unstable states of a dataset's
split driven to stable ones by the run's model (planning/stabilise.py), saved for the judge and Table I."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from latentctl.data import Dataset
from latentctl.io import write_json_atomic, write_npz_atomic
from latentctl.judge.physics import judge_readings
from latentctl.planning.stabilise import AMTrajectories, StabiliseConfig, run_am
from latentctl.runs import open_run, select_unstable


def stabilise(run: str | os.PathLike, data: str | os.PathLike | Dataset, config: StabiliseConfig = StabiliseConfig(),
              out: str | os.PathLike | None = None) -> AMTrajectories:
    """Run the experiment with the model of `run` on `config.episodes` unstable states of `data`'s
    `config.split` (select_unstable); returns (and, with `out`, saves to out/trajectories.npz and
    out/config.json) the trajectories of run_am, their config recording the run and the dataset."""
    opened = open_run(run, data)
    ws = opened.workspace()
    states = opened.states(config.split, select_unstable(opened.dataset, config.split, config.episodes, config.seed))
    result = run_am(ws.model, ws.robot, ws.oracle, states, config)
    result.meta.update(dataset=ws.provenance["dataset"], dataset_fingerprint=ws.provenance["dataset_fingerprint"],
                       run=str(run))
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_npz_atomic(out / "trajectories.npz", **result.arrays())
        write_json_atomic(out / "config.json", result.meta)
    return result


def evaluate_result(res_dir: str | os.PathLike, collisions: bool = True) -> dict[str, Any]:
    """Judge RES/trajectories.npz in both readings; writes RES/results.json."""
    res_dir = Path(res_dir)
    meta = json.loads((res_dir / "config.json").read_text())
    data = np.load(res_dir / "trajectories.npz")
    dataset = Dataset(meta["dataset"])  # judged with the physics that labelled the dataset
    robot = dataset.robot()
    oracle = dataset.oracle(robot)
    run_info = json.loads((Path(meta["run"]) / "run.json").read_text()) if (Path(meta["run"]) / "run.json").is_file() else {}
    out: dict[str, Any] = {"method": meta["method"], "config": meta["config"], "run": meta["run"],
                           "beta": run_info.get("train", {}).get("beta") if meta["method"] == "latent" else None,
                           "head_training": run_info.get("robustify", {}).get("head"),
                           "steps_moved": float(np.mean(data["steps"])) if "steps" in data else None}
    out.update(judge_readings(data["x"], data["x_first_decoded"], data["contacts"], meta["x_layout"], robot, oracle,
                              data["p_stable"], meta["rate_hz"], collisions))
    write_json_atomic(res_dir / "results.json", out)
    return out
