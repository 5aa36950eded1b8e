"""The per-robot rows of docs/robots.md from `latentctl reproduce --robot NAME --quick --out DIR` runs:
classifier accuracy, strict Table I of latent-AM, the two-cycle walk in MuJoCo (open and closed loop).

    .venv/bin/python tools/robots_reproduce.py NAME=DIR [NAME=DIR ...]   # prints a Markdown table
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def row(name: str, run: Path) -> str:
    ev = json.loads((run / "latent" / "evaluation.json").read_text())
    strict = json.loads((run / "stab-latent" / "results.json").read_text())["strict"]["rates"]
    oracle = json.loads((run / "stab-oracle" / "results.json").read_text())["strict"]["rates"]
    episodes = json.loads((run / "pipeline.json").read_text())["episodes"]

    def rate(r: dict) -> str:
        r = r["success_and_feasible"]
        return f"{100 * r['rate']:.1f} ({100 * r['ci95'][0]:.1f}–{100 * r['ci95'][1]:.1f})"

    def walk(d: str) -> str:
        m = json.loads((run / d / "simulation.json").read_text())["metrics"]
        return (f"{100 * m['forward_distance_m']:.1f} cm, {'fell' if m['fell'] else 'no fall'}, "
                f"{100 * m['contact_agreement_all_feet']:.1f} %, {1e3 * m['slip_per_contact_phase_m']['median']:.1f} mm")

    return (f"| {name} | {100 * ev['stability_accuracy']:.2f} / {100 * ev['stance_accuracy']:.1f} | {rate(strict)} "
            f"of {episodes} | {rate(oracle)} | {walk('walk')} | {walk('walk-closed-loop')} |")


if __name__ == "__main__":
    print("| robot | classifier accuracy % (stability / stance) | strict Table I, latent-AM % (95 % CI) | "
          "the same, oracle head (the bound) | walk, open loop: forward, fall, contacts as planned, slip median | "
          "walk, closed loop |")
    print("|---|---|---|---|---|---|")
    for arg in sys.argv[1:]:
        name, _, path = arg.partition("=")
        print(row(name, Path(path)))
