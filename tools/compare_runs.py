"""Compare two result trees file by file (two `latentctl reproduce` directories, two walks): identical or not.

    .venv/bin/python tools/compare_runs.py BEFORE AFTER

JSON files are compared without their wall-clock fields (seconds, timings, versions, cluster addresses, paths),
npz files array by array and weights (.pt) tensor by tensor (exactly), every other file byte by byte; figures, GIFs and reports are skipped, and
so are the timing files (bench.json, solvers.json, timings.json). Prints the count and every file that differs
(docs/lab/2026-12-22-restructuring.md)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

SKIPPED_KEYS = {"seconds", "generation_seconds_last_run", "cluster_address_last_run", "train_seconds",
                "robustify_seconds", "planning_seconds", "planning_seconds_total", "nominal_seconds",
                "latentctl_version", "files", "descent_steps", "real_time"}
SKIPPED_FILES = {"timings.json", "bench.json", "solvers.json"}
SKIPPED_SUFFIXES = {".png", ".gif", ".html", ".md", ".lock", ".jsonl"}
SKIPPED_ARRAYS = {"key", "planning_seconds", "descent_steps"}


def _strip(o):
    """A JSON value without its wall-clock fields, paths replaced by a placeholder."""
    if isinstance(o, dict):
        return {k: _strip(v) for k, v in o.items() if k not in SKIPPED_KEYS and not k.endswith(("_seconds", "_s"))
                and "time" not in k}
    if isinstance(o, list):
        return [_strip(v) for v in o]
    return "<path>" if isinstance(o, str) and "/" in o and ("runs" in o or o.startswith("/")) else o


def same(a: Path, b: Path) -> bool:
    if a.suffix == ".json":
        return _strip(json.loads(a.read_text())) == _strip(json.loads(b.read_text()))
    if a.suffix == ".npz":
        x, y = np.load(a), np.load(b)
        return set(x.files) == set(y.files) and all(np.array_equal(x[k], y[k]) for k in x.files if k not in SKIPPED_ARRAYS)
    if a.suffix == ".pt":   # weights: the tensors (a zip's bytes carry its archive's name)
        import torch

        x, y = torch.load(a, weights_only=True), torch.load(b, weights_only=True)
        return x.keys() == y.keys() and all(torch.equal(x[k], y[k]) for k in x)
    return a.read_bytes() == b.read_bytes()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("before", type=Path)
    p.add_argument("after", type=Path)
    args = p.parse_args()
    identical, differ = 0, []
    for f in sorted(x for x in args.before.rglob("*") if x.is_file()):
        rel = f.relative_to(args.before)
        if f.suffix in SKIPPED_SUFFIXES or rel.name in SKIPPED_FILES:
            continue
        g = args.after / rel
        if not g.exists():
            differ.append(f"{rel} (missing after)")
        elif same(f, g):
            identical += 1
        else:
            differ.append(str(rel))
    print(f"{identical} identical; {len(differ)} differ")
    for d in differ:
        print(f"  differs: {d}")


if __name__ == "__main__":
    main()
