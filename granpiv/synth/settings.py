"""Settings of the ``[camera]`` table of a simulate config (see :mod:`granpiv.config`).

``[realism]`` is :class:`granpiv.synth.realism.Realism` itself (a frozen, checked dataclass).
"""

from __future__ import annotations

from dataclasses import dataclass

from granpiv.config import check_fields, setting


@dataclass(frozen=True)
class CameraSettings:
    """the filming camera (defaults: the paper's Phantom v9.0)"""

    SECTION = "camera"

    px_per_cm: float = setting(12.5, "image scale, px/cm", range="(0, 1e5]")
    width: int = setting(1200, "image width, px", range="[1, 16384]")
    height: int = setting(1200, "image height, px", range="[1, 16384]")
    fps: float = setting(100.0, "frames per second", range="(0, 1e8]")
    bit_depth: int = setting(8, "bits per pixel", range="[8, 16]")
    exposure_s: float = setting(5e-4, "exposure time, s (motion blur)", range="(0, 10]")
    origin_px: tuple = setting(
        (),
        "[x, y] px of the box origin in the image; [] = centre the image on the box",
        lengths=(0, 2),
        items="[-1e9, 1e9]",
    )

    def __post_init__(self) -> None:
        check_fields(self)
