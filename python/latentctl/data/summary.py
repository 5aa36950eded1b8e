"""The summary of a dataset (`latentctl inspect`, summary.json): counts and stable fractions per stance,
rejections by reason, the fraction of labels the torque limits decide; of moving states, the fraction the motion
decides."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from latentctl.gait import LEGS
from latentctl.data.dataset import Dataset
from latentctl.data.generate import REJECTION_REASONS


def summarise(dataset: Dataset) -> dict[str, Any]:
    """Counts per stance, stable fraction per stance, rejections by reason, torque-decided fraction."""
    import pyarrow.parquet as pq

    cols = dataset.columns()
    rejections = dict.fromkeys(REJECTION_REASONS, 0)
    for k in range(dataset.num_shards):
        meta = json.loads(pq.read_schema(dataset.shard_path(k)).metadata[b"latentctl"])
        for reason, count in meta["rejections"].items():
            rejections[reason] += count
    stable = cols["stable"]
    polygon = cols["support_margin"] > 0
    decided = stable != polygon
    per_stance = []
    gait = dataset.gait
    if dataset.config.get("motion_source") == "gaits":   # stance: the contact set's code (experiments.gait_states)
        rows = [(int(s), [f for f in range(4) if not (int(s) >> f) & 1]) for s in np.unique(cols["stance"])]
    else:
        rows = [(s, list(gait.swing_feet(s))) for s in range(gait.num_stances)]
    for s, swing in rows:
        m = cols["stance"] == s
        per_stance.append({
            "stance": s,
            "swing_foot": "+".join(LEGS[f] for f in swing) if len(swing) else None,
            "count": int(m.sum()),
            "stable_fraction": float(stable[m].mean()) if m.any() else float("nan"),
            "torque_decided_fraction": float(decided[m].mean()) if m.any() else float("nan"),
        })
    attempts = len(stable) + sum(rejections.values())
    moving = {}
    if dataset.dynamic:  # what the motion does: the labels the same poses would have at rest
        moving = {"stable_at_rest_fraction": float(cols["stable_at_rest"].mean()),
                  "motion_decided_fraction": float((cols["stable_at_rest"] != stable).mean())}
    return {
        "states": int(len(stable)),
        "train": int((~cols["test"]).sum()),
        "test": int(cols["test"].sum()),
        "stable_fraction": float(stable.mean()),
        "torque_decided_fraction": float(decided.mean()),
        "troubled_solves": int((cols["status"] != 0).sum()),
        "rejections": rejections,
        "acceptance_rate": float(len(stable) / attempts) if attempts else float("nan"),
        "per_stance": per_stance,
        **moving,
    }


def format_summary(summary: dict[str, Any]) -> str:
    lines = [
        f"{summary['states']} states ({summary['train']} train / {summary['test']} test), "
        f"stable {100 * summary['stable_fraction']:.1f} %, labels decided by the torque limits"
        f"{' and the motion' if 'motion_decided_fraction' in summary else ''} "
        f"(differ from the support-polygon test) {100 * summary['torque_decided_fraction']:.2f} %",
        "rejected: " + ", ".join(f"{k} {v}" for k, v in summary["rejections"].items())
        + f"  (acceptance {100 * summary['acceptance_rate']:.1f} %); troubled solves {summary['troubled_solves']}",
        f"{'stance':>6s} {'swing':>6s} {'count':>7s} {'stable %':>9s} {'torque-decided %':>17s}",
    ]
    if "motion_decided_fraction" in summary:
        lines.insert(1, f"moving states: stable at rest {100 * summary['stable_at_rest_fraction']:.1f} %, labels the motion "
                        f"changes {100 * summary['motion_decided_fraction']:.2f} %")
    for row in summary["per_stance"]:
        lines.append(f"{row['stance']:6d} {row['swing_foot'] or '-':>6s} {row['count']:7d} "
                     f"{100 * row['stable_fraction']:9.1f} {100 * row['torque_decided_fraction']:17.2f}")
    return "\n".join(lines)
