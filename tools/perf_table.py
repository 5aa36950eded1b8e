"""The oracles' speed figures (docs/performance.md), measured on the same states in one run, optionally beside
other builds of latentctl (`--baseline [LABEL=]DIR`, repeatable: a folder holding an older installed `latentctl`
package), so that before and after come from the same machine at the same time.

    python tools/perf_table.py [--baseline [LABEL=]DIR ...] [--n 88000] [--rounds 2] [--only KEYS] [--out perf.json]

Rows: the lp label (batch and single calls from Python), the C++ network oracle against torch, the force QP on
unstable states, Ipopt's exact cone on unstable states, dataset generation, and strict judging of 1000 x 300
poses. Each timed figure is the best of three repeats in a process, and of `--rounds` processes per build
(alternating); generation is timed once per process.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

ROWS = [  # key, label, unit, goal
    ("lp_label_batch", "lp label + depth, batch, per state (dataset test states)", "µs", "≤ 3"),
    ("lp_label_only_batch", "lp label alone (depth=False), batch, per state (dataset test states)", "µs", "≤ 3"),
    ("lp_label_batch_random", "lp label + depth, batch, per state (random tilted states, 3-4 contacts)", "µs", "≤ 3"),
    ("lp_label_single", "lp label, single call from Python", "µs", "≤ 3"),
    ("network_single", "network oracle, C++, single call", "µs", "≤ 3"),
    ("network_batch", "network oracle, C++, batch of 1000, per state", "µs", "≤ torch batch"),
    ("torch_batch", "network oracle, torch, batch of 1000, per state", "µs", "-"),
    ("force_qp_unstable", "label + force QP, unstable states, batch, per state", "µs", "≤ 50"),
    ("ipopt_unstable", "Ipopt exact cone, unstable states, median per state", "ms", "≤ 20"),
    ("generation", "dataset generation, 88,000 states, 2 workers", "s", "≤ 10"),
    ("judging", "strict judging of 1000 x 300 poses, self-collision included", "s", "≤ 5"),
]


def best_of(fn: Callable[[], Any], repeats: int = 3, min_seconds: float = 0.2) -> float:
    """Best-of-`repeats` seconds per call of fn, each repeat at least min_seconds: latentctl bench's timer
    (the one of the build under test)."""
    from latentctl.timing.oracles import _time

    return _time(fn, states=1, min_seconds=repeats * min_seconds, repeats=repeats)


def measure(n: int, workers: int, only: set[str] | None = None) -> dict[str, float]:
    """Every row's figure (those in `only`, if given) with the latentctl on sys.path."""
    import torch

    import latentctl
    from latentctl.judge.physics import Trajectories, judge
    from latentctl.data import GenerationConfig, generate
    from latentctl.export import export_network
    from latentctl.models import LatentModel, ModelConfig
    from latentctl.training import save_checkpoint

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from helpers import random_static_states

    out: dict[str, float] = {"version": latentctl.__version__}

    def want(key: str) -> bool:
        return only is None or key in only

    tmp = Path(tempfile.mkdtemp(prefix="perf_"))
    t0 = time.perf_counter()
    data = generate(GenerationConfig(n=n, seed=0), tmp / "data", workers=workers, progress=False, log=lambda s: None)
    if want("generation"):
        out["generation"] = time.perf_counter() - t0
    robot = data.robot()
    lp = data.oracle(robot)
    cols = data.columns("test")
    q, g, c = cols["q"][:1000], cols["g_b"][:1000], cols["contacts"][:1000]
    if want("lp_label_batch") or want("lp_label_only_batch"):
        out["lp_label_batch"] = 1e6 * best_of(lambda: lp.check_batch(q, g, c, False, False)) / len(q)
    if want("lp_label_only_batch"):
        try:  # the label alone, where this build has it
            lp.check_batch(q[:1], g[:1], c[:1], False, False, depth=False)
            out["lp_label_only_batch"] = 1e6 * best_of(lambda: lp.check_batch(q, g, c, False, False, depth=False)) / len(q)
        except TypeError:
            out["lp_label_only_batch"] = out["lp_label_batch"]
    qr, gr, cr = random_static_states(robot, 1000, seed=0)
    if want("lp_label_batch_random"):
        out["lp_label_batch_random"] = 1e6 * best_of(lambda: lp.check_batch(qr, gr, cr, False, False)) / len(qr)
    label = getattr(lp, "label", None)
    if label is not None:
        single = lambda: [label(q[i], g[i], c[i]) for i in range(200)]  # noqa: E731
    else:
        single = lambda: [lp.check_batch(q[i], g[i], c[i], False, False) for i in range(200)]  # noqa: E731
    if want("lp_label_single"):
        out["lp_label_single"] = 1e6 * best_of(single) / 200

    unstable = ~lp.check_batch(qr, gr, cr, False, False)["stable"]
    qu, gu, cu = qr[unstable], gr[unstable], cr[unstable]
    out["unstable_states"] = int(unstable.sum())
    if want("force_qp_unstable"):
        out["force_qp_unstable"] = 1e6 * best_of(lambda: lp.check_batch(qu, gu, cu)) / len(qu)
    if want("ipopt_unstable"):
        ipopt = data.oracle(robot, backend="ipopt")
        times = []
        for i in range(20):
            t = time.perf_counter()
            ipopt.check(qu[i], gu[i], cu[i])
            times.append(time.perf_counter() - t)
        out["ipopt_unstable"] = 1e3 * float(np.median(times))

    torch.manual_seed(0)
    model = LatentModel(ModelConfig(kind="latent")).eval()
    x = np.hstack([q, robot.foot_positions(q).reshape(len(q), 12), np.zeros((len(q), 24)), g]).astype(np.float32)
    xt = torch.as_tensor(x)
    model.standardizer.set(xt.mean(0), xt.std(0) + 1e-3)
    run = tmp / "run"
    save_checkpoint(run, model, {"dataset": {}, "train": {}})
    net = export_network(run)
    if want("network_single"):
        out["network_single"] = 1e6 * best_of(lambda: [net.probabilities(x[i]) for i in range(200)]) / 200
    if want("network_batch"):
        out["network_batch"] = 1e6 * best_of(lambda: net.probabilities(x)) / len(x)

    def torch_batch():
        with torch.no_grad():
            model.stability_probability(xt)

    if want("torch_batch"):
        out["torch_batch"] = 1e6 * best_of(torch_batch) / len(x)
    if not want("judging"):
        return out

    # 1000 episodes of 301 poses: each unstable test state moved smoothly towards standing (a stabilisation's
    # trajectory without the model), its gravity and contacts kept.
    tq, tg, tc = cols["q"], cols["g_b"], cols["contacts"]
    pick = np.flatnonzero(~cols["stable"])[:1000]
    s = np.linspace(0.0, 1.0, 301)[None, :, None]
    q0 = tq[pick][:, None]
    traj = Trajectories(q=np.ascontiguousarray(q0 + s * 0.3 * (robot.standing - q0)),
                        g_b=np.ascontiguousarray(np.repeat(tg[pick][:, None], 301, axis=1)), contacts=tc[pick])
    robot.self_collision(robot.standing)  # build the collision model outside the timing
    t0 = time.perf_counter()
    judge(traj, robot, lp, "strict")
    out["judging"] = time.perf_counter() - t0
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", action="append", default=[], metavar="[LABEL=]DIR",
                    help="folder holding an older installed latentctl package, measured first (repeatable: one "
                         "column each, in order; LABEL names the column, default 'before')")
    ap.add_argument("--n", type=int, default=88_000, help="states generated (and timed)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=2, help="alternating runs of each build; each figure's best is kept")
    ap.add_argument("--out", help="JSON of the figures")
    ap.add_argument("--only", help="comma-separated row keys to time (default: every row; keys: "
                                   + ", ".join(k for k, *_ in ROWS) + ")")
    ap.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    only = set(args.only.split(",")) if args.only else None
    if only is not None and not only <= {k for k, *_ in ROWS}:
        ap.error(f"--only: unknown row keys {sorted(only - {k for k, *_ in ROWS})}")
    if args.measure:
        print(json.dumps(measure(args.n, args.workers, only)))
        return
    results: dict[str, dict[str, float]] = {}
    rounds: dict[str, list[dict[str, float]]] = {}
    # Rounds alternate the builds, and each figure keeps its best: on a shared machine a whole process can land
    # in a slow spell, which one round would charge to one build.
    builds = [tuple(b.split("=", 1)) if "=" in b else ("before", b) for b in args.baseline] + [("after", None)]
    if len({name for name, _ in builds}) != len(builds):
        ap.error("--baseline: give each column its own LABEL=DIR")
    for _ in range(args.rounds):
        for name, path in builds:
            env = dict(os.environ)
            if path:
                env["PYTHONPATH"] = os.pathsep.join([str(Path(path).resolve())] + env.get("PYTHONPATH", "").split(os.pathsep))
            proc = subprocess.run([sys.executable, __file__, "--measure", "--n", str(args.n), "--workers",
                                   str(args.workers), *(["--only", args.only] if args.only else [])],
                                  env=env, capture_output=True, text=True, check=True)
            got = json.loads(proc.stdout.strip().splitlines()[-1])
            rounds.setdefault(name, []).append(got)
            results[name] = {k: min(v, results[name][k]) if isinstance(v, float) and name in results else v
                             for k, v in got.items()}
    names = list(results)
    # each cell: the best process's figure, and with three rounds or more the median's in parentheses; the
    # speed-up: the first column's best over the last's
    def cell(v: float) -> str:
        return f"{v:.3g}" if v < 100 else f"{v:.0f}"

    head = "| figure | unit | " + " | ".join(names) + (" | speed-up" if len(names) >= 2 else "") + " | goal |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for key, label, unit, goal in ROWS:
        if key not in results[names[-1]]:
            continue
        vals = [results[k][key] for k in names]
        cells = [cell(v) + (f" ({cell(float(np.median([r[key] for r in rounds[k]])))})" if args.rounds >= 3 else "")
                 for k, v in zip(names, vals)]
        ratio = [f"{vals[0] / vals[-1]:.1f}x"] if len(vals) >= 2 else []
        lines.append("| " + " | ".join([label, unit, *cells, *ratio, goal]) + " |")
    print("\n".join(lines))
    if args.out:
        Path(args.out).write_text(json.dumps({**results, "rounds": rounds}, indent=1))


if __name__ == "__main__":
    main()
