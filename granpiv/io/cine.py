"""Phantom ``.cine`` reader (Vision Research high-speed cameras).

What we know of the format is in ``../shared/cine/README.md``; in short (little-endian, packed):
a 44-byte file header (``"CI"``), a BITMAPINFOHEADER, a SETUP struct whose own ``Length`` says how
much of it the file holds, tagged blocks (per-image times, exposures, ...), a table of image
pointers (u32 when the header's Version is 0, i64 otherwise), then per image an annotation and
the pixels.

Every offset and size is checked against the file size before anything is read, so a truncated
or corrupt file gives one :class:`~granpiv.errors.FormatError` and never a huge allocation.

Pixels
------
- 8/16-bit mono (biCompression 0): rows are stored bottom-up; :meth:`CineReader.read` returns a
  read-only, zero-copy view of the memory map with row 0 at the top.  16-bit values run up to
  ``2**RealBPP - 1`` (``bit_depth``), not left-aligned.
- Packed 10-bit (P10, biCompression 256) and packed 12-bit (P12L, 1024), rows top-down, are
  unpacked to uint16.  P10 holds companded codes: raw codes are returned by default
  (``bit_depth`` 10); ``linearize=True`` maps them through the vendor's 10 -> 12-bit table
  (``bit_depth`` 12).
- Raw Bayer colour (Compression 2): the mosaic by default (``bayer="mosaic"``), or
  ``bayer="gray"``: each pixel becomes the mean of the 2 x 2 block starting at it (edges
  replicated), i.e. (R + 2G + B) / 4 whatever the CFA phase.
- Interpolated colour (24/48-bit BGR): converted to gray with the ITU-R BT.601 luma weights.

Times
-----
``times`` are seconds relative to the trigger: ``first_image_number / fps`` for the first saved
image, then the differences of the per-image timestamps (tagged block 1002, integer arithmetic on
TIME64) — image clocks and the trigger clock may differ, so only differences of image times are
used.  Without a time block, ``(first_image_number + i) / fps``.
"""

from __future__ import annotations

import datetime as _dt
import os
import struct
from pathlib import Path
from typing import Any

import numpy as np

from granpiv.errors import FormatError, InputError, UnsupportedFormatError
from granpiv.io.base import FrameSource

MAGIC = b"CI"
FILE_HEADER = struct.Struct("<2sHHHiIiIIIIII")  # 44 bytes
BITMAP_HEADER = struct.Struct("<IiiHHIIiiII")  # 40 bytes
SETUP_LENGTH_OFFSET = 0x8E
MIN_SETUP_LENGTH = SETUP_LENGTH_OFFSET + 2
TAG_HEAD = struct.Struct("<IHH")

BI_PLAIN = 0
BI_P10 = 256
BI_P12L = 1024
COMPRESSION_GRAY = 0
COMPRESSION_JPEG = 1
COMPRESSION_RAW_BAYER = 2

TAG_TIME_TOTAL = 1001
TAG_TIME_ONLY = 1002
TAG_EXPOSURE = 1003
TAG_RANGE = 1004
TAG_TIMECODE = 1007

TIME64_UNIT = 2.0**32
# Largest frame (pixels) we agree to decode: guards a nonsense header before any allocation
# (the file-size checks already bound it; this keeps error messages about the header).
MAX_SIDE = 1 << 16

# SETUP fields we use: name -> (struct offset, format).  A field exists only if it ends inside
# the file's SETUP Length.
SETUP_FIELDS: dict[str, tuple[int, str]] = {
    "FrameRate16": (0x000, "<H"),
    "DescriptionOld": (0x013, "<121s"),
    "Length": (0x08E, "<H"),
    "Serial": (0x2E7, "<I"),
    "FrameRate": (0x300, "<I"),
    "Shutter": (0x304, "<I"),  # microseconds
    "CameraVersion": (0x318, "<I"),
    "FirmwareVersion": (0x31C, "<I"),
    "SoftwareVersion": (0x320, "<I"),
    "CFA": (0x328, "<I"),
    "RealBPP": (0x380, "<I"),
    "ShutterNs": (0x620, "<I"),
    "Description": (0x63C, "<4096s"),
    "BlackLevel": (0x1664, "<i"),
    "WhiteLevel": (0x1668, "<i"),
    "CameraModel": (0x2790, "<256s"),
    "fDecimation": (0x2894, "<f"),
    "dFrameRate": (0x28A0, "<d"),
}

PACKING_NAMES = {BI_PLAIN: None, BI_P10: "P10", BI_P12L: "P12L"}
OPTIONS = ("linearize", "bayer")


def _cstring(raw: bytes) -> str:
    return raw.split(b"\0", 1)[0].decode("latin-1").strip()


def time64_to_iso(seconds: int, fraction: int) -> str:
    """A TIME64 (u32 seconds since 1970 UTC, u32 fraction x 2**-32) as ISO 8601 UTC."""
    micro = (fraction * 1_000_000) >> 32
    t = _dt.datetime(1970, 1, 1, tzinfo=_dt.UTC) + _dt.timedelta(
        seconds=seconds, microseconds=micro
    )
    return t.isoformat().replace("+00:00", "Z")


class CineHeader:
    """The parsed, validated headers of a .cine file (no pixels).

    Raises :class:`FormatError` for anything inconsistent with the file size.
    """

    def __init__(self, buf, size: int, name: str) -> None:
        self.name = name
        self.size = size
        if size < FILE_HEADER.size:
            raise FormatError(f"{name}: truncated .cine: {size} bytes, the file header needs 44")
        (
            magic,
            self.header_size,
            self.compression,
            self.version,
            self.first_movie_image,
            self.total_image_count,
            self.first_image_number,
            self.image_count,
            self.off_image_header,
            self.off_setup,
            self.off_image_offsets,
            trig_frac,
            trig_sec,
        ) = FILE_HEADER.unpack_from(buf, 0)
        if magic != MAGIC:
            raise FormatError(f"{name}: not a Phantom .cine file (no 'CI' magic)")
        self.trigger_time64 = (trig_sec, trig_frac)
        if self.image_count == 0:
            raise FormatError(f"{name}: the .cine file holds zero frames")
        if self.compression == COMPRESSION_JPEG:
            raise UnsupportedFormatError(f"{name}: JPEG-compressed .cine files are not supported")
        if self.compression not in (COMPRESSION_GRAY, COMPRESSION_RAW_BAYER):
            raise FormatError(f"{name}: unknown .cine Compression {self.compression}")
        self.pointer_size = 4 if self.version == 0 else 8

        # BITMAPINFOHEADER
        self._need(self.off_image_header, BITMAP_HEADER.size, "image header")
        (
            _bi_size,
            self.width,
            self.height,
            _planes,
            self.bit_count,
            self.bi_compression,
            self.bi_size_image,
            *_rest,
        ) = BITMAP_HEADER.unpack_from(buf, self.off_image_header)
        self.height = abs(self.height)
        if not (0 < self.width <= MAX_SIDE and 0 < self.height <= MAX_SIDE):
            raise FormatError(f"{name}: implausible frame size {self.width} x {self.height}")
        if self.bi_compression not in PACKING_NAMES:
            raise UnsupportedFormatError(
                f"{name}: unsupported pixel packing biCompression={self.bi_compression}"
            )
        self.packing = PACKING_NAMES[self.bi_compression]

        # SETUP: only what lies inside its own Length
        self._need(self.off_setup, MIN_SETUP_LENGTH, "SETUP")
        (self.setup_length,) = struct.unpack_from("<H", buf, self.off_setup + SETUP_LENGTH_OFFSET)
        if self.setup_length < MIN_SETUP_LENGTH:
            raise FormatError(f"{name}: SETUP Length {self.setup_length} is too short")
        self._need(self.off_setup, self.setup_length, "SETUP")
        self.setup: dict[str, Any] = {}
        for key, (off, fmt) in SETUP_FIELDS.items():
            if off + struct.calcsize(fmt) <= self.setup_length:
                (val,) = struct.unpack_from(fmt, buf, self.off_setup + off)
                self.setup[key] = _cstring(val) if isinstance(val, bytes) else val

        # pointers
        n = self.image_count
        self._need(self.off_image_offsets, n * self.pointer_size, "image pointer table")
        ptype = "<u4" if self.pointer_size == 4 else "<i8"
        self.pointers = np.frombuffer(
            buf, dtype=ptype, count=n, offset=self.off_image_offsets
        ).astype(np.int64)

        self._geometry()
        bad = np.flatnonzero((self.pointers < 0) | (self.pointers + 8 + self.frame_bytes > size))
        if bad.size:
            i = int(bad[0])
            raise FormatError(
                f"{name}: truncated or corrupt: image {i} at byte {int(self.pointers[i])} "
                f"(+{self.frame_bytes} bytes of pixels) lies beyond the end of the file ({size})"
            )

        # each image (an annotation of at least 8 bytes, then its pixels) starts after the
        # pointer table and after the previous image: a duplicate or backwards pointer would
        # analyse one frame as another
        table_end = self.off_image_offsets + n * self.pointer_size
        if n and self.pointers[0] < table_end:
            raise FormatError(
                f"{name}: corrupt image pointer table: image 0 at byte {int(self.pointers[0])} "
                f"lies inside the header (which ends at byte {table_end})"
            )
        step = np.diff(self.pointers)
        back = np.flatnonzero(step < 8 + self.frame_bytes)
        if back.size:
            i = int(back[0])
            what = "the same byte as" if step[i] == 0 else (
                "before" if step[i] < 0 else "inside")  # fmt: skip
            raise FormatError(
                f"{name}: corrupt image pointer table: image {i + 1} starts at byte "
                f"{int(self.pointers[i + 1])}, {what} image {i} (at byte "
                f"{int(self.pointers[i])}, {8 + self.frame_bytes} bytes or more)"
            )

        self.tags = self._read_tags(buf)

    def _need(self, offset: int, length: int, what: str) -> None:
        if offset < 0 or length < 0 or offset + length > self.size:
            raise FormatError(
                f"{self.name}: truncated or corrupt .cine: the {what} (bytes {offset}"
                f"..{offset + length}) lies beyond the end of the file ({self.size} bytes)"
            )

    def _geometry(self) -> None:
        w, h, bits = self.width, self.height, self.bit_count
        npix = w * h
        cfa = self.setup.get("CFA", 0) & 0x00FFFFFF
        self.cfa = cfa
        if self.packing == "P10":
            self.kind, self.stored_bits = "p10", 10
            self.frame_bytes = (10 * npix + 7) // 8
        elif self.packing == "P12L":
            self.kind, self.stored_bits = "p12", 12
            self.frame_bytes = (12 * npix + 7) // 8
        elif bits in (8, 16):
            self.stored_bits = bits
            self.frame_bytes = npix * bits // 8
            raw = self.compression == COMPRESSION_RAW_BAYER
            self.kind = "bayer" if raw else "mono"
        elif bits in (24, 48) and self.compression == COMPRESSION_GRAY:
            self.kind, self.stored_bits = "bgr", bits // 3
            self.frame_bytes = npix * bits // 8
        else:
            raise UnsupportedFormatError(
                f"{self.name}: unsupported .cine pixel format: {bits} bits per pixel, "
                f"Compression {self.compression}"
            )
        real = int(self.setup.get("RealBPP", 0) or 0)
        if self.packing == "P10":
            real = 10
        elif self.packing == "P12L":
            real = 12
        elif not 1 <= real <= self.stored_bits:
            real = self.stored_bits
        self.real_bits = real

    def _read_tags(self, buf) -> dict[int, tuple[int, int]]:
        """Walk every tagged block between SETUP and the pointer table: type -> (start, length).

        Blocks may come in any order; unknown ones and range data (1004) are skipped by size.
        """
        tags: dict[int, tuple[int, int]] = {}
        pos = self.off_setup + self.setup_length
        end = self.off_image_offsets
        while pos + TAG_HEAD.size <= end:
            bsize, btype, _reserved = TAG_HEAD.unpack_from(buf, pos)
            if bsize < TAG_HEAD.size or pos + bsize > end:
                raise FormatError(
                    f"{self.name}: corrupt tagged block at byte {pos}: size {bsize} "
                    f"(the block area ends at {end})"
                )
            tags.setdefault(btype, (pos + TAG_HEAD.size, bsize - TAG_HEAD.size))
            pos += bsize
        return tags


class CineReader(FrameSource):
    """Frames of a Phantom .cine file, memory-mapped.

    Parameters
    ----------
    path : str or Path
    linearize : bool
        Packed 10-bit only: map codes through the vendor's 10 -> 12-bit table.
    bayer : {"mosaic", "gray"}
        Raw colour only: return the Bayer mosaic (default) or a gray image.

    Attributes (beyond :class:`FrameSource`)
    ----------------------------------------
    first_image_number : int
        Image number of the first saved frame relative to the trigger (often negative).
    packing : None, "P10" or "P12L"
    exposures : ndarray of shape (n,) or None
        Per-image exposure (s) from tagged block 1003.
    """

    format_name = "cine"
    # the reader's declaration for open_frames (granpiv.io.open): suffixes, magic, what it needs
    suffixes = (".cine", ".cin")
    why_not = "no 'CI' magic at the start"

    @staticmethod
    def magic(head: bytes) -> bool:
        """True for a Phantom .cine's first bytes."""
        return is_cine(head)

    reopen_per_chunk = True  # frames are views of a memory map of the whole file

    def __init__(self, path, *, linearize: bool = False, bayer: str = "mosaic") -> None:
        self.path = Path(path)
        self._reopen_args = ((str(path),), {"linearize": linearize, "bayer": bayer})
        name = str(path)
        try:
            size = os.path.getsize(self.path)
        except OSError as exc:
            raise InputError(f"{name}: cannot open: {exc.strerror or exc}") from None
        if size == 0:
            raise FormatError(f"{name}: empty file")
        self._fd = None
        self._mm = np.memmap(self.path, dtype=np.uint8, mode="r")
        hd = CineHeader(self._mm, size, name)
        self.header = hd
        if bayer not in ("mosaic", "gray"):
            raise InputError(f"bayer must be 'mosaic' or 'gray', got {bayer!r}")
        self._linearize = bool(linearize)
        if self._linearize and hd.packing != "P10":
            raise InputError(f"{name}: linearize=True applies to packed 10-bit files only")
        self._bayer = bayer
        self._n = hd.image_count
        self.shape = (hd.height, hd.width)
        self.packing = hd.packing
        self.first_image_number = hd.first_image_number
        self.dtype = np.dtype(np.uint8 if hd.stored_bits == 8 else np.uint16)
        self.bit_depth = 12 if self._linearize else hd.real_bits
        self._pix_offset = np.full(self._n, -1, dtype=np.int64)
        self._lut = None
        self._fd = os.open(self.path, os.O_RDONLY)
        self._timing()
        self.meta = self._meta()

    # ---------------------------------------------------------------- timing and meta
    def _timing(self) -> None:
        hd, n, s = self.header, self._n, self.header.setup
        fps = 0.0
        if s.get("dFrameRate", 0.0) and np.isfinite(s["dFrameRate"]) and s["dFrameRate"] > 0:
            fps = float(s["dFrameRate"])
        elif s.get("FrameRate", 0):
            fps = float(s["FrameRate"])
        elif s.get("FrameRate16", 0):
            fps = float(s["FrameRate16"])
        self.recorded_fps = fps
        dec = s.get("fDecimation", 0.0)
        self.decimation = float(dec) if (np.isfinite(dec) and dec > 0) else 1.0
        fps /= self.decimation

        stamps = None
        for tag in (TAG_TIME_ONLY, TAG_TIME_TOTAL):
            if tag in hd.tags and hd.tags[tag][1] >= 8 * n:
                start, _ = hd.tags[tag]
                raw = np.frombuffer(self._mm, dtype="<u4", count=2 * n, offset=start)
                raw = raw.astype(np.int64).reshape(n, 2)
                stamps = (raw[:, 1] << 32) | raw[:, 0]  # seconds << 32 | fraction
                break
        rel = None
        self.time_source = "nominal"
        if stamps is not None:
            d = stamps - stamps[0]
            if n == 1 or np.all(np.diff(d) > 0):
                rel = d / TIME64_UNIT
                self.time_source = "timestamps"
        if not (np.isfinite(fps) and fps > 0):
            if rel is not None and n > 1:
                fps = float(1.0 / np.median(np.diff(rel)))
            else:
                raise FormatError(f"{hd.name}: no frame rate and no image timestamps")
        self.fps = fps
        t0 = hd.first_image_number / fps
        if rel is None:
            self.times = t0 + np.arange(n, dtype=np.float64) / fps
        else:
            self.times = t0 + rel

        self.exposures = None
        if TAG_EXPOSURE in hd.tags and hd.tags[TAG_EXPOSURE][1] >= 4 * n:
            start, _ = hd.tags[TAG_EXPOSURE]
            ex = np.frombuffer(self._mm, dtype="<u4", count=n, offset=start)
            self.exposures = ex.astype(np.float64) / TIME64_UNIT

    def _meta(self) -> dict[str, Any]:
        hd, s = self.header, self.header.setup
        if self.exposures is not None:
            exposure = float(np.median(self.exposures))
        elif s.get("ShutterNs"):
            exposure = s["ShutterNs"] * 1e-9
        elif s.get("Shutter"):
            exposure = s["Shutter"] * 1e-6
        else:
            exposure = None
        model = s.get("CameraModel") or ""
        if not model and s.get("CameraVersion"):
            model = f"Phantom v{s['CameraVersion']}"
        sec, frac = hd.trigger_time64
        description = s.get("Description") or s.get("DescriptionOld") or ""
        colour = {"bayer": "raw bayer", "bgr": "colour (BGR)"}.get(hd.kind, "mono")
        if hd.kind == "bayer" and self._bayer == "gray":
            colour += " -> gray"
        elif hd.kind == "bgr":
            colour += " -> gray"
        return {
            "format": "cine",
            "camera": model or None,
            "camera_version": s.get("CameraVersion"),
            "serial": s.get("Serial"),
            "software_version": s.get("SoftwareVersion"),
            "firmware_version": s.get("FirmwareVersion"),
            "exposure_s": exposure,
            "black_level": s.get("BlackLevel"),
            "white_level": s.get("WhiteLevel"),
            "trigger_time": time64_to_iso(sec, frac) if sec else None,
            "description": description,
            "packing": hd.packing,
            "stored_bit_depth": hd.stored_bits,
            "container_bits": hd.bit_count,
            "real_bit_depth": hd.real_bits,
            "linearized": self._linearize,
            "first_image_number": hd.first_image_number,
            "total_image_count": hd.total_image_count,
            "recorded_fps": self.recorded_fps,
            "decimation": self.decimation,
            "time_source": self.time_source,
            "colour": colour,
            "cfa": hd.cfa,
            "setup_length": hd.setup_length,
            "pointer_width": 8 * hd.pointer_size,
            "tagged_blocks": sorted(hd.tags),
        }

    # ---------------------------------------------------------------- pixels
    def __len__(self) -> int:
        return self._n

    def close(self) -> None:
        self._mm = None
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __del__(self) -> None:
        fd = getattr(self, "_fd", None)
        if fd is not None:
            os.close(fd)

    def _pread(self, offset: int, buf: np.ndarray) -> None:
        """Fill the contiguous array ``buf`` with file bytes from ``offset``.

        One copy from the page cache and no page-table faults: faster, on a first pass, than
        touching a fresh part of the memory map.
        """
        if self._fd is None:
            raise InputError(f"{self.header.name}: reader is closed")
        view = memoryview(buf).cast("B")
        done = os.preadv(self._fd, [view], offset)
        while done < view.nbytes:  # short read: a signal, or the file shrank under us
            got = os.preadv(self._fd, [view[done:]], offset + done)
            if got <= 0:
                raise FormatError(f"{self.header.name}: the file shrank while reading")
            done += got

    def _require_open(self):
        if self._mm is None:
            raise InputError(f"{self.header.name}: reader is closed")
        return self._mm

    def _pixels_at(self, i: int) -> int:
        """Byte offset of image ``i``'s pixels, validated (annotation, ImageSize)."""
        off = int(self._pix_offset[i])
        if off >= 0:
            return off
        mm = self._require_open()
        hd = self.header
        p = int(hd.pointers[i])
        (ann,) = struct.unpack_from("<I", mm, p)
        if ann < 8 or p + ann + hd.frame_bytes > hd.size:
            raise FormatError(
                f"{hd.name}: corrupt image {i}: annotation size {ann} puts its "
                f"{hd.frame_bytes} bytes of pixels beyond the end of the file ({hd.size})"
            )
        (img_size,) = struct.unpack_from("<I", mm, p + ann - 4)
        if img_size < hd.frame_bytes:
            raise FormatError(
                f"{hd.name}: corrupt image {i}: ImageSize {img_size} is smaller than the "
                f"{hd.frame_bytes} bytes a {hd.width} x {hd.height} frame needs"
            )
        off = p + ann
        self._pix_offset[i] = off
        return off

    def raw_bytes(self, i: int) -> np.ndarray:
        """The stored pixel bytes of frame ``i`` (uint8, read-only view), as in the file."""
        j = self._index(i)
        off = self._pixels_at(j)
        return self._mm[off : off + self.header.frame_bytes].view(np.ndarray)

    def _read(self, i: int) -> np.ndarray:
        return self._decode(i, None)

    def _decode(self, i: int, out: np.ndarray | None) -> np.ndarray:
        hd = self.header
        off = self._pixels_at(i)
        h, w = self.shape
        kind = hd.kind
        if kind in ("mono", "bayer", "bgr"):
            raw = self._require_open()[off : off + hd.frame_bytes].view(np.ndarray)
        if kind in ("mono", "bayer"):
            img = raw.view(self.dtype.newbyteorder("<")).reshape(h, w)[::-1]
            if kind == "bayer" and self._bayer == "gray":
                img = bayer_to_gray(img)
            if out is None:
                return img
            out[...] = img
            return out
        if kind == "bgr":
            pix = raw.view(np.dtype("<u1" if hd.stored_bits == 8 else "<u2"))
            img = bgr_to_gray(pix.reshape(h, w, 3)[::-1], self.dtype)
            if out is None:
                return img
            out[...] = img
            return out
        # packed: rows top-down
        from granpiv.io import _kernels

        if out is None:
            out = np.empty((h, w), dtype=np.uint16)
        elif not out.flags.c_contiguous:
            out[...] = self._decode(i, None)
            return out
        flat = out.reshape(-1)
        raw = np.empty(hd.frame_bytes, dtype=np.uint8)
        self._pread(off, raw)
        if kind == "p10":
            if self._linearize:
                _kernels.unpack_p10_lut(raw, flat, self._p10_lut())
            else:
                _kernels.unpack_p10(raw, flat)
        else:
            _kernels.unpack_p12(raw, flat)
        return out

    def _p10_lut(self) -> np.ndarray:
        if self._lut is None:
            self._lut = p10_linearization_table()
        return self._lut

    def read_range(self, a: int, b: int, out: np.ndarray | None = None) -> np.ndarray:
        out = self._range_out(a, b, out)
        for k, i in enumerate(range(a, b)):
            self._decode(i, out[k])
        return out


def p10_linearization_table() -> np.ndarray:
    """The vendor's packed-10-bit -> 12-bit linear table, shape (1024,), uint16."""
    from granpiv.io._p10_table import P10_TO_12

    return np.asarray(P10_TO_12, dtype=np.uint16)


def bayer_to_gray(mosaic: np.ndarray) -> np.ndarray:
    """Gray image from a Bayer mosaic: mean of each 2 x 2 block (R + 2G + B) / 4.

    Parameters
    ----------
    mosaic : ndarray of shape (h, w), uint8 or uint16

    Returns
    -------
    ndarray of shape (h, w), same dtype: pixel (r, c) is the rounded mean of rows r, r+1 and
    columns c, c+1 (the last row/column replicated), which holds one R, two G and one B sample
    for any CFA phase.
    """
    m = np.asarray(mosaic, dtype=np.uint32)
    p = np.pad(m, ((0, 1), (0, 1)), mode="edge")
    s = p[:-1, :-1] + p[1:, :-1] + p[:-1, 1:] + p[1:, 1:]
    return ((s + 2) // 4).astype(mosaic.dtype)


def bgr_to_gray(bgr: np.ndarray, dtype) -> np.ndarray:
    """ITU-R BT.601 luma of a (h, w, 3) B, G, R image, rounded to ``dtype``."""
    f = bgr.astype(np.float32)
    y = 0.114 * f[..., 0] + 0.587 * f[..., 1] + 0.299 * f[..., 2]
    return np.rint(y).astype(dtype)


def is_cine(head: bytes) -> bool:
    """True if the first bytes of a file carry the .cine magic."""
    return head[:2] == MAGIC and len(head) >= 8
