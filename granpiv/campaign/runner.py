"""Running a campaign: every video analysed once, here or on a Dask cluster.

Each video is one task, :func:`run_job`, a plain function of a :class:`Job` that any process
can run (a ``--jobs`` worker, a Dask worker): it hashes the input, reuses a complete result
whose campaign key matches (input content, effective config, frame range, scale, pipeline
revision), resumes a ``.partial`` of the same key, or runs
:func:`granpiv.pipeline.analyze_video` into ``<out>/<label>.result.h5`` — the file
``granpiv analyze`` writes.  A failure becomes a row (status ``failed``, the one-line error)
and the other videos go on.

A task holds an exclusive lock on ``<out>/.locks/<label>.lock`` while it works, so two
processes never write one result (a rerun started while an orphaned worker of a killed batch
finishes waits for it, then reuses its result).  ``--jobs`` workers die with their parent
(Linux ``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from granpiv.campaign.manifest import Job
from granpiv.errors import GranpivError, InputError

#: the summary's columns, in order (summary.csv; summary.json has the same keys per row)
COLUMNS = (
    "label",
    "path",
    "status",
    "error",
    "t0",
    "E0",
    "t_jam",
    "sigma_exponent",
    "sigma_exponent_lo",
    "sigma_exponent_hi",
    "gamma",
    "gamma_lo",
    "gamma_hi",
    "phi0",
    "a_cm",
    "v0_cm_s",
    "n_pairs",
    "warnings",
    "seconds",
    "input_sha256",
    "action",
    "result",
    "host",
    "started_utc",
    "finished_utc",
)

DASK_HINT = "the --scheduler option needs Dask: pip install 'granpiv[dask]'"


def cores() -> int:
    """CPU cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def result_path(out_dir: str | Path, label: str) -> Path:
    return Path(out_dir) / f"{label}.result.h5"


def plots_dir(out_dir: str | Path, label: str) -> Path:
    return Path(out_dir) / f"{label}.plots"


@contextlib.contextmanager
def _lock(out_dir: Path, label: str):
    import fcntl

    d = out_dir / ".locks"
    d.mkdir(exist_ok=True)
    with open(d / f"{label}.lock", "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)  # released when the file closes (or the process dies)
        yield


def _attr(f, name: str):
    v = f.attrs.get(name)
    return v.decode() if isinstance(v, bytes) else v


def _stored_key(path: Path) -> str | None:
    """The campaign key of a result or partial file; None when absent or unreadable."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return _attr(f, "campaign_key")
    except (OSError, KeyError, ValueError):
        return None


def row_from_result(path: str | Path, *, label: str, video: str) -> dict[str, Any]:
    """A summary row read from a finished result file."""
    from granpiv.analysis.results import summary

    s = summary(path)
    prov = s.get("provenance") or {}
    warn = s.get("warnings")
    if warn is None:
        warn = s.get("notes", [])
    if isinstance(warn, list | tuple):
        warn = "; ".join(str(w) for w in warn)
    sci, gci = s["sigma_exponent_ci"], s["gamma_ci"]
    row = {k: None for k in COLUMNS}
    row.update(
        label=label,
        path=video,
        status="ok",
        error="",
        t0=s["t0"],
        E0=s["E0"],
        t_jam=s["t_jam"],
        sigma_exponent=s["sigma_exponent"],
        sigma_exponent_lo=sci[0],
        sigma_exponent_hi=sci[1],
        gamma=s["gamma"],
        gamma_lo=gci[0],
        gamma_hi=gci[1],
        phi0=s["phi0"],
        a_cm=s["a_cm"],
        v0_cm_s=s["v0_cm_s"],
        n_pairs=s["n_pairs"],
        warnings=warn or "",
        input_sha256=prov.get("input_sha256"),
        result=Path(path).name,
        host=prov.get("host"),
        started_utc=prov.get("started_utc"),
        finished_utc=prov.get("finished_utc"),
    )
    return row


def failed_row(job: Job, error: str, **extra) -> dict[str, Any]:
    row = {k: None for k in COLUMNS}
    row.update(label=job.label, path=job.path, status="failed", error=error, warnings="")
    row.update(extra)
    return row


def pending_row(job: Job) -> dict[str, Any]:
    row = {k: None for k in COLUMNS}
    row.update(label=job.label, path=job.path, status="pending", error="", warnings="")
    return row


def _die_with_parent() -> None:
    """Worker initializer: the kernel kills this process when its parent dies (Linux)."""
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass


def run_job(
    job: Job,
    out_dir: str,
    *,
    overwrite: bool = False,
    piv_jobs: int | None = None,
    plots: bool = True,
    host_slots: dict | None = None,
) -> dict[str, Any]:
    """Analyse one video of a campaign (or reuse its result); return its summary row.

    Parameters
    ----------
    job : Job
    out_dir : path
        The campaign folder; the result is ``<out_dir>/<label>.result.h5``.
    overwrite : bool
        Redo a video whose existing result was made from other input or settings (without
        it such a video fails with a message saying so; its result is kept).
    piv_jobs : int, optional
        PIV threads for this video (default the config's ``[pipeline] jobs``).
    plots : bool
        Also write the PNG plots into ``<out_dir>/<label>.plots/``.
    host_slots : dict, optional
        Dask: worker address -> videos run at once on that worker's machine; the PIV
        threads are then this machine's cores divided by it.

    Never raises for a bad video: the error is the row's ``error`` (KeyboardInterrupt and
    SystemExit propagate).
    """
    from granpiv.io.provenance import input_sha256
    from granpiv.io.results import partial_path
    from granpiv.io.safe import check_output

    t_start = time.perf_counter()
    out = Path(out_dir)
    res = result_path(out, job.label)
    if host_slots:
        piv_jobs = _dask_piv_jobs(host_slots)
    try:
        check_output(res, overwrite=True, inputs=[job.path], what="result")
        with _lock(out, job.label):
            if not Path(job.path).exists() and not any(c in job.path for c in "*?["):
                raise InputError(f"no such video: {job.path}")
            files = None
            if not Path(job.path).exists():
                from granpiv.io import open_frames

                with contextlib.closing(open_frames(job.path)) as src:
                    files = list(getattr(src, "files", []) or [])
            sha = input_sha256(job.path, files=files)
            key = job.key(sha)
            action = "ran"
            if res.exists():
                if _stored_key(res) == key:
                    action = "skipped"
                elif not overwrite:
                    raise InputError(
                        f"{res} exists but was made from other input or settings "
                        "(use --overwrite to redo it)"
                    )
            if action == "ran":
                part = partial_path(res)
                if part.exists():
                    if _stored_key(part) == key:
                        action = "resumed"
                    else:
                        part.unlink()  # an unfinished run of other input/settings: start over
                _analyze(job, res, sha, key, piv_jobs)
            if plots:
                _write_plots(res, plots_dir(out, job.label), reused=action == "skipped")
            row = row_from_result(res, label=job.label, video=job.path)
    except GranpivError as exc:
        return failed_row(
            job, str(exc), seconds=round(time.perf_counter() - t_start, 3), action="failed"
        )
    except Exception as exc:  # a bug or an unforeseen file: recorded, the campaign goes on
        return failed_row(
            job,
            f"internal error ({type(exc).__name__}: {exc})",
            seconds=round(time.perf_counter() - t_start, 3),
            action="failed",
        )
    row["action"] = action
    row["seconds"] = round(time.perf_counter() - t_start, 3)
    if action == "skipped":  # the stored run's duration (1 s resolution), not this check's
        row["seconds"] = _stored_seconds(row) or row["seconds"]
    return row


#: written into a video's plot folder once every plot of its result is there
PLOTS_COMPLETE = ".complete"


def _write_plots(res: Path, pd: Path, *, reused: bool) -> None:
    """The video's PNG plots into ``pd``, each file atomically, then the folder's
    :data:`PLOTS_COMPLETE` marker.  For a reused result an incomplete folder (a batch killed
    while it wrote them) is completed: only the missing plots are written, none replaced."""
    import tempfile

    from granpiv.analysis.results import read_result
    from granpiv.figures.analysis import write_plots
    from granpiv.io.safe import publish

    marker = pd / PLOTS_COMPLETE
    if reused and marker.exists():
        return
    pd.mkdir(exist_ok=True)
    data = read_result(res)
    with tempfile.TemporaryDirectory(prefix=".plots.", dir=pd.parent) as tmp:
        for q in write_plots(data, tmp):
            if not (reused and (pd / q.name).exists()):
                publish(q, pd / q.name, overwrite=True)
    marker.touch()


def _stored_seconds(row: dict) -> float | None:
    import datetime as dt

    try:
        a = dt.datetime.fromisoformat(row["started_utc"])
        b = dt.datetime.fromisoformat(row["finished_utc"])
    except (TypeError, ValueError):
        return None
    return float((b - a).total_seconds())


def _analyze(job: Job, res: Path, sha: str, key: str, piv_jobs: int | None) -> None:
    from granpiv.pipeline import analyze_video

    prov = {"input_sha256": sha, "campaign_key": key, "campaign_label": job.label}
    kwargs = dict(
        out=res,
        config=job.config,
        config_text=job.config_text,
        frames=job.frames,
        px_per_cm=job.px_per_cm,
        fps=job.fps,
        jobs=piv_jobs,
        command=f"granpiv batch ({job.label})",
        provenance=prov,
    )
    try:
        analyze_video(job.path, resume=True, **kwargs)
    except InputError as exc:
        if not str(exc).startswith("cannot resume"):
            raise
        # same key, other analyze fingerprint (the folder moved, say): start this one over
        analyze_video(job.path, resume=False, **kwargs)


def _dask_piv_jobs(host_slots: dict) -> int:
    try:
        from distributed import get_worker

        slots = host_slots.get(get_worker().address, 1)
    except (ImportError, ValueError):
        slots = 1
    return max(1, cores() // max(1, int(slots)))


# --------------------------------------------------------------------------- the campaign


def _fmt_row(i: int, n: int, row: dict) -> str:
    head = f"[{i}/{n}] {row['label']}"
    if row["status"] == "failed":
        return f"{head}: FAILED: {row['error']}"

    def g(key: str, fmt: str = "{:.3g}") -> str:
        v = row.get(key)
        return "n/a" if v is None or v != v else fmt.format(v)

    took = (
        f"skipped (its result reused; analysed in {row['seconds']:.0f} s)"
        if row["action"] == "skipped"
        else f"{row['action']} in {row['seconds']:.1f} s"
    )
    return (
        f"{head}: {took}; t_jam {g('t_jam', '{:.4f}')} s, "
        f"Sigma exponent {g('sigma_exponent')}, gamma {g('gamma')}"
    )


def run_campaign(
    jobs: Sequence[Job],
    out_dir: str | Path,
    *,
    n_jobs: int | None = None,
    scheduler: str | None = None,
    overwrite: bool = False,
    plots: bool = True,
    log: Callable[[str], None] | None = None,
    progress: Callable[..., None] | None = None,
) -> list[dict[str, Any]]:
    """Analyse every job; write ``summary.csv``, ``summary.json`` and ``index.html``.

    ``log`` gets one line per finished video; ``progress`` (a :class:`granpiv.progress.Progress`
    or any ``(done, total, info=)`` callable) is told after each video.

    Parameters
    ----------
    jobs : sequence of Job
    out_dir : path
        Created when absent.
    n_jobs : int, optional
        Videos at once on this machine (default 1); each gets ``cores // n_jobs`` PIV
        threads.  With ``scheduler="local"``: the LocalCluster's worker processes (default 2).
    scheduler : str, optional
        ``"tcp://HOST:PORT"`` of a running ``dask.distributed`` scheduler, or ``"local"``.
    overwrite, plots : see :func:`run_job`
    log : callable, optional
        Receives one line per finished video.

    Returns
    -------
    list of dict
        The summary rows, in the jobs' order.
    """
    from granpiv.campaign.summary import write_index, write_summary

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} is a file, not a folder")
    if not out.parent.is_dir():
        raise InputError(f"the folder of --out does not exist: {out.parent}")
    out.mkdir(exist_ok=True)
    if not jobs:
        raise InputError("the campaign has no videos")
    labels = [j.label for j in jobs]
    if len(set(labels)) != len(labels):
        raise InputError("two videos of the campaign have the same label")
    log = log or (lambda _msg: None)
    rows: dict[str, dict] = {j.label: pending_row(j) for j in jobs}
    order = [j.label for j in jobs]
    done = 0

    t_start = time.monotonic()

    def finished(row: dict) -> None:
        nonlocal done
        done += 1
        rows[row["label"]] = row
        left = len(jobs) - done
        eta = (time.monotonic() - t_start) / done * left
        log(_fmt_row(done, len(jobs), row) + (f"  (ETA {eta:.0f} s)" if left else ""))
        if progress is not None:
            progress(done, len(jobs), info=f"{row['label']} {row['status']}")
        write_summary(out, [rows[k] for k in order])  # after each video: a kill loses nothing

    if scheduler:
        _run_dask(jobs, out, scheduler, n_jobs, overwrite, plots, finished)
    elif n_jobs is None or n_jobs <= 1:
        for j in jobs:
            finished(run_job(j, str(out), overwrite=overwrite, plots=plots))
    else:
        _run_pool(jobs, out, n_jobs, overwrite, plots, finished)
    final = [rows[k] for k in order]
    write_summary(out, final)
    write_index(out, final)
    return final


def _run_pool(jobs, out, n_jobs, overwrite, plots, finished) -> None:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    piv = max(1, cores() // n_jobs)
    ctx = mp.get_context("spawn")  # no fork of a process holding numba/OpenCV threads
    with ProcessPoolExecutor(
        max_workers=min(n_jobs, len(jobs)), mp_context=ctx, initializer=_die_with_parent
    ) as pool:
        futs = [
            pool.submit(run_job, j, str(out), overwrite=overwrite, piv_jobs=piv, plots=plots)
            for j in jobs
        ]
        try:
            for fut in as_completed(futs):
                finished(fut.result())
        except BaseException:
            for f in futs:
                f.cancel()
            raise


#: the Dask settings of ``--scheduler local`` (why: :func:`local_cluster`)
_LOCAL_CLUSTER_CONFIG = {
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    "distributed.worker.profile.enabled": False,
    # the event loop's bookkeeping, woken every 20 / 100 / 500 ms by default, takes the GIL
    # from the task thread; seconds are enough for tasks that run for seconds
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
}


def local_cluster(n_workers: int):
    """The ``--scheduler local`` cluster: ``n_workers`` worker processes of one thread each
    on loopback, with the settings of :data:`_LOCAL_CLUSTER_CONFIG`.

    Dask's nanny starts workers with ``MALLOC_TRIM_THRESHOLD_=65536``, which turns off
    glibc's adaptive mmap threshold: every frame-sized array is then a fresh mmap,
    page-faulted in and returned (a 1200^2 video cost 2.9x the CPU, measured).  The
    worker's statistical profiler samples the task thread's stack every 10 ms on the event
    loop: on a 1200^2 campaign it took about half the event loop's CPU (docs/campaigns.md),
    and a campaign does not need it.  The event loop's other periodic work (the 20 ms tick,
    the memory and system monitors) runs once a second or two instead: it cost the event
    loop 0.3 CPU-s and the task thread ~10 % (GIL hand-overs) per 3 videos of 100 1200^2
    frames, measured per thread.
    """
    import dask
    from distributed import LocalCluster

    with dask.config.set(_LOCAL_CLUSTER_CONFIG):
        return LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=":0",  # a free port: 8787 may be taken
        )


def _run_dask(jobs, out, scheduler, n_jobs, overwrite, plots, finished) -> None:
    import importlib.util

    if importlib.util.find_spec("distributed") is None:
        raise InputError(DASK_HINT)
    import logging

    from distributed import Client, as_completed

    logging.getLogger("distributed").setLevel(logging.ERROR)
    cluster = None
    if scheduler == "local":
        cluster = local_cluster(n_jobs or 2)
        client = Client(cluster)
    elif scheduler.startswith("tcp://"):
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
    else:
        raise InputError(f"--scheduler must be tcp://HOST:PORT or local, got {scheduler!r}")
    try:
        info = client.scheduler_info()
        workers = info.get("workers", {})
        if not workers:
            client.wait_for_workers(1, timeout=60)
            workers = client.scheduler_info().get("workers", {})
        per_host: dict[str, int] = {}
        for w in workers.values():
            per_host[w.get("host")] = per_host.get(w.get("host"), 0) + int(w.get("nthreads", 1))
        slots = {addr: per_host[w.get("host")] for addr, w in workers.items()}
        futs = [
            client.submit(
                run_job,
                j,
                str(out),
                overwrite=overwrite,
                plots=plots,
                host_slots=slots,
                key=f"granpiv-batch-{j.label}-{os.getpid()}-{time.time_ns()}",
                pure=False,
            )
            for j in jobs
        ]
        for fut in as_completed(futs):
            try:
                finished(fut.result())
            except Exception as exc:  # the worker died (memory, a crash): a failed row
                job = jobs[futs.index(fut)]
                finished(failed_row(job, f"Dask task failed ({type(exc).__name__}: {exc})"))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def default_log(msg: str) -> None:
    sys.stderr.write(msg + "\n")
    sys.stderr.flush()
