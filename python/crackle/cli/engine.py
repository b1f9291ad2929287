"""Dask for many runs: a local cluster by default, or an existing one (``--scheduler tcp://host:port``).

Workers need only the installed package: tasks are top-level functions of ``crackle.cli`` modules
that take plain data (parameters, arrays) and return plain data.
"""

from __future__ import annotations

import contextlib
import os

from crackle.base.errors import InputError


def default_workers() -> int:
    return max(1, min(8, os.cpu_count() or 1))


@contextlib.contextmanager
def client(scheduler: str | None = None, workers: int | None = None):
    """A dask.distributed Client: to `scheduler`, or to a fresh local cluster of `workers`
    single-threaded processes; closed (and the local cluster shut down) on leaving."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - a core dependency
        raise InputError("dask.distributed is not installed (pip install 'dask[distributed]')") from None
    import logging

    logging.getLogger("distributed").setLevel(logging.ERROR)
    if scheduler:
        if "://" not in scheduler:
            scheduler = "tcp://" + scheduler
        try:
            c = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot reach the Dask scheduler at {scheduler} ({' '.join(str(exc).split())[:160]})") from None
        try:
            yield c
        finally:
            c.close()
        return
    n = workers or default_workers()
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.ERROR)
    c = Client(cluster)
    try:
        yield c
    finally:
        c.close()
        cluster.close()


def n_workers(c) -> int:
    try:
        return max(1, len(c.scheduler_info().get("workers", {})))
    except Exception:
        return 1
