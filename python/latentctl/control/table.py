"""Table I: stabilisation results under the strict protocol and the paper's looser reading, beside the
paper's numbers, with 95 % Wilson intervals."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

import latentctl
from latentctl.control.judge import MARGINS, judge_readings
from latentctl.io import write_json_atomic

PAPER = {"latent": {"success": 0.946, "feasible": 1.0, "success_and_feasible": 0.946},
         "input": {"success": 0.626, "feasible": 0.593, "success_and_feasible": 0.259}}


def evaluate_result(res_dir: str | os.PathLike, collisions: bool = True) -> dict[str, Any]:
    """Judge RES/trajectories.npz in both readings; writes RES/results.json."""
    res_dir = Path(res_dir)
    meta = json.loads((res_dir / "config.json").read_text())
    data = np.load(res_dir / "trajectories.npz")
    robot = latentctl.load_robot(json.loads((Path(meta["dataset"]) / "dataset.json").read_text())["config"]["robot"])
    oracle = latentctl.StabilityOracle(robot)
    out: dict[str, Any] = {"method": meta["method"], "config": meta["config"], "run": meta["run"]}
    out.update(judge_readings(data["x"], data["x_first_decoded"], data["contacts"], meta["x_layout"], robot, oracle,
                              data["p_stable"], meta["rate_hz"], collisions))
    write_json_atomic(res_dir / "results.json", out)
    return out


def _cell(rates: dict, key: str) -> str:
    r = rates[key]
    lo, hi = r["ci95"]
    return f"{100 * r['rate']:.1f} ({100 * lo:.1f}-{100 * hi:.1f})"


def format_table(results: list[dict[str, Any]]) -> str:
    margins = [int(round(100 * k)) for k in MARGINS]
    lines = ["Table I (success = CoM in the support polygon shrunk by k % of its area at the final step; "
             "95 % Wilson intervals)", ""]
    head = "| method | reading | " + " | ".join(f"k={m}%" for m in margins) + \
           " | region label | no slip | g_b ok | kinematic | dynamic | success & feasible | fooled | paper success / feasible / both |"
    lines += [head, "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"]
    for res in results:
        for reading in ("strict", "loose"):
            r = res[reading]["rates"]
            paper = PAPER.get(res["method"], {})
            cells = [_cell(r, f"success_{m}") for m in margins]
            cells.append(_cell(r, "oracle_final"))
            cells += [_cell(r, k) if k in r else "-" for k in ("no_slip", "gravity_consistent")]
            cells += [_cell(r, "kinematic"), _cell(r, "dynamic"), _cell(r, "success_and_feasible")]
            cells.append(_cell(r, "fooled") if "fooled" in r else "-")
            cells.append(f"{100 * paper.get('success', float('nan')):.1f} / {100 * paper.get('feasible', float('nan')):.1f}"
                         f" / {100 * paper.get('success_and_feasible', float('nan')):.1f}" if reading == "loose" else "")
            lines.append(f"| {res['method']}-AM | {reading} | " + " | ".join(cells) + " |")
    lines.append("")
    for res in results:
        d = res["strict"]["distributions"]
        lines.append(f"{res['method']}-AM (strict): max joint speed median {d['max_speed']['p50']:.2f}, p99 "
                     f"{d['max_speed']['p99']:.2f}, max {d['max_speed']['p100']:.2f} rad/s; max acceleration median "
                     f"{d['max_acceleration']['p50']:.1f} rad/s^2"
                     + (f"; max foot slip median {100 * d['max_slip']['p50']:.2f} cm" if "max_slip" in d else ""))
    return "\n".join(lines)
