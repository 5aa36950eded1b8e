"""The core's dense solvers against maintained ones, from Python, on the problems the oracle solves for the same
states (docs/performance.md#maintained-solvers-side-by-side): the depth LP against HiGHS (SciPy), lambda* of the stable
states and the L1 fallback of the unstable ones against ProxQP (proxsuite, when installed). Every call crosses
Python on both sides; the C++-only comparison with Clp and eiquadprog is tools/solver_bench.py."""

from __future__ import annotations

import numpy as np
import pytest
import latentctl
from latentctl import _core
from latentctl.timing.solvers import depth_highs, solve_qp_core, solve_qp_proxqp, load_proxqp, slack_qp
from helpers import random_static_states

N = 200


@pytest.fixture(scope="module")
def problems(anymal_b):
    q, g, c = random_static_states(anymal_b, N, seed=0)
    oracle = latentctl.StabilityOracle(anymal_b)
    stable = oracle.check_batch(q, g, c, False, False)["stable"]
    probs = [_core._nullspace_problems(oracle, q[i], g[i], c[i]) for i in range(N)]
    return probs, stable


def _depth_ours(probs):
    return [_core._solve_lp(p["depth_c"], p["depth_A"], p["depth_b"], 1e5)[2] for p in probs]


def _depth_highs(probs):
    return [depth_highs(p) for p in probs]


def test_depth_lps_agree(problems):
    probs, _ = problems
    np.testing.assert_allclose(_depth_ours(probs[:40]), _depth_highs(probs[:40]), atol=1e-7)


@pytest.mark.benchmark(group="depth LP (solver only)")
def test_depth_lp_latentctl(benchmark, problems):
    benchmark.extra_info.update(states=N, ratio_to="depth_lp_highs")
    benchmark(_depth_ours, problems[0])


@pytest.mark.benchmark(group="depth LP (solver only)")
def test_depth_lp_highs(benchmark, problems):
    benchmark.extra_info.update(states=N)
    benchmark.pedantic(_depth_highs, args=(problems[0],), rounds=2, iterations=1)


def _unstable(problems):
    probs, stable = problems
    return [p for p, s in zip(probs, stable) if not s]


@pytest.mark.benchmark(group="unstable states' force QP (solver only)")
def test_fallback_l1_active_set(benchmark, problems):
    unstable = _unstable(problems)
    benchmark.extra_info.update(states=len(unstable), ratio_to="fallback_goldfarb_idnani")
    benchmark(lambda: [_core._solve_l1_penalty(p["A"], p["b"]) for p in unstable])


@pytest.mark.benchmark(group="unstable states' force QP (solver only)")
def test_fallback_goldfarb_idnani(benchmark, problems):
    unstable = _unstable(problems)
    qps = [(slack_qp(p["A"], p["b"]), p["A"].shape[1]) for p in unstable]  # y: the first A.shape[1] of (y, s)
    benchmark.extra_info.update(states=len(unstable))

    def run():
        return [solve_qp_core(qp)[:d] for qp, d in qps]

    benchmark.pedantic(run, rounds=2, iterations=1)


@pytest.mark.benchmark(group="unstable states' force QP (solver only)")
def test_fallback_proxqp(benchmark, problems):
    proxqp = load_proxqp()
    if proxqp is None:
        pytest.skip("proxsuite is the optional [solvers] extra")
    unstable = _unstable(problems)
    qps = [slack_qp(p["A"], p["b"]) for p in unstable]
    benchmark.extra_info.update(states=len(unstable))

    def run():
        return [solve_qp_proxqp(proxqp, qp) for qp in qps]

    benchmark.pedantic(run, rounds=2, iterations=1)


def test_fallback_solvers_agree(problems):
    for p in _unstable(problems)[:20]:
        status, y, _ = _core._solve_l1_penalty(p["A"], p["b"])
        if status != "optimal":
            continue
        H, g, CI, ci = slack_qp(p["A"], p["b"])
        x = solve_qp_core((H, g, CI, ci))
        np.testing.assert_allclose(y, x[:len(y)], atol=1e-6)
