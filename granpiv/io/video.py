"""Video files (AVI, MP4, MOV, MKV, ...) through OpenCV, converted to 8-bit gray.

Random-access policy (frame-accurate, never approximate)
--------------------------------------------------------
Opening a video builds an index by grabbing every frame once: the exact frame count (container
counts are estimates for many formats) and each frame's presentation time
(``CAP_PROP_POS_MSEC``).  Then:

- reading the next frame is one decode (sequential reading costs nothing extra);
- a forward jump of up to ``FORWARD_GRAB`` frames grabs (decodes without converting) the frames
  in between;
- any other jump seeks (``CAP_PROP_POS_FRAMES``) and **verifies** that the decoded frame carries
  the indexed timestamp of the frame asked for; if it does not (keyframe-approximate seeking,
  which many codecs do) or timestamps are not unique, the file is reopened and decoded from the
  start up to the frame — slow, but exact.
- the last ``CACHE_FRAMES`` frames read are kept, so PIV's pair-wise access (n, n+1, n+1, n+2)
  decodes each frame once.

Frame times are the container's timestamps when they increase strictly, else ``i / fps``.

A truncated file (the container announces more frames than decode) is read as the shorter
video it is, minus its last decodable frame (which may be only partly there), and says so:
``meta["truncated"]`` and a warning naming both counts.  A frame rate must be known: from
the container, its timestamps or the ``fps`` option; without one, times are frame numbers
and ``meta["time_source"]`` is :data:`granpiv.io.base.NO_RATE`.
"""

from __future__ import annotations

import warnings
from collections import OrderedDict
from pathlib import Path

import numpy as np

from granpiv.errors import FormatError, InputError
from granpiv.io.base import NO_RATE, FrameSource

FORWARD_GRAB = 64
CACHE_FRAMES = 4
MSEC_TOLERANCE = 1e-3  # ms: a seek is accepted only if it lands on the indexed timestamp


class VideoReader(FrameSource):
    """Frames of a video file, as uint8 gray images of shape (h, w).

    Parameters
    ----------
    path : str or Path
    fps : float, optional
        Override the container's frame rate (times become ``i / fps``).
    """

    format_name = "video"
    # the reader's declaration for open_frames (granpiv.io.open); FFmpeg reads many containers
    # without a signature checked here, so the suffix alone is enough to try it
    suffixes = (".avi", ".mp4", ".mov", ".mkv", ".m4v", ".wmv", ".mpg", ".mpeg", ".webm")
    why_not = "no AVI/MP4/Matroska signature"
    opens_by_suffix = True

    @staticmethod
    def magic(head: bytes) -> bool:
        """True for RIFF AVI, ISO ``ftyp`` (MP4, MOV) or Matroska / WebM."""
        return (head[:4] == b"RIFF" and head[8:12] == b"AVI ") or (
            head[4:8] == b"ftyp" or head[:4] == b"\x1aE\xdf\xa3"
        )

    def __init__(self, path, *, fps: float | None = None) -> None:
        import cv2

        self._cv2 = cv2
        self._reopen_args = ((str(path),), {"fps": fps})
        self.path = Path(path)
        if fps is not None and not (np.isfinite(fps) and fps > 0):
            raise InputError(f"fps must be a positive number, got {fps!r}")
        cap = self._open()
        container_fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        if not np.isfinite(container_fps) or container_fps < 0:
            container_fps = 0.0
        fourcc = int(cap.get(cv2.CAP_PROP_FOURCC) or 0)
        announced = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        msec = []
        while cap.grab():
            msec.append(float(cap.get(cv2.CAP_PROP_POS_MSEC)))
        cap.release()
        truncated = None
        if announced > len(msec) and len(msec) > 1:
            # the last frame that decoded may be only partly in the file: not used
            truncated = {"announced": announced, "decoded": len(msec), "used": len(msec) - 1}
            msec = msec[:-1]
            warnings.warn(
                f"{self.path}: truncated video: the container announces {announced} frames, "
                f"{truncated['decoded']} decode; using the first {truncated['used']} (the last "
                "decodable one may be incomplete)",
                stacklevel=2,
            )
        if not msec:
            raise FormatError(f"{self.path}: OpenCV opened the video but decoded no frames")
        self._n = len(msec)
        self._msec = np.asarray(msec)
        self._cap = self._open()
        self._next = 0
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()
        first = self._decode_next()
        self._remember(0, first)
        self.shape = first.shape
        self.dtype = first.dtype
        self.bit_depth = 8
        d = np.diff(self._msec)
        self._unique_stamps = bool(self._n == 1 or np.all(d > 0))
        if fps is not None:
            self.fps = float(fps)
            self.times = np.arange(self._n, dtype=np.float64) / self.fps
            source = "fps option"
        elif self._unique_stamps and self._n > 1:
            self.times = (self._msec - self._msec[0]) / 1000.0
            self.fps = container_fps if container_fps > 0 else float(1.0 / np.median(d / 1000.0))
            source = "container timestamps"
        elif container_fps > 0:
            self.fps = container_fps
            self.times = np.arange(self._n, dtype=np.float64) / self.fps
            source = "container frame rate"
        else:  # analyze refuses this unless it is given a rate (see NO_RATE)
            self.fps = 1.0
            self.times = np.arange(self._n, dtype=np.float64)
            source = NO_RATE
        codec = "".join(chr((fourcc >> (8 * k)) & 0xFF) for k in range(4)).strip("\0 ")
        self.meta = {
            "format": f"video ({self.path.suffix.lstrip('.').lower() or '?'}"
            + (f", {codec}" if codec else "")
            + ")",
            "camera": None,
            "exposure_s": None,
            "trigger_time": None,
            "description": "",
            "time_source": source,
            "container_fps": container_fps,
            "stored_bit_depth": 8,
            "truncated": truncated,
        }

    def _open(self):
        cv2 = self._cv2
        if not self.path.is_file():
            raise InputError(f"{self.path}: no such file")
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            raise FormatError(f"{self.path}: OpenCV cannot open this video")
        return cap

    def __len__(self) -> int:
        return self._n

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def _decode_next(self) -> np.ndarray:
        ok, img = self._cap.read()
        if not ok or img is None:
            raise FormatError(f"{self.path}: frame {self._next} could not be decoded")
        self._next += 1
        if img.ndim == 3:
            code = self._cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else self._cv2.COLOR_BGR2GRAY
            img = self._cv2.cvtColor(img, code)
        return img

    def _remember(self, i: int, img: np.ndarray) -> None:
        img.flags.writeable = False  # shared with the cache: callers copy to modify
        self._cache[i] = img
        self._cache.move_to_end(i)
        while len(self._cache) > CACHE_FRAMES:
            self._cache.popitem(last=False)

    def _seek_verified(self, i: int) -> bool:
        cv2 = self._cv2
        self._cap.set(cv2.CAP_PROP_POS_FRAMES, i)
        if not self._cap.grab():
            return False
        if abs(self._cap.get(cv2.CAP_PROP_POS_MSEC) - self._msec[i]) > MSEC_TOLERANCE:
            return False
        self._next = i + 1
        return True

    def _read(self, i: int) -> np.ndarray:
        if self._cap is None:
            raise InputError(f"{self.path}: reader is closed")
        if i in self._cache:
            self._cache.move_to_end(i)
            return self._cache[i]
        if not (self._next <= i <= self._next + FORWARD_GRAB):
            if self._unique_stamps and self._seek_verified(i):
                ok, img = self._cap.retrieve()
                if ok and img is not None:
                    if img.ndim == 3:
                        img = self._cv2.cvtColor(img, self._cv2.COLOR_BGR2GRAY)
                    self._remember(i, img)
                    return img
            # exact fallback: decode from the start
            self._cap.release()
            self._cap = self._open()
            self._next = 0
        while self._next < i:
            if not self._cap.grab():
                raise FormatError(f"{self.path}: the video ended at frame {self._next}")
            self._next += 1
        img = self._decode_next()
        self._remember(i, img)
        return img
