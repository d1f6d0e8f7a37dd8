"""Mass-weighted PIV on binarized frames (DESIGN section 4)."""

from granpiv._lazy import lazy_exports
from granpiv.piv.energy import field_energy, translational_energy, window_weights
from granpiv.piv.field import VelocityField
from granpiv.piv.grid import Grid, make_grid
from granpiv.piv.passes import piv_pair

__all__ = [
    "Grid",
    "VelocityField",
    "field_energy",
    "make_grid",
    "piv_pair",
    "translational_energy",
    "window_weights",
]


__getattr__, __dir__ = lazy_exports(
    __name__,
    {name: "granpiv.piv.video" for name in ("piv_video", "iter_piv_video", "PIVRun", "PIV_SCHEMA")}
    | {"PIVSettings": "granpiv.piv.settings", "StreamSettings": "granpiv.piv.settings"},
)
