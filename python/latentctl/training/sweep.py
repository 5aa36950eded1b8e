"""A small grid of trainings (beta x force source, plus the input-space baseline per force source), each in
its own run directory; finished runs (evaluation.json present) are not redone. The table sets accuracy,
reconstruction and active dimensions side by side. Runs are the VAE and the classifier as trained (no pose
head, no oracle rounds): `latentctl ablate` derives the robustified runs from them."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any, Sequence

from latentctl.cluster import map_tasks
from latentctl.data import Dataset
from latentctl.io import write_json_atomic, write_text_atomic
from latentctl.runs import run_name
from latentctl.training.evaluate import evaluate_run
from latentctl.training.trainer import TrainConfig, train

DEFAULT_BETAS = (1e-3, 1e-2, 1e-1, 0.3)
DEFAULT_FORCES = ("star", "bal")


def _train_and_evaluate(data: str, run: str, cfg: TrainConfig, progress: bool = False) -> str:
    """One sweep job (a cluster task too): train into `run`, then evaluate; idempotent per run directory."""
    if not (Path(run) / "evaluation.json").is_file():
        train(data, run, cfg, progress=progress)
        evaluate_run(run, data)
    return run


def sweep(data: str | os.PathLike, out: str | os.PathLike, betas: Sequence[float] = DEFAULT_BETAS,
          forces: Sequence[str] = DEFAULT_FORCES, base: TrainConfig = TrainConfig(), baseline: bool = True,
          progress: bool = True, scheduler: str | None = None, workers: int = 1) -> list[dict[str, Any]]:
    """Train the grid, one task per run (latentctl.cluster.map_tasks: inline, on a local cluster of `workers`
    processes, or on `scheduler`)."""
    dataset = Dataset(data)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [("latent", b, f) for f in forces for b in betas] + ([("input", None, f) for f in forces] if baseline else [])
    # The grid measures the VAE and the classifier as trained; the ablations derive the robustified runs
    # (pose head, oracle rounds) from these.
    configs = [dataclasses.replace(base, model=k, forces=f, beta=base.beta if b is None else b, pose_head=False,
                                   oracle_rounds=0) for k, b, f in jobs]
    runs = [out / run_name(k, b, f) for k, b, f in jobs]
    todo = [i for i, run in enumerate(runs) if not (run / "evaluation.json").is_file()]
    # cluster tasks train on one thread each (one process per core) and show no progress bar
    on_cluster = scheduler is not None or workers > 1
    tasks = [(str(dataset.path), str(runs[i]), dataclasses.replace(configs[i], threads=1) if on_cluster else configs[i],
              progress and not on_cluster) for i in todo]
    map_tasks(_train_and_evaluate, tasks,
              [runs[i].name for i in todo], what="sweep run", workers=workers, scheduler=scheduler)
    rows = [_row(run, k, b, f) for run, (k, b, f) in zip(runs, jobs)]
    table = format_table(rows)
    write_text_atomic(out / "sweep.md", table + "\n")
    write_json_atomic(out / "sweep.json", rows)
    return rows


def _row(run: Path, kind: str, beta: float | None, forces: str) -> dict[str, Any]:
    m = json.loads((run / "evaluation.json").read_text())
    info = json.loads((run / "run.json").read_text())
    row = {"run": run.name, "model": kind, "beta": beta, "forces": forces,
           "stability_accuracy": m["stability_accuracy"], "stance_accuracy": m["stance_accuracy"],
           "ece": m["calibration"]["ece"], "epochs": info["summary"]["epochs_run"],
           "train_seconds": info["summary"]["train_seconds"]}
    if "reconstruction" in m:
        row.update(q_mae=m["reconstruction"]["q"]["mae"], feet_mae=m["reconstruction"]["feet"]["mae"],
                   joint_max_median=m["joint_error_max_per_state"]["median"],
                   joint_max_p95=m["joint_error_max_per_state"]["p95"], active=m["active_dimensions"],
                   active_au=m["active_dimensions_au"])
    return row


def format_table(rows: list[dict[str, Any]]) -> str:
    head = ("| model | beta | forces | stability acc % | stance acc % | ECE | q MAE rad | feet MAE mm | "
            "max joint err median / p95 rad | active dims (var<0.5 / AU) | epochs | train s |")
    lines = [head, "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"]
    for r in rows:
        rec = (f"{r['q_mae']:.4f} | {1e3 * r['feet_mae']:.2f} | {r['joint_max_median']:.3f} / {r['joint_max_p95']:.3f} | "
               f"{r['active']} / {r['active_au']}") if "q_mae" in r else "- | - | - | -"
        beta = "-" if r["beta"] is None else f"{r['beta']:g}"
        lines.append(f"| {r['model']} | {beta} | {r['forces']} | {100 * r['stability_accuracy']:.2f} | "
                     f"{100 * r['stance_accuracy']:.2f} | {r['ece']:.4f} | {rec} | {r['epochs']} | {r['train_seconds']:.0f} |")
    return "\n".join(lines)
