"""Mass-weighted PIV on binarized frames (DESIGN section 4)."""

from granpiv.piv.field import VelocityField

__all__ = ["VelocityField"]
