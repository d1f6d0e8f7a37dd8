"""``open_frames``: pick the right reader for a path, by content first, then by suffix.

Readers declare themselves (the pims way): each reader class carries, in one place,

- ``suffixes``: the file name endings it reads (lower case, with the dot);
- ``magic(head) -> bool``: a static method recognising a file's first 16 bytes;
- ``why_not``: why it refused a file, for the message when no reader can open one;
- ``opens_folders`` (default False): it reads a folder or a glob of files;
- ``opens_by_suffix`` (default False): the suffix alone is enough to try it;
- its options: the keyword-only parameters of its ``__init__``.

:data:`READERS` lists them in order of priority (``"module:Class"``, imported only when
needed); :func:`register_reader` adds one.  Adding a format is one reader module and one line.
"""

from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from granpiv.errors import InputError, UnsupportedFormatError
from granpiv.io.base import FrameSource
from granpiv.io.safe import check_input_file

#: the readers, in order of priority: reader name -> "module:Class"
READERS: dict[str, str] = {
    "cine": "granpiv.io.cine:CineReader",
    "image sequence": "granpiv.io.sequence:ImageSequence",
    "hdf5 stack": "granpiv.io.truth:FrameStackSource",
    "video": "granpiv.io.video:VideoReader",
}


@dataclass(frozen=True)
class ReaderInfo:
    """What a reader class declares (see the module docstring)."""

    name: str
    cls: type
    suffixes: tuple[str, ...]
    options: tuple[str, ...]
    why_not: str
    opens_folders: bool
    opens_by_suffix: bool

    def magic(self, head: bytes) -> bool:
        test = getattr(self.cls, "magic", None)
        return bool(test(head)) if test is not None else False


def register_reader(name: str, target: str) -> None:
    """Add a reader (``"module:Class"``) after the built-in ones; replaces one of that name."""
    if ":" not in target:
        raise InputError(f"a reader is given as 'module:Class', got {target!r}")
    READERS[name] = target
    _INFO.pop(name, None)


_INFO: dict[str, ReaderInfo] = {}


def reader_info(name: str) -> ReaderInfo:
    """The declaration of reader ``name`` (imports its module)."""
    if name not in _INFO:
        module, cls_name = READERS[name].split(":")
        cls = getattr(importlib.import_module(module), cls_name)
        params = inspect.signature(cls.__init__).parameters.values()
        _INFO[name] = ReaderInfo(
            name=name,
            cls=cls,
            suffixes=tuple(s.lower() for s in getattr(cls, "suffixes", ())),
            options=tuple(p.name for p in params if p.kind is p.KEYWORD_ONLY),
            why_not=getattr(cls, "why_not", "not recognised"),
            opens_folders=bool(getattr(cls, "opens_folders", False)),
            opens_by_suffix=bool(getattr(cls, "opens_by_suffix", False)),
        )
    return _INFO[name]


def _readers() -> list[ReaderInfo]:
    return [reader_info(n) for n in READERS]


def sniff(head: bytes) -> str | None:
    """Reader name for a file's first bytes (magic numbers), or None."""
    for r in _readers():
        if r.magic(head):
            return r.name
    return None


def by_suffix(path: Path) -> str | None:
    """Reader name for a path's suffix, or None."""
    s = path.suffix.lower()
    for r in _readers():
        if s in r.suffixes:
            return r.name
    return None


def _folder_reader() -> str:
    for r in _readers():
        if r.opens_folders:
            return r.name
    raise UnsupportedFormatError("no reader reads folders")


def _make(name: str, path, options: dict[str, Any]) -> FrameSource:
    info = reader_info(name)
    unknown = sorted(set(options) - set(info.options))
    if unknown:
        valid = ", ".join(info.options) or "none"
        raise InputError(
            f"option {', '.join(map(repr, unknown))} is not understood by the {name} reader "
            f"(its options: {valid})"
        )
    return info.cls(path, **options)


def choose_reader(path) -> str:
    """The name of the reader :func:`open_frames` would use for ``path`` (no pixels read).

    Raises the errors :func:`open_frames` raises for a missing, unreadable, non-regular or
    unrecognised path.
    """
    if isinstance(path, list | tuple):
        return _folder_reader()
    p = Path(path)
    text = str(path)
    if p.is_dir():
        return _folder_reader()
    if not p.exists():
        if any(c in text for c in "*?["):
            return _folder_reader()
        raise InputError(f"{text}: no such file or folder")
    check_input_file(p, what="video")  # a FIFO or /dev/zero would be read forever
    try:
        with open(p, "rb") as f:
            head = f.read(16)
    except OSError as exc:
        raise InputError(f"{text}: cannot read: {exc.strerror or exc}") from None
    if not head:
        raise UnsupportedFormatError(f"{text}: empty file")
    name = sniff(head)
    if name is not None:
        return name
    name = by_suffix(p)
    if name is not None and reader_info(name).opens_by_suffix:
        return name
    # Nothing recognised the content: say what each reader wanted.
    why = {}
    for r in _readers():
        why[r.name] = r.why_not
        if r.opens_by_suffix:
            why[r.name] = (
                f"suffix {p.suffix or '(none)'!r} is not a {r.name} type "
                f"({', '.join(r.suffixes)}) and {r.why_not}"
            )
    if name is not None:
        why[name] += f" (although the suffix {p.suffix!r} suggests it)"
    tried = "; ".join(f"{k}: {v}" for k, v in why.items())
    raise UnsupportedFormatError(f"{text}: no reader can open it ({tried})")


def reader_options(path) -> tuple[str, ...]:
    """The options the reader chosen for ``path`` accepts."""
    return reader_info(choose_reader(path)).options


def gap_options(path, allow_gaps: bool) -> dict | None:
    """The reader options of ``--allow-gaps``: ``{"allow_gaps": True}`` for a reader that has
    gaps to allow (image sequences), None otherwise (a .cine or video file has none)."""
    if allow_gaps and "allow_gaps" in reader_options(path):
        return {"allow_gaps": True}
    return None


def open_frames(path, **options) -> FrameSource:
    """Open a video, an image file, a folder of images or a glob as a :class:`FrameSource`.

    The reader is chosen by the file's magic bytes (``CI`` -> Phantom .cine; PNG/TIFF/BMP/JPEG
    signatures -> image; HDF5 -> a granpiv frame stack; RIFF AVI, ISO ``ftyp``, Matroska ->
    video through OpenCV), then by the suffix; a folder or a glob pattern (``*``, ``?``,
    ``[``) is an image sequence.  Pipes, devices and other non-regular files are refused.

    Parameters
    ----------
    path : str, Path, or a list of image files
    **options
        Passed to the reader: ``linearize``, ``bayer`` (cine); ``fps``, ``px_per_cm``,
        ``allow_gaps`` (image sequences); ``fps`` (video, to override the container's rate).

    Raises
    ------
    InputError
        The path does not exist or is not a regular file, or an option is not one the chosen
        reader takes.
    UnsupportedFormatError
        No reader can open the path; the message names the readers tried and why.
    FormatError
        The file is of a known format but corrupt or truncated.
    """
    name = choose_reader(path)
    target = list(path) if isinstance(path, list | tuple) else path
    if not isinstance(path, list | tuple) and (Path(path).is_dir() or not Path(path).exists()):
        target = path if not Path(path).is_dir() else Path(path)
    elif not isinstance(path, list | tuple):
        target = Path(path)
    return _make(name, target, options)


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
