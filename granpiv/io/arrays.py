"""Frames already in memory, or behind a pims reader, as a :class:`FrameSource`.

``ArrayFrames(array, fps=...)`` wraps a (T, H, W) stack a notebook made (from a simulation, a
crop, a filter); ``from_pims(reader)`` wraps any pims reader (``pims.open``,
``pims.ImageSequence``, ...) so granpiv's PIV and analysis accept what trackpy users already
have.  Both support ``len``, indexing and slicing like every granpiv reader.
"""

from __future__ import annotations

import math

import numpy as np

from granpiv.errors import InputError
from granpiv.io.base import FrameSource, check_frame_times, take_frame_attrs

_DTYPES = (np.uint8, np.uint16)


def _meta(fmt: str, description: str, px_per_cm) -> dict:
    return {
        "format": fmt,
        "camera": None,
        "exposure_s": None,
        "trigger_time": None,
        "description": description,
        "px_per_cm": None if px_per_cm is None else _positive(px_per_cm, "px_per_cm"),
    }


def _positive(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a positive number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{name} must be a positive number, got {value!r}")
    return v


def _timing(n: int, fps, times) -> tuple[np.ndarray, float, str]:
    """Frame times (s), nominal fps and where they came from."""
    if times is not None:
        t = check_frame_times(times)
        if t.shape != (n,):
            raise InputError(f"times has {t.size} values for {n} frames")
        if fps is None:
            fps = 1.0 / float(np.median(np.diff(t))) if n > 1 else 1.0
        return t, _positive(fps, "fps"), "given times"
    if fps is None:
        return np.arange(n, dtype=np.float64), 1.0, "no fps given: 1 frame per second"
    f = _positive(fps, "fps")
    return np.arange(n, dtype=np.float64) / f, f, "index / fps"


class ArrayFrames(FrameSource):
    """An in-memory video: a (T, H, W) uint8 or uint16 array as a frame source.

    Parameters
    ----------
    array : array_like of shape (T, H, W), uint8 or uint16
        The frames; row 0 is the top of the image.  Not copied when already a C-contiguous
        array of that dtype.
    fps : float, optional
        Frame rate (frames per second): ``times = index / fps``.
    times : array_like of shape (T,), s, optional
        Each frame's time (strictly increasing); ``fps`` defaults to 1 / median step.
    px_per_cm : float, optional
        Image scale; stored in ``meta["px_per_cm"]``, where ``piv_video`` and
        ``analyze_video`` look for it.
    bit_depth : int, optional
        Significant bits per pixel (default: 8 for uint8; for uint16 the fewest of 10, 12, 14,
        16 that hold the largest value).

    With neither ``fps`` nor ``times`` the frames are one second apart (velocities come out
    per frame); ``meta["timing"]`` says so.
    """

    format_name = "array"

    def __init__(self, array, *, fps=None, times=None, px_per_cm=None, bit_depth=None) -> None:
        a = np.asarray(array)
        if a.ndim != 3:
            raise InputError(f"ArrayFrames needs a (T, H, W) array, got shape {a.shape}")
        if a.dtype not in _DTYPES:
            raise InputError(f"ArrayFrames needs uint8 or uint16 frames, got {a.dtype}")
        self._frames = np.ascontiguousarray(a)
        n = a.shape[0]
        self.shape = (int(a.shape[1]), int(a.shape[2]))
        self.dtype = a.dtype
        self.times, self.fps, timing = _timing(n, fps, times)
        self.meta = _meta("array", f"{n} frames held in memory", px_per_cm)
        self.meta["timing"] = timing
        if bit_depth is None:
            top = int(a.max()) if a.size else 0
            bit_depth = (
                8 if a.dtype == np.uint8 else next(b for b in (10, 12, 14, 16) if top < 1 << b)
            )
        self.bit_depth = int(bit_depth)
        if not 1 <= self.bit_depth <= 8 * a.dtype.itemsize:
            raise InputError(f"bit_depth {bit_depth} does not fit {a.dtype}")

    def __len__(self) -> int:
        return self._frames.shape[0]

    def _read(self, i: int) -> np.ndarray:
        return self._frames[i]

    def read_range(self, a: int, b: int, out: np.ndarray | None = None) -> np.ndarray:
        out = self._range_out(a, b, out)
        out[...] = self._frames[a:b]
        return out

    @property
    def frames(self) -> np.ndarray:
        """The whole (T, H, W) array (a view, not a copy)."""
        return self._frames

    def __reduce__(self):  # in memory: a pickle carries the pixels (there is no file)
        return (_rebuild_array, (self._frames, self.times, self.fps, self.meta, self.bit_depth))


def _rebuild_array(frames, times, fps, meta, bit_depth):
    src = ArrayFrames(frames, times=times, fps=fps, bit_depth=bit_depth)
    src.meta = dict(meta)
    return src


class PimsFrames(FrameSource):
    """A pims reader (any ``pims.FramesSequence``) as a frame source; see :func:`from_pims`."""

    format_name = "pims"

    def __init__(self, reader, *, fps=None, times=None, px_per_cm=None, bit_depth=None) -> None:
        try:
            n = len(reader)
            first = np.asarray(reader[0])
        except Exception as exc:  # a reader of another library: say what failed, in one line
            raise InputError(f"cannot read frames from {type(reader).__name__}: {exc}") from None
        if first.ndim not in (2, 3):
            raise InputError(f"pims frames must be 2-D (or colour), got shape {first.shape}")
        self.reader = reader
        self.shape = (int(first.shape[0]), int(first.shape[1]))
        self.dtype = first.dtype
        if fps is None and times is None:
            rate = getattr(reader, "frame_rate", None)
            fps = rate if isinstance(rate, int | float) and rate > 0 else None
        self.times, self.fps, timing = _timing(n, fps, times)
        self.meta = _meta("pims", f"pims {type(reader).__name__}", px_per_cm)
        self.meta["timing"] = timing
        self.bit_depth = int(bit_depth or 8 * first.dtype.itemsize)
        self._n = n

    def __len__(self) -> int:
        return self._n

    def _read(self, i: int) -> np.ndarray:
        f = np.asarray(self.reader[i])
        if f.shape[:2] != self.shape or f.dtype != self.dtype:
            raise InputError(
                f"frame {i} of the pims reader is {f.shape} {f.dtype}, not like frame 0"
            )
        return f

    def close(self) -> None:
        close = getattr(self.reader, "close", None)
        if callable(close):
            close()

    def __reduce__(self):
        return (_rebuild_pims, (self.reader, self.times, self.fps, self.meta, self.bit_depth))


def _rebuild_pims(reader, times, fps, meta, bit_depth):
    src = PimsFrames(reader, times=times, fps=fps, bit_depth=bit_depth)
    src.meta = dict(meta)
    return src


def from_pims(reader, *, fps=None, times=None, px_per_cm=None, bit_depth=None) -> PimsFrames:
    """Wrap a pims reader as a granpiv frame source.

    Parameters
    ----------
    reader : pims.FramesSequence (or anything with ``len`` and integer indexing)
    fps : float, optional
        Frame rate; default the reader's ``frame_rate`` when it has one, else 1 frame/s.
    times : array_like of shape (len(reader),), s, optional
        Each frame's time, instead of ``index / fps``.
    px_per_cm : float, optional
        Image scale (``meta["px_per_cm"]``).
    bit_depth : int, optional
        Significant bits per pixel (default: the dtype's size).
    """
    return PimsFrames(reader, fps=fps, times=times, px_per_cm=px_per_cm, bit_depth=bit_depth)


class InvertedFrames(FrameSource):
    """Another source's frames with grey levels inverted: ``(2**bit_depth - 1) - frame``.

    Dark particles on a bright plate become bright particles on a dark one, as granpiv's
    binarization expects (``--invert``, ``[binarize] invert = true``).  Attributes are the
    parent's; closing this closes the parent only when it was made by :meth:`reopen`.
    """

    inverted = True

    def __init__(self, parent: FrameSource, *, owns_parent: bool = False) -> None:
        self.parent = parent
        self._owns = owns_parent
        take_frame_attrs(self, parent)
        self.first_image_number = parent.first_image_number
        self.times = np.asarray(parent.times, dtype=np.float64)
        self.fps = parent.fps
        self.meta = {**parent.meta, "inverted": True}
        if np.dtype(self.dtype).kind not in "ui":
            raise InputError(f"--invert needs integer grey frames, not {self.dtype}")
        self._top = self.dtype.type((1 << int(self.bit_depth)) - 1)

    def __len__(self) -> int:
        return len(self.parent)

    def _read(self, i: int) -> np.ndarray:
        f = self.parent._read(i)
        return self._top - np.minimum(f, self._top)

    def reopen(self) -> FrameSource | None:
        twin = self.parent.reopen()
        return None if twin is None else InvertedFrames(twin, owns_parent=True)

    def close(self) -> None:
        if self._owns:
            self.parent.close()

    def __reduce__(self):
        return (InvertedFrames, (self.parent,))


def inverted(source: FrameSource) -> FrameSource:
    """``source`` with inverted grey levels (itself when it is inverted already)."""
    return source if getattr(source, "inverted", False) else InvertedFrames(source)


def as_frame_source(obj, **options) -> tuple[FrameSource, bool]:
    """Any frames as a :class:`FrameSource`: ``(source, opened_here)``.

    ``obj`` is a FrameSource (returned as is), a path (opened with
    :func:`granpiv.io.open_frames`, ``options`` passed on; the caller closes it), a (T, H, W)
    uint8/uint16 array (:class:`ArrayFrames`) or a pims reader (:func:`from_pims`).
    """
    import os

    if isinstance(obj, FrameSource):
        return obj, False
    if isinstance(obj, str | os.PathLike):
        from granpiv.io.open import open_frames

        return open_frames(obj, **options), True
    if isinstance(obj, np.ndarray):
        return ArrayFrames(obj, **options), False
    if hasattr(obj, "__len__") and hasattr(obj, "__getitem__"):
        return from_pims(obj, **options), False
    raise InputError(
        f"cannot read frames from a {type(obj).__name__}: give a path, a FrameSource, "
        "a (T, H, W) array or a pims reader"
    )


def source_scale(source: FrameSource, *, px_per_cm=0.0, fps=0.0) -> tuple[float | None, np.ndarray]:
    """The scale (px/cm, None when unknown) and frame times (s) to use for ``source``.

    ``px_per_cm > 0`` wins over the source's ``meta["px_per_cm"]``; ``fps > 0`` gives
    ``times = index / fps`` instead of the source's own times.
    """
    scale = px_per_cm or (source.meta or {}).get("px_per_cm") or None
    if scale is not None:
        scale = _positive(scale, "px_per_cm")
    if fps:
        times = np.arange(len(source), dtype=np.float64) / _positive(fps, "fps")
    else:
        times = np.asarray(source.times, dtype=np.float64)
    return scale, times
