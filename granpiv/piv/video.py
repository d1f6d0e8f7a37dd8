"""PIV of a whole video, pair by pair, in chunks of frames processed in parallel processes.

Memory stays bounded: the main process reads one chunk of frames at a time (with one frame of
overlap, so that every pair is inside a chunk), at most ``2 x workers`` chunks are in flight,
and results come back in order.  Each worker runs one thread (numba, OpenCV, BLAS) and prepares
each frame once for the two pairs it belongs to.

Velocities use each pair's own time step from the frame timestamps:
``u = displacement / (t[i+1] - t[i])`` in px/s, and the pair's time is the midpoint.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from granpiv.config import merge
from granpiv.errors import ConfigError, InputError
from granpiv.piv.field import VelocityField
from granpiv.piv.passes import (
    PIVSettings,
    frame_level,
    piv_prepared,
    prepare_frame,
)

#: configuration schema (defaults) of :func:`piv_video`; see docs/architecture.md
PIV_SCHEMA: dict[str, Any] = {
    "piv": {
        "window": 16,
        "step": 8,
        "max_displacement": 10.0,
        "engine": "direct",
        "downsample": 4,
        "blur": 1.0,
        "n_iter": 6,
        "median_threshold": 2.0,
        "median_eps": 0.1,
        "min_peak_ratio": 1.0,
    },
    "binarize": {
        "method": "otsu",
        "threshold": None,
        "block_size": 51,
        "offset": None,
        "opening_radius": 0,
        "fill_holes": False,
        "max_hole_area": -1,
        "min_area": 0,
        "background": "none",
        "background_frames": 25,
        "level_frames": 9,
    },
    "roi": {"rectangle": [], "circle": [], "polygon": []},
    "run": {"workers": 0, "chunk": 16, "start": 0, "stop": -1, "warm_start": True},
}


@dataclass
class PIVRun:
    """Velocity fields of consecutive frame pairs of one video, in pixel units.

    Attributes
    ----------
    x : ndarray of shape (nx,), px
    y : ndarray of shape (ny,), px (up from the bottom edge)
    frame : ndarray of shape (m,), int
        Index of frame a of each pair.
    time : ndarray of shape (m,), s
        Midpoint of the pair's frame times.
    dt : ndarray of shape (m,), s
        Time between the pair's frames.
    u, v : ndarray of shape (m, ny, nx), px/s (float32)
        Velocity (``v > 0`` up); NaN in windows without mass.
    mass, weight : ndarray of shape (m, ny, nx), white px (float32)
        Window mass in frame a, and its share counting every white pixel once.
    valid : ndarray of shape (m, ny, nx), bool
    peak_ratio : ndarray of shape (m, ny, nx) (float32)
    level : float or None
        The binarization level used for every frame (None: boolean or adaptive).
    """

    x: np.ndarray
    y: np.ndarray
    frame: np.ndarray
    time: np.ndarray
    dt: np.ndarray
    u: np.ndarray
    v: np.ndarray
    mass: np.ndarray
    weight: np.ndarray
    valid: np.ndarray
    peak_ratio: np.ndarray
    level: float | None


def _settings(cfg: dict) -> PIVSettings:
    p = cfg["piv"]
    try:
        return PIVSettings(**p)
    except InputError as exc:
        raise ConfigError(f"[piv] {exc}") from None


def _binarize_options(cfg: dict, roi_mask, background) -> dict:
    from granpiv.image import roi_from_config
    from granpiv.image import roi_mask as make_roi

    b = cfg["binarize"]
    keys = ("method", "block_size", "opening_radius", "fill_holes", "min_area")
    opts = {k: b[k] for k in keys}
    if b["max_hole_area"] >= 0:
        opts["max_hole_area"] = b["max_hole_area"]
    if b["threshold"] is not None:
        opts["threshold"] = float(b["threshold"])
    if b["offset"] is not None:
        opts["offset"] = float(b["offset"])
    roi_cfg = {k: v for k, v in cfg["roi"].items() if v}
    shape_roi = roi_from_config(roi_cfg)
    roi = roi_mask
    if shape_roi is not None:
        roi = shape_roi if roi is None else None
        if roi is None:  # both: their intersection, as an array
            roi = np.asarray(roi_mask) != 0
            roi = roi & make_roi(shape_roi, roi.shape)
    if roi is not None:
        opts["roi"] = roi
    if background is not None:
        opts["background"] = background
    return opts


def _worker_init() -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    try:
        import cv2

        cv2.setNumThreads(1)
    except ImportError:  # pragma: no cover
        pass
    try:
        import numba

        numba.set_num_threads(1)
    except (ImportError, ValueError):  # pragma: no cover
        pass


def _warm_kernels(st: PIVSettings) -> None:
    """Compile the numba kernels (or load them from numba's on-disk cache) in this process
    before spawning workers: with a stale cache every worker would compile them (~10 s) at
    once; after this they only load the cached machine code (~1 s)."""
    from granpiv.errors import GranpivError

    yy, xx = np.mgrid[0:96, 0:96]
    a = (((xx - 40.0) ** 2 + (yy - 48.0) ** 2) < 100).astype(np.uint8) * 200 + 20
    b = np.roll(a, 2, axis=1)
    try:
        small = PIVSettings(**{**st.__dict__, "window": 32, "step": 16})
        pa, pb = prepare_frame(a, small), prepare_frame(b, small)
        f = piv_prepared(pa, pb, small)
        piv_prepared(pa, pb, small, (f.u, f.v))
    except GranpivError:  # settings that do not suit a tiny frame: the workers will compile
        pass


def _process_chunk(
    frames: np.ndarray, st: PIVSettings, opts: dict, level, times=None, warm: bool = True
) -> list[VelocityField]:
    """Fields of the pairs (frames[k], frames[k+1]) of one chunk.

    Each frame is prepared once.  With ``warm`` (the default), every pair after the chunk's
    first starts from the previous pair's field scaled by the ratio of the time steps
    (``times``, s; equal steps when None): see :func:`granpiv.piv.passes.piv_prepared`.
    """
    out = []
    prev = prepare_frame(frames[0], st, opts, level)
    field = None
    for k in range(1, len(frames)):
        cur = prepare_frame(frames[k], st, opts, level, need_binary=k < len(frames) - 1)
        predictor = None
        if warm and field is not None:
            ratio = 1.0
            if times is not None:
                ratio = (times[k] - times[k - 1]) / (times[k - 1] - times[k - 2])
            predictor = (field.u * ratio, field.v * ratio)
        field = piv_prepared(prev, cur, st, predictor)
        out.append(field)
        prev = cur
    return out


def _video_level(source, idx, opts) -> float | None:
    levels = [frame_level(source.read(int(i)), opts) for i in idx]
    if any(lv is None for lv in levels):
        return None
    return float(np.median(levels))


def _plan(source, cfg: dict, roi_mask):
    """Checked settings, binarization options, level, chunk bounds, times, workers."""
    from granpiv.image.background import estimate_background, sample_indices

    st = _settings(cfg)
    n = len(source)
    run = cfg["run"]
    start = run["start"]
    stop = n if run["stop"] < 0 else min(run["stop"], n)
    if not 0 <= start < stop or stop - start < 2:
        raise ConfigError(f"[run] start/stop select fewer than 2 of the {n} frames")
    chunk = run["chunk"]
    if chunk < 1:
        raise ConfigError("[run] chunk must be >= 1 pair")
    workers = run["workers"] or max(1, min(os.cpu_count() or 1, 8))
    times = np.asarray(source.times, dtype=np.float64)
    if times.shape != (n,):
        raise InputError(f"the source has {n} frames but {times.shape} timestamps")
    dts = np.diff(times[start:stop])
    if np.any(~np.isfinite(dts)) or np.any(dts <= 0):
        raise InputError("frame times must be finite and strictly increasing")

    bcfg = cfg["binarize"]
    if bcfg["background"] not in ("none", "median", "mean", "min"):
        raise ConfigError(
            f"[binarize] background must be none, median, mean or min, got {bcfg['background']!r}"
        )
    background = None
    if bcfg["background"] != "none":
        idx = sample_indices(stop - start, bcfg["background_frames"]) + start
        background = estimate_background(
            np.stack([source.read(int(i)) for i in idx]), bcfg["background"]
        )
    opts = _binarize_options(cfg, roi_mask, background)
    from granpiv.image import METHODS

    if opts["method"] not in METHODS:
        raise ConfigError(f"[binarize] method must be one of {METHODS}, got {opts['method']!r}")
    level = _video_level(source, sample_indices(stop - start, bcfg["level_frames"]) + start, opts)

    bounds = [(a, min(a + chunk, stop - 1)) for a in range(start, stop - 1, chunk)]
    return st, opts, level, bounds, times, workers, bool(run["warm_start"])


def _stream(source, plan) -> Iterator[tuple[int, float, float, VelocityField]]:
    st, opts, level, bounds, times, workers, warm = plan

    def emit(a: int, fields: list[VelocityField]):
        for k, f in enumerate(fields):
            i = a + k
            yield i, 0.5 * (times[i] + times[i + 1]), times[i + 1] - times[i], f

    if workers == 1 or len(bounds) == 1:
        for a, b in bounds:
            yield from emit(
                a,
                _process_chunk(
                    source.read_range(a, b + 1), st, opts, level, times[a : b + 1], warm
                ),
            )
        return

    import multiprocessing as mp
    from collections import deque
    from concurrent.futures import ProcessPoolExecutor

    # spawn, not fork: a forked child inherits OpenCV's and numba's thread pools in whatever
    # state they were (locks held) and can hang on its first cv2 call
    ctx = mp.get_context("spawn")
    _warm_kernels(st)
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init) as ex:
        pending: deque = deque()
        it = iter(bounds)
        for a, b in it:
            pending.append(
                (
                    a,
                    ex.submit(
                        _process_chunk,
                        source.read_range(a, b + 1),
                        st,
                        opts,
                        level,
                        times[a : b + 1],
                        warm,
                    ),
                )
            )
            if len(pending) >= 2 * workers:
                break
        while pending:
            a, fut = pending.popleft()
            nxt = next(it, None)
            if nxt is not None:
                pending.append(
                    (
                        nxt[0],
                        ex.submit(
                            _process_chunk,
                            source.read_range(nxt[0], nxt[1] + 1),
                            st,
                            opts,
                            level,
                            times[nxt[0] : nxt[1] + 1],
                            warm,
                        ),
                    )
                )
            yield from emit(a, fut.result())


def iter_piv_video(
    source, config: dict | None = None, *, roi_mask=None
) -> Iterator[tuple[int, float, float, VelocityField]]:
    """Stream the PIV of a video: yields ``(i, time, dt, field)`` for pairs (i, i+1) in order.

    ``field`` is in px per frame (as :func:`piv_pair` returns it); divide by ``dt`` (s) for
    px/s.  The configuration is checked (and the background and level estimated) before the
    first pair.  Arguments as :func:`piv_video`.
    """
    plan = _plan(source, merge(PIV_SCHEMA, config or {}), roi_mask)
    return _stream(source, plan)


def piv_video(source, config: dict | None = None, *, roi_mask=None) -> PIVRun:
    """PIV of every consecutive frame pair of a video.

    Parameters
    ----------
    source : FrameSource
        ``len``, ``times`` (s), ``read(i)``, ``read_range(a, b)`` (see granpiv.io.base).
    config : dict, optional
        Sections ``[piv]`` (the options of :func:`piv_pair`), ``[binarize]`` (method,
        threshold, block_size, offset, opening_radius, fill_holes, min_area, ``background`` =
        none/median/mean/min over ``background_frames`` sampled frames, and ``level_frames``:
        the global level is the median of the levels of that many sampled frames, then fixed
        for the whole video), ``[roi]`` (rectangle, circle or polygon in px) and ``[run]``
        (``workers``: processes, 0 = all cores; ``chunk``: pairs per task; ``start``/``stop``
        frame range, ``stop = -1`` for the end; ``warm_start``: every pair of a chunk after
        the first starts from the previous pair's field and skips the coarse correlation
        when that validates, see :func:`granpiv.piv.passes.piv_prepared`).
        Defaults in :data:`PIV_SCHEMA`.
    roi_mask : ndarray of shape (h, w), optional
        A region-of-interest mask image (read by :func:`granpiv.io.mask.read_mask`).

    Returns
    -------
    PIVRun
        Velocities in px/s using each pair's own time step.

    Notes
    -----
    With ``workers > 1`` the worker processes are *spawned* (a forked child can hang in OpenCV),
    so a script that calls this must guard its entry point with
    ``if __name__ == "__main__":``, as Python's multiprocessing requires for spawn.
    """
    cfg = merge(PIV_SCHEMA, config or {})
    rows: dict[str, list] = {
        k: [] for k in ("frame", "time", "dt", "u", "v", "mass", "weight", "valid", "peak_ratio")
    }
    plan = _plan(source, cfg, roi_mask)
    x = y = None
    for i, t, dt, f in _stream(source, plan):
        x, y = f.x, f.y
        rows["frame"].append(i)
        rows["time"].append(t)
        rows["dt"].append(dt)
        rows["u"].append((f.u / dt).astype(np.float32))
        rows["v"].append((f.v / dt).astype(np.float32))
        rows["mass"].append(f.mass.astype(np.float32))
        rows["weight"].append(f.weight.astype(np.float32))
        rows["valid"].append(f.valid)
        rows["peak_ratio"].append(f.peak_ratio.astype(np.float32))
    level = plan[2]
    return PIVRun(
        x=x,
        y=y,
        frame=np.asarray(rows["frame"], np.int64),
        time=np.asarray(rows["time"], np.float64),
        dt=np.asarray(rows["dt"], np.float64),
        u=np.stack(rows["u"]),
        v=np.stack(rows["v"]),
        mass=np.stack(rows["mass"]),
        weight=np.stack(rows["weight"]),
        valid=np.stack(rows["valid"]),
        peak_ratio=np.stack(rows["peak_ratio"]),
        level=level,
    )
