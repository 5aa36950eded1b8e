"""The open-loop walk (`latentctl walk RUN --out W`): a walk planned by latent trajectory optimisation
(planning/walk/planner.py) with the locomotion model of a run, saved window by window so an interrupted walk
resumes, then written as W/walk.npz, W/losses.npz and W/walk.json (what made it, the plan's summary)."""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

import latentctl
from latentctl.constants import RATE_HZ
from latentctl.io import write_json_atomic, write_npz_atomic
from latentctl.planning.walk.plan import WalkConfig
from latentctl.planning.walk.planner import WalkPlan, assemble_walk, config_hash, plan_latents
from latentctl.runs import open_workspace
from latentctl.workspace import Workspace

FORMAT = "latentctl-walk"


def workspace_of(source: Workspace | str | os.PathLike, data: str | os.PathLike | None = None) -> Workspace:
    """`source` itself, or the workspace of the run at that path with `data` (its recorded dataset by default)."""
    if isinstance(source, Workspace):
        if data is not None:
            raise ValueError("data: give it with a run's path, not with an opened workspace")
        return source
    return open_workspace(source, data)


class WindowStore:
    """W/windows.npz: the latents (and loss histories) of the windows planned so far, under the key of what
    they depend on; a store of another key holds nothing (it is re-planned)."""

    def __init__(self, path: Path, key: str) -> None:
        self.path, self.key = path, key

    def load(self) -> tuple[list[np.ndarray], list[dict[str, np.ndarray]], dict[str, np.ndarray]]:
        """(latents per window, histories per window, the other arrays saved) of a store with this key."""
        if not self.path.exists():
            return [], [], {}
        saved = np.load(self.path)
        if str(saved["key"]) != self.key:
            return [], [], {}
        n = int(saved["done"])
        latents = [saved[f"z{w}"] for w in range(n)]
        histories = [{k[len(f"h{w}_"):]: saved[k] for k in saved.files if k.startswith(f"h{w}_")} for w in range(n)]
        rest = {k: saved[k] for k in saved.files if k not in ("key", "done") and not k.startswith(("z", "h"))}
        return latents, histories, rest

    def save(self, latents: list[np.ndarray], histories: list[dict[str, np.ndarray]] = (), **arrays: np.ndarray) -> None:
        """Save the windows' latents (H, 64) each, their histories and `arrays`, atomically."""
        out = {"key": np.array(self.key), "done": np.array(len(latents)), **arrays}
        out.update({f"z{i}": z for i, z in enumerate(latents)})
        for i, h in enumerate(histories):
            out.update({f"h{i}_{k}": v for k, v in h.items()})
        write_npz_atomic(self.path, **out)


def walk_meta(ws: Workspace, config: WalkConfig, summary: dict[str, Any], **extra: Any) -> dict[str, Any]:
    """walk.json of a walk: what made it (configuration, run, robot, dataset and its oracle's parameters,
    version: the workspace's provenance), the plan's summary, and `extra`."""
    p = ws.provenance
    return {"format": FORMAT, "latentctl_version": latentctl.__version__, "config": dataclasses.asdict(config),
            "run": p.get("run"), "robot": p.get("robot"), "dataset": p.get("dataset"),
            "dataset_fingerprint": p.get("dataset_fingerprint"), "oracle": p.get("oracle"),
            "rate_hz": RATE_HZ, "x_layout": [list(b) for b in ws.layout], "summary": summary,
            # a user URDF's SRDF, feet and standing pose (absent for a bundled robot)
            **({"robot_files": p["robot_files"]} if "robot_files" in p else {}), **extra}


def walk(source: Workspace | str | os.PathLike, config: WalkConfig = WalkConfig(), out: str | os.PathLike | None = None,
         data: str | os.PathLike | None = None, progress: bool = True) -> dict[str, Any]:
    """Optimise a walk with the locomotion model of `source` (an opened workspace, or a run's path opened here
    with `data`); returns the trajectory (and, with `out`, writes out/walk.npz, out/losses.npz and out/walk.json,
    resuming after an interruption from out/windows.npz). The oracle has the physics of the run's dataset."""
    ws = workspace_of(source, data)
    config = config.for_robot(ws.robot)   # the robot-scaled defaults get their values (recorded in walk.json)
    out_dir = Path(out) if out is not None else None
    store = None
    resumed: list[np.ndarray] = []
    histories: list[dict[str, np.ndarray]] = []
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        store = WindowStore(out_dir / "windows.npz", config_hash(ws, config))
        resumed, histories, _ = store.load()

    from tqdm import tqdm

    bar = tqdm(total=config.windows * config.iterations, desc="walk", unit="it", disable=not progress, file=sys.stderr,
               initial=len(resumed) * config.iterations)

    def saved(w: int, plan: WalkPlan) -> None:
        bar.set_postfix(window=f"{w + 1}/{config.windows}")
        if store is not None:
            store.save(plan.latents[1:], histories + plan.histories)

    plan = plan_latents(ws, config, resumed, saved, lambda t, _v, _o: bar.update(1 if t < config.iterations else 0))
    bar.close()
    histories = histories + plan.histories
    result = assemble_walk(ws, config, plan)
    summary = result.pop("summary")
    meta = walk_meta(ws, config, summary, final_losses=[{k: float(v[-1]) for k, v in h.items()} for h in histories])
    result["meta"] = meta
    result["histories"] = histories
    if out_dir is not None:
        write_npz_atomic(out_dir / "walk.npz", **{k: v for k, v in result.items() if k not in ("meta", "histories")})
        write_npz_atomic(out_dir / "losses.npz", **{f"w{i}_{k}": v for i, h in enumerate(histories) for k, v in h.items()})
        write_json_atomic(out_dir / "walk.json", meta)
    return result
