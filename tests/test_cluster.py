"""Dataset generation on a Dask cluster, local and on 127.0.0.1 only: the same bytes as one process, a worker
killed mid-run loses nothing, a failing shard is retried a bounded number of times and reported by name."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import distributed
import pytest

from latentctl.cluster import RETRIES
from latentctl.data import Dataset, generate, make_config
from latentctl.data.generate import ShardSampler

SMALL = dict(n=960, shard_size=60)  # 16 shards


def _bytes(path: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(path.glob("shard-*.parquet"))}


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Dataset:
    return generate(make_config(**SMALL), tmp_path_factory.mktemp("one"), workers=1, progress=False)


@pytest.mark.slow
def test_local_cluster_gives_the_same_bytes(reference, tmp_path):
    ds = generate(make_config(**SMALL), tmp_path, workers=2, progress=False)
    assert _bytes(ds.path) == _bytes(reference.path)
    import json

    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["cluster_address_last_run"].startswith("tcp://127.0.0.1:")


@pytest.mark.slow
def test_killed_worker_loses_nothing(reference, tmp_path):
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, silence_logs=50) as cluster, distributed.Client(cluster) as client:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        pids = list(client.run(os.getpid).values())
        result: dict = {}

        def run():
            try:
                result["ds"] = generate(make_config(**SMALL), tmp_path, scheduler=cluster.scheduler_address, progress=False)
            except Exception as e:  # surfaced below
                result["error"] = e

        thread = threading.Thread(target=run)
        thread.start()
        deadline = time.time() + 120
        while time.time() < deadline and not list(tmp_path.glob("shard-*.parquet")):
            time.sleep(0.01)
        written_at_kill = len(list(tmp_path.glob("shard-*.parquet")))
        os.kill(pids[0], signal.SIGKILL)
        thread.join(timeout=300)
    assert 1 <= written_at_kill < 16, "the kill should land mid-run"
    assert "error" not in result, result.get("error")
    assert len(list(tmp_path.glob("shard-*.parquet"))) == 16
    assert _bytes(tmp_path) == _bytes(reference.path)


def test_failing_shard_is_retried_then_reported(tmp_path, monkeypatch):
    attempts = {"n": 0}
    original = ShardSampler.sample

    def flaky(self, shard):
        if shard == 1:
            attempts["n"] += 1
            raise RuntimeError("injected core failure")
        return original(self, shard)

    monkeypatch.setattr(ShardSampler, "sample", flaky)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None,
                                  silence_logs=50) as cluster:
        assert cluster.scheduler_address.startswith("inproc://")  # in this process: no socket at all
        with pytest.raises(ValueError, match=r"1 shard\(s\) failed on the cluster after retries: shard-00001.parquet: "
                                             r"RuntimeError: injected core failure \(the others are complete; rerun to retry\)"):
            generate(make_config(n=240, shard_size=60), tmp_path, scheduler=cluster.scheduler_address, progress=False)
    assert attempts["n"] == 1 + RETRIES  # bounded, not forever
    assert sorted(p.name for p in tmp_path.glob("shard-*.parquet")) == ["shard-00000.parquet", "shard-00002.parquet",
                                                                       "shard-00003.parquet"]
    assert Dataset(tmp_path).missing_shards() == [1]


def test_bad_scheduler_address(tmp_path):
    with pytest.raises(ValueError, match="scheduler must be an address like tcp://HOST:PORT"):
        generate(make_config(n=60, shard_size=60), tmp_path, scheduler="localhost:8786", progress=False)


@pytest.mark.slow
def test_sweep_on_a_local_cluster(reference, tmp_path):
    from latentctl.training import TrainConfig
    from latentctl.training.sweep import sweep

    base = TrainConfig(epochs=2, threads=1)  # cluster tasks train on one thread: so does the serial run
    rows = sweep(reference.path, tmp_path / "c", betas=[1e-3, 0.3], forces=["star"], base=base, progress=False, workers=2)
    serial = sweep(reference.path, tmp_path / "s", betas=[1e-3, 0.3], forces=["star"], base=base, progress=False)
    assert [r["run"] for r in rows] == [r["run"] for r in serial]
    # Same seeds, same data: the cluster runs train the same models.
    for r, s in zip(rows, serial):
        assert r["stability_accuracy"] == s["stability_accuracy"] and r["stance_accuracy"] == s["stance_accuracy"]


@pytest.mark.slow
def test_ablations_on_a_local_cluster(reference, tmp_path):
    from latentctl.experiments.ablations import ablate
    from latentctl.training import TrainConfig
    from latentctl.training.sweep import sweep

    sweep(reference.path, tmp_path / "m", betas=[0.3], forces=["star"], base=TrainConfig(epochs=2), progress=False)
    # the rows' distribution is under test here, not the derived runs (tests/planning/test_stabilise.py has those)
    on_cluster = ablate(tmp_path / "m", reference.path, tmp_path / "c", episodes=6, steps=5, workers=2, derived=False)
    here = ablate(tmp_path / "m", reference.path, tmp_path / "s", episodes=6, steps=5, derived=False)
    assert [r["setting"] for r in on_cluster] == [r["setting"] for r in here] and len(here) >= 10
    for a, b in zip(on_cluster, here):
        assert a["strict_success"] == b["strict_success"] and a["loose_success"] == b["loose_success"]


def test_local_cluster_serves_no_http_and_keeps_its_scratch_private():
    """Reliability item 19: the local cluster served HTTP routes on 8787 and wrote dask-scratch-space into
    the shared temp directory."""
    import tempfile
    import urllib.error
    import urllib.request

    from latentctl.cluster import cluster_client

    with cluster_client(None, 1) as client:
        ports = client.run_on_scheduler(lambda dask_scheduler: [s.getsockname()[1] for s in
                                                                dask_scheduler.http_server._sockets.values()])
        assert ports and 8787 not in ports
        for route in ("", "health", "metrics", "status", "info/main/workers.html"):
            with pytest.raises(urllib.error.HTTPError) as err:
                urllib.request.urlopen(f"http://127.0.0.1:{ports[0]}/{route}", timeout=5)
            assert err.value.code == 404
        # Dask's router always answers its own site map: it lists nothing else
        with urllib.request.urlopen(f"http://127.0.0.1:{ports[0]}/sitemap.json", timeout=5) as sitemap:
            assert json.loads(sitemap.read()) == {"paths": ["/sitemap.json"]}
        (scratch,) = client.run(lambda dask_worker: dask_worker.local_directory).values()
    shared = Path(tempfile.gettempdir()) / "dask-scratch-space"
    assert "latentctl-dask-" in scratch and not Path(scratch).exists()
    assert not Path(scratch).is_relative_to(shared)
