"""The one work-distribution engine: tasks on dask.distributed, results as they finish.

    with open_client(workers=2) as client:          # a LocalCluster on this machine
    with open_client(scheduler="tcp://host:8786"):  # an existing scheduler and its workers
        for key, outcome, value in run_tasks(client, tasks, fn): ...

`run_tasks` submits `fn(*args)` for each (key, args) and yields (key, outcome, value) in the
order they finish: outcome "result" (value = the return value) or "error" (value = "Type:
message" of what the task raised, or of the worker's death, e.g. KilledWorker). The LocalCluster
runs one single-threaded worker process per core (the numerical code holds the GIL), without
the dashboard. Used by `deorbit montecarlo` and, through cli.fanout, `validate` and `compare`.
"""
from __future__ import annotations

import contextlib
import logging
import os

from deorbit_guidance.errors import require


@contextlib.contextmanager
def open_client(workers: int | None = None, scheduler: str | None = None):
    """A dask.distributed Client: on `scheduler` if given, else on a LocalCluster of `workers`
    single-threaded worker processes (default: the machine's cores)."""
    dd = require("dask.distributed", "the Monte Carlo and validate/compare workers", "dask distributed")
    Client, LocalCluster = dd.Client, dd.LocalCluster
    if scheduler:
        client = Client(scheduler, timeout="30s")
        try:
            yield client
        finally:
            client.close()
        return
    n = max(1, int(workers or os.cpu_count() or 1))
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=logging.ERROR,
                           worker_dashboard_address=None)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def run_tasks(client, tasks, fn, tag: str = "task"):
    """Submit fn(*args) for each (key, args); yield (key, outcome, value) as each finishes."""
    from dask.distributed import as_completed
    futures = {}
    for key, args in tasks:
        fut = client.submit(fn, *args, key=f"{tag}-{key}-{os.getpid()}", pure=False, retries=0)
        futures[fut] = key
    if not futures:
        return
    try:
        for fut in as_completed(list(futures)):
            key = futures[fut]
            try:
                value = fut.result()
                yield key, "result", value
            except Exception as exc:  # the task raised, or its worker died
                yield key, "error", f"{type(exc).__name__}: {exc}"
            fut.release()
    finally:
        for fut in futures:
            if not fut.done():
                fut.cancel()
