"""The camera: maps MD coordinates (σ units) to pixels, and MD time to frame times.

The paper filmed with a Phantom v9.0 at 1200 × 1200 px, 12.5 px/cm, 100 frames/s; the dry-ice
disks have radius σ ≈ 0.8 cm, so a disk is 10 px in radius.  The MD engine works in σ for length
and σ/c for time (c the velocity unit, 300 000 cm/s in the paper: DESIGN §5).

Pixel coordinates follow DESIGN §2: x to the right, y **up** from the bottom edge of the image;
the pixel (row r, column c) of an H-row image covers x in [c, c+1), y in [H−r−1, H−r).
Physical positions in cm are pixel positions divided by ``px_per_cm`` (origin at the image's
bottom-left corner), as in granpiv's PIV output.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from granpiv.config import as_table
from granpiv.errors import ConfigError, InputError
from granpiv.synth.settings import CameraSettings

#: Paper values of the MD units (DESIGN §5).
PAPER_SIGMA_CM = 0.8
PAPER_C_CM_PER_S = 3.0e5


@dataclasses.dataclass(frozen=True)
class MDScale:
    """Physical size of the MD units: σ in cm and the velocity unit c in cm/s.

    Time unit σ/c in s.  ``granpiv.md.Units`` carries the same two numbers; :func:`md_scale`
    converts either.
    """

    sigma_cm: float = PAPER_SIGMA_CM
    c_cm_per_s: float = PAPER_C_CM_PER_S

    def __post_init__(self) -> None:
        for name in ("sigma_cm", "c_cm_per_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InputError(f"MD unit '{name}' must be a positive number, got {v!r}")

    @property
    def time_s(self) -> float:
        """The MD time unit σ/c, in seconds."""
        return self.sigma_cm / self.c_cm_per_s


_SIGMA_NAMES = ("sigma_cm", "length_cm", "sigma")
_C_NAMES = ("c_cm_per_s", "velocity_cm_per_s", "c_cm_s", "c")


def md_scale(units=None) -> MDScale:
    """An :class:`MDScale` from None (paper values), an MDScale, or a ``granpiv.md.Units``."""
    if units is None:
        return MDScale()
    if isinstance(units, MDScale):
        return units
    sigma = next((getattr(units, n) for n in _SIGMA_NAMES if hasattr(units, n)), None)
    c = next((getattr(units, n) for n in _C_NAMES if hasattr(units, n)), None)
    if sigma is None or c is None:
        raise InputError(f"cannot read σ (cm) and c (cm/s) from units {units!r}")
    return MDScale(float(sigma), float(c))


@dataclasses.dataclass(frozen=True)
class Camera:
    """A camera filming the MD box from above.

    Attributes
    ----------
    px_per_cm : float
        Image scale (paper: 12.5 px/cm).
    width, height : int
        Image size in px (paper: 1200 × 1200).
    fps : float
        Frame rate (paper: 100 frames/s).
    bit_depth : int
        Bits per pixel of the written frames, 8 to 16 (paper's Phantom v9.0: 8).
    origin_px : (float, float)
        Pixel position (x right, y up) of the MD box's corner (0, 0).
    sigma_cm : float
        The MD length unit σ (the disk radius) in cm; the disk radius in px is
        ``sigma_cm * px_per_cm`` (paper: 0.8 × 12.5 = 10 px).
    exposure_s : float
        Exposure time written to .cine files, s.  The paper prints "500 ms", impossible at
        100 frames/s (10 ms apart); we read it as 500 µs.  Frames are rendered as instantaneous
        snapshots (motion during 0.5 ms at 50 cm/s is 0.3 px).
    """

    px_per_cm: float = 12.5
    width: int = 1200
    height: int = 1200
    fps: float = 100.0
    bit_depth: int = 8
    origin_px: tuple[float, float] = (0.0, 0.0)
    sigma_cm: float = PAPER_SIGMA_CM
    exposure_s: float = 5e-4

    def __post_init__(self) -> None:
        for name in ("px_per_cm", "fps", "sigma_cm", "exposure_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise InputError(f"camera '{name}' must be a finite number, got {v!r}")
            if v <= 0:
                raise InputError(f"camera '{name}' must be > 0, got {v!r}")
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or not 1 <= v <= 16384:
                raise InputError(f"camera '{name}' must be a whole number in [1, 16384], got {v!r}")
        b = self.bit_depth
        if isinstance(b, bool) or not isinstance(b, int | np.integer) or not 8 <= b <= 16:
            raise InputError(f"camera 'bit_depth' must be a whole number in [8, 16], got {b!r}")
        o = tuple(float(v) for v in self.origin_px)
        if len(o) != 2 or not all(math.isfinite(v) for v in o):
            raise InputError(
                f"camera 'origin_px' must be two finite numbers, got {self.origin_px!r}"
            )
        object.__setattr__(self, "origin_px", o)

    @classmethod
    def centered_on(cls, box_width: float, box_height: float, **kwargs) -> Camera:
        """A camera whose image is centred on an MD box of the given size (σ units)."""
        cam = cls(**kwargs)
        s = cam.sigma_cm * cam.px_per_cm
        origin = ((cam.width - box_width * s) / 2, (cam.height - box_height * s) / 2)
        return dataclasses.replace(cam, origin_px=origin)

    @property
    def shape(self) -> tuple[int, int]:
        """Frame (height, width), px."""
        return (int(self.height), int(self.width))

    @property
    def px_per_sigma(self) -> float:
        """Pixels per MD length unit."""
        return self.sigma_cm * self.px_per_cm

    @property
    def radius_px(self) -> float:
        """Disk radius in px (the disk radius is σ)."""
        return self.px_per_sigma

    @property
    def dtype(self) -> np.dtype:
        """dtype of the written frames: uint8 for 8 bits, else uint16."""
        return np.dtype(np.uint8 if self.bit_depth <= 8 else np.uint16)

    @property
    def full_scale(self) -> int:
        """The count of a saturated pixel, 2**bit_depth − 1."""
        return (1 << int(self.bit_depth)) - 1

    def to_px(self, positions_sigma) -> np.ndarray:
        """MD positions (..., 2) in σ → pixel positions (..., 2), x right, y up."""
        p = np.asarray(positions_sigma, dtype=np.float64)
        return p * self.px_per_sigma + np.asarray(self.origin_px)

    def frame_times(self, n_frames: int, t0_s: float = 0.0) -> np.ndarray:
        """Times of ``n_frames`` frames, s: t0 + k / fps."""
        return t0_s + np.arange(int(n_frames), dtype=np.float64) / self.fps

    def md_snapshot_times(self, n_frames: int, units=None, t0_md: float = 0.0) -> np.ndarray:
        """MD times (units σ/c) of the camera's frames, to pass to ``simulate(snapshot_times=)``.

        Frame k is at MD time t0_md + k / (fps · σ/c).
        """
        dt_md = 1.0 / (self.fps * md_scale(units).time_s)
        return t0_md + np.arange(int(n_frames), dtype=np.float64) * dt_md

    def to_counts(self, intensity) -> np.ndarray:
        """Intensity in [0, 1] → integer counts of ``bit_depth`` bits (rounded, clipped)."""
        x = np.clip(np.asarray(intensity, dtype=np.float32), 0.0, 1.0) * np.float32(self.full_scale)
        return np.rint(x).astype(self.dtype)


#: The ``[camera]`` section of a simulate config, from
#: :class:`~granpiv.synth.settings.CameraSettings` (defaults: the paper's Phantom v9.0).
#: ``origin_px`` = [] centres the image on the box.
CAMERA_SCHEMA: dict = as_table(CameraSettings())


def camera_from_config(section=None, box_size=None, units=None) -> Camera:
    """A :class:`Camera` from a config section (see :data:`CAMERA_SCHEMA`).

    Parameters
    ----------
    section : mapping, optional
        The ``[camera]`` table; unknown keys raise ConfigError naming the closest one.
    box_size : (float, float), optional
        The MD box (σ); with ``origin_px`` empty the image is centred on it.
    units : granpiv.md.Units or MDScale, optional
        Gives σ in cm (hence the disk radius in px).
    """
    from granpiv.config import settings_from

    cfg = as_table(settings_from(CameraSettings, dict(section or {}), "camera"))
    origin = cfg.pop("origin_px")
    sc = md_scale(units)
    try:
        if origin:
            return Camera(**cfg, origin_px=tuple(origin), sigma_cm=sc.sigma_cm)
        if box_size is None:
            return Camera(**cfg, sigma_cm=sc.sigma_cm)
        return Camera.centered_on(*box_size, **cfg, sigma_cm=sc.sigma_cm)
    except InputError as exc:
        raise ConfigError(str(exc)) from None
