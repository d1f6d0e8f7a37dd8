"""The two clusters in binary frames: segmentation, contact detection, geometry.

Pixel conventions follow DESIGN section 2: arrays are row-major with row 0 at
the top; physical positions use x to the right and y up from the bottom-left,
with the pixel (r, c) of an H-row image centred at ``x = c + 0.5``,
``y = H - r - 0.5``.

How the clusters are found.  In the first frame, particles are blurred over a
couple of particle diameters and thresholded on local area fraction: the two
largest dense regions are the clusters (sparse gas is ignored).  Every
particle blob (8-connected white component) takes the cluster of the dense
region it lies in.  In the following frames each blob inherits the cluster of
the previous frame's cluster pixels it overlaps once they are shifted by that
cluster's last displacement; this needs a displacement per frame smaller than
a particle, which is true for the paper's videos (about 4 px per frame for
10-px particles).  The clusters *touch* in the first frame where one blob
overlaps both clusters (particles of the two clusters merged into one blob) or
the smallest distance between their white pixels is at most ``touch_px``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granpiv.analysis import _image_ops as ops
from granpiv.analysis.settings import ContactSettings
from granpiv.errors import InputError


def particle_area_px(binary: np.ndarray) -> float:
    """Median area of the white blobs of a binary frame (px), a particle's area.

    Close-packed particles that touch merge into larger blobs; the median is
    dominated by single particles as long as most are separate.
    """
    _, n, stats = ops.label8(binary, stats=True)
    return _median_area(stats, n)


def _median_area(stats: np.ndarray, n: int) -> float:
    """:func:`particle_area_px` from the statistics of :func:`~._image_ops.label8`."""
    if n == 0:
        raise InputError("the frame has no white pixels: check the binarization")
    areas = stats[1:, 4].astype(np.int64)  # cv2.CC_STAT_AREA
    areas = areas[areas >= 4]  # single-pixel specks are noise, not particles
    if areas.size == 0:
        raise InputError("the frame has no particle-sized white blobs")
    return float(np.median(areas))


def _cluster_regions(
    binary: np.ndarray, smooth_px: int, density_threshold: float, min_fraction: float
) -> list[tuple[tuple[int, int, int, int], np.ndarray]]:
    """The two densest large regions, left one first: each as its box (rows ``r0:r1``,
    columns ``c0:c1``) and the region's pixels in that box."""
    b = np.asarray(binary, dtype=bool)
    dens = ops.box_fraction(b, max(3, int(smooth_px)))
    lab, n, stats = ops.label8(dens > density_threshold, stats=True)
    if n < 2:
        raise InputError(
            f"found {n} dense cluster region(s) in the first frame, expected two separate "
            "clusters: start the analysis before the collision (--frames) or check "
            "[contact] density_threshold"
        )
    # white pixels per region (whole numbers: what summing the 0/1 frame gives)
    mass = np.bincount(lab[b], minlength=n + 1)[1:].astype(np.float64)
    order = np.argsort(mass)[::-1]
    first, second = order[0] + 1, order[1] + 1
    if mass[order[1]] < min_fraction * mass[order[0]]:
        raise InputError(
            "only one cluster found in the first frame (the second-largest dense region holds "
            f"{mass[order[1]] / mass[order[0]]:.0%} of the largest's mass): start before the "
            "collision (--frames)"
        )
    regions, cx = [], []
    for k in (first, second):
        c0, r0, w, h = (int(v) for v in stats[k, :4])
        inside = lab[r0 : r0 + h, c0 : c0 + w] == k
        # the column sum of its white pixels: a whole number, exact however it is summed
        cols = np.count_nonzero(inside & b[r0 : r0 + h, c0 : c0 + w], axis=0)
        moment = int(np.dot(np.arange(c0, c0 + w, dtype=np.int64), cols))
        cx.append(float(np.float64(moment) / mass[k - 1]))
        regions.append(((r0, r0 + h, c0, c0 + w), inside))
    return regions if cx[0] <= cx[1] else regions[::-1]


def _shifted_window(mask: np.ndarray, dr: int, dc: int, window: tuple) -> np.ndarray:
    """Rows ``r0:r1``, columns ``c0:c1`` (``window``) of ``mask`` moved by (dr, dc) pixels
    with zero fill (no wrap-around)."""
    r0, r1, c0, c1 = window
    h, w = mask.shape
    out = np.zeros((r1 - r0, c1 - c0), dtype=mask.dtype)
    # source rows/columns that land in the window, and where they land
    sr0, sr1 = max(r0 - dr, 0), min(r1 - dr, h)
    sc0, sc1 = max(c0 - dc, 0), min(c1 - dc, w)
    if sr1 > sr0 and sc1 > sc0:
        out[sr0 + dr - r0 : sr1 + dr - r0, sc0 + dc - c0 : sc1 + dc - c0] = mask[sr0:sr1, sc0:sc1]
    return out


def _bbox(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    return int(rows[0]), int(rows[-1]), int(cols[0]), int(cols[-1])


def white_gap(
    a: np.ndarray, b: np.ndarray, *, max_px: float, boxes: tuple | None = None
) -> tuple[float, tuple]:
    """Smallest distance between the white pixels of two masks, minus one pixel.

    Two pixels side by side give 0 (they touch); one black pixel between them
    gives 1.  Distances above ``max_px`` are reported as a lower bound (the
    boxes' separation), which is all contact detection needs.

    Parameters
    ----------
    boxes : (box of a, box of b), optional
        Their bounding boxes (first row, last row, first column, last column; None if
        empty), when known.

    Returns
    -------
    gap : float, px
    where : tuple (row, col) or ()
        The midpoint (image rows/columns, float) of the closest pair, when found.
    """
    ba, bb = boxes if boxes is not None else (_bbox(a), _bbox(b))
    if ba is None or bb is None:
        return float("inf"), ()
    m = int(np.ceil(max_px)) + 2
    r0 = max(ba[0], bb[0]) - m
    r1 = min(ba[1], bb[1]) + m
    c0 = max(ba[2], bb[2]) - m
    c1 = min(ba[3], bb[3]) + m
    dr = max(0, max(ba[0], bb[0]) - min(ba[1], bb[1]))
    dc = max(0, max(ba[2], bb[2]) - min(ba[3], bb[3]))
    box = float(np.hypot(dr, dc)) - 1.0
    if r1 < r0 or c1 < c0 or box > max_px + 1:
        return box, ()
    h, w = a.shape
    r0, c0 = max(r0, 0), max(c0, 0)
    r1, c1 = min(r1, h - 1), min(c1, w - 1)
    ca = a[r0 : r1 + 1, c0 : c1 + 1]
    cb = b[r0 : r1 + 1, c0 : c1 + 1]
    if not ca.any() or not cb.any():
        return max(box, float(m)), ()
    d2, (rb, cbb), (ra, caa) = ops.nearest_pair(ca, cb)
    mid = (r0 + (ra + rb) / 2.0, c0 + (caa + cbb) / 2.0)
    return float(np.sqrt(np.float64(d2))) - 1.0, mid


@dataclass
class ContactStep:
    """What :class:`ContactTracker` saw in one frame.

    Attributes
    ----------
    gap_px : float
        Smallest white-to-white gap between the clusters (px); 0 or less when touching.
    touching : bool
    where : tuple
        (row, col) image position of the closest approach, if found.
    """

    gap_px: float
    touching: bool
    where: tuple
    spanning: bool = False


class ContactTracker:
    """Follows the two clusters from frame to frame until they touch.

    Parameters
    ----------
    first : ndarray of shape (h, w), bool
        The first binary frame; the clusters must be apart in it.
    smooth_px : int
        Blur width for finding the dense regions (0: two particle diameters).
    density_threshold : float
        Local area fraction above which a region is part of a cluster.
    min_fraction : float
        The smaller cluster must hold at least this share of the larger's mass.
    touch_px : float
        The clusters touch when their white pixels come this close (px of black between).
    """

    def __init__(
        self,
        first: np.ndarray,
        *,
        smooth_px: int = ContactSettings.smooth_px,
        density_threshold: float = ContactSettings.density_threshold,
        min_fraction: float = ContactSettings.min_cluster_fraction,
        touch_px: float = ContactSettings.touch_px,
    ) -> None:
        first = np.asarray(first, dtype=bool)
        if first.ndim != 2:
            raise InputError(f"a binary frame must be 2-D, got shape {first.shape}")
        lab, n, stats = ops.label8(first, stats=True)
        self.particle_area = _median_area(stats, n)
        self.particle_radius = float(np.sqrt(self.particle_area / np.pi))
        if smooth_px <= 0:
            smooth_px = int(round(4 * self.particle_radius)) | 1
        regions = _cluster_regions(first, smooth_px, density_threshold, min_fraction)
        cnt1, cnt2 = (
            np.bincount(lab[r0:r1, c0:c1][inside], minlength=n + 1)
            for (r0, r1, c0, c1), inside in regions
        )
        self.touch_px = float(touch_px)
        # only the blobs that overlap a region join a cluster: assign within their box
        box = _blobs_box(stats, (cnt1 > 0) | (cnt2 > 0), first.shape)
        sub = lab[box[0] : box[1], box[2] : box[3]]
        self._assign(sub, cnt1, cnt2, window=(first.shape, box))
        self.displacement = [(0, 0), (0, 0)]
        self.first_step = self._measure()

    def _assign(
        self, lab: np.ndarray, cnt1: np.ndarray, cnt2: np.ndarray, window: tuple | None = None
    ) -> bool:
        """Each blob of ``lab`` (the labels of ``window``: rows ``r0:r1``, columns ``c0:c1``,
        default the whole frame) to the cluster it overlaps most; the masks, boxes and
        centroids of both; True when a blob overlaps both substantially."""
        comp = np.zeros(cnt1.size, dtype=np.int8)
        comp[(cnt1 > cnt2) & (cnt1 > 0)] = 1
        comp[(cnt2 >= cnt1) & (cnt2 > 0)] = 2
        comp[0] = 0
        # a blob overlapping both predicted clusters substantially: they merged
        both = np.minimum(cnt1, cnt2) >= max(2.0, 0.05 * self.particle_area)
        both[0] = False
        pix = comp[lab]
        shape, (r0, r1, c0, c1) = window or (lab.shape, (0, lab.shape[0], 0, lab.shape[1]))
        self.masks, self._boxes, self._centroids = [], [], []
        for k in (1, 2):
            part = pix == k
            m = np.zeros(shape, dtype=bool)
            m[r0:r1, c0:c1] = part
            self.masks.append(m)
            box = _bbox(part)
            self._boxes.append(
                None if box is None else (box[0] + r0, box[1] + r0, box[2] + c0, box[3] + c0)
            )
            self._centroids.append(_centroid(part, box, r0, c0))
        return bool(both.any())

    def _measure(self, spanning: bool = False) -> ContactStep:
        if spanning:  # the blobs merged: the split into clusters is no longer reliable
            return ContactStep(gap_px=0.0, touching=True, where=(), spanning=True)
        gap, where = white_gap(
            self.masks[0], self.masks[1], max_px=self.touch_px + 4, boxes=tuple(self._boxes)
        )
        return ContactStep(gap_px=gap, touching=gap <= self.touch_px, where=where)

    def _crop_box(self, shape) -> tuple[int, int, int, int]:
        """Rows/columns around both clusters, wide enough for a frame's motion."""
        boxes = [b for b in self._boxes if b is not None]
        if not boxes:
            return 0, shape[0], 0, shape[1]
        dmax = max(max(abs(d[0]), abs(d[1])) for d in self.displacement)
        m = int(np.ceil(4 * self.particle_radius)) + 2 * dmax + 4
        r0 = max(min(b[0] for b in boxes) - m, 0)
        r1 = min(max(b[1] for b in boxes) + m + 1, shape[0])
        c0 = max(min(b[2] for b in boxes) - m, 0)
        c1 = min(max(b[3] for b in boxes) + m + 1, shape[1])
        return r0, r1, c0, c1

    def centroids(self) -> list[tuple[float, float]]:
        """(row, col) centroid of each cluster's white pixels, left cluster first."""
        return list(self._centroids)

    def step(self, binary: np.ndarray) -> ContactStep:
        """Advance to the next binary frame and report the gap.

        Only a window around the clusters (grown by two particle diameters and the last
        displacement) is labelled: blobs far from both clusters are gas either way.
        """
        binary = np.asarray(binary, dtype=bool)
        before = self.centroids()
        window = self._crop_box(binary.shape)
        r0, r1, c0, c1 = window
        pred = [
            _shifted_window(m, *d, window)
            for m, d in zip(self.masks, self.displacement, strict=True)
        ]
        lab, n = ops.label8(binary[r0:r1, c0:c1])
        cnt1 = np.bincount(lab[pred[0]], minlength=n + 1)
        cnt2 = np.bincount(lab[pred[1]], minlength=n + 1)
        spanning = self._assign(lab, cnt1, cnt2, window=(binary.shape, window))
        after = self.centroids()
        self.displacement = [
            (int(round(a[0] - b[0])), int(round(a[1] - b[1])))
            if np.isfinite(a[0]) and np.isfinite(b[0])
            else (0, 0)
            for a, b in zip(after, before, strict=True)
        ]
        return self._measure(spanning)


def _blobs_box(stats: np.ndarray, chosen: np.ndarray, shape) -> tuple[int, int, int, int]:
    """Rows ``r0:r1``, columns ``c0:c1`` holding every ``chosen`` blob (label 0, the
    background, never), from :func:`~._image_ops.label8`'s statistics; the whole frame when
    none is chosen."""
    sel = np.flatnonzero(chosen)
    sel = sel[sel > 0]
    if sel.size == 0:
        return 0, shape[0], 0, shape[1]
    left, top, width, height = (stats[sel, j] for j in range(4))
    return int(top.min()), int((top + height).max()), int(left.min()), int((left + width).max())


def _centroid(part: np.ndarray, box, r0: int, c0: int) -> tuple[float, float]:
    """(row, col) mean of the white pixels of ``part`` (whose bounding box is ``box``; ``r0``,
    ``c0`` its offset in the frame), as ``np.nonzero(...)[i].mean()`` gives it: that sums the
    indices in float64, exactly (whole numbers below 2**53), so exact integer sums of the
    rows' and columns' counts weighted by their index, divided by the count, are the same."""
    if box is None:
        return (np.nan, np.nan)
    crop = part[box[0] : box[1] + 1, box[2] : box[3] + 1]
    rows = np.count_nonzero(crop, axis=1)
    cols = np.count_nonzero(crop, axis=0)
    n = int(rows.sum())
    sr = int(np.dot(np.arange(rows.size, dtype=np.int64), rows))
    sc = int(np.dot(np.arange(cols.size, dtype=np.int64), cols))
    return (float(np.float64(sr) / n) + (box[0] + r0), float(np.float64(sc) / n) + (box[2] + c0))


@dataclass(frozen=True)
class ClusterGeometry:
    """Shape of one cluster in the last frame before contact.

    Attributes
    ----------
    side : str
        ``"left"`` or ``"right"``.
    phi0 : float
        Area fraction: white area over the area of the filled outline.
    a_cm, b_cm : float, cm
        Semi-axes along x (the direction of motion) and along y, from the second
        moments of the filled outline (exact for an ellipse: ``a = 2 sqrt(var x)``).
    x_cm, y_cm : float, cm
        Centroid of the white pixels (y up from the bottom edge).
    mass_px : float
        White pixels.
    outline_px : float
        Area of the filled outline, px.
    """

    side: str
    phi0: float
    a_cm: float
    b_cm: float
    x_cm: float
    y_cm: float
    mass_px: float
    outline_px: float


def filled_outline(mask: np.ndarray, radius_px: float) -> np.ndarray:
    """The cluster's filled outline: closing with a disk of ``radius_px``, holes filled."""
    out = np.zeros(np.shape(mask), dtype=bool)
    box = _outline_box(np.asarray(mask, dtype=bool), radius_px)
    if box is not None:
        filled, r0, c0 = box
        out[r0 : r0 + filled.shape[0], c0 : c0 + filled.shape[1]] = filled
    return out


def _outline_box(mask: np.ndarray, radius_px: float) -> tuple[np.ndarray, int, int] | None:
    """:func:`filled_outline` within the box around ``mask`` grown by the disk (nothing
    outside it is filled), and the box's first row and column; None for an empty mask."""
    r = max(1, int(np.ceil(radius_px)))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    disk = xx * xx + yy * yy <= r * r
    bb = _bbox(mask)
    if bb is None:
        return None
    pad = r + 2
    r0, c0 = max(bb[0] - pad, 0), max(bb[2] - pad, 0)
    r1, c1 = min(bb[1] + pad + 1, mask.shape[0]), min(bb[3] + pad + 1, mask.shape[1])
    crop = np.pad(mask[r0:r1, c0:c1], pad)
    return ops.close_and_fill(crop, disk)[pad:-pad, pad:-pad], r0, c0


def _nonzero(mask: np.ndarray, r0: int = 0, c0: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``np.nonzero`` of the part of a big image that holds all its white pixels (``mask``,
    whose first row and column are ``r0``, ``c0``), in the big image's coordinates: the same
    pixels in the same (raster) order, so sums and moments over them round the same."""
    bb = _bbox(mask)
    if bb is None:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    r, c = np.nonzero(mask[bb[0] : bb[1] + 1, bb[2] : bb[3] + 1])
    return r + (bb[0] + r0), c + (bb[2] + c0)


def cluster_geometry(
    mask: np.ndarray, *, side: str, px_per_cm: float, fill_radius_px: float
) -> tuple[ClusterGeometry, np.ndarray]:
    """Area fraction, semi-axes and centroid of one cluster.

    Parameters
    ----------
    mask : ndarray of shape (h, w), bool
        The cluster's white pixels.
    side : str
        Label stored in the result.
    px_per_cm : float
    fill_radius_px : float
        Closing radius that bridges the gaps between neighbouring particles
        (about one particle radius).

    Returns
    -------
    ClusterGeometry, and the outline mask of shape (h, w).
    """
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        raise InputError(f"the {side} cluster has no white pixels")
    filled, r0, c0 = _outline_box(mask, fill_radius_px)
    outline = np.zeros(mask.shape, dtype=bool)
    outline[r0 : r0 + filled.shape[0], c0 : c0 + filled.shape[1]] = filled
    h = mask.shape[0]
    r, c = _nonzero(filled, r0, c0)
    x = c + 0.5
    y = h - r - 0.5
    a_px = 2.0 * float(np.sqrt(x.var() + 1.0 / 12.0))
    b_px = 2.0 * float(np.sqrt(y.var() + 1.0 / 12.0))
    wr, wc = _nonzero(mask)
    geom = ClusterGeometry(
        side=side,
        phi0=float(wr.size / r.size),
        a_cm=a_px / px_per_cm,
        b_cm=b_px / px_per_cm,
        x_cm=float((wc + 0.5).mean()) / px_per_cm,
        y_cm=float((h - wr - 0.5).mean()) / px_per_cm,
        mass_px=float(wr.size),
        outline_px=float(r.size),
    )
    return geom, outline


def window_cluster_labels(
    outlines: list[np.ndarray], x_px: np.ndarray, y_px: np.ndarray, margin_px: float
) -> np.ndarray:
    """Which cluster (1 left, 2 right, 0 none) each PIV window centre belongs to.

    Parameters
    ----------
    outlines : list of two bool arrays (h, w)
        Filled outlines (left, right).
    x_px, y_px : ndarray of shape (nx,), (ny,)
        Window centres (y up from the bottom edge, DESIGN section 2).
    margin_px : float
        Grow each outline by this much first (about half a window), so windows
        straddling the edge still count.
    """
    h, w = outlines[0].shape
    cols = np.clip(np.floor(x_px).astype(int), 0, w - 1)
    rows = np.clip(np.floor(h - y_px).astype(int), 0, h - 1)
    out = np.zeros((y_px.size, x_px.size), dtype=np.int8)
    for k, ol in enumerate(outlines, start=1):
        grown = ops.grow(ol, margin_px)
        sel = grown[np.ix_(rows, cols)]
        out[sel & (out == 0)] = k
    return out
