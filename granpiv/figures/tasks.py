"""Independent runs of a study, here (serially or ``jobs`` processes) or on a Dask cluster.

Each task is a module-level function and its arguments (picklable); it writes its own cached
output (:mod:`granpiv.figures.cache`) and returns something small (a path), so a killed
study resumes from what was finished and a Dask worker needs only the shared folder.
``scheduler`` is ``None`` (local processes), ``"local"`` (a ``dask.distributed``
LocalCluster of ``jobs`` workers) or ``"tcp://HOST:PORT"`` (a running scheduler whose
workers see the same file system), as ``granpiv batch --scheduler``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence

from granpiv.errors import InputError

DASK_HINT = "--scheduler needs dask.distributed: pip install 'dask[distributed]'"


def _single_threaded() -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def _dask_client(scheduler: str, jobs: int):
    import importlib.util

    if importlib.util.find_spec("distributed") is None:
        raise InputError(DASK_HINT)
    import logging

    from distributed import Client, LocalCluster

    logging.getLogger("distributed").setLevel(logging.ERROR)
    if scheduler == "local":
        cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)  # fmt: skip
        return Client(cluster), cluster
    if scheduler.startswith("tcp://"):
        try:
            return Client(scheduler, timeout="20s"), None
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
    raise InputError(f"--scheduler must be tcp://HOST:PORT or local, got {scheduler!r}")


def run_tasks(
    fn: Callable,
    tasks: Sequence[tuple],
    *,
    jobs: int = 1,
    scheduler: str | None = None,
    log: Callable[[str], None] | None = None,
    label: str = "task",
) -> list:
    """``[fn(*t) for t in tasks]``, in order, run serially, on ``jobs`` processes or on Dask.

    A task that fails stops the study with its error (the finished ones stay cached).
    """
    done = 0

    def tick():
        nonlocal done
        done += 1
        if log is not None:
            log(f"{label}: {done}/{len(tasks)} done")

    if scheduler is not None:
        client, cluster = _dask_client(scheduler, jobs)
        try:
            stamp = f"{os.getpid()}-{time.time_ns()}"
            futs = [client.submit(fn, *t, key=f"granpiv-study-{label}-{i}-{stamp}", pure=False)
                    for i, t in enumerate(tasks)]  # fmt: skip
            out = []
            for f in futs:
                out.append(f.result())
                tick()
            return out
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    if jobs > 1 and len(tasks) > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        # spawn, not fork: the parent may already run numba's OpenMP threads (fork-unsafe)
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=ctx,
                                 initializer=_single_threaded) as pool:  # fmt: skip
            futs = [pool.submit(fn, *t) for t in tasks]
            out = []
            for f in futs:
                out.append(f.result())
                tick()
            return out
    out = []
    for t in tasks:
        out.append(fn(*t))
        tick()
    return out
