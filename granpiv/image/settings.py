"""Settings of the ``[binarize]`` and ``[roi]`` config sections (see :mod:`granpiv.config`)."""

from __future__ import annotations

from dataclasses import dataclass

from granpiv.config import SettingError, check_fields, setting
from granpiv.image.background import METHODS as BACKGROUNDS

#: the threshold methods of :func:`granpiv.image.binarize` (defined here, where the setting
#: is, so that binarize's keyword defaults can come from :class:`BinarizeSettings`)
METHODS = ("otsu", "fixed", "triangle", "adaptive")


@dataclass(frozen=True)
class BinarizeSettings:
    """granpiv.image.binarize: particles white (True)"""

    SECTION = "binarize"

    method: str = setting("otsu", "threshold method", choices=METHODS)
    threshold: float = setting(
        0.0, 'grey level for method = "fixed" (ignored otherwise)', range="[0, 65535]"
    )
    block_size: int = setting(
        51, "adaptive: odd local-mean kernel, px (larger than a particle)", range="[3, 4095]"
    )
    offset: float = setting(
        -1.0,
        "adaptive: offset in grey units; negative = 0.1 of the grey range",
        range="[-65535, 65535]",
    )
    opening_radius: int = setting(0, "morphological opening radius, px (0 = none)", range="[0, 50]")
    fill_holes: bool = setting(
        False,
        "fill dark holes enclosed by white (also fills the gaps between touching disks: "
        "+6-10 % mass in dense clusters)",
    )
    max_hole_area: int = setting(
        -1, "with fill_holes: fill only holes up to this area, px (-1 = all)", range="[-1, 1e8]"
    )
    min_area: int = setting(
        0, "drop white blobs smaller than this, px (0 = keep all)", range="[0, 1e8]"
    )
    background: str = setting(
        "none", "subtract a background frame first", choices=("none", *BACKGROUNDS)
    )
    background_frames: int = setting(25, "sampled frames for the background", range="[1, 10000]")
    level_frames: int = setting(
        9,
        "one threshold for the whole video: median of the levels of this many sampled frames",
        range="[1, 10000]",
    )
    invert: bool = setting(
        False, "dark particles on a bright plate: invert the grey levels first (--invert)"
    )

    def __post_init__(self) -> None:
        check_fields(self)
        if self.block_size % 2 == 0:
            raise SettingError(
                f"config key 'binarize.block_size' must be odd, got {self.block_size!r}"
            )


@dataclass(frozen=True)
class RoiSettings:
    """region of interest: pixels outside are background (one shape at most)"""

    SECTION = "roi"

    rectangle: tuple = setting(
        (),
        "[x0, y0, x1, y1] px, x from the left, y up from the bottom edge",
        lengths=(0, 4),
        items="[-1e6, 1e6]",
    )
    circle: tuple = setting((), "[x, y, radius] px", lengths=(0, 3), items="[-1e6, 1e6]")
    polygon: tuple = setting((), "[[x, y], ...] px, three vertices or more")

    def __post_init__(self) -> None:
        from granpiv.image.roi import roi_from_config

        check_fields(self)
        object.__setattr__(self, "polygon", tuple(tuple(p) for p in self.polygon))
        roi_from_config({k: v for k, v in self.__dict__.items() if v})  # one valid shape
