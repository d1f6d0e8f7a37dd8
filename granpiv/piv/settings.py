"""Settings of the ``[piv]`` and ``[pipeline]`` config sections (see :mod:`granpiv.config`)."""

from __future__ import annotations

from dataclasses import dataclass

from granpiv.config import check_fields, setting
from granpiv.piv.correlate import ENGINES
from granpiv.piv.validate import MEDIAN_EPS, MEDIAN_THRESHOLD


@dataclass(frozen=True)
class PIVSettings:
    """granpiv.piv.piv_pair options"""

    SECTION = "piv"

    window: int = setting(
        16,
        "interrogation window, px (smaller than a 20-px particle: see docs/measurements.md)",
        range="[4, 512]",
    )
    step: int = setting(8, "grid spacing, px (step < window overlaps windows)", range="[1, 512]")
    max_displacement: float = setting(
        10.0, "largest displacement searched, px per frame", range="(0, 256]"
    )
    engine: str = setting("direct", "coarse-pass correlation", choices=ENGINES)
    downsample: int = setting(4, "coarse-pass reduction factor", range="[1, 64]")
    blur: float = setting(
        1.0, "Gaussian blur of the fine-fit images, px (0 = none)", range="[0, 10]"
    )
    n_iter: int = setting(6, "fine-fit iterations", range="[1, 100]")
    median_threshold: float = setting(
        MEDIAN_THRESHOLD, "normalized median test threshold", range="(0, 1e6]"
    )
    median_eps: float = setting(
        MEDIAN_EPS, "normalized median test noise level, px", range="[0, 1e6]"
    )
    min_peak_ratio: float = setting(
        1.0, "coarse peak ratio below which a vector is invalid (1 = no test)", range="[0, 1e6]"
    )
    body_fit: bool = setting(
        True,
        "windows whose fit matches badly are re-fitted body by body (mass-weighted mean), "
        "and a good match is kept whatever its neighbours",
    )

    def __post_init__(self) -> None:
        check_fields(self)


#: most PIV threads granpiv starts (more than this rarely helps: the kernels are memory-bound)
MAX_JOBS = 256


@dataclass(frozen=True)
class StreamSettings:
    """how the PIV streams through the video"""

    SECTION = "pipeline"

    chunk_pairs: int = setting(
        32,
        "frame pairs per work block (the first pair of a block has no warm start)",
        range="[1, 4096]",
    )
    jobs: int = setting(
        0,
        "PIV threads, 0 = all cores (--jobs overrides; more than the cores is capped, with a note)",
        range=f"[0, {MAX_JOBS}]",
    )

    def __post_init__(self) -> None:
        check_fields(self)
