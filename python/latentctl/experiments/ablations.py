"""The stabilisation ablation table: each mechanism of docs/design-learning.md a row, on unstable training-split states
(settings are chosen there; the test split is kept for the final table). Models come from a sweep directory
(`latentctl sweep`): latent-beta=B-forces=F and input-forces=F runs."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

from dataclasses import dataclass

from latentctl.cluster import map_tasks
from latentctl.judge.physics import judge_readings
from latentctl.experiments.stabilise import StabiliseConfig, stabilise
from latentctl.data import Dataset
from latentctl.io import write_json_atomic, write_text_atomic
from latentctl.runs import run_name

PAPER = dict(delta_decoding=False, alpha=1e-3, head="latent", contact="free", loss="bce")
CHOSEN = dict(delta_decoding=True, alpha=1e-2, head="latent", contact="free", loss="bce")
PROJECT = dict(CHOSEN, contact="project")
POSE = dict(delta_decoding=True, alpha=3e-3, head="pose", contact="project", loss="margin")


@dataclass(frozen=True)
class Ablation:
    """One row: a model of the sweep (kind, beta, forces), optionally robustified first (`derive`: 'pose'
    fits the pose head, 'rounds' runs oracle-in-the-loop rounds on the run's own head), and the
    StabiliseConfig overrides."""

    label: str
    kind: str
    beta: float | None
    forces: str
    overrides: dict[str, Any]
    derive: str | None = None


ABLATIONS: list[Ablation] = [
    *[Ablation(f"beta {b:g}, paper decoding, alpha 1e-3", "latent", b, "star", PAPER) for b in (1e-3, 1e-2, 0.1, 0.3)],
    *[Ablation(f"beta {b:g}, delta decoding, alpha 1e-2", "latent", b, "star", CHOSEN) for b in (1e-3, 1e-2, 0.1, 0.3)],
    *[Ablation(f"beta 0.3, delta decoding, alpha {a:g}", "latent", 0.3, "star", dict(CHOSEN, alpha=a)) for a in (3e-3, 3e-2, 1e-1)],
    Ablation("beta 0.3, delta, alpha 1e-2, re-encoding each step", "latent", 0.3, "star", dict(CHOSEN, reencode=True)),
    Ablation("beta 0.3, delta, alpha 1e-2, hinge to logit 5", "latent", 0.3, "star", dict(CHOSEN, loss="hinge")),
    Ablation("beta 0.3, delta, alpha 1e-2, forces lambda_bal", "latent", 0.3, "bal", CHOSEN),
    *[Ablation(f"beta 0.3, delta, alpha 1e-2, feet term {w:g}", "latent", 0.3, "star", dict(CHOSEN, foot_weight=w))
      for w in (3e-4, 1e-3)],
    # the levers of the robust latent space, one at a time, then combined
    *[Ablation(f"beta {b:g}, latent head, contact-consistent decoding", "latent", b, "star", PROJECT) for b in (1e-3, 0.3)],
    Ablation("beta 0.001, latent head + oracle rounds", "latent", 1e-3, "star", CHOSEN, derive="rounds"),
    Ablation("beta 0.001, latent head + oracle rounds, contact-consistent", "latent", 1e-3, "star", PROJECT, derive="rounds"),
    Ablation("beta 0.001, pose head, free contacts", "latent", 1e-3, "star", dict(POSE, contact="free"), derive="pose"),
    Ablation("beta 0.001, pose head, contact-consistent, BCE", "latent", 1e-3, "star", dict(POSE, loss="bce"), derive="pose"),
    *[Ablation(f"beta 0.001, pose head, contact-consistent, margin hinge, alpha {a:g}", "latent", 1e-3, "star",
               dict(POSE, alpha=a), derive="pose") for a in (1e-3, 3e-3, 1e-2)],
    Ablation("beta 0.001, pose head, contact-consistent, margin hinge, certified stop 5 mm", "latent", 1e-3, "star",
             dict(POSE, certify=0.005), derive="pose"),
    Ablation("beta 0.001, pose head, contact-consistent, paper decoding", "latent", 1e-3, "star",
             dict(POSE, delta_decoding=False), derive="pose"),
    *[Ablation(f"beta {b:g}, pose head, contact-consistent, margin hinge", "latent", b, "star", POSE, derive="pose")
      for b in (1e-2, 0.3)],
    *[Ablation(f"input-AM, alpha {a:g}", "input", None, "star", dict(alpha=a, contact="free")) for a in (1e-3, 1e-2, 1e-1)],
    Ablation("input-AM, alpha 0.001, contact-consistent", "input", None, "star", dict(alpha=1e-3, contact="project")),
    Ablation("input-AM, alpha 0.001, contact-consistent, + oracle rounds", "input", None, "star",
             dict(alpha=1e-3, contact="project"), derive="rounds"),
]


def _derived_run(models: Path, out: Path, row: Ablation, data: str, mining_episodes: int) -> Path:
    """The run a row uses: the sweep's, or a robustified copy of it in out/models (made once)."""
    from latentctl.training.evaluate import evaluate_run
    from latentctl.training.robustify import RobustifyConfig, robustify

    run = models / run_name(row.kind, row.beta, row.forces)
    if row.derive is None:
        return run
    contact = row.overrides.get("contact", "project")  # rounds mine with the row's own decoding
    derived = out / "models" / (f"{run.name}-pose" if row.derive == "pose" else f"{run.name}-rounds-{contact}")
    if not (derived / "evaluation.json").is_file():
        head = "pose" if row.derive == "pose" else ("latent" if row.kind == "latent" else "auto")
        rounds = 0 if row.derive == "pose" else None  # None: the head's default
        robustify(run, data, derived, RobustifyConfig(rounds=rounds, head=head, episodes=mining_episodes,
                                                      stabilise=dict(contact=contact)), progress=False)
        evaluate_run(derived, data)
    return derived


def _ablation_row(label: str, run: str, data: str, cfg: StabiliseConfig) -> dict[str, Any]:
    """One row (a cluster task too): stabilise on training states, judge both readings."""
    dataset = Dataset(data)
    robot = dataset.robot()
    oracle = dataset.oracle(robot)
    res = stabilise(run, dataset, cfg)
    readings = judge_readings(res.x, res.x_first_decoded, res.contacts, res.meta["x_layout"], robot, oracle,
                              res.p_stable, collisions=False)
    strict, loose = readings["strict"]["rates"], readings["loose"]["rates"]
    info = json.loads((Path(run) / "run.json").read_text())
    evaluation = json.loads((Path(run) / "evaluation.json").read_text()) if (Path(run) / "evaluation.json").is_file() else {}
    summary = info.get("summary", {})
    seconds = summary.get("train_seconds", 0.0) + info.get("robustify", {}).get("seconds", 0.0)
    return {"setting": label, "run": Path(run).name, "config": dataclasses.asdict(cfg),
            **{f"strict_{k}": strict[k]["rate"] for k in ("success_and_feasible", "success", "no_slip", "dynamic", "fooled")},
            "loose_success": loose["success"]["rate"],
            "joint_error_median": evaluation.get("joint_error_max_per_state", {}).get("median"),
            "train_seconds": seconds, "mean_steps": float(res.steps.mean())}


def ablate(models: str | os.PathLike, data: str | os.PathLike, out: str | os.PathLike, episodes: int = 300,
           steps: int = 300, seed: int = 0, scheduler: str | None = None, workers: int = 1,
           mining_episodes: int = 2000, derived: bool = True) -> list[dict[str, Any]]:
    """Run every ablation whose model exists in `models`; rows are cached in out/ablations.json. Robustified
    runs (pose head, oracle rounds with `mining_episodes` per round) are derived into out/models first
    (`derived=False` leaves their rows out). Each row is a task of latentctl.cluster.map_tasks: inline, on a
    local cluster of `workers` processes, or on `scheduler`."""
    models, out = Path(models), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    dataset = Dataset(data)
    cache_path = out / "ablations.json"
    cache = {r["setting"]: r for r in json.loads(cache_path.read_text())} if cache_path.is_file() else {}
    jobs = []
    for row in ABLATIONS:
        if (derived or row.derive is None) and (models / run_name(row.kind, row.beta, row.forces) / "run.json").is_file():
            run = _derived_run(models, out, row, str(dataset.path), mining_episodes)
            cfg = dataclasses.replace(StabiliseConfig(episodes=episodes, steps=steps, split="train", seed=seed), **row.overrides)
            jobs.append((row.label, str(run), str(dataset.path), cfg))
    todo = [j for j in jobs if j[0] not in cache]

    def keep(row: dict[str, Any]) -> None:
        cache[row["setting"]] = row
        write_json_atomic(cache_path, list(cache.values()), indent=1)

    map_tasks(_ablation_row, todo, [j[0] for j in todo], what="ablation", workers=workers, scheduler=scheduler,
              on_done=lambda i, row: keep(row))
    rows = [cache[job[0]] for job in jobs]
    write_text_atomic(out / "ablations.md", format_ablations(rows, episodes) + "\n")
    return rows


def format_ablations(rows: list[dict[str, Any]], episodes: int) -> str:
    lines = [f"Ablations ({episodes} unstable training-split states; strict = success and feasible; self-collision "
             "not checked here)", "",
             "| setting | strict % | strict success % | no slip % | dynamic % | loose % | fooled % | joint err median rad "
             "| train s | steps |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        err = r.get("joint_error_median")
        lines.append(f"| {r['setting']} | {100 * r['strict_success_and_feasible']:.1f} | {100 * r['strict_success']:.1f} | "
                     f"{100 * r['strict_no_slip']:.1f} | {100 * r['strict_dynamic']:.1f} | {100 * r['loose_success']:.1f} | "
                     f"{100 * r['strict_fooled']:.1f} | {'-' if err is None else f'{err:.3f}'} | "
                     f"{r.get('train_seconds', 0.0):.0f} | {r.get('mean_steps', float('nan')):.0f} |")
    return "\n".join(lines)
