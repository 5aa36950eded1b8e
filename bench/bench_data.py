"""Dataset generation throughput on the same parameters: one process (workers=1, the core's threads) and
two worker processes (one core each). The full 88,000-state dataset: `latentctl generate --out DIR`."""

from __future__ import annotations

import shutil

import pytest

from latentctl.data import generate, make_config

N = 12_000


def _run(tmp_path, workers: int):
    out = tmp_path / f"w{workers}"
    shutil.rmtree(out, ignore_errors=True)
    generate(make_config(n=N, shard_size=1000), out, workers=workers, progress=False)


@pytest.mark.benchmark(group="dataset generation")
@pytest.mark.parametrize("workers", [1, 2])
def test_generation(benchmark, tmp_path, workers):
    benchmark.extra_info.update(states=N, ratio_to="generation[1]")
    benchmark.pedantic(_run, args=(tmp_path, workers), rounds=1, iterations=1)
    benchmark.extra_info["states_per_second"] = N / benchmark.stats.stats.mean if benchmark.stats else None
