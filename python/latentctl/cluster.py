"""Scale-out on a Dask distributed cluster (PyPI `distributed`): shards of dataset generation and runs of a
sweep become cluster tasks. `scheduler="tcp://HOST:PORT"` uses a running cluster; `workers=N` starts a local
one bound to 127.0.0.1 (its HTTP servers serve no routes; its scratch space is a private temporary
directory). Tasks are idempotent (each writes its own files atomically), so a lost
or restarted worker loses nothing: Dask reruns its tasks elsewhere, and a rerun of the command finishes only
what is missing. A task that keeps failing is retried a bounded number of times, then reported by name."""

from __future__ import annotations

import contextlib
import tempfile
from typing import Any, Callable, Iterator, Sequence

#: attempts of a failing task beyond the first
RETRIES = 2


def _require_distributed():
    try:
        import distributed
    except ImportError:
        raise ValueError("cluster runs need Dask distributed: pip install 'latentctl[cluster]' (or distributed)") from None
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


def run_tasks(client: Any, fn: Callable, args: Sequence[tuple], names: Sequence[str],
              on_done: Callable[[int, Any], None] | None = None) -> dict[str, str]:
    """Submit fn(*a) for each a (pure=False, RETRIES retries); call on_done(i, result) as they finish.
    Returns {name: error} of the tasks that failed after all their attempts."""
    from distributed import as_completed

    futures = [client.submit(fn, *a, key=f"latentctl-{name}-{id(args)}", pure=False, retries=RETRIES)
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


def address(client: Any) -> str:
    return str(client.scheduler.address)
