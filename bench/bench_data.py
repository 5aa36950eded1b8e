"""Dataset generation throughput on the same parameters: in one process (the core's threads), and on a
local Dask cluster of 2 worker processes (one core each). The full 88,000-state dataset:
`latentctl generate --out DIR`."""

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
@pytest.mark.parametrize("workers", [1, 2], ids=["in-process", "dask-2"])
def test_generation(benchmark, tmp_path, workers):
    benchmark.extra_info.update(states=N, ratio_to="generation[in-process]")
    benchmark.pedantic(_run, args=(tmp_path, workers), rounds=1, iterations=1)
