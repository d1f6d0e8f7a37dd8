"""Settings of the analysis config sections (see :mod:`granpiv.config`): ``[scale]``,
``[contact]``, ``[energy]``, ``[geometry]``, ``[jamming]``, ``[decay]``, ``[distributions]``
and ``[montage]``.  Each is checked when it is made: types, ranges and the relations between
keys (``fit_tau`` lo < hi, ...)."""

from __future__ import annotations

from dataclasses import dataclass

from granpiv.analysis.jamming import PHI_J
from granpiv.config import SettingError, check_fields, setting


def _ordered_pair(key: str, value: tuple, what: str) -> None:
    if value and not value[0] < value[1]:
        raise SettingError(f"config key '{key}' must be {what} with lo < hi, got {list(value)!r}")


@dataclass(frozen=True)
class ScaleSettings:
    """image scale and frame rate"""

    SECTION = "scale"

    px_per_cm: float = setting(
        0.0,
        "image scale, px/cm; 0 = from --px-per-cm or the video's metadata (granpiv.toml)",
        range="[0, 1e5]",
    )
    fps: float = setting(
        0.0,
        "frames/s; 0 = use the frames' own timestamps; >0 = times are index / fps",
        range="[0, 1e8]",
    )

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class ContactSettings:
    """finding the two clusters and the frame where they first touch"""

    SECTION = "contact"

    smooth_px: int = setting(
        0, "blur width for the dense cluster regions, px (0 = 4 particle radii)", range="[0, 1000]"
    )
    density_threshold: float = setting(
        0.3, "local area fraction above which a pixel is inside a cluster", range="(0, 1)"
    )
    min_cluster_fraction: float = setting(
        0.2, "the smaller cluster must hold this share of the larger's mass", range="(0, 1]"
    )
    touch_px: float = setting(
        0.5,
        "touching when at most this many black px separate the clusters (0.5: none; 1 calls "
        "contact up to a frame early)",
        range="[0, 100]",
    )

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class EnergySettings:
    """E0 and the energy-drop onset"""

    SECTION = "energy"

    plateau_pairs: int = setting(
        10, "E0 = mean E_T of this many last pre-contact pairs (0 = all)", range="[0, 1e6]"
    )
    onset_sigmas: float = setting(
        3.0, "energy-drop onset: E_T below E0 - this many plateau std devs", range="(0, 100]"
    )

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class GeometrySettings:
    """cluster shape from the last frame before contact"""

    SECTION = "geometry"

    fill_radius_px: float = setting(
        0.0,
        "closing radius for the filled outline, px (0 = one particle radius)",
        range="[0, 1000]",
    )
    v0_pairs: int = setting(
        3, "v0 = mass-weighted mean |u| over this many last pre-contact pairs", range="[1, 1e6]"
    )

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class JammingSettings:
    """jammed share, the front and t_jam; Sigma(tau) and its predictions"""

    SECTION = "jamming"

    velocity_fraction: float = setting(
        0.5,
        "jammed: velocity along the cluster's original direction < this * v0",
        range="(0, 1)",
    )
    jammed_fraction: float = setting(
        0.95, "t_jam: first time the jammed share of the mass reaches this", range="(0, 1]"
    )
    fit_tau: tuple = setting(
        (0.2, 0.8),
        "Sigma(tau) power-law fit range [lo, hi] in tau = t / t_jam. Below 0.2 only a few "
        "particles have met (Sigma is flat, paper Fig. 4a); above 0.8 the front nears the "
        "clusters' rear and Sigma bends over",
        lengths=(2,),
        items="(0, 1e6]",
    )
    phi_j: float = setting(PHI_J, "jamming area fraction, pi / sqrt(12)", range="(0, 1)")
    density_exponents: tuple = setting(
        (1.0, 1.5),
        "exponents of (phi_J / (phi_J - phi0)) in the prediction: 1 as printed in the paper, "
        "3/2 as derived (DESIGN section 6)",
        lengths=tuple(range(1, 9)),
        items="[0, 10]",
    )
    t_jam: str = setting(
        "share",
        "t_jam's definition: 'share' = the jammed share of the mass reaches jammed_fraction; "
        "'front' = the paper's, the jamming front has swept each cluster to its rear edge "
        "(both are stored)",
        choices=("share", "front"),
    )

    def __post_init__(self) -> None:
        check_fields(self)
        _ordered_pair("jamming.fit_tau", self.fit_tau, "[lo, hi]")


@dataclass(frozen=True)
class DecaySettings:
    """the late power-law decay of E_T / E0"""

    SECTION = "decay"

    fit_range: tuple = setting(
        (),
        "[lo, hi] of t - t_jam in s for gamma; [] = from max(t_jam, 3 frames) to the last pair",
        lengths=(0, 2),
        items="(0, 1e6]",
    )

    def __post_init__(self) -> None:
        check_fields(self)
        _ordered_pair("decay.fit_range", self.fit_range, "[] or [lo, hi] (s after t_jam)")


@dataclass(frozen=True)
class DistributionsSettings:
    """velocity distributions P(v) and their tails"""

    SECTION = "distributions"

    times: tuple = setting(
        (),
        "s from t0; [] = last pair before contact, 0.5 s and 9.0 s (nearest existing pairs)",
        lengths=tuple(range(0, 101)),
        items="[-1e6, 1e6]",
    )
    bins: int = setting(
        120, "histogram bins over [-v_max, v_max] (0.05 v0 wide by default)", range="[1, 1e5]"
    )
    v_max: float = setting(3.0, "histogram range, in units of v0", range="(0, 1000]")
    tail_min: float = setting(
        0.1, "tails: |v| / v0 >= this (and above the one-particle floor)", range="[0, 1000]"
    )
    particle_area_px: float = setting(
        0.0, "one particle's white area, px (0 = median blob area before contact)", range="[0, 1e8]"
    )

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class MontageSettings:
    """frames kept for the |v|/v0 montage plot"""

    SECTION = "montage"

    panels: int = setting(
        8, "frames in the |v|/v0 montage (half before t_jam, half after)", range="[1, 100]"
    )

    def __post_init__(self) -> None:
        check_fields(self)


def _sections() -> dict[str, type]:
    from granpiv.image.settings import BinarizeSettings, RoiSettings
    from granpiv.piv.settings import PIVSettings, StreamSettings

    return {
        "scale": ScaleSettings,
        "binarize": BinarizeSettings,
        "roi": RoiSettings,
        "piv": PIVSettings,
        "pipeline": StreamSettings,
        "contact": ContactSettings,
        "energy": EnergySettings,
        "geometry": GeometrySettings,
        "jamming": JammingSettings,
        "decay": DecaySettings,
        "distributions": DistributionsSettings,
        "montage": MontageSettings,
    }


#: the ``granpiv analyze`` configuration: section name -> its settings dataclass, in the order
#: of ``configs/default.toml`` (which is :func:`granpiv.config.render_toml` of this)
SECTIONS: dict[str, type] = _sections()


@dataclass(frozen=True)
class AnalysisSettings:
    """Every section of an analyze configuration, checked (see :data:`SECTIONS`)."""

    scale: ScaleSettings
    binarize: object
    roi: object
    piv: object
    pipeline: object
    contact: ContactSettings
    energy: EnergySettings
    geometry: GeometrySettings
    jamming: JammingSettings
    decay: DecaySettings
    distributions: DistributionsSettings
    montage: MontageSettings

    @classmethod
    def from_config(cls, cfg: dict | None) -> AnalysisSettings:
        """From a config dict (tables by section; missing keys take their defaults)."""
        from granpiv.config import sections_from

        return cls(**sections_from(SECTIONS, cfg))

    def as_config(self) -> dict[str, dict]:
        """The config dict (lists, not tuples: as TOML and JSON have it)."""
        from granpiv.config import as_table

        return {name: as_table(getattr(self, name)) for name in SECTIONS}


#: the comment at the top of configs/default.toml
DEFAULT_TOML_HEADER = """\
granpiv analyze: default configuration.  Every key is optional; a file you pass with -c
overrides only the keys it sets.  Unknown keys and bad values are errors that name the key.
Units: px (image pixels), cm, s.  Positions: x to the right, y up from the image's bottom-left.
Each key's comment gives its valid values: [a, b] includes its ends, (a, b) does not.
Generated from granpiv/analysis/settings.py (and the piv/ and image/ settings):
    python scripts/make_default_config.py > configs/default.toml"""


def default_toml() -> str:
    """The text of ``configs/default.toml``: every key, its default, meaning and range."""
    from granpiv.config import render_toml

    return render_toml(SECTIONS, DEFAULT_TOML_HEADER)
