"""``open_frames``: pick the right reader for a path, by content first, then by suffix."""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

import numpy as np

from granpiv.errors import InputError, UnsupportedFormatError
from granpiv.io.base import FrameSource

IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".bmp", ".jpg", ".jpeg")
VIDEO_SUFFIXES = (".avi", ".mp4", ".mov", ".mkv", ".m4v", ".wmv", ".mpg", ".mpeg", ".webm")
CINE_SUFFIXES = (".cine", ".cin")

# reader name -> (module, class, options it accepts)
READERS: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "cine": ("granpiv.io.cine", "CineReader", ("linearize", "bayer")),
    "image sequence": ("granpiv.io.sequence", "ImageSequence", ("fps", "px_per_cm")),
    "video": ("granpiv.io.video", "VideoReader", ("fps",)),
    "hdf5 stack": ("granpiv.io.truth", "FrameStackSource", ()),
}


def sniff(head: bytes) -> str | None:
    """Reader name for a file's first bytes (magic numbers), or None."""
    if head[:2] == b"CI" and len(head) >= 8:
        return "cine"
    if (
        head.startswith(b"\x89PNG\r\n\x1a\n")
        or head[:4] in (b"II*\0", b"MM\0*")
        or head.startswith(b"BM")
        or head.startswith(b"\xff\xd8\xff")
    ):
        return "image sequence"
    if head.startswith(b"\x89HDF\r\n\x1a\n"):
        return "hdf5 stack"
    if head[:4] == b"RIFF" and head[8:12] == b"AVI ":
        return "video"
    if head[4:8] == b"ftyp" or head[:4] == b"\x1aE\xdf\xa3":  # MP4/MOV, Matroska/WebM
        return "video"
    return None


def by_suffix(path: Path) -> str | None:
    s = path.suffix.lower()
    if s in CINE_SUFFIXES:
        return "cine"
    if s in IMAGE_SUFFIXES:
        return "image sequence"
    if s in VIDEO_SUFFIXES:
        return "video"
    if s in (".h5", ".hdf5"):
        return "hdf5 stack"
    return None


def _make(name: str, path, options: dict[str, Any]) -> FrameSource:
    module, cls, accepted = READERS[name]
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        valid = ", ".join(accepted) or "none"
        raise InputError(
            f"option {', '.join(map(repr, unknown))} is not understood by the {name} reader "
            f"(its options: {valid})"
        )
    reader = getattr(importlib.import_module(module), cls)
    return reader(path, **options)


def open_frames(path, **options) -> FrameSource:
    """Open a video, an image file, a folder of images or a glob as a :class:`FrameSource`.

    The reader is chosen by the file's magic bytes (``CI`` -> Phantom .cine; PNG/TIFF/BMP/JPEG
    signatures -> image; HDF5 -> a granpiv frame stack; RIFF AVI, ISO ``ftyp``, Matroska ->
    video through OpenCV), then by the suffix; a folder or a glob pattern (``*``, ``?``,
    ``[``) is an image sequence.

    Parameters
    ----------
    path : str, Path, or a list of image files
    **options
        Passed to the reader: ``linearize``, ``bayer`` (cine); ``fps``, ``px_per_cm`` (image
        sequences); ``fps`` (video, to override the container's rate).

    Raises
    ------
    InputError
        The path does not exist, or an option is not one the chosen reader takes.
    UnsupportedFormatError
        No reader can open the path; the message names the readers tried and why.
    FormatError
        The file is of a known format but corrupt or truncated.
    """
    if isinstance(path, list | tuple):
        return _make("image sequence", list(path), options)
    p = Path(path)
    text = str(path)
    if p.is_dir():
        return _make("image sequence", p, options)
    if not p.exists():
        if any(c in text for c in "*?["):
            return _make("image sequence", text, options)
        raise InputError(f"{text}: no such file or folder")
    try:
        with open(p, "rb") as f:
            head = f.read(16)
    except OSError as exc:
        raise InputError(f"{text}: cannot read: {exc.strerror or exc}") from None
    if not head:
        raise UnsupportedFormatError(f"{text}: empty file")
    name = sniff(head)
    if name is not None:
        return _make(name, p, options)
    name = by_suffix(p)
    if name == "video":
        return _make(name, p, options)
    # Nothing recognised the content: say what each reader wanted.
    why = {
        "cine": "no 'CI' magic at the start",
        "image sequence": "not a PNG, TIFF, BMP or JPEG image (by signature), nor a folder",
        "hdf5 stack": "no HDF5 signature",
        "video": f"suffix {p.suffix or '(none)'!r} is not a video type "
        f"({', '.join(VIDEO_SUFFIXES)}) and no AVI/MP4/Matroska signature",
    }
    if name is not None:
        why[name] += f" (although the suffix {p.suffix!r} suggests it)"
    tried = "; ".join(f"{k}: {v}" for k, v in why.items())
    raise UnsupportedFormatError(f"{text}: no reader can open it ({tried})")


def describe(src: FrameSource, *, gap_factor: float = 1.5) -> dict[str, Any]:
    """A summary of a frame source, as ``granpiv info`` prints it (JSON-safe values).

    Δt statistics come from the frame times; a frame is flagged as following dropped frames
    when the gap before it exceeds ``gap_factor`` times the median Δt.

    Returns
    -------
    dict with keys ``format, path, width, height, frame_count, bit_depth, stored_bit_depth,
    packing, fps, dt_mean, dt_min, dt_max, dt_median, dropped_after, duration,
    first_image_number, trigger_time, camera, exposure_s, time_source`` (and ``px_per_cm`` when
    known).  Times in seconds; ``dropped_after`` lists frame indices i where t[i+1] - t[i] is
    a gap.
    """
    h, w = src.shape
    t = np.asarray(src.times, dtype=np.float64)
    meta = src.meta
    out: dict[str, Any] = {
        "format": meta.get("format", src.format_name),
        "path": str(getattr(src, "path", "")),
        "width": int(w),
        "height": int(h),
        "frame_count": len(src),
        "bit_depth": int(src.bit_depth),
        "stored_bit_depth": int(meta.get("stored_bit_depth", src.dtype.itemsize * 8)),
        "packing": src.packing,
        "fps": float(src.fps),
    }
    if t.size > 1:
        dt = np.diff(t)
        med = float(np.median(dt))
        gaps = np.flatnonzero(dt > gap_factor * med)
        out.update(
            dt_mean=float(dt.mean()),
            dt_min=float(dt.min()),
            dt_max=float(dt.max()),
            dt_median=med,
            dropped_after=[int(i) for i in gaps],
            duration=float(t[-1] - t[0]),
        )
    else:
        out.update(
            dt_mean=None, dt_min=None, dt_max=None, dt_median=None, dropped_after=[], duration=0.0
        )
    out.update(
        first_image_number=int(src.first_image_number),
        trigger_time=meta.get("trigger_time"),
        camera=meta.get("camera"),
        exposure_s=meta.get("exposure_s"),
        time_source=meta.get("time_source"),
    )
    if meta.get("colour") is not None:
        out["colour"] = meta["colour"]
    if meta.get("px_per_cm") is not None:
        out["px_per_cm"] = meta["px_per_cm"]
    return out


__all__ = ["describe", "open_frames"]
