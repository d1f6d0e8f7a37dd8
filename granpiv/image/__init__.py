"""Binarization, background, morphology and regions of interest (arrays in, arrays out)."""

from granpiv.image.background import estimate_background
from granpiv.image.binarize import METHODS, binarize, threshold_level, white_mass
from granpiv.image.morphology import fill_holes, opening, remove_small
from granpiv.image.roi import Circle, Polygon, Rectangle, roi_from_config, roi_mask
from granpiv.image.threshold import threshold_otsu, threshold_triangle

__all__ = [
    "METHODS",
    "Circle",
    "Polygon",
    "Rectangle",
    "binarize",
    "estimate_background",
    "fill_holes",
    "opening",
    "remove_small",
    "roi_from_config",
    "roi_mask",
    "threshold_level",
    "threshold_otsu",
    "threshold_triangle",
    "white_mass",
]
