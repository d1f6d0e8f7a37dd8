"""Contact / t0: follow the two clusters frame by frame until they touch (before the PIV).

The first touching frame defines t0; the frame before it gives each cluster's geometry
(phi0, a, b, outline), written to ``/geometry`` by :class:`~.geometry.GeometryStage`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from granpiv.errors import InputError


@dataclass(frozen=True)
class ContactScan:
    """The clusters up to their first contact.

    Attributes
    ----------
    frame : int
        Index of the first touching frame (defines t0).
    gap_px : ndarray of shape (k,), px
        Smallest gap between the clusters in each scanned frame.
    geometry : tuple of two ClusterGeometry
        Left and right cluster in the last frame before contact.
    outlines : tuple of two ndarray of shape (h, w), bool
        Their filled outlines.
    x_contact_px, y_contact_px : float
        Where they first touch, px (y up from the bottom edge).
    particle_area_px, particle_radius_px : float
        One particle's white area and radius, px.
    """

    frame: int
    gap_px: np.ndarray
    geometry: tuple
    outlines: tuple
    x_contact_px: float
    y_contact_px: float
    particle_area_px: float
    particle_radius_px: float


def scan_contact(
    source,
    first: int,
    last: int,
    *,
    settings,
    px_per_cm: float,
    binarize: Callable[[np.ndarray], np.ndarray],
) -> ContactScan:
    """Follow the clusters from frame ``first`` until they touch (before frame ``last``).

    Parameters
    ----------
    source : FrameSource
    first, last : int
        Frame range scanned.
    settings : AnalysisSettings
        Uses ``[contact]`` and ``[geometry] fill_radius_px``.
    px_per_cm : float
    binarize : callable
        frame -> binary frame.

    Raises
    ------
    InputError
        When the clusters touch in the first frame or never touch.
    """
    from granpiv.analysis.geometry import ContactTracker

    c = settings.contact
    prev = binarize(source.read(first))
    tracker = ContactTracker(
        prev,
        smooth_px=c.smooth_px,
        density_threshold=c.density_threshold,
        min_fraction=c.min_cluster_fraction,
        touch_px=c.touch_px,
    )
    step = tracker.first_step
    gaps = [step.gap_px]
    if step.touching:
        raise InputError(
            f"the clusters already touch in the first analysed frame ({first}): start the "
            "analysis earlier (--frames)"
        )
    k = first
    prev_masks = tracker.masks
    prev_where = step.where
    while True:
        k += 1
        if k >= last:
            raise InputError(
                f"the two clusters never touch in frames {first}:{last} (smallest gap "
                f"{min(gaps):.1f} px); analyse a longer range or check [contact] touch_px"
            )
        prev_masks = tracker.masks
        prev_where = step.where or prev_where
        cur = binarize(source.read(k))
        step = tracker.step(cur)
        gaps.append(step.gap_px)
        if step.touching:
            break
        prev = cur
    return _before_contact(
        k, gaps, prev.shape[0], prev_masks, step.where or prev_where, tracker, settings, px_per_cm
    )


def _before_contact(k, gaps, h, masks, where, tracker, settings, px_per_cm) -> ContactScan:
    """The geometry of the clusters in the last frame before contact, and where they meet."""
    from granpiv.analysis.geometry import cluster_geometry

    fill = settings.geometry.fill_radius_px or tracker.particle_radius
    geoms, outlines = [], []
    for side, m in zip(("left", "right"), masks, strict=True):
        g, ol = cluster_geometry(m, side=side, px_per_cm=px_per_cm, fill_radius_px=fill)
        geoms.append(g)
        outlines.append(ol)
    if where:
        xc, yc = where[1] + 0.5, h - where[0] - 0.5
    else:  # between the facing edges of the two clusters
        cols_l = np.flatnonzero(masks[0].any(axis=0))
        cols_r = np.flatnonzero(masks[1].any(axis=0))
        xc = 0.5 * (cols_l[-1] + 1 + cols_r[0])
        yc = 0.5 * (geoms[0].y_cm + geoms[1].y_cm) * px_per_cm
    return ContactScan(
        frame=k,
        gap_px=np.asarray(gaps, dtype=np.float64),
        geometry=tuple(geoms),
        outlines=tuple(outlines),
        x_contact_px=float(xc),
        y_contact_px=float(yc),
        particle_area_px=tracker.particle_area,
        particle_radius_px=tracker.particle_radius,
    )
