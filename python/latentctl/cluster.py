"""Scale-out on a Dask distributed cluster (PyPI `distributed`): `map_tasks` is the one way latentctl runs a
list of named tasks (shards of dataset generation, runs of a sweep, rows of the ablation table): inline in this
process, on a local cluster, or on a running scheduler. `scheduler="tcp://HOST:PORT"` uses a running cluster; `workers=N` starts a local
one bound to 127.0.0.1 (its HTTP servers serve no routes; its scratch space is a private temporary
directory). Tasks are idempotent (each writes its own files atomically), so a lost
or restarted worker loses nothing: Dask reruns its tasks elsewhere, and a rerun of the command finishes only
what is missing. A task that keeps failing is retried a bounded number of times, then reported by name."""

from __future__ import annotations

import contextlib
import os
import tempfile
from typing import Any, Callable, Iterator, Sequence

#: attempts of a failing task beyond the first
RETRIES = 2

#: the default of every `--workers` flag: one worker process per core
DEFAULT_WORKERS = max(1, os.cpu_count() or 1)


def _require_distributed():
    try:
        import distributed
    except ImportError:
        raise ValueError("runs with --workers > 1 or --scheduler need Dask distributed, a dependency of "
                         "latentctl: pip install distributed") from None
    return distributed


@contextlib.contextmanager
def cluster_client(scheduler: str | None, workers: int) -> Iterator[Any]:
    """A Dask client: connected to `scheduler`, or to a fresh local cluster of `workers` processes on 127.0.0.1."""
    distributed = _require_distributed()
    if scheduler is not None:
        if not scheduler.startswith(("tcp://", "tls://", "inproc://")):
            raise ValueError(f"scheduler must be an address like tcp://HOST:PORT, got '{scheduler}'")
        try:
            client = distributed.Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise ValueError(f"cannot reach the Dask scheduler at {scheduler}: {e}") from None
        with client:
            yield client
        return
    import dask

    # Dask starts an HTTP server on every node whatever the dashboard setting (the scheduler's at port
    # 8787): without routes or dashboard it serves only its router's site map, on a free loopback port. The workers' spill and lock files
    # go into a private directory, not the shared temp directory's dask-scratch-space.
    no_http = {"distributed.scheduler.http.routes": [], "distributed.worker.http.routes": []}
    with dask.config.set(no_http), tempfile.TemporaryDirectory(prefix="latentctl-dask-") as scratch:
        cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                           dashboard_address="127.0.0.1:0", worker_dashboard_address="127.0.0.1:0",
                                           scheduler_kwargs={"dashboard": False}, local_directory=scratch,
                                           silence_logs=40)
        with cluster, distributed.Client(cluster) as client:
            yield client


def map_tasks(fn: Callable, args: Sequence[tuple], names: Sequence[str], *, what: str, workers: int = 1,
              scheduler: str | None = None, on_done: Callable[[int, Any], None] | None = None) -> str | None:
    """Run fn(*a) for each tuple a of `args`, the task called names[i]; call on_done(i, result) in this
    process as each finishes (in any order on a cluster).

    Inline in this process when workers == 1 and there is no `scheduler` (a task's exception propagates as
    raised); else as Dask tasks, each on one core thread, on a local cluster of `workers` processes or on the
    running `scheduler`. fn must be importable by name and its tasks idempotent.
    Returns the cluster's address (None inline). Raises ValueError naming every task (a `what`, e.g. "shard")
    that still failed after RETRIES retries; the others are complete."""
    if scheduler is None and workers <= 1:
        for i, a in enumerate(args):
            result = fn(*a)
            if on_done is not None:
                on_done(i, result)
        return None
    with cluster_client(scheduler, workers) as client:
        where = str(client.scheduler.address)
        failed = _run_on(client, fn, args, names, on_done)
    if failed:
        raise ValueError(f"{len(failed)} {what}(s) failed on the cluster after retries: " +
                         "; ".join(f"{name}: {err}" for name, err in sorted(failed.items())) +
                         " (the others are complete; rerun to retry)")
    return where


def _one_thread(fn: Callable, *args: Any) -> Any:
    """A task on a worker: one process per core, so no nested threading in the core (restored afterwards,
    for a worker that runs inside the client's process)."""
    import latentctl

    threads = latentctl.num_threads()
    latentctl.set_num_threads(1)
    try:
        return fn(*args)
    finally:
        latentctl.set_num_threads(threads)


def _run_on(client: Any, fn: Callable, args: Sequence[tuple], names: Sequence[str],
            on_done: Callable[[int, Any], None] | None) -> dict[str, str]:
    """Submit the tasks (pure=False, RETRIES retries); returns {name: error} of those that failed throughout."""
    from distributed import as_completed

    futures = [client.submit(_one_thread, fn, *a, key=f"latentctl-{name}-{id(args)}", pure=False, retries=RETRIES)
               for a, name in zip(args, names)]
    index = {f.key: i for i, f in enumerate(futures)}
    failures: dict[str, str] = {}
    for future in as_completed(futures):
        i = index[future.key]
        try:
            result = future.result()
        except Exception as e:  # the task's own exception, after its retries
            failures[names[i]] = f"{type(e).__name__}: {e}"
            continue
        if on_done is not None:
            on_done(i, result)
    return failures
