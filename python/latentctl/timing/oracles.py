"""`latentctl bench`: the paper's timing claim measured on the same states, in one run: the learned oracle
(torch eager single/batched, the C++ network oracle single/batched; CUDA when present) against the analytical
one (lp label single/batched, Ipopt exact cone). The paper: 0.72 ms (network) vs 6.56 ms (analytical)."""

from __future__ import annotations

import os
import time
from typing import TYPE_CHECKING, Any, Callable

import numpy as np
import torch

if TYPE_CHECKING:
    from latentctl.data import Dataset

PAPER_MS = {"network": 0.72, "analytical": 6.56}


def _time(fn: Callable[[], Any], states: int, min_seconds: float = 0.3, repeats: int = 3) -> float:
    """Best-of-repeats seconds per state."""
    fn()  # warm up
    best = float("inf")
    for _ in range(repeats):
        calls, t0 = 0, time.perf_counter()
        while True:
            fn()
            calls += 1
            elapsed = time.perf_counter() - t0
            if elapsed >= min_seconds / repeats:
                break
        best = min(best, elapsed / calls / states)
    return best


def oracle_timings(run: str, x: np.ndarray, q: np.ndarray, g: np.ndarray, contacts: np.ndarray,
                   dataset: "Dataset", single: int = 200, ipopt_states: int = 20,
                   analytical: bool = True) -> list[dict[str, Any]]:
    """Per-state seconds of each oracle on the same states of `dataset` (x: model inputs (N, d) of those
    states); the analytical oracles carry the dataset's physics. The analytical rows (and the speed-up column
    against Ipopt) only with `analytical`."""
    from latentctl.export import export_network
    from latentctl.models.checkpoint import load_checkpoint

    model, info = load_checkpoint(run)
    net = export_network(run)
    xt = torch.as_tensor(x, dtype=torch.float32)
    x32 = np.ascontiguousarray(x, dtype=np.float32)
    n = len(x)
    single, ipopt_states = min(single, n), min(ipopt_states, n)
    robot = dataset.robot()
    lp, ipopt = dataset.oracle(robot), dataset.oracle(robot, backend="ipopt")
    kind = info["model"]["kind"]
    unstable = ~lp.check_batch(q, g, contacts, False, False, depth=False)["stable"]
    unstable_q, unstable_g, unstable_c = q[unstable], g[unstable], contacts[unstable]

    def torch_single():
        with torch.no_grad():
            for i in range(single):
                model.stability_probability(xt[i:i + 1])

    def torch_batch():
        with torch.no_grad():
            model.stability_probability(xt)

    rows = [
        (f"network ({kind}), torch eager, single state", "network", lambda: torch_single(), single),
        (f"network ({kind}), torch eager, batch of {n}", "network", torch_batch, n),
        (f"network ({kind}), C++, single state", "network", lambda: [net.probabilities(x32[i]) for i in range(single)], single),
        (f"network ({kind}), C++, batch of {n}", "network", lambda: net.probabilities(x32), n),
        ("analytical lp (label), single state", "analytical",
         lambda: [lp.label(q[i], g[i], contacts[i]) for i in range(single)], single),
        (f"analytical lp (label), batch of {n}", "analytical",
         lambda: lp.check_batch(q, g, contacts, False, False, depth=False), n),
        (f"analytical lp (label + depth), batch of {n}", "analytical", lambda: lp.check_batch(q, g, contacts, False, False), n),
        *([(f"analytical lp (label + forces), the {len(unstable_q)} unstable states, batch", "analytical",
            lambda: lp.check_batch(unstable_q, unstable_g, unstable_c), len(unstable_q))] if len(unstable_q) else []),
        ("analytical lp (label + forces), single state", "analytical",
         lambda: [lp.check(q[i], g[i], contacts[i]) for i in range(single)], single),
        ("analytical lp feasible-region polygon + margin, single state", "analytical",
         lambda: [lp.feasible_region(q[i], g[i], contacts[i]) for i in range(min(50, n))], min(50, n)),
        ("analytical ipopt (exact cone), single state", "analytical",
         lambda: [ipopt.check(q[i], g[i], contacts[i]) for i in range(ipopt_states)], ipopt_states),
    ]
    if torch.cuda.is_available():
        gpu_model = model.to("cuda")
        xg = xt.to("cuda")

        def cuda_batch():
            with torch.no_grad():
                gpu_model.stability_probability(xg)
            torch.cuda.synchronize()

        rows.append((f"network ({kind}), torch CUDA, batch of {n}", "network", cuda_batch, n))
    out = [{"oracle": name, "family": family, "seconds_per_state": _time(fn, states)}
           for name, family, fn, states in rows if analytical or family == "network"]
    if analytical:
        add_speed_ups(out)
    return out


def bench_run(run: str | os.PathLike, data: "str | os.PathLike | Dataset", states: int = 1000,
              analytical: bool = True) -> list[dict[str, Any]]:
    """`oracle_timings` of run `run` on the first `states` test states of its dataset `data`, in the run's own
    x layout (`latentctl bench`, and the report of `reproduce`)."""
    from latentctl.runs import open_run

    opened = open_run(run, data)
    cols = opened.dataset.columns("test")
    x = opened.arrays("test")["x"]
    n = min(states, len(x))
    return oracle_timings(str(run), x[:n], cols["q"][:n], cols["g_b"][:n], cols["contacts"][:n], opened.dataset,
                          analytical=analytical)


def add_speed_ups(rows: list[dict[str, Any]]) -> None:
    """Set each row's speed-up against the Ipopt row."""
    ref = next(r["seconds_per_state"] for r in rows if r["oracle"].startswith("analytical ipopt"))
    for r in rows:
        r["speed_up_vs_ipopt"] = ref / r["seconds_per_state"]


def format_timings(rows: list[dict[str, Any]]) -> str:
    lines = ["| oracle | ms per state | states per second | vs Ipopt exact | paper (ms) |", "|---|---|---|---|---|"]
    for r in rows:
        s = r["seconds_per_state"]
        lines.append(f"| {r['oracle']} | {1e3 * s:.4f} | {1 / s:,.0f} | {r['speed_up_vs_ipopt']:,.1f}x | "
                     f"{PAPER_MS[r['family']]} ({r['family']}) |")
    return "\n".join(lines)
