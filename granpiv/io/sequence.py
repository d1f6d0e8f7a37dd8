"""Image sequences: a folder, a glob, or one file of PNG / TIFF (multi-page too) / BMP / JPEG.

Files are taken in natural order (``f2`` before ``f10``); every page of a multi-page TIFF is a
frame.  Colour images are converted to gray (OpenCV's BGR -> gray luma).  All frames must share
one size and dtype (uint8 or uint16): a file that differs is a :class:`FormatError` naming it
(checked for the first and last file on open, and for every file when it is read).

Images carry no time, so frame times come from, in order: the ``fps`` option, or ``fps`` in a
``granpiv.toml`` beside the images (top-level keys ``fps``, ``px_per_cm``, ``description``,
``bit_depth``; other sections are left to their owners).  With neither, ``times`` are frame
numbers (``fps = 1``) and ``meta["time_source"]`` says so.
"""

from __future__ import annotations

import glob as _glob
import re
from pathlib import Path
from typing import Any

import numpy as np

from granpiv.config import merge, read_toml
from granpiv.errors import ConfigError, FormatError, InputError
from granpiv.io.base import FrameSource

IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".bmp", ".jpg", ".jpeg")
TIFF_SUFFIXES = (".tif", ".tiff")
METADATA_FILE = "granpiv.toml"
METADATA_SCHEMA: dict[str, Any] = {"fps": 0.0, "px_per_cm": 0.0, "description": "", "bit_depth": 0}


def natural_key(name: str) -> list:
    """Sort key putting ``f2`` before ``f10`` (digit runs compare as numbers)."""
    return [(0, int(t), "") if t.isdigit() else (1, 0, t.lower()) for t in re.split(r"(\d+)", name)]


def _list_files(path) -> tuple[list[Path], Path]:
    """Image files for a folder / glob (naturally sorted) / single file / list; and the folder."""
    if isinstance(path, list | tuple):  # the caller's order is kept
        files = [Path(p) for p in path]
        if not files:
            raise FormatError("an empty list of image files")
        missing = [f for f in files if not f.is_file()]
        if missing:
            raise FormatError(f"{missing[0]}: no such image file")
        return files, files[0].parent
    else:
        p = Path(path)
        if p.is_dir():
            folder = p
            files = [q for q in p.iterdir() if q.suffix.lower() in IMAGE_SUFFIXES and q.is_file()]
            if not files:
                raise FormatError(f"{p}: no images (PNG, TIFF, BMP, JPEG) in this folder")
        elif p.is_file():
            folder = p.parent
            files = [p]
        else:
            pattern = str(path)
            files = [Path(q) for q in _glob.glob(pattern) if Path(q).is_file()]
            if not files:
                raise FormatError(f"{pattern}: no files match this pattern")
            folder = files[0].parent
            files = [q for q in files if q.suffix.lower() in IMAGE_SUFFIXES]
            if not files:
                raise FormatError(f"{pattern}: no images (PNG, TIFF, BMP, JPEG) match")
    files.sort(key=lambda q: natural_key(q.name))
    return files, folder


def _is_tiff(f: Path) -> bool:
    if f.suffix.lower() in TIFF_SUFFIXES:
        return True
    try:
        with open(f, "rb") as fh:
            return fh.read(4) in (b"II*\0", b"MM\0*")
    except OSError:
        return False


def _to_gray(img: np.ndarray, cv2) -> np.ndarray:
    if img.ndim == 3:
        if img.shape[2] == 1:
            return img[:, :, 0]
        code = cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        return cv2.cvtColor(img, code)
    return img


class ImageSequence(FrameSource):
    """Frames from image files.

    Parameters
    ----------
    path : folder, glob pattern, single image file, or list of files
    fps : float, optional
        Frame rate (frames/s); overrides ``granpiv.toml``.
    px_per_cm : float, optional
        Image scale, exposed as ``meta["px_per_cm"]``; overrides ``granpiv.toml``.
    """

    format_name = "image sequence"

    def __init__(self, path, *, fps: float | None = None, px_per_cm: float | None = None):
        import cv2

        self._cv2 = cv2
        self._reopen_args = ((path,), {"fps": fps, "px_per_cm": px_per_cm})
        self.path = path if isinstance(path, list | tuple) else Path(path)
        files, folder = _list_files(path)
        self.files = files
        meta_file = folder / METADATA_FILE
        md = dict(METADATA_SCHEMA)
        if meta_file.is_file():
            data, _ = read_toml(meta_file)
            top = {k: v for k, v in data.items() if not isinstance(v, dict)}
            try:
                md = merge(METADATA_SCHEMA, top)
            except ConfigError as exc:
                raise ConfigError(f"{meta_file}: {exc}") from None
        if fps is not None:
            md["fps"] = fps
        if px_per_cm is not None:
            md["px_per_cm"] = px_per_cm
        for key in ("fps", "px_per_cm"):
            v = md[key]
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) or v < 0:
                raise InputError(f"{key} must be a positive number, got {v!r}")

        # frame -> (file, page); TIFFs may hold several pages
        counts = []
        self._tiff = [_is_tiff(f) for f in files]
        for f, tiff in zip(files, self._tiff, strict=True):
            n = 1
            if tiff:
                try:
                    n = int(cv2.imcount(str(f)))
                except cv2.error:
                    n = 0
                if n < 1:
                    raise FormatError(f"{f}: not a readable TIFF image")
            counts.append(n)
        self._file_of = np.repeat(np.arange(len(files)), counts)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        self._page_of = np.arange(int(np.sum(counts))) - np.repeat(starts, counts)
        self._n = int(self._file_of.size)

        first = self._load(0, check=False)
        self.shape = first.shape
        self.dtype = first.dtype
        if self.dtype not in (np.uint8, np.uint16):
            raise FormatError(f"{files[0]}: unsupported pixel type {self.dtype} (uint8/uint16)")
        if self._n > 1:
            self._load(self._n - 1)
        bits = int(md["bit_depth"]) or 8 * self.dtype.itemsize
        if not 1 <= bits <= 8 * self.dtype.itemsize:
            raise ConfigError(f"{meta_file}: bit_depth {bits} does not fit {self.dtype}")
        self.bit_depth = bits
        if md["fps"] > 0:
            self.fps = float(md["fps"])
            source = "fps option" if fps is not None else f"fps in {METADATA_FILE}"
        else:
            self.fps = 1.0
            source = "frame index (no fps given: times are frame numbers)"
        self.times = np.arange(self._n, dtype=np.float64) / self.fps
        suffixes = sorted({f.suffix.lower().lstrip(".") for f in files})
        self.meta = {
            "format": "image sequence (" + ", ".join(suffixes) + ")",
            "camera": None,
            "exposure_s": None,
            "trigger_time": None,
            "description": md["description"],
            "px_per_cm": float(md["px_per_cm"]) if md["px_per_cm"] > 0 else None,
            "time_source": source,
            "files": len(files),
            "first_file": str(files[0]),
            "stored_bit_depth": 8 * self.dtype.itemsize,
        }

    def __len__(self) -> int:
        return self._n

    def _load(self, i: int, check: bool = True) -> np.ndarray:
        cv2 = self._cv2
        k = int(self._file_of[i])
        f = self.files[k]
        page = int(self._page_of[i])
        try:
            if self._tiff[k]:
                ok, mats = cv2.imreadmulti(str(f), page, 1, flags=cv2.IMREAD_UNCHANGED)
                img = mats[0] if ok and len(mats) else None
            else:
                img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        except cv2.error:
            img = None
        if img is None:
            raise FormatError(f"{f}: cannot decode this image (corrupt or not an image)")
        img = _to_gray(img, cv2)
        if check and (img.shape != self.shape or img.dtype != self.dtype):
            where = f"{f}" + (f" page {page}" if page else "")
            raise FormatError(
                f"{where}: frame of {img.shape[1]} x {img.shape[0]} {img.dtype}, but the sequence "
                f"is {self.shape[1]} x {self.shape[0]} {self.dtype}"
            )
        return img

    def _read(self, i: int) -> np.ndarray:
        return self._load(i)
