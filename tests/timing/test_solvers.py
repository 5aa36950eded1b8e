"""The solver comparison of `latentctl bench` (latentctl.timing.solvers): every maintained solver agrees with
the core's on the problems the oracle solves, and the rows say so."""

from __future__ import annotations

from pathlib import Path

import pytest

import latentctl
from latentctl.timing import solvers as solver_compare
from latentctl.timing.solvers import format_comparison, load_proxqp, solver_timings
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


def test_preload_loads_missing_dependencies_first_and_refuses_a_cycle(tmp_path, monkeypatch):
    """cmeel's libraries: a library whose dependency the loader cannot find gets that dependency loaded first
    (from cmeel.prefix/lib); a dependency cycle raises the loader's error instead of recursing for ever."""
    needs = {"liba.so": "libb.so", "libb.so": "libc.so", "libc.so": None, "libx.so": "liby.so", "liby.so": "libx.so"}
    for name in needs:
        (tmp_path / name).touch()
    loaded: list[str] = []
    tried: list[str] = []

    def fake_cdll(path: str, mode: int = 0):
        name = Path(path).name
        tried.append(name)
        need = needs[name]
        if need is not None and need not in loaded:
            raise OSError(f"{need}: cannot open shared object file: No such file or directory")
        loaded.append(name)

    monkeypatch.setattr(solver_compare, "CMEEL_LIB", tmp_path)
    monkeypatch.setattr(solver_compare.ctypes, "CDLL", fake_cdll)
    solver_compare._preload("liba.so")
    assert loaded == ["libc.so", "libb.so", "liba.so"]
    tried.clear()
    with pytest.raises(OSError, match="libx.so: cannot open"):
        solver_compare._preload("libx.so")
    assert tried == ["libx.so", "liby.so"]  # y needs x, whose load is under way: raised at once
