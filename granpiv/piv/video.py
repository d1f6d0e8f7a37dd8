"""PIV of a whole video, pair by pair, in chunks of frames processed in parallel threads.

Memory stays bounded: each chunk task reads its frames one at a time (through its thread's own
reopened reader, a memory-mapped one reopened per chunk, or the shared source under a lock when
it cannot be reopened: :class:`_Frames`), at most ``workers + 1`` chunks are in flight, and
results come back in order.  Threads, not processes:
the numba kernels release the GIL, as do OpenCV and NumPy's large-array operations, so two
threads keep two cores busy without pickling frames or starting interpreters (~1.5 s each).
Each frame is prepared once for the two pairs it belongs to, into recycled buffers.  When
fewer chunks run than there are threads (a stream's last chunks), a running chunk prepares its
next frame on an idle core while it fits a pair (:class:`_Lender`).

Velocities use each pair's own time step from the frame timestamps:
``u = displacement / (t[i+1] - t[i])`` in px/s, and the pair's time is the midpoint.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from granpiv.config import as_table, merge
from granpiv.errors import ConfigError, InputError
from granpiv.image.settings import BinarizeSettings, RoiSettings
from granpiv.piv.field import VelocityField
from granpiv.piv.passes import piv_prepared
from granpiv.piv.prepare import frame_level, prepare_frame, soft_floor
from granpiv.piv.settings import PIVSettings, StreamSettings

#: configuration schema (defaults) of :func:`piv_video`, from the settings dataclasses
#: (granpiv.piv.settings, granpiv.image.settings): threads and block size are analyze's
#: [pipeline] jobs/chunk_pairs; ``run`` is the frame range and the warm-start switch
PIV_SCHEMA: dict[str, Any] = {
    "piv": as_table(PIVSettings()),
    "binarize": as_table(BinarizeSettings()),
    "roi": as_table(RoiSettings()),
    "pipeline": as_table(StreamSettings()),
    "run": {"start": 0, "stop": -1, "warm_start": True},
    # piv_video only: px_per_cm > 0 gives cm and cm/s (else the source's meta["px_per_cm"]);
    # fps > 0 replaces the frame times by index / fps
    "scale": {"px_per_cm": 0.0, "fps": 0.0},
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
    units : str
        Units of ``u`` and ``v``: "cm/s" when the scale was known (then ``x`` and ``y`` are
        in cm), else "px/s" (``x``, ``y`` in px).
    px_per_cm : float or None
        The scale used (None: unknown).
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
    units: str = "px/s"
    px_per_cm: float | None = None


@dataclass(frozen=True)
class Binarization:
    """How every frame of a video range is binarized (:func:`video_binarization`).

    Attributes
    ----------
    options : dict
        Keyword arguments of :func:`granpiv.image.binarize` (ROI as a mask, background frame).
    level : float or None
        The one binarization level (grey value) of every frame; None for boolean frames or the
        adaptive method.
    floor : float or None
        The plate's grey value (see :func:`granpiv.piv.prepare.soft_image`); None with
        ``level``.
    """

    options: dict
    level: float | None
    floor: float | None


@dataclass(frozen=True)
class _Plan:
    """Everything a video stream needs, checked before the first pair (:func:`_plan`)."""

    settings: PIVSettings
    binarization: Binarization
    #: chunk bounds (a, b): the pairs (i, i + 1) for a <= i < b
    bounds: list
    #: every frame's time, s, shape (len(source),)
    times: np.ndarray
    workers: int
    warm: bool


def _settings(cfg: dict) -> PIVSettings:
    p = cfg["piv"]
    try:
        return PIVSettings(**p)
    except InputError as exc:
        raise ConfigError(f"[piv] {exc}") from None


def binarize_options(cfg: dict, roi_mask=None, background=None) -> dict:
    """Keyword arguments of :func:`granpiv.image.binarize` from the ``[binarize]`` and
    ``[roi]`` sections (``threshold`` is used by the ``fixed`` method only and must then be
    > 0; a negative ``offset`` or ``max_hole_area`` means the method's default), with a mask
    image ``roi_mask`` (intersected with a configured shape) and a ``background`` frame."""
    from granpiv.image import roi_from_config
    from granpiv.image import roi_mask as make_roi

    b = cfg["binarize"]
    keys = ("method", "block_size", "opening_radius", "fill_holes", "min_area")
    opts = {k: b[k] for k in keys}
    if b["max_hole_area"] >= 0:
        opts["max_hole_area"] = b["max_hole_area"]
    if b["method"] == "fixed":
        if not b["threshold"] > 0:
            raise ConfigError(
                "[binarize] method 'fixed' needs a threshold > 0 (grey level), "
                f"got {b['threshold']!r}"
            )
        opts["threshold"] = float(b["threshold"])
    if b["offset"] >= 0:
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


def video_binarization(source, cfg: dict, start: int, stop: int, roi_mask=None) -> Binarization:
    """Binarization options, and the one level and plate grey value (``floor``, see
    :func:`granpiv.piv.prepare.soft_image`) used for every frame of ``start:stop``.

    The ``[binarize]`` background (none/median/mean/min of ``background_frames`` sampled
    frames) is estimated here, a configured ROI shape becomes its mask, and the level and
    the floor are the medians over ``level_frames`` sampled frames (None for boolean frames
    or the adaptive method).  Fixed values keep every frame's mass comparable and cost no
    threshold search or histogram per frame.
    """
    from granpiv.image import METHODS
    from granpiv.image import roi_mask as make_roi
    from granpiv.image.background import estimate_background, sample_indices

    bcfg = cfg["binarize"]
    if bcfg["method"] not in METHODS:
        raise ConfigError(f"[binarize] method must be one of {METHODS}, got {bcfg['method']!r}")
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
    opts = binarize_options(cfg, roi_mask, background)
    if "roi" in opts:  # a shape becomes its mask once, not once a frame
        opts["roi"] = make_roi(opts["roi"], tuple(source.shape[:2]))
    idx = sample_indices(stop - start, bcfg["level_frames"]) + start
    frames = (source.read(int(i)) for i in idx)
    pairs = [(frame_level(f, opts), soft_floor(f, background)) for f in frames]
    if any(lv is None for lv, _ in pairs):
        return Binarization(opts, None, None)
    level = float(np.median([p[0] for p in pairs]))
    return Binarization(opts, level, float(np.median([p[1] for p in pairs])))


def _process_chunk(read, a: int, b: int, plan: _Plan, done=None, lend=None) -> list[VelocityField]:
    """Fields of the pairs (i, i + 1) for i in a .. b - 1; ``read(i)`` gives frame i.

    Each frame is prepared once (three prepared frames' buffers are recycled).  With
    ``plan.warm``, every pair after the chunk's first starts from the previous pair's field
    scaled by the ratio of the time steps (``plan.times``, s, indexed by frame): see
    :func:`granpiv.piv.passes.piv_prepared`.  ``done`` (a :class:`threading.Event`) is set
    after the first pair.  ``lend(fn, *args)``, when given, runs ``fn(*args)`` on a core the
    stream's other chunks leave idle and returns its future, or returns None (no core idle):
    the next frame is then prepared there while this pair is fitted (:class:`_Lender`); the
    frames, and so the fields, are the same.
    """
    st, times, warm = plan.settings, plan.times, plan.warm
    opts, level, floor = plan.binarization.options, plan.binarization.level, plan.binarization.floor

    def prepare(i, spare, near):
        return prepare_frame(read(i), st, opts, level, i < b, spare, floor, near=near)

    out = []
    prev = prepare_frame(read(a), st, opts, level, floor=floor)
    spare = ahead = field = None
    stats: dict = {}
    baseline = 0.0  # share of windows the last cold pair rejected: the video's noise floor
    try:
        for i in range(a + 1, b + 1):
            if ahead is None:
                cur, spare = prepare(i, spare, prev), None
            else:
                cur, ahead = ahead.result(), None
            if lend is not None and i < b:
                ahead = lend(prepare, i + 1, spare, cur)  # reads frame i + 1 while i is fitted
                if ahead is not None:
                    spare = None
            predictor = None
            if warm and field is not None:
                ratio = (times[i] - times[i - 1]) / (times[i - 1] - times[i - 2])
                predictor = (field.u * ratio, field.v * ratio)
            field = piv_prepared(prev, cur, st, predictor, stats=stats, expected_rejected=baseline)
            if not stats["warm"]:
                baseline = stats["rejected"]
            out.append(field)
            if done is not None:
                done.set()
            spare, prev = prev, cur
    finally:
        if ahead is not None:  # an error: the frame's reader must outlive its last read
            ahead.exception()
    return out


class _Lender:
    """The cores a stream's chunk tasks leave idle, lent to the running chunks.

    A stream of ``workers`` threads keeps them all busy while chunks are waiting; in its last
    chunks (and in a stream of fewer chunks than threads) some are idle.  A running chunk then
    prepares its next frame on an idle core while it fits the current pair
    (:func:`_process_chunk`'s ``lend``): the same work on more cores, the same fields.
    """

    def __init__(self, workers: int) -> None:
        self.idle = workers
        self.workers = workers
        self.lock = threading.Lock()
        self.pool = None

    def busy(self, n: int) -> None:
        """``n`` more cores are busy (a chunk started, or lent work; negative: ended)."""
        with self.lock:
            self.idle -= n

    def __call__(self, fn, *args):
        """``fn(*args)`` on an idle core (its future), or None when no core is idle."""
        from concurrent.futures import ThreadPoolExecutor

        with self.lock:
            if self.idle <= 0 or self.workers < 2:
                return None
            self.idle -= 1
            if self.pool is None:
                self.pool = ThreadPoolExecutor(self.workers - 1, thread_name_prefix="granpiv-prep")

        def lent():
            try:
                return fn(*args)
            finally:  # (before the future is done: its waiter finds the core idle again)
                self.busy(-1)

        try:
            return self.pool.submit(lent)
        except RuntimeError:  # the pool takes no more work (the interpreter is ending)
            self.busy(-1)
            return None  # (the chunk prepares the frame itself)
        except BaseException:
            self.busy(-1)
            raise

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True)


class _Frames:
    """Frame access for the chunk tasks of one stream.

    Readers that memory-map their file (``FrameSource.reopen_per_chunk``) are reopened for
    each chunk, so the pages a map gathers are dropped with it and the resident set stays
    bounded whatever the video's length; other readers are opened once per thread (reopening
    a video file or an image folder re-indexes it); sources that cannot be reopened (frames in
    memory) are shared under a lock.  The chunks of a stream of ``workers`` threads share its
    idle cores (:class:`_Lender`).
    """

    def __init__(self, source, workers: int = 1):
        self.source = source
        self.lock = threading.Lock()
        self.local = threading.local()
        self.opened: list = []
        self.lend = _Lender(workers)

    def _shared_read(self, i):
        with self.lock:
            return np.array(self.source.read(i))

    def process(self, a: int, b: int, plan: _Plan, done=None) -> list[VelocityField]:
        """:func:`_process_chunk` of pairs ``a .. b - 1`` on this thread's reader."""
        self.lend.busy(1)
        try:
            return self._process(a, b, plan, done)
        finally:
            self.lend.busy(-1)

    def _process(self, a: int, b: int, plan: _Plan, done) -> list[VelocityField]:
        src = self.source
        if getattr(src, "reopen_per_chunk", False):
            own = src.reopen()
            if own is not None:
                try:
                    return _process_chunk(own.read, a, b, plan, done, self.lend)
                finally:
                    own.close()
        reader = getattr(self.local, "reader", None)
        if reader is None:
            reader = src.reopen() or self
            self.local.reader = reader
            if reader is not self:
                with self.lock:
                    self.opened.append(reader)
        read = self._shared_read if reader is self else reader.read
        return _process_chunk(read, a, b, plan, done, self.lend)

    def close(self) -> None:
        self.lend.close()
        with self.lock:
            for r in self.opened:
                r.close()
            self.opened.clear()


_CV2 = {"lock": threading.Lock(), "streams": 0, "threads": None}


def _opencv_single_threaded(enter: bool) -> None:
    """While any stream runs, OpenCV uses one thread (the chunks are the parallelism); the
    setting is the process's, so it is saved by the first stream and restored by the last."""
    import cv2

    with _CV2["lock"]:
        if enter:
            if _CV2["streams"] == 0:
                _CV2["threads"] = cv2.getNumThreads()
                cv2.setNumThreads(1)
            _CV2["streams"] += 1
        else:
            _CV2["streams"] -= 1
            if _CV2["streams"] == 0:
                cv2.setNumThreads(_CV2["threads"])


def _cores() -> int:
    """The cores this process may run on (``workers = 0``), at most 8."""
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        n = os.cpu_count() or 1
    return max(1, min(n, 8))


def _plan(source, cfg: dict, roi_mask, times=None, skip_pairs: int = 0, binarization=None) -> _Plan:
    """Checked settings, binarization, chunk bounds, times, workers and the warm-start switch
    (``binarization``: :func:`video_binarization`'s result, if made)."""
    st = _settings(cfg)
    n = len(source)
    run = cfg["run"]
    start = run["start"]
    stop = n if run["stop"] < 0 else min(run["stop"], n)
    if not 0 <= start < stop or stop - start < 2:
        raise ConfigError(f"[run] start/stop select fewer than 2 of the {n} frames")
    stream = StreamSettings(**cfg["pipeline"])  # the checks of analyze's [pipeline]
    chunk = stream.chunk_pairs
    workers = stream.jobs or _cores()
    times = np.asarray(source.times if times is None else times, dtype=np.float64)
    if times.shape != (n,):
        raise InputError(f"the source has {n} frames but {times.shape} timestamps")
    dts = np.diff(times[start:stop])
    if np.any(~np.isfinite(dts)) or np.any(dts <= 0):
        raise InputError("frame times must be finite and strictly increasing")

    if binarization is None:
        binarization = video_binarization(source, cfg, start, stop, roi_mask)
    elif not isinstance(binarization, Binarization):
        raise InputError(f"binarization must be a Binarization, got {type(binarization)}")

    # chunks are aligned to ``start`` whatever is skipped, so a resumed run repeats the cold
    # and warm-started pairs of an uninterrupted one exactly
    bounds = [(a, min(a + chunk, stop - 1)) for a in range(start, stop - 1, chunk)]
    if not (isinstance(skip_pairs, int) and skip_pairs >= 0 and skip_pairs % chunk == 0):
        raise InputError(
            f"skip_pairs must be a whole number of {chunk}-pair chunks, got {skip_pairs!r}"
        )
    bounds = [(a, b) for a, b in bounds if a >= start + skip_pairs]
    return _Plan(st, binarization, bounds, times, workers, bool(run["warm_start"]))


class _Started:
    """The chunks of a stream on a thread pool, the first ``workers + 1`` submitted when it is
    made: iterate for ``(i, time, dt, field)`` in order; :meth:`close` stops the threads."""

    def __init__(self, source, plan: _Plan) -> None:
        from concurrent.futures import ThreadPoolExecutor

        self.plan = plan
        self.frames = _Frames(source, plan.workers)
        self.bounds = iter(plan.bounds)
        self.pending: list = []
        self.closed = False
        self.paired = threading.Event()  # set when a thread has measured its first pair
        _opencv_single_threaded(True)
        self.ex = ThreadPoolExecutor(max_workers=plan.workers, thread_name_prefix="granpiv-piv")
        for _ in range(plan.workers + 1):
            self._submit()

    def _submit(self) -> None:
        nxt = next(self.bounds, None)
        if nxt is not None:
            a, b = nxt
            task = self.ex.submit(self.frames.process, a, b, self.plan, self.paired)
            self.pending.append((a, task))

    def wait_first_pair(self) -> None:
        """Wait until a thread has measured its first pair (its kernels are loaded: numba's
        first call imports and links for ~1 s, holding the GIL) or a chunk has ended."""
        while not self.paired.wait(0.02):
            if not self.pending or any(fut.done() for _, fut in self.pending):
                return

    def __iter__(self) -> Iterator[tuple[int, float, float, VelocityField]]:
        times = self.plan.times
        while self.pending:
            a, fut = self.pending.pop(0)
            fields = fut.result()
            self._submit()
            for k, f in enumerate(fields):
                i = a + k
                yield i, 0.5 * (times[i] + times[i + 1]), times[i + 1] - times[i], f

    def read(self, i: int) -> np.ndarray:
        """Frame ``i`` of the source (a copy), safe to call beside the threads: under the lock
        they share the source with when it cannot be reopened."""
        return self.frames._shared_read(i)

    def close(self) -> None:
        """Cancel the chunks not started, wait for those running, restore OpenCV's threads."""
        if self.closed:
            return
        self.closed = True
        for _, fut in self.pending:
            fut.cancel()
        self.ex.shutdown(wait=True, cancel_futures=True)
        self.frames.close()
        _opencv_single_threaded(False)


def _stream(source, plan: _Plan) -> Iterator[tuple[int, float, float, VelocityField]]:
    if plan.workers > 1 and len(plan.bounds) > 1:
        started = _Started(source, plan)
        try:
            yield from started
        finally:
            started.close()
        return
    times = plan.times
    frames = _Frames(source, plan.workers)
    _opencv_single_threaded(True)
    try:
        for a, b in plan.bounds:
            for k, f in enumerate(frames.process(a, b, plan)):
                i = a + k
                yield i, 0.5 * (times[i] + times[i + 1]), times[i + 1] - times[i], f
    finally:
        frames.close()
        _opencv_single_threaded(False)


def _renamed(config: dict | None) -> dict:
    """``config`` with a clear error for the old names of [pipeline]'s keys in [run]."""
    config = dict(config or {})
    old = {"workers": "jobs", "chunk": "chunk_pairs"}
    used = [k for k in old if k in (config.get("run") or {})]
    if used:
        raise ConfigError(
            "config keys "
            + ", ".join(f"'run.{k}'" for k in used)
            + " are now "
            + ", ".join(f"'pipeline.{old[k]}'" for k in used)
            + " (as in analyze's config)"
        )
    return config


def iter_piv_video(
    source,
    config: dict | None = None,
    *,
    roi_mask=None,
    times=None,
    skip_pairs: int = 0,
    binarization: Binarization | None = None,
) -> Iterator[tuple[int, float, float, VelocityField]]:
    """Stream the PIV of a video: yields ``(i, time, dt, field)`` for pairs (i, i+1) in order.

    ``field`` is in px per frame (as :func:`piv_pair` returns it); divide by ``dt`` (s) for
    px/s.  The configuration is checked (and the background and level estimated) before the
    first pair.  Arguments as :func:`piv_video`, and:

    times : ndarray of shape (len(source),), s, optional
        Frame times to use instead of ``source.times`` (e.g. from a given frame rate).
    skip_pairs : int
        Leave out the first chunks of the run's range holding this many pairs (to resume
        work already done: a multiple of ``[pipeline] chunk_pairs``).  The binarization level, the
        background and the chunks are still those of the whole range, so the pairs that
        follow are the same as in an uninterrupted run.
    binarization : Binarization, optional
        :func:`video_binarization` of this range and config, when the caller made it already.

    The generator holds worker threads until it is exhausted or closed (``close()``, or
    ``contextlib.closing``).
    """
    cfg = merge(PIV_SCHEMA, _renamed(config))
    if cfg["binarize"]["invert"]:  # dark particles on a bright plate
        from granpiv.io.arrays import inverted

        source = inverted(source)
    plan = _plan(source, cfg, roi_mask, times, skip_pairs, binarization)
    return _stream(source, plan)


def start_piv_video(
    source,
    config: dict | None = None,
    *,
    times=None,
    skip_pairs: int = 0,
    binarization: Binarization | None = None,
):
    """:func:`iter_piv_video`, but started now: the first ``jobs + 1`` chunks are handed to the
    threads before this returns, so the PIV runs while the caller does other work (the
    pipeline's contact scan).  The same pairs in the same order; always on a thread pool (one
    thread for ``jobs = 1``).  Iterate once; ``close()`` (or ``contextlib.closing``) stops
    the threads, whether or not it was iterated."""
    cfg = merge(PIV_SCHEMA, _renamed(config))
    if cfg["binarize"]["invert"]:
        from granpiv.io.arrays import inverted

        source = inverted(source)
    return _Started(source, _plan(source, cfg, None, times, skip_pairs, binarization))


def piv_video(source, config: dict | None = None, *, roi_mask=None) -> PIVRun:
    """PIV of every consecutive frame pair of a video.

    Parameters
    ----------
    source : FrameSource, path, (T, H, W) array or pims reader
        Any granpiv source (``open_frames``, a slice ``src[a:b]``, ``ArrayFrames``,
        ``from_pims``); a path is opened and closed here, an array or a pims reader wrapped.
    config : dict, optional
        Any subset of the sections and keys below (the rest take the defaults).
        Sections ``[piv]`` (the options of :func:`piv_pair`), ``[binarize]`` (method,
        threshold, block_size, offset, opening_radius, fill_holes, min_area, ``background`` =
        none/median/mean/min over ``background_frames`` sampled frames, and ``level_frames``:
        the global level is the median of the levels of that many sampled frames, then fixed
        for the whole video), ``[roi]`` (rectangle, circle or polygon in px), ``[pipeline]``
        (as analyze's: ``jobs`` threads, 0 = all cores up to 8; ``chunk_pairs`` pairs per
        task) and ``[run]`` (``start``/``stop``
        frame range, ``stop = -1`` for the end; ``warm_start``: every pair of a chunk after
        the first starts from the previous pair's field and skips the coarse correlation
        when that validates, see :func:`granpiv.piv.passes.piv_prepared`).
        ``[binarize] invert = true`` for dark particles on a bright plate; ``[scale]``
        ``px_per_cm`` (else the source's ``meta["px_per_cm"]``) and ``fps`` (else the frames'
        own times).  Defaults in :data:`PIV_SCHEMA`.
    roi_mask : ndarray of shape (h, w), optional
        A region-of-interest mask image (read by :func:`granpiv.io.mask.read_mask`).

    Returns
    -------
    PIVRun
        Velocities using each pair's own time step: in cm/s (and x, y in cm) when the scale is
        known, else px/s (px); ``run.units`` says which.

    Notes
    -----
    The result holds every pair's fields in memory; for long videos use
    :func:`iter_piv_video`, which streams them.
    """
    from granpiv.io.arrays import as_frame_source, inverted, source_scale

    cfg = merge(PIV_SCHEMA, _renamed(config))
    source, opened = as_frame_source(source)
    try:
        if cfg["binarize"]["invert"]:
            source = inverted(source)
        scale, times = source_scale(source, **cfg["scale"])
        run = _piv_run(source, cfg, roi_mask, times)
    finally:
        if opened:
            source.close()
    if scale is None:
        return run
    k = np.float32(1.0 / scale)
    run.x, run.y, run.u, run.v = run.x / scale, run.y / scale, run.u * k, run.v * k
    run.units, run.px_per_cm = "cm/s", scale
    return run


def _piv_run(source, cfg, roi_mask, times) -> PIVRun:
    """The stream's fields written into the run's arrays as they come (no lists to stack)."""
    from granpiv.io.results import PIV_DATASETS  # the per-window fields and their dtypes

    plan = _plan(source, cfg, roi_mask, times)
    m = sum(b - a for a, b in plan.bounds)
    frame, time, dts = np.empty(m, np.int64), np.empty(m), np.empty(m)
    out: dict[str, np.ndarray] = {}
    x = y = None
    for k, (i, t, dt, f) in enumerate(_stream(source, plan)):
        if not out:
            x, y = f.x, f.y
            out = {n: np.empty((m, *f.shape), dtype) for n, (dtype, _) in PIV_DATASETS.items()}
        frame[k], time[k], dts[k] = i, t, dt
        np.divide(f.u, dt, out=out["u"][k], casting="same_kind")  # (f.u / dt) in float32
        np.divide(f.v, dt, out=out["v"][k], casting="same_kind")
        for n in ("mass", "weight", "peak_ratio", "valid"):
            out[n][k] = getattr(f, n)
    return PIVRun(x=x, y=y, frame=frame, time=time, dt=dts, level=plan.binarization.level, **out)
