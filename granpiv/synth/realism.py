"""Realism knobs for synthetic frames: the difficulties the paper names for its real videos.

The paper's dry-ice disks appear white on an anodized-black plate, but "the particles could be
partially transparent and non-uniform in brightness", some had "non-circular shape", and the
quality of the ice varied from day to day.  Each of those is one knob here, separately settable;
all are off in the ``ideal`` preset and on, at modest levels, in the ``paper`` preset.

All intensities are fractions of the camera's full scale (0 = black, 1 = saturated).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Mapping
from typing import Any

from granpiv.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class Realism:
    """How far synthetic frames depart from ideal white-on-black coverage.

    Attributes
    ----------
    brightness : float
        Mean particle brightness (fraction of full scale).
    brightness_spread : float
        Relative standard deviation of the per-particle brightness (fixed for each particle).
    transparent_fraction : float
        Fraction of particles that are partially transparent (the background shows through).
    opacity_min, opacity_max : float
        Opacity of the partially transparent particles is uniform in [opacity_min, opacity_max].
    texture : float
        Relative amplitude of the smooth brightness pattern inside each particle (it turns with
        the particle, so rotation is visible).
    limb : float
        Relative darkening of a particle's edge against its centre.
    outline : float
        Relative amplitude of the outline's departure from a circle (modes 2 to 4); 0.03 moves
        the edge of a 10 px disk by about 0.3 px.
    blur : float
        Standard deviation of the Gaussian optical blur, px.
    noise : float
        Standard deviation of additive sensor (read) noise, fraction of full scale, per frame.
    shot_noise : float
        Standard deviation of signal-dependent noise at full scale (scales as sqrt(intensity)).
    background : float
        Mean background level.
    background_variation : float
        Relative amplitude of the smooth, static background non-uniformity (illumination).
    specks_per_mpx : float
        Number of static bright specks per megapixel of image.
    speck_brightness : float
        Peak brightness of a speck above the background.
    speck_radius : float
        Gaussian radius of a speck, px.
    """

    brightness: float = 1.0
    brightness_spread: float = 0.0
    transparent_fraction: float = 0.0
    opacity_min: float = 0.5
    opacity_max: float = 0.8
    texture: float = 0.0
    limb: float = 0.0
    outline: float = 0.0
    blur: float = 0.0
    noise: float = 0.0
    shot_noise: float = 0.0
    background: float = 0.0
    background_variation: float = 0.0
    specks_per_mpx: float = 0.0
    speck_brightness: float = 0.6
    speck_radius: float = 1.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"realism '{f.name}' must be a finite number, got {v!r}")
            if v < 0:
                raise ConfigError(f"realism '{f.name}' must be >= 0, got {v!r}")
        for name in ("brightness", "transparent_fraction", "background", "speck_brightness"):
            if getattr(self, name) > 1:
                raise ConfigError(f"realism '{name}' must be <= 1, got {getattr(self, name)!r}")
        if not 0 < self.opacity_min <= self.opacity_max <= 1:
            raise ConfigError(
                "realism needs 0 < opacity_min <= opacity_max <= 1, got "
                f"{self.opacity_min!r}, {self.opacity_max!r}"
            )
        if self.outline > 0.2:
            raise ConfigError(
                f"realism 'outline' must be <= 0.2 (a near-circle), got {self.outline}"
            )
        if self.brightness == 0:
            raise ConfigError("realism 'brightness' must be > 0")

    @property
    def is_ideal(self) -> bool:
        """True when frames are plain anti-aliased coverage (every knob off)."""
        return self == IDEAL

    def replace(self, **changes: Any) -> Realism:
        """A copy with some knobs changed (unknown names raise ConfigError)."""
        return dataclasses.replace(self, **_checked_keys(changes))


def _checked_keys(changes: Mapping[str, Any]) -> dict:
    names = [f.name for f in dataclasses.fields(Realism)]
    for k in changes:
        if k not in names:
            close = difflib.get_close_matches(k, names, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise ConfigError(f"unknown realism knob '{k}'{hint}")
    return dict(changes)


IDEAL = Realism()

#: Modest departures from the ideal, chosen to look like the paper's videos (white dry-ice disks
#: on black, 8-bit) while a standard binarization (background subtraction + Otsu) still recovers
#: the white mass within a few per cent.
PAPER = Realism(
    brightness=0.8,
    brightness_spread=0.12,
    transparent_fraction=0.15,
    opacity_min=0.6,
    opacity_max=0.85,
    texture=0.12,
    limb=0.05,
    outline=0.025,
    blur=0.6,
    noise=0.015,
    shot_noise=0.01,
    background=0.07,
    background_variation=0.3,
    specks_per_mpx=30.0,
    speck_brightness=0.5,
    speck_radius=1.0,
)

PRESETS = {"ideal": IDEAL, "paper": PAPER}


def get_realism(realism: Realism | str | Mapping[str, Any] | None = None, **overrides) -> Realism:
    """Resolve a realism spec: None (ideal), a preset name, a Realism, or a mapping.

    A mapping may name a ``preset`` and override single knobs, e.g.
    ``{"preset": "paper", "blur": 0.0}``.  Keyword ``overrides`` are applied last.
    """
    if realism is None:
        base = IDEAL
    elif isinstance(realism, Realism):
        base = realism
    elif isinstance(realism, str):
        if realism not in PRESETS:
            raise ConfigError(
                f"unknown realism preset '{realism}' (choose from {', '.join(PRESETS)})"
            )
        base = PRESETS[realism]
    elif isinstance(realism, Mapping):
        data = dict(realism)
        name = data.pop("preset", "ideal")
        base = get_realism(name).replace(**data)
    else:
        raise ConfigError(f"realism must be a preset name or a Realism, got {realism!r}")
    return base.replace(**overrides) if overrides else base
