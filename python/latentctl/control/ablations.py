"""The stabilisation ablation table: each mechanism of DESIGN.md a row, on unstable training-split states
(settings are chosen there; the test split is kept for the final table). Models come from a sweep directory
(`latentctl sweep`): latent-beta=B-forces=F and input-forces=F runs."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import latentctl
from latentctl.control.judge import judge_readings
from latentctl.control.stabilise import StabiliseConfig, stabilise
from latentctl.data import Dataset
from latentctl.training.sweep import run_name

PAPER = dict(delta_decoding=False, alpha=1e-3)
CHOSEN = dict(delta_decoding=True, alpha=1e-2)

#: (label, model kind, beta, forces, StabiliseConfig overrides)
ABLATIONS: list[tuple[str, str, float | None, str, dict[str, Any]]] = [
    *[(f"beta {b:g}, paper decoding, alpha 1e-3", "latent", b, "star", PAPER) for b in (1e-3, 1e-2, 0.1, 0.3)],
    *[(f"beta {b:g}, delta decoding, alpha 1e-2", "latent", b, "star", CHOSEN) for b in (1e-3, 1e-2, 0.1, 0.3)],
    *[(f"beta 0.3, delta decoding, alpha {a:g}", "latent", 0.3, "star", dict(CHOSEN, alpha=a)) for a in (3e-3, 3e-2, 1e-1)],
    ("beta 0.3, delta, alpha 1e-2, re-encoding each step", "latent", 0.3, "star", dict(CHOSEN, reencode=True)),
    ("beta 0.3, delta, alpha 1e-2, hinge to logit 5", "latent", 0.3, "star", dict(CHOSEN, loss="hinge")),
    ("beta 0.3, delta, alpha 1e-2, forces lambda_bal", "latent", 0.3, "bal", CHOSEN),
    *[(f"beta 0.3, delta, alpha 1e-2, feet term {w:g}", "latent", 0.3, "star", dict(CHOSEN, foot_weight=w)) for w in (3e-4, 1e-3)],
    *[(f"input-AM, alpha {a:g}", "input", None, "star", dict(alpha=a)) for a in (1e-3, 1e-2, 1e-1)],
]


def _ablation_row(label: str, run: str, data: str, cfg: StabiliseConfig) -> dict[str, Any]:
    """One row (a cluster task too): stabilise on training states, judge both readings."""
    dataset = Dataset(data)
    robot = latentctl.load_robot(dataset.config["robot"])
    oracle = latentctl.StabilityOracle(robot)
    res = stabilise(run, dataset, cfg)
    readings = judge_readings(res["x"], res["x_first_decoded"], res["contacts"], res["meta"]["x_layout"], robot, oracle,
                              res["p_stable"], collisions=False)
    strict, loose = readings["strict"]["rates"], readings["loose"]["rates"]
    return {"setting": label, "run": Path(run).name, "config": dataclasses.asdict(cfg),
            **{f"strict_{k}": strict[k]["rate"] for k in ("success_and_feasible", "success", "no_slip", "dynamic", "fooled")},
            "loose_success": loose["success"]["rate"]}


def ablate(models: str | os.PathLike, data: str | os.PathLike, out: str | os.PathLike, episodes: int = 300,
           steps: int = 300, seed: int = 0, scheduler: str | None = None, workers: int = 1) -> list[dict[str, Any]]:
    """Run every ablation whose model exists in `models`; rows are cached in out/ablations.json. With
    `scheduler` (or workers > 1, a local Dask cluster) every row is a cluster task."""
    models, out = Path(models), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    dataset = Dataset(data)
    cache_path = out / "ablations.json"
    cache = {r["setting"]: r for r in json.loads(cache_path.read_text())} if cache_path.is_file() else {}
    jobs = []
    for label, kind, beta, forces, overrides in ABLATIONS:
        run = models / run_name(kind, beta, forces)
        if (run / "run.json").is_file():
            cfg = dataclasses.replace(StabiliseConfig(episodes=episodes, steps=steps, split="train", seed=seed), **overrides)
            jobs.append((label, str(run), str(dataset.path), cfg))
    todo = [j for j in jobs if j[0] not in cache]

    def keep(row: dict[str, Any]) -> None:
        cache[row["setting"]] = row
        cache_path.write_text(json.dumps(list(cache.values()), indent=1) + "\n")

    if scheduler is not None or workers > 1:
        from latentctl.cluster import cluster_client, run_tasks

        with cluster_client(scheduler, workers) as client:
            failed = run_tasks(client, _ablation_row, todo, [j[0] for j in todo], lambda i, row: keep(row))
        if failed:
            raise ValueError(f"{len(failed)} ablation(s) failed on the cluster after retries: " +
                             "; ".join(f"{k}: {v}" for k, v in sorted(failed.items())))
    else:
        for job in todo:
            keep(_ablation_row(*job))
    rows = [cache[label] for label, *_ in jobs]
    (out / "ablations.md").write_text(format_ablations(rows, episodes) + "\n")
    return rows


def format_ablations(rows: list[dict[str, Any]], episodes: int) -> str:
    lines = [f"Ablations ({episodes} unstable training-split states; strict = success and feasible; self-collision "
             "not checked here)", "",
             "| setting | strict % | strict success % | no slip % | dynamic % | loose % | fooled % |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['setting']} | {100 * r['strict_success_and_feasible']:.1f} | {100 * r['strict_success']:.1f} | "
                     f"{100 * r['strict_no_slip']:.1f} | {100 * r['strict_dynamic']:.1f} | {100 * r['loose_success']:.1f} | "
                     f"{100 * r['strict_fooled']:.1f} |")
    return "\n".join(lines)
