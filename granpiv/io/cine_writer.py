"""Streaming Phantom ``.cine`` writer: our synthetic videos and the reader's round-trip tests.

Frames are appended one at a time and go straight to disk; only the per-frame pointer, time and
exposure (20 bytes a frame) are kept in memory.  Usage::

    with CineWriter("out.cine", width=1200, height=1200, bit_depth=8, fps=2000.0) as w:
        for frame in frames:            # (height, width) arrays, row 0 at the top
            w.append(frame)

    write_cine("out.cine", frames, fps=2000.0, packing="P10")   # the same, in one call

Layout written: file header, BITMAPINFOHEADER, SETUP (``setup_length`` bytes: only the fields
that fit are written, so short old-style SETUPs can be produced), tagged blocks (1002 image times,
1003 exposures), the image-pointer table (i64, or u32 with ``pointer_width=32``), then each image
(u32 annotation size, optional annotation bytes, u32 image size, pixels) on a 16-byte boundary.
When the frame count is not given up front, room for ``max_frames`` entries is reserved and the
unused tail of the block area becomes one filler block of an unassigned type, which readers skip.
"""

from __future__ import annotations

import math
import os
import struct
import time as _time
from pathlib import Path

import numpy as np

from granpiv.errors import InputError
from granpiv.io.cine import (
    BI_P10,
    BI_P12L,
    BI_PLAIN,
    BITMAP_HEADER,
    FILE_HEADER,
    MIN_SETUP_LENGTH,
    SETUP_FIELDS,
    TAG_EXPOSURE,
    TAG_HEAD,
    TAG_TIME_ONLY,
    TIME64_UNIT,
)

# A SETUP long enough for every field we know (dFrameRate ends at 0x28A8).
FULL_SETUP_LENGTH = 0x2A00
FILLER_TAG = 0x7FFF
IMAGE_ALIGN = 16
PACKED_BITS = {"P10": 10, "P12L": 12}


class CineWriter:
    """Write a .cine file frame by frame.

    Parameters
    ----------
    path : str or Path
        Output file (overwritten).
    width, height : int
        Frame size in pixels.
    bit_depth : {8, 16}
        Stored bits per pixel for unpacked files (ignored for packed files except as a check).
    packing : None, "P10" or "P12L"
        Packed 10-bit (4 pixels in 5 bytes) or packed 12-bit (2 in 3); frames are uint16 codes.
    real_bpp : int, optional
        Significant bits (16-bit files: e.g. 12).  Values above ``2**real_bpp - 1`` are refused.
    fps : float
        Frame rate (frames/s); also the default spacing of the image times.
    frame_count : int, optional
        Number of frames that will be appended, if known (exact block sizes, no reserve).
    max_frames : int
        Reserve when ``frame_count`` is not given.
    first_image_number : int
        Image number of the first frame relative to the trigger (may be negative).
    trigger_time : float, optional
        Trigger instant, seconds since 1970 UTC (default: now).
    exposure_s : float, optional
        Exposure of every frame in seconds (default ``0.9 / fps``).
    pointer_width : {64, 32}
        Image pointers as i64 (Version 1) or u32 (Version 0; files must stay under 4 GiB).
    setup_length : int
        Bytes of SETUP to write (>= 144); shorter SETUPs drop the fields that do not fit.
    time_block, exposure_block : bool
        Write the per-image time (1002) and exposure (1003) tagged blocks.
    annotation_size : int
        Per-image annotation size including its two u32 fields (>= 8).
    camera_model, description : str
    serial, software_version, black_level : int
        ``software_version`` tells readers such as pims which SETUP fields exist; the default
        (800, newer than any layout revision they know) means "a full modern SETUP".
    white_level : int, optional
        Default ``2**bits - 1``.
    """

    def __init__(
        self,
        path,
        width: int,
        height: int,
        *,
        bit_depth: int = 8,
        packing: str | None = None,
        real_bpp: int | None = None,
        fps: float = 100.0,
        frame_count: int | None = None,
        max_frames: int = 65536,
        first_image_number: int = 0,
        trigger_time: float | None = None,
        exposure_s: float | None = None,
        pointer_width: int = 64,
        setup_length: int = FULL_SETUP_LENGTH,
        time_block: bool = True,
        exposure_block: bool = True,
        annotation_size: int = 8,
        camera_model: str = "granpiv synthetic",
        description: str = "",
        serial: int = 0,
        software_version: int = 800,
        black_level: int = 0,
        white_level: int | None = None,
    ) -> None:
        if not (isinstance(width, int | np.integer) and isinstance(height, int | np.integer)):
            raise InputError("width and height must be integers")
        if not (0 < width <= 1 << 16 and 0 < height <= 1 << 16):
            raise InputError(f"implausible frame size {width} x {height}")
        if packing not in (None, "P10", "P12L"):
            raise InputError(f"packing must be None, 'P10' or 'P12L', got {packing!r}")
        if packing is None:
            if bit_depth not in (8, 16):
                raise InputError(f"bit_depth must be 8 or 16 for unpacked files, got {bit_depth}")
            bits = bit_depth if real_bpp is None else int(real_bpp)
            if not 1 <= bits <= bit_depth:
                raise InputError(f"real_bpp {real_bpp} must be between 1 and {bit_depth}")
            self.container_bits = bit_depth
        else:
            bits = PACKED_BITS[packing]
            if bit_depth not in (8, 16, bits) or (real_bpp not in (None, bits)):
                raise InputError(f"{packing} stores {bits}-bit values (got bit_depth={bit_depth})")
            self.container_bits = 16
        if not (math.isfinite(fps) and fps > 0):
            raise InputError(f"fps must be a positive number, got {fps}")
        if pointer_width not in (32, 64):
            raise InputError("pointer_width must be 32 or 64")
        if not MIN_SETUP_LENGTH <= setup_length <= 0xFFFF:
            raise InputError(f"setup_length must be in [{MIN_SETUP_LENGTH}, 65535]")
        if annotation_size < 8:
            raise InputError("annotation_size must be >= 8 (it counts its own two u32 fields)")
        if frame_count is not None and frame_count < 1:
            raise InputError("frame_count must be >= 1")
        self.path = Path(path)
        self.width, self.height = int(width), int(height)
        self.packing = packing
        self.bits = bits
        self.fps = float(fps)
        self.first_image_number = int(first_image_number)
        self.trigger_time = _time.time() if trigger_time is None else float(trigger_time)
        self.exposure_s = 0.9 / self.fps if exposure_s is None else float(exposure_s)
        self.pointer_width = pointer_width
        self.setup_length = int(setup_length)
        self.time_block, self.exposure_block = bool(time_block), bool(exposure_block)
        self.annotation_size = int(annotation_size)
        self.capacity = int(frame_count) if frame_count is not None else int(max_frames)
        self.exact = frame_count is not None
        npix = self.width * self.height
        if packing is None:
            self.frame_bytes = npix * self.container_bits // 8
        else:
            self.frame_bytes = (bits * npix + 7) // 8
        self._setup_values = {
            "camera_model": camera_model,
            "description": description,
            "serial": int(serial),
            "software_version": int(software_version),
            "black_level": int(black_level),
            "white_level": (1 << bits) - 1 if white_level is None else int(white_level),
        }
        self._pointers: list[int] = []
        self._stamps: list[int] = []
        self._exposures: list[int] = []
        self._trigger64 = round(self.trigger_time * TIME64_UNIT)

        self.off_setup = FILE_HEADER.size + BITMAP_HEADER.size
        self.off_blocks = self.off_setup + self.setup_length
        cap = self.capacity
        block_bytes = 0
        if self.time_block:
            block_bytes += TAG_HEAD.size + 8 * cap
        if self.exposure_block:
            block_bytes += TAG_HEAD.size + 4 * cap
        if not self.exact and block_bytes:
            block_bytes += TAG_HEAD.size  # room for the filler's head when under-filled
        self.off_pointers = self.off_blocks + block_bytes
        self._pos = self.off_pointers + cap * (pointer_width // 8)
        self._f = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._closed = False

    # ----------------------------------------------------------------------------- frames
    def __len__(self) -> int:
        return len(self._pointers)

    def append(
        self, frame: np.ndarray, *, time: float | None = None, exposure: float | None = None
    ) -> None:
        """Append one frame (shape (height, width), row 0 at the top).

        ``time`` is seconds relative to the trigger (default ``(first_image_number + i) / fps``);
        ``exposure`` seconds (default the writer's ``exposure_s``).
        """
        if self._closed:
            raise InputError("the .cine writer is closed")
        i = len(self._pointers)
        if i >= self.capacity:
            raise InputError(
                f"more than {self.capacity} frames appended; pass frame_count or max_frames"
            )
        a = np.asarray(frame)
        if a.shape != (self.height, self.width):
            raise InputError(
                f"frame {i} has shape {a.shape}, the video is {self.height} x {self.width}"
            )
        if not np.issubdtype(a.dtype, np.integer) and a.dtype != np.bool_:
            raise InputError(f"frame {i}: integer pixel values required, got {a.dtype}")
        top = (1 << self.bits) - 1
        if a.size and (int(a.max()) > top or int(a.min()) < 0):
            raise InputError(f"frame {i}: values must lie in 0..{top} for {self.bits}-bit data")
        payload = self._encode(a)

        pos = -(-self._pos // IMAGE_ALIGN) * IMAGE_ALIGN
        if self.pointer_width == 32 and pos + self.annotation_size + self.frame_bytes >= 1 << 32:
            raise InputError("a .cine with 32-bit pointers cannot exceed 4 GiB; use 64")
        self._f.seek(pos)
        ann = struct.pack("<I", self.annotation_size)
        ann += bytes(self.annotation_size - 8) + struct.pack("<I", self.frame_bytes)
        self._f.write(ann)
        self._f.write(payload)
        self._pos = pos + len(ann) + self.frame_bytes
        self._pointers.append(pos)
        t = (self.first_image_number + i) / self.fps if time is None else float(time)
        self._stamps.append(self._trigger64 + round(t * TIME64_UNIT))
        e = self.exposure_s if exposure is None else float(exposure)
        self._exposures.append(min(max(round(e * TIME64_UNIT), 0), 0xFFFFFFFF))

    def _encode(self, a: np.ndarray) -> bytes | memoryview:
        if self.packing is None:
            dt = "<u1" if self.container_bits == 8 else "<u2"
            return np.ascontiguousarray(a[::-1], dtype=dt).data  # rows bottom-up
        from granpiv.io import _kernels

        pix = np.ascontiguousarray(a, dtype=np.uint16).reshape(-1)  # rows top-down
        out = np.empty(self.frame_bytes, dtype=np.uint8)
        if self.packing == "P10":
            _kernels.pack_p10(pix, out)
        else:
            _kernels.pack_p12(pix, out)
        return out.data

    # ----------------------------------------------------------------------------- headers
    def _setup_bytes(self) -> bytes:
        v = self._setup_values
        fields = {
            "FrameRate16": min(round(self.fps), 0xFFFF),
            "Length": self.setup_length,
            "Serial": v["serial"],
            "FrameRate": min(round(self.fps), 0xFFFFFFFF),
            "Shutter": round(self.exposure_s * 1e6),
            "SoftwareVersion": v["software_version"],
            "CFA": 0,
            "RealBPP": self.bits,
            "ShutterNs": min(round(self.exposure_s * 1e9), 0xFFFFFFFF),
            "Description": v["description"].encode("latin-1", "replace")[:4095],
            "DescriptionOld": v["description"].encode("latin-1", "replace")[:120],
            "BlackLevel": v["black_level"],
            "WhiteLevel": v["white_level"],
            "CameraModel": v["camera_model"].encode("latin-1", "replace")[:255],
            "fDecimation": 1.0,
            "dFrameRate": self.fps,
        }
        buf = bytearray(self.setup_length)
        for key, val in fields.items():
            off, fmt = SETUP_FIELDS[key]
            if off + struct.calcsize(fmt) <= self.setup_length:
                struct.pack_into(fmt, buf, off, val)
        return bytes(buf)

    def _block_bytes(self, n: int) -> bytes:
        blocks: list[tuple[int, bytes]] = []
        if self.time_block:
            st = np.asarray(self._stamps, dtype=np.int64)
            tv = np.empty((n, 2), dtype="<u4")
            tv[:, 0] = st & 0xFFFFFFFF
            tv[:, 1] = st >> 32
            blocks.append((TAG_TIME_ONLY, tv.tobytes()))
        if self.exposure_block:
            blocks.append((TAG_EXPOSURE, np.asarray(self._exposures, dtype="<u4").tobytes()))
        room = self.off_pointers - self.off_blocks
        used = sum(TAG_HEAD.size + len(b) for _, b in blocks)
        if room - used >= TAG_HEAD.size:
            blocks.append((FILLER_TAG, bytes(room - used - TAG_HEAD.size)))
        out = bytearray()
        for k, (tag, body) in enumerate(blocks):
            more = 1 if k < len(blocks) - 1 else 0  # what PCC-era readers use as "more blocks"
            out += TAG_HEAD.pack(TAG_HEAD.size + len(body), tag, more) + body
        assert len(out) == room
        return bytes(out)

    def close(self) -> None:
        """Write the headers, blocks and pointer table; the file is complete afterwards."""
        if self._closed:
            return
        n = len(self._pointers)
        try:
            if n == 0:
                raise InputError(f"{self.path}: no frames were appended; a .cine needs one")
            sec, frac = divmod(self._trigger64, 1 << 32)
            header = FILE_HEADER.pack(
                b"CI",
                FILE_HEADER.size,
                0,
                0 if self.pointer_width == 32 else 1,
                self.first_image_number,
                n,
                self.first_image_number,
                n,
                FILE_HEADER.size,
                self.off_setup,
                self.off_pointers,
                frac,
                sec,
            )
            compression = {None: BI_PLAIN, "P10": BI_P10, "P12L": BI_P12L}[self.packing]
            bitmap = BITMAP_HEADER.pack(
                BITMAP_HEADER.size,
                self.width,
                self.height,
                1,
                self.container_bits if self.packing is None else 16,
                compression,
                self.frame_bytes,
                0,
                0,
                0,
                1 << self.bits if self.bits <= 16 else 0,
            )
            ptype = "<u4" if self.pointer_width == 32 else "<i8"
            pointers = np.zeros(self.capacity, dtype=ptype)
            pointers[:n] = self._pointers
            f = self._f
            f.seek(0)
            f.write(header)
            f.write(bitmap)
            f.write(self._setup_bytes())
            f.write(self._block_bytes(n))
            f.write(pointers.tobytes())
            f.flush()
        except BaseException:
            self._f.close()
            self._closed = True
            try:
                os.unlink(self.path)
            except OSError:
                pass
            raise
        self._f.close()
        self._closed = True

    def __enter__(self) -> CineWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:  # a failed run leaves no half-written file
            self._f.close()
            self._closed = True
            try:
                os.unlink(self.path)
            except OSError:
                pass


def write_cine(path, frames, *, fps: float = 100.0, times=None, exposures=None, **options) -> Path:
    """Write the frames of an iterable to a .cine file (streaming; see :class:`CineWriter`).

    Parameters
    ----------
    path : str or Path
    frames : iterable of ndarray of shape (h, w), or an array of shape (n, h, w)
        Pixel values (uint8 for 8-bit, uint16 codes otherwise), row 0 at the top.
    fps : float
        Frame rate (frames/s).
    times : sequence of float, optional
        Per-frame times relative to the trigger (s).
    exposures : sequence of float, optional
        Per-frame exposures (s).
    **options
        Any :class:`CineWriter` option (``bit_depth``, ``packing``, ``real_bpp``, ...).
        ``bit_depth`` defaults to 8 for uint8 frames and 16 otherwise.

    Returns
    -------
    Path of the written file.
    """
    it = iter(frames)
    try:
        first = np.asarray(next(it))
    except StopIteration:
        raise InputError("write_cine: no frames given") from None
    if first.ndim != 2:
        raise InputError(f"write_cine: frames must be 2-D, got shape {first.shape}")
    if "frame_count" not in options and hasattr(frames, "__len__"):
        options["frame_count"] = len(frames)
    if "bit_depth" not in options and options.get("packing") is None:
        options["bit_depth"] = 8 if first.dtype == np.uint8 else 16
    h, w = first.shape
    with CineWriter(path, w, h, fps=fps, **options) as wr:
        k = 0
        frame = first
        while True:
            wr.append(
                frame,
                time=None if times is None else times[k],
                exposure=None if exposures is None else exposures[k],
            )
            k += 1
            try:
                frame = next(it)
            except StopIteration:
                break
    return Path(path)
