"""The solver comparison of `latentctl bench` (latentctl.solver_compare): every maintained solver agrees with
the core's on the problems the oracle solves, and the rows say so."""

from __future__ import annotations

import latentctl
from latentctl.solver_compare import format_comparison, load_proxqp, solver_timings
from helpers import random_static_states


def test_solvers_agree_with_the_core_on_the_oracles_problems(anymal_b):
    q, g, c = random_static_states(anymal_b, 60, seed=11)
    oracle = latentctl.StabilityOracle(anymal_b)
    rows = solver_timings(oracle, q, g, c, repeats=1)
    by = {(r["problem"], r["solver"].split(" (")[0].split(",")[0]): r for r in rows}
    stable = oracle.check_batch(q, g, c, False, False, depth=False)["stable"]
    assert by["depth LP", "latentctl solveLp"]["problems"] == by["depth LP", "HiGHS dual simplex"]["problems"] == 60
    assert by["L1 fallback QP (unstable states)", "latentctl solveL1Penalty"]["problems"] == int((~stable).sum()) > 0
    assert 0 < by["lambda* QP (stable states)", "latentctl solveQp"]["problems"] <= int(stable.sum())
    expected = 5 + 2 * (load_proxqp() is not None)
    assert len(rows) == expected
    for r in rows:
        assert r["largest_difference"] < 1e-6, r   # depth [N], forces [N]
        assert r["seconds_per_problem"] > 0
        if r["solver"].startswith("latentctl") and r["relative_to_core"] == 1.0:
            assert r["largest_difference"] == 0.0
    text = format_comparison({"states": 60, "solvers": rows, "peer": []})
    assert "| depth LP | 60 | HiGHS dual simplex (SciPy) |" in text and "latentctl[peers]" in text
