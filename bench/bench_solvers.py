"""The core's dense solvers against maintained ones, from Python, on the problems the oracle solves for the same
states (docs/performance.md#maintained-solvers): the depth LP against HiGHS (SciPy), lambda* of the stable
states and the L1 fallback of the unstable ones against ProxQP (proxsuite, when installed). Every call crosses
Python on both sides; the C++-only comparison with Clp and eiquadprog is scripts/solver_bench.py."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

import latentctl
from latentctl import _core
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
    return [linprog(p["depth_c"], A_ub=p["depth_A"], b_ub=p["depth_b"], bounds=(None, None), method="highs").fun
            for p in probs]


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


def _slack_qp(p):
    A, b = p["A"], p["b"]
    m, d = A.shape
    H = np.diag(np.r_[np.full(d, 2.0), np.full(m, 2.0 * _core.SLACK_REGULARISATION)])
    g = np.r_[np.zeros(d), np.full(m, _core.VIOLATION_WEIGHT)]
    CI = np.block([[-A, np.eye(m)], [np.zeros((m, d)), np.eye(m)]])
    return H, g, CI, np.r_[-b, np.zeros(m)]


@pytest.mark.benchmark(group="unstable states' force QP (solver only)")
def test_fallback_l1_active_set(benchmark, problems):
    unstable = _unstable(problems)
    benchmark.extra_info.update(states=len(unstable), ratio_to="fallback_goldfarb_idnani")
    benchmark(lambda: [_core._solve_l1_penalty(p["A"], p["b"]) for p in unstable])


@pytest.mark.benchmark(group="unstable states' force QP (solver only)")
def test_fallback_goldfarb_idnani(benchmark, problems):
    unstable = _unstable(problems)
    qps = [_slack_qp(p) for p in unstable]
    benchmark.extra_info.update(states=len(unstable))
    d = unstable[0]["A"].shape[1]

    def run():
        return [_core._solve_qp(H, g, np.zeros((0, len(g))), np.zeros(0), CI, ci)[1][:d] for H, g, CI, ci in qps]

    benchmark.pedantic(run, rounds=2, iterations=1)


@pytest.mark.benchmark(group="unstable states' force QP (solver only)")
def test_fallback_proxqp(benchmark, problems):
    proxqp = pytest.importorskip("proxsuite").proxqp
    unstable = _unstable(problems)
    qps = [_slack_qp(p) for p in unstable]
    benchmark.extra_info.update(states=len(unstable))

    def run():
        out = []
        for H, g, CI, ci in qps:
            qp = proxqp.dense.QP(len(g), 0, len(ci))
            qp.settings.eps_abs, qp.settings.eps_rel, qp.settings.verbose = 1e-9, 0.0, False
            qp.init(H, g, None, None, CI, ci, np.full(len(ci), 1e20))
            qp.solve()
            out.append(qp.results.x)
        return out

    benchmark.pedantic(run, rounds=2, iterations=1)


def test_fallback_solvers_agree(problems):
    for p in _unstable(problems)[:20]:
        status, y, _ = _core._solve_l1_penalty(p["A"], p["b"])
        if status != "optimal":
            continue
        H, g, CI, ci = _slack_qp(p)
        _, x, _ = _core._solve_qp(H, g, np.zeros((0, len(g))), np.zeros(0), CI, ci)
        np.testing.assert_allclose(y, x[:len(y)], atol=1e-6)
