"""Find every disk in one grey frame: centre (sub-pixel), radius and a quality score.

Built for the case that matters in the paper's videos: white disks of one size on a dark
plate, packed into dense clusters (area fraction ~0.7) where neighbours touch and the binary
image has no gap between them.  The steps (:func:`detect_disks`):

1. **Levels and background.**  Otsu's level of the lightly smoothed frame separates disks
   from plate; a second binary image, 0.6 of the way from the plate (the median of the
   pixels below Otsu's level) to Otsu's level, adds candidates for dim particles (the ice's
   brightness varies; one near Otsu's level breaks into pieces), only where the first has
   none (that lower level closes the gap between three touching disks).  Before both, a
   binary image by local contrast (LOCAL_FRACTION of the way from the plate to the local
   brightest level): in dense clusters of small blurred disks the interstices are lit above
   Otsu's level and the cluster is one blob; its peaks come first.  The plate's level
   at each disk is the local mean of the clearly dark pixels (a box of ~8 radii), so a
   smooth illumination gradient does not matter.
2. **Radius** (when not given): a rough value, the median height of the distance-transform
   peaks (:func:`estimate_radius`), for the search; the reported radius is then the median
   of the measured radii (the search repeated with it when they differ by more than 5 %).
3. **Candidates**: local maxima of the distance transform of the binary image higher than
   half a radius -- in a touching cluster the transform still peaks once per disk, at its
   centre, because the contact is a point -- thinned by non-maximum suppression at 1.2 radii.
4. **Sub-pixel refinement** (numba, :mod:`granpiv.image._detect_kernels`): each pixel is
   owned by its nearest candidate (a Voronoi partition: for touching equal disks the boundary
   is the common tangent), and each disk's centre is the centroid of its *soft coverage*
   ``clip((I - plate)/(b - plate), 0, 1)`` over its own pixels, b its brightness (fitted
   inside radius − 1.5 px: mean, gradient and radial fall-off).  After the first pass the
   inner part (closer than radius − 1 px) counts as fully covered, so a particle's
   brightness pattern (texture, transparency) does not pull the centroid: only its outline
   does.  Three passes; the radius is √(coverage / π).
5. **Score**: soft intersection-over-union of the coverage with an ideal disk of the measured
   radius (1 = a perfect disk; a speck, a blob of two half-seen disks or a smear score low);
   duplicates (centres closer than half a radius) keep the best score.

Polydisperse disks: each disk's radius is measured from its own area, and its window grows
with it over the passes, so radii within about ±25 % of ``radius_px`` are found and measured;
much smaller disks fall under the candidate height (half a radius) and are missed, much
larger ones may get two candidates more than 1.2 radii apart and be split.  Give the smallest
radius as ``radius_px`` for a wide size range.  Disks cut by the image's edge are measured
from their visible part only (their centres are biased inward).

Coordinates of the result: x right, y **up** from the image's bottom-left corner (DESIGN §2),
px; pixel (row r, column c) of an H-row image covers x in [c, c + 1), y in [H − r − 1, H − r).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from granpiv.errors import InputError
from granpiv.image.threshold import check_frame, threshold_otsu

#: Candidates: distance-transform peaks at least this many radii high.
PEAK_MIN = 0.5
#: Non-maximum suppression distance, radii (touching centres are 2 radii apart).
NMS_RADII = 1.2
#: Refined centres closer than this many radii are one disk (the better score is kept).
DUPLICATE_RADII = 0.5
#: A disk's window reaches this many px beyond its radius (blur + partial pixels).
REACH_PX = 2.5
#: After the first pass, coverage is 1 closer than radius - CORE_PX to the centre.
CORE_PX = 1.0
#: Refinement passes, and how many of the first recompute the pixels' owners.
PASSES = 3
OWNER_PASSES = 2
#: Default lowest score kept (a clean disk scores > 0.9; a speck or a smear < 0.5).
MIN_SCORE = 0.6
#: Measured radii accepted, as a fraction of ``radius_px``.
RADIUS_RANGE = (0.5, 1.6)
#: With the radius estimated, the search is repeated with the median measured radius when
#: that differs from the rough estimate by more than this fraction.
RERUN_REL = 0.05
#: Smoothing before thresholding, px (noise would punch holes in the binary disks).
SMOOTH_PX = 1.0
#: Background: mean of dark pixels in a box of this many radii, sampled every this many px.
BACKGROUND_BOX_RADII = 8
BACKGROUND_STEP = 4
#: Otsu's level from every this-many-th pixel of each axis (the histogram hardly changes).
LEVEL_STEP = 4
#: A second binary image's level, as a fraction of the way from the plate to Otsu's level:
#: the particles' brightness varies (transparency), and a dim one near Otsu's level breaks
#: into pieces with no distance-transform peak.  Its peaks are candidates only where Otsu's
#: have none (:func:`_candidates`).  See docs/twin.md for how 0.6 was chosen.
LOW_LEVEL_FRACTION = 0.6
#: A first binary image, by local contrast: a pixel counts when it is above Otsu's level and
#: LOCAL_FRACTION of the way from the plate to the local top (the brightest of the frame
#: smoothed by LOCAL_SMOOTH_PX within LOCAL_WINDOW_RADII radii).  In a dense, blurred cluster
#: the three disks around an interstice light it well above Otsu's level (~0.6-0.7 of a disk
#: for 7-8 px disks blurred by 1-1.5 px), so at Otsu's level the cluster is one blob with no
#: distance-transform peak per disk; relative to the disks' own brightness the interstices
#: open again, dim disks included.  Its peaks come first (:func:`_candidates`), Otsu's and the
#: low level's fill in.  Chosen on 8 dim, blurred scenes (docs/twin.md); 0.6-0.7 and windows of
#: 0.5-0.7 radii all separate the r = 8 px case.
LOCAL_FRACTION = 0.65
LOCAL_WINDOW_RADII = 0.7
LOCAL_SMOOTH_PX = 1.5


@dataclass(frozen=True)
class Disks:
    """Disks found in one frame (N of them), sorted by x then y.

    Attributes
    ----------
    x_px, y_px : ndarray of shape (N,), px
        Centres, x right and y up from the image's bottom-left corner.
    r_px : ndarray of shape (N,), px
        Radius of each disk, from its measured area.
    score : ndarray of shape (N,)
        Soft intersection-over-union with an ideal disk, in [0, 1].
    radius_px : float
        The radius the search used (given, or estimated from the frame).
    radius_estimated : bool
        True when ``radius_px`` was estimated.
    shape : (int, int)
        (height, width) of the frame.
    """

    x_px: np.ndarray
    y_px: np.ndarray
    r_px: np.ndarray
    score: np.ndarray
    radius_px: float
    radius_estimated: bool
    shape: tuple[int, int]

    def __len__(self) -> int:
        return int(self.x_px.size)

    @property
    def xy_px(self) -> np.ndarray:
        """Centres as an (N, 2) array, px (x right, y up)."""
        return np.column_stack([self.x_px, self.y_px])


def _as_float(frame: np.ndarray) -> np.ndarray:
    if frame.dtype == np.float32:
        return np.ascontiguousarray(frame)
    return np.ascontiguousarray(frame, dtype=np.float32)


def _dt_peaks(dist: np.ndarray, lowest: float) -> np.ndarray:
    """Flat indices of the local maxima (5 × 5) of the distance transform at least ``lowest``
    high (ties kept)."""
    from granpiv.image import _detect_kernels as K

    idx = np.flatnonzero(dist.ravel() >= lowest)
    return idx[K.local_maxima(dist, idx, 2)]


def estimate_radius(binary: np.ndarray, dist: np.ndarray | None = None) -> float:
    """Rough disk radius (px) of a binary frame: the median height of its distance-transform
    peaks (+0.5 px, the pixel-centre offset).

    Every disk, isolated or touching its neighbours at points, has one peak at its centre as
    high as its radius; peaks lower than half the first median (specks, rims) are dropped
    and the median taken again.  Good to a few per cent (the transform's metric is the
    approximate 3 × 3 one); :func:`detect_disks` then reports the median of the measured
    radii.

    Raises
    ------
    InputError
        When the frame holds nothing disk-like.
    """
    import cv2

    if dist is None:
        dist = cv2.distanceTransform(binary.astype(np.uint8), cv2.DIST_L2, 3)
    heights = dist.ravel()[_dt_peaks(dist, 2.0)]
    if heights.size == 0:
        raise InputError("no disks in the frame: nothing brighter than the plate is round")
    heights = heights[heights >= PEAK_MIN * np.median(heights)]
    return float(np.median(heights) + 0.5)


def _levels(smooth: np.ndarray) -> tuple[float, float, float]:
    """(Otsu's level, the dim disks' level, the plate's level) of a smoothed frame, from every
    LEVEL_STEP-th pixel of each axis; the plate is the median of the pixels below Otsu's
    level, the dim disks' level LOW_LEVEL_FRACTION of the way from it to Otsu's."""
    sub = smooth[::LEVEL_STEP, ::LEVEL_STEP]
    otsu = threshold_otsu(sub)
    below = sub[sub < otsu]
    plate = float(np.median(below)) if below.size else otsu
    return otsu, plate + LOW_LEVEL_FRACTION * (otsu - plate), plate


def _local_binary(smooth: np.ndarray, otsu: float, plate: float, r: float) -> np.ndarray:
    """Pixels above Otsu's level and above LOCAL_FRACTION of the way from the plate to the
    local top (see LOCAL_FRACTION) for disks of radius ~``r``; the top is taken on every
    other pixel of each axis (a smooth map; 4x cheaper)."""
    import cv2

    half = cv2.GaussianBlur(smooth[::2, ::2], (0, 0), LOCAL_SMOOTH_PX / 2)
    k = 2 * max(int(round(LOCAL_WINDOW_RADII * r / 2)), 1) + 1
    top = cv2.dilate(half, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    top = cv2.resize(top, (smooth.shape[1], smooth.shape[0]), interpolation=cv2.INTER_LINEAR)
    level = cv2.addWeighted(top, LOCAL_FRACTION, top, 0.0, (1 - LOCAL_FRACTION) * plate)
    return (smooth > level) & (smooth > otsu)


def _background_at(img: np.ndarray, level: float, radius: float, cx, cy) -> np.ndarray:
    """The plate's grey level at each disk: the mean of the clearly dark pixels (below the
    midpoint between the plate's median and ``level``) within ~BACKGROUND_BOX_RADII radii,
    from every BACKGROUND_STEP-th pixel (a smooth illumination needs no more), so it costs
    little whatever the frame size."""
    import cv2

    s = BACKGROUND_STEP
    sub = np.ascontiguousarray(img[::s, ::s], dtype=np.float32)
    below = sub[sub < level]
    if below.size == 0:
        return np.full(np.size(cx), float(img.min()))
    g = float(np.median(below))
    dark = (sub < 0.5 * (g + level)).astype(np.float32)
    k = 2 * int(round(BACKGROUND_BOX_RADII * radius / s / 2)) + 1
    num = cv2.blur(sub * dark, (k, k), borderType=cv2.BORDER_REFLECT)
    den = cv2.blur(dark, (k, k), borderType=cv2.BORDER_REFLECT)
    bg = np.where(den > 1e-3, num / np.maximum(den, 1e-3), g)
    ri = np.clip((np.asarray(cy) / s).astype(np.intp), 0, sub.shape[0] - 1)
    ci = np.clip((np.asarray(cx) / s).astype(np.intp), 0, sub.shape[1] - 1)
    return bg[ri, ci].astype(np.float64)


def _nms(x: np.ndarray, y: np.ndarray, height: np.ndarray, dmin: float) -> np.ndarray:
    """Indices kept by greedy non-maximum suppression (highest first) at distance ``dmin``."""
    from granpiv.image import _detect_kernels as K

    x = np.ascontiguousarray(x, dtype=np.float64)
    y = np.ascontiguousarray(y, dtype=np.float64)
    order = np.argsort(-np.asarray(height, dtype=np.float64), kind="stable")
    return np.flatnonzero(K.nms(x, y, height, float(dmin), order))


def detect_disks(
    frame,
    *,
    radius_px: float | None = None,
    level: float | None = None,
    min_score: float = MIN_SCORE,
    mask: np.ndarray | None = None,
    passes: int = PASSES,
) -> Disks:
    """Centres, radii and scores of the bright disks in one grey frame.

    Parameters
    ----------
    frame : ndarray of shape (H, W)
        Grey image, any numeric dtype; disks bright on a dark plate.
    radius_px : float, optional
        Disk radius, px.  Default: estimated from the frame -- a rough value from the
        distance-transform peaks (:func:`estimate_radius`) for the search, then the median of
        the measured radii (the search repeated with it when the two differ by more than
        RERUN_REL).
    level : float, optional
        Grey level separating disks from the plate (for the candidates), in the frame's
        units.  Default: Otsu's level of the frame smoothed by SMOOTH_PX, with a local-contrast
        level (LOCAL_FRACTION) before it for dense blurred clusters and a lower level
        (LOW_LEVEL_FRACTION) after it for dim disks; a given level is used alone.
    min_score : float
        Lowest score kept, in [0, 1] (see the module docstring).
    mask : ndarray of shape (H, W), bool, optional
        Only disks whose centre lies where ``mask`` is True are kept (a region of interest).
    passes : int
        Refinement passes (≥ 1).

    Returns
    -------
    Disks
        Centres in px with x right and y up from the bottom-left corner.
    """
    import cv2

    arr = check_frame(frame)
    img = arr if arr.dtype in (np.uint8, np.uint16, np.float32) else _as_float(arr)
    img = np.ascontiguousarray(img)
    h, w = img.shape
    if radius_px is not None:
        r = float(radius_px)
        if not (math.isfinite(r) and 1.0 <= r <= min(h, w)):
            raise InputError(f"radius_px must be in [1, {min(h, w)}] px, got {radius_px!r}")
    if not (isinstance(passes, int) and passes >= 1):
        raise InputError(f"passes must be a whole number ≥ 1, got {passes!r}")
    if not 0 <= min_score <= 1:
        raise InputError(f"min_score must be in [0, 1], got {min_score!r}")
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (h, w):
            raise InputError(f"mask has shape {mask.shape}, the frame {(h, w)}")
    smooth = cv2.GaussianBlur(img, (5, 5), SMOOTH_PX, borderType=cv2.BORDER_REFLECT)
    lev, low, plate = _levels(smooth) if level is None else (float(level), None, None)
    dists = [_distance(smooth > lev, mask)]
    r = float(radius_px) if radius_px is not None else estimate_radius(dists[0] > 0, dists[0])
    if low is not None:  # local contrast first; the dim disks' candidates where none are
        dists.insert(0, _distance(_local_binary(smooth, lev, plate, r), mask))
        dists.append(_distance(smooth > low, mask))
    if radius_px is not None:
        found = _search(img, smooth, dists, lev, r, min_score, passes)
        return _as_disks(found, mask, r, False, (h, w))
    for _ in range(2):
        found = _search(img, smooth, dists, lev, r, min_score, passes)
        if found[0].size == 0:
            break
        measured = float(np.median(found[2]))
        rerun = abs(measured / r - 1) > RERUN_REL
        r = measured
        if not rerun:
            break
    return _as_disks(found, mask, r, True, (h, w))


def _distance(binary: np.ndarray, mask) -> np.ndarray:
    """Distance transform (3 × 3 metric) of a binary frame inside ``mask``."""
    import cv2

    if mask is not None:
        binary &= mask
    return cv2.distanceTransform(binary.astype(np.uint8), cv2.DIST_L2, 3)


def _candidates(dists, r: float) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the candidate centres: the distance-transform peaks of the first
    binary image (local contrast), then those of the others (Otsu's, then the lower level)
    where none is within NMS_RADII radii -- a lower level finds dim disks, but closes the gap
    between three touching disks into one blob whose peak lies between them."""
    w = dists[0].shape[1]
    rows, cols, rank = [], [], []
    for i, d in enumerate(dists):
        idx = _dt_peaks(d, PEAK_MIN * r)
        rr, cc = np.divmod(idx, w)
        rows.append(rr)
        cols.append(cc)
        rank.append(d[rr, cc] - i * (d.shape[0] + d.shape[1]))  # every peak of one first
    rows, cols, rank = np.concatenate(rows), np.concatenate(cols), np.concatenate(rank)
    keep = _nms(cols + 0.5, rows + 0.5, rank, NMS_RADII * r)
    return rows[keep], cols[keep]


def _search(img, smooth, dists, lev, r, min_score, passes):
    """(cx, cy, radius, score) of the disks of radius ~``r``, image coordinates (y down);
    ``lev`` separates disks from plate for the plate's level (:func:`_background_at`)."""
    from granpiv.image import _detect_kernels as K

    h, w = img.shape
    rows, cols = _candidates(dists, r)
    if rows.size == 0:
        return tuple(np.zeros(0) for _ in range(4))
    cx = (cols + 0.5).astype(np.float64)
    cy = (rows + 0.5).astype(np.float64)
    rad = np.full(cx.size, r)
    bg = _background_at(smooth, lev, r, cx, cy)
    # every label ever read is -1 or a valid index (later passes read around moved centres)
    owner = np.full((h, w), -1, np.int32)
    owner2 = np.full((h, w), -1, np.int32)
    out = np.zeros((cx.size, 5))
    for p in range(passes):
        if p < OWNER_PASSES:  # later passes move centres by < 0.1 px: the shares still hold
            reach = np.clip(rad, RADIUS_RANGE[0] * r, RADIUS_RANGE[1] * r) + REACH_PX
            K.owners(h, w, cx, cy, reach, owner, owner2)
        K.refine_step(
            img, bg, owner, owner2, cx, cy, rad, reach, CORE_PX, p > 0, p == passes - 1, out
        )
        good = out[:, 2] > 0
        cx = np.where(good, out[:, 0], cx)
        cy = np.where(good, out[:, 1], cy)
        rad = np.where(good, out[:, 2], rad)
    score = out[:, 3]
    ok = (
        (score >= min_score)
        & (rad >= RADIUS_RANGE[0] * r)
        & (rad <= RADIUS_RANGE[1] * r)
        & (cx >= 0)
        & (cx <= w)
        & (cy >= 0)
        & (cy <= h)
    )
    cx, cy, rad, score = cx[ok], cy[ok], rad[ok], score[ok]
    if cx.size > 1:
        keep = np.sort(_nms(cx, cy, score, DUPLICATE_RADII * r))
        cx, cy, rad, score = cx[keep], cy[keep], rad[keep], score[keep]
    return cx, cy, rad, score


def _as_disks(found, mask, r, estimated, shape) -> Disks:
    """The search's disks inside ``mask``, y turned up, sorted by x then y."""
    h, w = shape
    cx, cy, rad, score = found
    if mask is not None and cx.size:
        ci = np.clip(cx.astype(np.intp), 0, w - 1)
        ri = np.clip(cy.astype(np.intp), 0, h - 1)
        inside = mask[ri, ci]
        cx, cy, rad, score = cx[inside], cy[inside], rad[inside], score[inside]
    x_up, y_up = cx, h - cy
    order = np.lexsort((y_up, x_up))
    return Disks(
        x_px=x_up[order],
        y_px=y_up[order],
        r_px=rad[order],
        score=score[order],
        radius_px=float(r),
        radius_estimated=estimated,
        shape=(h, w),
    )


def match_disks(found_xy, true_xy, max_dist: float) -> tuple[np.ndarray, np.ndarray]:
    """Pair found centres with true ones one-to-one (nearest first) within ``max_dist``.

    Parameters
    ----------
    found_xy, true_xy : array_like of shape (M, 2) and (N, 2)
    max_dist : float
        Largest distance of a pair (same units as the centres).

    Returns
    -------
    (i_found, i_true) : two int arrays of equal length
        Matched indices.
    """
    from scipy.spatial import cKDTree

    a = np.asarray(found_xy, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(true_xy, dtype=np.float64).reshape(-1, 2)
    if a.size == 0 or b.size == 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    pairs = cKDTree(a).sparse_distance_matrix(cKDTree(b), max_dist, output_type="ndarray")
    order = np.argsort(pairs["v"], kind="stable")
    used_a = np.zeros(a.shape[0], bool)
    used_b = np.zeros(b.shape[0], bool)
    ia, ib = [], []
    for k in order:
        i, j = int(pairs["i"][k]), int(pairs["j"][k])
        if not used_a[i] and not used_b[j]:
            used_a[i] = used_b[j] = True
            ia.append(i)
            ib.append(j)
    return np.asarray(ia, np.intp), np.asarray(ib, np.intp)
