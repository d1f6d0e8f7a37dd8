"""HDF5 files of synthetic videos: the ground-truth file and the frame stack.

Both are written streaming (appended chunk by chunk, memory bounded) into ``<path>.partial`` and
moved into place only when complete, so an interrupted run never leaves a half file under the
final name.

Truth file (``kind = "granpiv synthetic truth"``)::

    /             attrs: kind, granpiv_version, created, n_particles, radius_px, mass_px,
                         px_per_cm, fps, energy_units, plus whatever the writer passes (camera,
                         realism, MD units, video path)
    frame_index   (T,)       int64
    time          (T,)       s
    time_md       (T,)       MD time units (σ/c)
    positions_px  (T, N, 2)  px, x right, y up from the bottom edge (DESIGN §2)
    positions_cm  (T, N, 2)  cm, positions_px / px_per_cm
    velocities    (T, N, 2)  cm/s
    omega         (T, N)     rad/s, counter-clockwise positive
    angle         (T, N)     rad
    E_T, E_R      (T,)       white px · (cm/s)²  (mass of a disk = its area in px)

Frame stack (``kind = "granpiv frame stack"``)::

    /frames  (T, H, W) uint8 or uint16, row 0 at the top; attrs fps, bit_depth, px_per_cm
    /time    (T,) s
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from granpiv.errors import FormatError, InputError
from granpiv.io.base import FrameSource, check_frame_times
from granpiv.io.results import plain_attr

TRUTH_KIND = "granpiv synthetic truth"
STACK_KIND = "granpiv frame stack"

#: (name, trailing shape given N, dtype, units)
_TRUTH_FIELDS = (
    ("frame_index", (), np.int64, "1"),
    ("time", (), np.float64, "s"),
    ("time_md", (), np.float64, "sigma/c"),
    ("positions_px", ("n", 2), np.float64, "px"),
    ("positions_cm", ("n", 2), np.float64, "cm"),
    ("velocities", ("n", 2), np.float64, "cm/s"),
    ("omega", ("n",), np.float64, "rad/s"),
    ("angle", ("n",), np.float64, "rad"),
    ("E_T", (), np.float64, "white px * (cm/s)^2"),
    ("E_R", (), np.float64, "white px * (cm/s)^2"),
)
TRUTH_FIELDS = tuple(f[0] for f in _TRUTH_FIELDS)


def _attr_value(v: Any):
    if isinstance(v, dict | list | tuple) and not (
        isinstance(v, tuple | list) and all(isinstance(x, int | float) for x in v)
    ):
        return json.dumps(v)
    if v is None:
        return "none"
    return v


def _version() -> str:
    from granpiv._version import __version__

    return __version__


class _PartialFile:
    """An h5py file written under ``<path>.partial`` and renamed into place on success."""

    def __init__(self, path):
        import h5py

        self.path = Path(path)
        if self.path.is_dir():
            raise InputError(f"{self.path} is a folder, expected an HDF5 file name")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = self.path.with_name(self.path.name + ".partial")
        self.h5 = h5py.File(self.tmp, "w")
        self.h5.attrs["granpiv_version"] = _version()
        self.h5.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        self._open = True

    def close(self, ok: bool = True) -> None:
        if not self._open:
            return
        self._open = False
        self.h5.close()
        if ok:
            os.replace(self.tmp, self.path)
        else:
            self.tmp.unlink(missing_ok=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc) -> None:
        self.close(ok=exc_type is None)


class TruthWriter(_PartialFile):
    """Append per-frame ground truth to an HDF5 file (see the module docstring for the layout).

    Parameters
    ----------
    path : path-like
        Final file name (``.truth.h5`` by convention).
    n_particles : int
        N.
    attrs : dict
        Root attributes; must include ``radius_px``, ``mass_px``, ``px_per_cm`` and ``fps``.
    """

    def __init__(self, path, n_particles: int, attrs: dict[str, Any]):
        missing = {"radius_px", "mass_px", "px_per_cm", "fps"} - set(attrs)
        if missing:
            raise InputError(f"truth attrs lack {sorted(missing)}")
        super().__init__(path)
        self.n = int(n_particles)
        h = self.h5
        h.attrs["kind"] = TRUTH_KIND
        h.attrs["n_particles"] = self.n
        h.attrs["energy_units"] = "white px * (cm/s)^2"
        for k, v in attrs.items():
            h.attrs[k] = _attr_value(v)
        for name, trail, dt, units in _TRUTH_FIELDS:
            shp = tuple(self.n if s == "n" else s for s in trail)
            chunk_rows = max(1, min(256, (1 << 18) // max(1, int(np.prod(shp, dtype=np.int64)))))
            ds = h.create_dataset(
                name,
                shape=(0, *shp),
                maxshape=(None, *shp),
                dtype=dt,
                chunks=(chunk_rows, *shp),
                compression="gzip",
                compression_opts=4,
                shuffle=True,
            )
            ds.attrs["units"] = units
        self.count = 0

    def append(self, **arrays: np.ndarray) -> None:
        """Append T frames: every field of the layout, each with leading length T."""
        missing = set(TRUTH_FIELDS) - set(arrays)
        if missing:
            raise InputError(f"truth append lacks {sorted(missing)}")
        t = np.asarray(arrays["time"]).shape[0]
        for name, trail, dt, _ in _TRUTH_FIELDS:
            a = np.asarray(arrays[name], dtype=dt)
            shp = (t, *(self.n if s == "n" else s for s in trail))
            if a.shape != shp:
                raise InputError(f"truth field {name} has shape {a.shape}, expected {shp}")
            ds = self.h5[name]
            ds.resize(self.count + t, axis=0)
            ds[self.count : self.count + t] = a
        self.count += t


def read_truth(path) -> dict[str, Any]:
    """Read a truth file: a dict of the arrays named in the layout plus ``attrs`` (a dict)."""
    import h5py

    p = Path(path)
    try:
        f = h5py.File(p, "r")
    except FileNotFoundError:
        raise InputError(f"truth file not found: {p}") from None
    except OSError as exc:
        raise FormatError(f"{p}: not an HDF5 file ({exc})") from None
    with f:
        if f.attrs.get("kind") != TRUTH_KIND:
            raise FormatError(f"{p}: not a granpiv truth file")
        out: dict[str, Any] = {name: f[name][()] for name in TRUTH_FIELDS if name in f}
        out["attrs"] = {k: plain_attr(v) for k, v in f.attrs.items()}
    return out


class FrameStackWriter(_PartialFile):
    """Append frames to an HDF5 stack ``/frames`` (T, H, W) with their times ``/time`` (s)."""

    def __init__(self, path, shape, dtype, fps: float, bit_depth: int, px_per_cm: float | None):
        super().__init__(path)
        h, w = (int(s) for s in shape)
        self.shape = (h, w)
        self.dtype = np.dtype(dtype)
        if self.dtype not in (np.uint8, np.uint16):
            raise InputError(f"frame stacks hold uint8 or uint16 frames, not {self.dtype}")
        f = self.h5
        f.attrs["kind"] = STACK_KIND
        ds = f.create_dataset(
            "frames",
            shape=(0, h, w),
            maxshape=(None, h, w),
            dtype=self.dtype,
            chunks=(1, h, w),
            compression="gzip",
            compression_opts=1,
            shuffle=self.dtype.itemsize > 1,
        )
        ds.attrs["fps"] = float(fps)
        ds.attrs["bit_depth"] = int(bit_depth)
        ds.attrs["px_per_cm"] = float(px_per_cm) if px_per_cm else 0.0
        ds.attrs["units"] = "counts"
        tds = f.create_dataset(
            "time", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(4096,)
        )
        tds.attrs["units"] = "s"
        self.count = 0
        self._last_time = -np.inf

    def append(self, frames: np.ndarray, times: np.ndarray) -> None:
        """Append frames (k, H, W) of this stack's dtype with their times (k,) in s."""
        fr = np.asarray(frames)
        if fr.ndim == 2:
            fr = fr[None]
        tt = np.atleast_1d(np.asarray(times, dtype=np.float64))
        if fr.shape[1:] != self.shape or fr.dtype != self.dtype or tt.shape != (fr.shape[0],):
            raise InputError(
                f"frames {fr.shape} {fr.dtype} / times {tt.shape} do not fit a stack of "
                f"{self.shape} {self.dtype}"
            )
        check_frame_times(np.concatenate([[self._last_time], tt]) if self.count else tt)
        k = fr.shape[0]
        self.h5["frames"].resize(self.count + k, axis=0)
        self.h5["frames"][self.count : self.count + k] = fr
        self.h5["time"].resize(self.count + k, axis=0)
        self.h5["time"][self.count : self.count + k] = tt
        self.count += k
        self._last_time = float(tt[-1])


class FrameStackSource(FrameSource):
    """Reads a granpiv HDF5 frame stack (random access, one frame at a time)."""

    format_name = "hdf5-stack"
    # the reader's declaration for open_frames (granpiv.io.open)
    suffixes = (".h5", ".hdf5")
    why_not = "no HDF5 signature"

    @staticmethod
    def magic(head: bytes) -> bool:
        """True for an HDF5 file's signature."""
        return head.startswith(b"\x89HDF\r\n\x1a\n")

    def __init__(self, path):
        import h5py

        self.path = Path(path)
        self._reopen_args = ((str(self.path),), {})
        try:
            self._f = h5py.File(self.path, "r")
        except FileNotFoundError:
            raise InputError(f"file not found: {self.path}") from None
        except OSError as exc:
            raise FormatError(f"{self.path}: not an HDF5 file ({exc})") from None
        try:
            if self._f.attrs.get("kind") != STACK_KIND or "frames" not in self._f:
                raise FormatError(f"{self.path}: not a granpiv HDF5 frame stack")
            ds = self._f["frames"]
            if ds.ndim != 3 or ds.dtype not in (np.uint8, np.uint16):
                raise FormatError(f"{self.path}: /frames must be (T, H, W) uint8 or uint16")
            if ds.shape[0] == 0:
                raise FormatError(f"{self.path}: the stack holds no frames")
            self._ds = ds
            self.shape = (int(ds.shape[1]), int(ds.shape[2]))
            self.dtype = ds.dtype
            self.bit_depth = int(ds.attrs.get("bit_depth", 8 * ds.dtype.itemsize))
            self.fps = float(ds.attrs.get("fps", 0.0))
            times = self._f["time"][()] if "time" in self._f else None
            if times is None or times.shape != (ds.shape[0],):
                if self.fps <= 0:
                    raise FormatError(f"{self.path}: no frame times and no fps")
                times = np.arange(ds.shape[0]) / self.fps
            self.times = check_frame_times(times)
            ppc = float(ds.attrs.get("px_per_cm", 0.0))
            self.meta = {
                "format": "granpiv HDF5 frame stack",
                "camera": "granpiv.synth",
                "exposure_s": None,
                "trigger_time": None,
                "description": str(self._f.attrs.get("description", "")),
                "px_per_cm": ppc if ppc > 0 else None,
                "path": str(self.path),
                "time_source": "stored times" if "time" in self._f else "fps",
            }
        except Exception:
            self._f.close()
            raise

    def __len__(self) -> int:
        return int(self._ds.shape[0])

    def _read(self, i: int) -> np.ndarray:
        return self._ds[i]

    def read_range(self, a: int, b: int, out: np.ndarray | None = None) -> np.ndarray:
        out = self._range_out(a, b, out)
        if b > a:
            self._ds.read_direct(out, np.s_[a:b])
        return out

    def close(self) -> None:
        self._f.close()


def is_frame_stack(path) -> bool:
    """True if ``path`` is an HDF5 file holding a granpiv frame stack."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            if fh.read(8) != b"\x89HDF\r\n\x1a\n":
                return False
        import h5py

        with h5py.File(p, "r") as f:
            return f.attrs.get("kind") == STACK_KIND
    except OSError:
        return False
