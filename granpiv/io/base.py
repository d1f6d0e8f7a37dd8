"""The frame-source interface every reader implements (DESIGN section 2)."""

from __future__ import annotations

import abc
from typing import Any

import numpy as np

from granpiv.errors import InputError


class FrameSource(abc.ABC):
    """Random access to the frames of one video, without loading it whole.

    Attributes every reader sets
    ----------------------------
    shape : tuple (h, w)
        Frame size in pixels; row 0 is the top of the image.
    dtype : numpy dtype
        dtype of the arrays ``read`` returns.
    bit_depth : int
        Significant bits per pixel (e.g. 12 for 12-bit data in 16-bit words).
    times : ndarray of shape (n,), float64, seconds
        Time of each frame, from the camera's own timestamps where the file
        has them, else ``index / fps``.
    fps : float
        Nominal frame rate (frames per second).
    meta : dict
        Format-specific metadata (camera, exposure, ...).  Keys every reader fills (None when
        unknown): ``format``, ``camera``, ``exposure_s``, ``trigger_time``, ``description``.
    packing : str or None
        Pixel packing on disk ("P10", "P12L") or None.
    first_image_number : int
        Number of the first frame relative to the trigger (0 where the format has no trigger).
    """

    format_name: str = "frames"
    #: readers that memory-map their file set this: a video streamed in chunks reopens them
    #: for each chunk, so the pages the map gathers do not add up over a long video
    reopen_per_chunk: bool = False
    packing: str | None = None
    first_image_number: int = 0
    shape: tuple[int, int]
    dtype: np.dtype
    bit_depth: int
    times: np.ndarray
    fps: float
    meta: dict[str, Any]

    @abc.abstractmethod
    def __len__(self) -> int: ...

    @abc.abstractmethod
    def _read(self, i: int) -> np.ndarray:
        """Frame ``i`` (already bounds-checked, 0 <= i < len)."""

    def _index(self, i: int) -> int:
        n = len(self)
        if isinstance(i, bool) or not isinstance(i, int | np.integer):
            raise TypeError(f"frame index must be an integer, got {type(i).__name__}")
        j = int(i) + n if i < 0 else int(i)
        if not 0 <= j < n:
            raise IndexError(f"frame {i} out of range for a video of {n} frames")
        return j

    def read(self, i: int) -> np.ndarray:
        """Frame ``i`` as a 2-D array of shape (h, w) (or (h, w, 3) for colour)."""
        return self._read(self._index(i))

    def read_range(self, a: int, b: int, out: np.ndarray | None = None) -> np.ndarray:
        """Frames ``a`` to ``b - 1`` stacked, shape (b - a, h, w).

        ``out``, if given, is filled and returned (shape (b - a, h, w), dtype ``self.dtype``):
        streaming consumers reuse one buffer instead of allocating a block per chunk.
        """
        out = self._range_out(a, b, out)
        for k, i in enumerate(range(a, b)):
            out[k] = self._read(i)
        return out

    def _range_out(self, a: int, b: int, out: np.ndarray | None) -> np.ndarray:
        n = len(self)
        if isinstance(a, bool) or isinstance(b, bool):
            raise TypeError("frame range bounds must be integers")
        if not (0 <= a <= b <= n):
            raise IndexError(f"range {a}:{b} out of bounds for a video of {n} frames")
        shape = (b - a, *self.shape)
        if out is None:
            return np.empty(shape, dtype=self.dtype)
        if out.shape != shape or out.dtype != self.dtype:
            raise InputError(
                f"out must have shape {shape} and dtype {self.dtype}, got {out.shape} {out.dtype}"
            )
        return out

    def __getitem__(self, i):
        """``src[i]``: frame ``i`` (an array); ``src[a:b:step]``: a :class:`FrameSlice` (a source
        of those frames with their own times, read lazily; a positive step only)."""
        if isinstance(i, slice):
            return FrameSlice(self, range(len(self))[i])
        return self.read(i)

    def __iter__(self):
        for i in range(len(self)):
            yield self._read(i)

    def close(self) -> None:
        """Release file handles (readers that hold them override this)."""
        return None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # Readers hold file handles, memory maps or decoders, none of which should travel to a
    # worker process: a pickled reader is just "reopen this path with these options".
    _reopen_args: tuple[tuple, dict] | None = None

    def reopen(self) -> FrameSource | None:
        """A new reader of the same video with its own file handles, maps and decoder (for a
        thread of its own, or to drop the pages a memory map has gathered), or None when
        this reader cannot be reopened (e.g. frames held in memory)."""
        if self._reopen_args is None:
            return None
        args, kwargs = self._reopen_args
        return type(self)(*args, **kwargs)

    def __reduce__(self):
        if self._reopen_args is None:
            raise TypeError(f"{type(self).__name__} cannot be pickled")
        args, kwargs = self._reopen_args
        return (_reopen, (type(self), args, kwargs))

    def __repr__(self) -> str:
        h, w = self.shape
        return f"<{type(self).__name__} {len(self)} frames {w}x{h} {self.bit_depth}-bit>"


#: what a view of another source (a slice, an inversion) has as its parent has it
FRAME_ATTRS = ("shape", "dtype", "bit_depth", "format_name", "reopen_per_chunk", "packing")


def take_frame_attrs(view, parent) -> None:
    """Give ``view`` the :data:`FRAME_ATTRS` of ``parent``."""
    for name in FRAME_ATTRS:
        setattr(view, name, getattr(parent, name))


class FrameSlice(FrameSource):
    """Frames ``indices`` of another source, as a source (what ``src[a:b:step]`` returns).

    Nothing is read until a frame is: ``times`` are the parent's times of those frames, ``fps``
    the parent's divided by the step, the other attributes the parent's.  A slice of a slice
    is a slice of the parent.  Closing a slice leaves its parent open.
    """

    def __init__(self, parent: FrameSource, indices: range, *, owns_parent: bool = False):
        if not isinstance(indices, range):
            raise TypeError("FrameSlice indices must be a range")
        if indices.step < 0:
            raise InputError("a frame slice must go forward in time (positive step)")
        if isinstance(parent, FrameSlice):  # compose: parent.indices[indices]
            indices = parent.indices[indices.start : indices.stop : indices.step]
            owns_parent = False
            parent = parent.parent
        self.parent = parent
        self.indices = indices
        self._owns = owns_parent
        take_frame_attrs(self, parent)
        self.times = np.asarray(parent.times, dtype=np.float64)[np.asarray(indices, dtype=np.int64)]
        self.fps = float(parent.fps) / indices.step
        self.first_image_number = int(parent.first_image_number) + (
            indices.start if len(indices) else 0
        )
        self.meta = {**parent.meta, "slice": [indices.start, indices.stop, indices.step]}

    def __len__(self) -> int:
        return len(self.indices)

    def _read(self, i: int) -> np.ndarray:
        return self.parent._read(self.indices[i])

    def read_range(self, a: int, b: int, out: np.ndarray | None = None) -> np.ndarray:
        out = self._range_out(a, b, out)
        if self.indices.step == 1 and b > a:
            s = self.indices.start
            return self.parent.read_range(s + a, s + b, out)
        return super().read_range(a, b, out)

    def reopen(self) -> FrameSource | None:
        twin = self.parent.reopen()
        return None if twin is None else FrameSlice(twin, self.indices, owns_parent=True)

    def close(self) -> None:
        if self._owns:
            self.parent.close()

    def __reduce__(self):
        return (FrameSlice, (self.parent, self.indices))

    def __repr__(self) -> str:
        r = self.indices
        return f"<FrameSlice [{r.start}:{r.stop}:{r.step}] of {self.parent!r}>"


def _reopen(cls, args, kwargs):
    return cls(*args, **kwargs)


#: ``meta["time_source"]`` of a reader that knows no frame rate (times are frame numbers):
#: analyses refuse such a source unless given a rate
NO_RATE = "frame index (no frame rate known: times are frame numbers)"


def check_frame_times(times: np.ndarray) -> np.ndarray:
    """Validate frame times: finite and strictly increasing (seconds)."""
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1:
        raise InputError("frame times must be one-dimensional")
    if not np.all(np.isfinite(t)):
        raise InputError("frame times contain NaN or infinite values")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise InputError("frame times are not strictly increasing")
    return t
