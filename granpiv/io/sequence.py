"""Image sequences: a folder, a glob, or one file of PNG / TIFF (multi-page too) / BMP / JPEG.

Files are taken in natural order (``f2`` before ``f10``); every page of a multi-page TIFF is a
frame.  Colour images are converted to gray (OpenCV's BGR -> gray luma).  All frames must share
one size and dtype (uint8 or uint16): a file that differs is a :class:`FormatError` naming it
(checked for the first and last file on open, and for every file when it is read).

Images carry no time, so frame times come from, in order: the ``fps`` option, or ``fps`` in a
``granpiv.toml`` beside the images (top-level keys ``fps``, ``px_per_cm``, ``description``,
``bit_depth``; other sections are left to their owners).  With neither, ``times`` are frame
numbers (``fps = 1``) and ``meta["time_source"]`` is :data:`granpiv.io.base.NO_RATE` (which
``analyze`` refuses).  ``fps = 0`` or a negative rate is an error.

Missing frames are found from the numbers in the names (``frame_000030.png`` absent between
29 and 31): when every file's name ends in a number, the smallest step between consecutive
numbers is one frame, and a larger step is a gap.  A gap is a :class:`FormatError` naming
the first missing file, unless ``allow_gaps=True``: then the frame times follow the numbers
(``t = (number - first) / step / fps``), so a pair across a gap has its true time step, and
``meta["missing_frames"]`` counts the frames absent.
"""

from __future__ import annotations

import glob as _glob
import re
from pathlib import Path
from typing import Any

import numpy as np

from granpiv.config import merge, read_toml
from granpiv.errors import ConfigError, FormatError, InputError
from granpiv.io.base import NO_RATE, FrameSource
from granpiv.io.safe import MAX_CONFIG_BYTES, check_input_file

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


_NUMBER = re.compile(r"^(.*?)(\d+)$")


def frame_numbers(files: list[Path]) -> np.ndarray | None:
    """The number at the end of each file's stem (``frame_000030.png`` -> 30), or None when
    some name has none or the names differ in what precedes the number."""
    nums, prefixes = [], set()
    for f in files:
        m = _NUMBER.match(f.stem)
        if m is None:
            return None
        prefixes.add(m.group(1))
        nums.append(int(m.group(2)))
    if len(prefixes) != 1:
        return None
    return np.asarray(nums, dtype=np.int64)


def _gaps(files: list[Path]) -> tuple[np.ndarray | None, int, list[tuple[int, int]]]:
    """(numbers, step, [(k, missing)]): after file k, ``missing`` frame numbers are absent."""
    nums = frame_numbers(files)
    if nums is None or nums.size < 2:
        return nums, 1, []
    d = np.diff(nums)
    if np.any(d <= 0):  # repeated numbers (frame_1.png, frame_01.png): not a numbering
        return None, 1, []
    step = int(d.min())
    bad = np.flatnonzero(d != step)
    return nums, step, [(int(k), int(d[k] // step) - 1 or 1) for k in bad]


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
    # the reader's declaration for open_frames (granpiv.io.open)
    suffixes = IMAGE_SUFFIXES
    why_not = "not a PNG, TIFF, BMP or JPEG image (by signature), nor a folder"
    opens_folders = True

    @staticmethod
    def magic(head: bytes) -> bool:
        """True for a PNG, TIFF, BMP or JPEG signature."""
        return (
            head.startswith(b"\x89PNG\r\n\x1a\n")
            or head[:4] in (b"II*\0", b"MM\0*")
            or head.startswith(b"BM")
            or head.startswith(b"\xff\xd8\xff")
        )

    def __init__(
        self,
        path,
        *,
        fps: float | None = None,
        px_per_cm: float | None = None,
        allow_gaps: bool = False,
    ):
        import cv2

        self._cv2 = cv2
        self._reopen_args = (
            (path,),
            {"fps": fps, "px_per_cm": px_per_cm, "allow_gaps": allow_gaps},
        )
        self.path = path if isinstance(path, list | tuple) else Path(path)
        files, folder = _list_files(path)
        self.files = files
        meta_file = folder / METADATA_FILE
        md = dict(METADATA_SCHEMA)
        fps_in_file = False
        if meta_file.exists():
            check_input_file(meta_file, what="metadata file", max_bytes=MAX_CONFIG_BYTES)
            data, _ = read_toml(meta_file)
            fps_in_file = "fps" in data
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
        if md["fps"] == 0 and (fps is not None or fps_in_file):
            where = "the fps option" if fps is not None else f"fps in {meta_file}"
            raise InputError(f"{where} is 0: a frame rate must be a positive number (frames/s)")
        nums, step, gaps = _gaps(files)
        if gaps and not allow_gaps:
            k, missing = gaps[0]
            first_missing = f"number {int(nums[k]) + step}"
            raise FormatError(
                f"{files[k].parent}: frames missing from the sequence: after {files[k].name} "
                f"the next is {files[k + 1].name} ({first_missing} absent; "
                f"{sum(m for _, m in gaps)} frame(s) missing in {len(gaps)} gap(s)); "
                "restore them, or allow gaps (--allow-gaps) to use the true time steps"
            )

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
            source = NO_RATE
        ticks = np.arange(self._n, dtype=np.float64)
        if gaps and self._n == len(files):  # one frame per file: times follow the numbers
            ticks = (nums - nums[0]).astype(np.float64) / step
        self.times = ticks / self.fps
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
            "missing_frames": sum(m for _, m in gaps),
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
