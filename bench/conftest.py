"""Shared fixtures of the benchmarks, and a summary that prints each group's ratios side by side.

Run `pytest bench/` for timings (the test command runs them once with --benchmark-disable). Each group
compares implementations on the same states in the same run; the summary divides every mean by the
group's reference (the entry named in its `ratio_to` extra_info).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import latentctl  # noqa: E402

N_BATCH = 1000  # states per batch in every benchmark


@pytest.fixture(scope="session")
def anymal_b() -> latentctl.Robot:
    return latentctl.load_robot("anymal_b")


@pytest.fixture(scope="session")
def states(anymal_b) -> np.ndarray:
    """N_BATCH joint configurations around standing (N, 12) [rad], seeded."""
    rng = np.random.default_rng(0)
    return anymal_b.standing + rng.uniform(-0.3, 0.3, size=(N_BATCH, anymal_b.nq))


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    session = getattr(config, "_benchmarksession", None)
    if session is None or session.disabled or not session.benchmarks:
        return
    groups: dict[str, list] = {}
    for b in session.benchmarks:
        groups.setdefault(b.group or "", []).append(b)
    tr = terminalreporter
    tr.write_sep("-", "per-state times and ratios (same states, same run)")
    for group, items in sorted(groups.items()):
        per_state = {b.name: b.stats.mean / b.extra_info.get("states", 1) for b in items}
        ref_name = next((b.extra_info["ratio_to"] for b in items if "ratio_to" in b.extra_info), None)
        ref = next((per_state[n] for n in per_state if ref_name and ref_name in n), None)
        tr.write_line(f"[{group}]")
        for name, t in sorted(per_state.items(), key=lambda kv: kv[1]):
            ratio = f"  speed-up vs {ref_name}: {ref / t:7.2f}" if ref and t > 0 and ref_name not in name else ""
            tr.write_line(f"  {name:55s} {t * 1e6:10.3f} us/state{ratio}")
