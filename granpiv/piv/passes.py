"""One frame pair -> one velocity field: coarse correlation, then gradient refinement.

Where the sub-pixel estimate comes from (DESIGN section 4 asks to decide it deliberately):

1. **Mass** comes from the binary frames: a window's mass is its count of white pixels in
   frame a, as in the paper.
2. **Coarse pass**: both frames are reduced ``downsample`` times (area average) and correlated
   over windows twice the final size but at least 64 px (normalized direct or FFT
   correlation, ``engine=``) on a coarser grid (windows ~3/4 of their size apart); a 3-point
   Gaussian peak fit, the normalized median test and replacement give a predictor good to
   about a pixel, robust to large displacements.
3. **Fine pass**: on the full-resolution *soft* images (the grey frame mapped so that the
   background is 0, the binarization level 1/2 and bright particles 1; for boolean inputs the
   binary frame itself), lightly Gaussian-blurred, a symmetric Lucas-Kanade fit with integer
   window offsets (frame a shifted back by half the displacement, frame b forward by the rest)
   solves for the residual displacement (|residual| <= 1/2 px).  The anti-aliased edges of the
   particles carry the sub-pixel information; a fit of the gradient uses all of it, so there is
   no peak locking from a correlation-peak fit.
4. **Validation**: vectors whose fit is singular, whose coarse peak ratio is too low, or that
   fail the normalized median test are re-fitted once from the median of their neighbours,
   and replaced by it (``valid`` False) if they still fail.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

from granpiv.errors import InputError
from granpiv.piv.correlate import correlation_planes, fit_peaks
from granpiv.piv.field import VelocityField
from granpiv.piv.grid import Grid, make_grid
from granpiv.piv.settings import PIVSettings  # the [piv] settings: one definition
from granpiv.piv.validate import MEDIAN_EPS, MEDIAN_THRESHOLD, normalized_median_test
from granpiv.piv.validate import replace_outliers as _replace

#: the coarse pass correlates windows twice the final size but at least this large (px, full
#: resolution): a smaller window over a close-packed lattice of disks (period ~ one diameter)
#: has several near-equal correlation peaks and aliases to a neighbouring lattice site
COARSE_MIN_WINDOW = 64


def _coarse_window(window: int) -> int:
    """Full-resolution size of the coarse pass's windows (px)."""
    return max(2 * int(window), COARSE_MIN_WINDOW)


def _coarse_stride(window: int, step: int) -> int:
    """The coarse pass runs on every k-th grid point in each direction, k such that its
    windows are ~3/4 of their size apart (they still overlap; closer costs more time for the
    same accuracy): k = 3 for 32-px windows on a 16-px grid, 6 for 16 on 8."""
    return max(1, int(round(0.75 * _coarse_window(window) / step)))


#: smallest eigenvalue of the gradient matrix per pixel below which a window's fit is singular
MIN_GRADIENT_EIGEN = 1e-5


def soft_floor(frame: np.ndarray, background=None) -> float:
    """The plate's grey value in a frame: its 1st percentile (every 4th pixel each way), after
    subtracting ``background`` when given."""
    arr = np.asarray(frame)
    sample = arr[::4, ::4]
    if background is None and arr.dtype in (np.uint8, np.uint16):
        hist = np.bincount(sample.ravel(), minlength=256)
        return float(np.searchsorted(np.cumsum(hist), 0.01 * sample.size))
    img = sample.astype(np.float32)
    if background is not None:
        img -= np.asarray(background, dtype=np.float32)[::4, ::4]
    return float(np.percentile(img, 1.0))


def soft_image(
    frame: np.ndarray, level: float, background=None, out=None, floor: float | None = None
) -> np.ndarray:
    """Grey frame -> float32 image with the background at 0, ``level`` at 1/2, bright at 1.

    The background grey value ``floor`` (default: :func:`soft_floor` of this frame) maps to 0;
    pixels above ``2 level - floor`` saturate at 1, so unevenly bright particles look alike
    while their anti-aliased edges keep their sub-pixel profile.  ``background`` (a frame) is
    subtracted first.  8- and 16-bit frames go through a lookup table (one pass).  ``out``
    (float32, the frame's shape), when given, receives the result.
    """
    arr = np.asarray(frame)
    out = _buffer(out, arr.shape)
    lo = soft_floor(arr, background) if floor is None else float(floor)
    span = 2.0 * (float(level) - lo)
    if background is None and arr.dtype in (np.uint8, np.uint16):
        import cv2

        lut = _soft_lut(arr.dtype, level, lo)
        if arr.dtype == np.uint8:
            return cv2.LUT(arr, lut.reshape(1, 256), dst=out)
        return np.take(lut, arr, out=out)
    img = np.subtract(arr, 0.0, out=out, dtype=np.float32, casting="unsafe")
    if background is not None:
        img -= np.asarray(background, dtype=np.float32)
    if not span > 0:
        np.greater(img, level, out=img, dtype=np.float32, casting="unsafe")
        return img
    img -= np.float32(lo)
    img *= np.float32(1.0 / span)
    np.clip(img, 0.0, 1.0, out=img)
    return img


def _buffer(out, shape) -> np.ndarray:
    """``out`` when it is a float32 array of ``shape`` to reuse, else a new one."""
    if out is not None and out.shape == tuple(shape) and out.dtype == np.float32:
        return out
    return np.empty(shape, np.float32)


@dataclass
class PreparedFrame:
    """One frame made ready for PIV (reused by both pairs a frame belongs to in a video).

    Attributes
    ----------
    binary : ndarray of shape (h, w), bool
        Particles True (mass).
    soft : ndarray of shape (h, w), float32
        Background 0, binarization level 1/2, bright particles 1 (see :func:`soft_image`).
    smooth : ndarray of shape (h, w), float32
        ``soft`` blurred (the fine fit takes its derivatives as it goes).
    downsample : int
        Reduction factor of :attr:`coarse`.

    The coarse image (``soft`` reduced ``downsample`` times by area averaging, shape
    (h // f, w // f)) is made on first use: a warm-started pair does not need it.
    """

    binary: np.ndarray
    soft: np.ndarray
    smooth: np.ndarray
    downsample: int = 1
    _coarse: np.ndarray | None = None
    #: the regions (r0, r1, c0, c1) where ``soft`` was computed, each a rectangle of
    #: ``smooth`` plus the blur's halo (zero elsewhere), shape (m, 4); None: the whole frame
    spans: np.ndarray | None = None
    #: the integral image of ``binary`` (``cv2.integral``), when it was made on the way
    integral: np.ndarray | None = None
    #: which ACTIVE_TILE px tiles hold a white pixel (active-region path only)
    tiles: np.ndarray | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.soft.shape

    @property
    def coarse(self) -> np.ndarray:
        if self._coarse is None:
            self._coarse = _reduce(self.soft, self.downsample)
        return self._coarse


def _reduce(soft: np.ndarray, f: int) -> np.ndarray:
    """``soft`` reduced ``f`` times by area averaging (the incomplete last rows/columns cut)."""
    import cv2

    h, w = soft.shape
    hc, wc = h // f, w // f
    if f > 1 and hc > 0 and wc > 0:
        return cv2.resize(soft[: hc * f, : wc * f], (wc, hc), interpolation=cv2.INTER_AREA)
    return soft


def _check_float(name, value, lo, hi, open_lo=False):
    ok = isinstance(value, int | float | np.floating | np.integer) and not isinstance(value, bool)
    ok = ok and np.isfinite(value) and (value > lo if open_lo else value >= lo) and value <= hi
    if not ok:
        bracket = "(" if open_lo else "["
        raise InputError(f"{name} must be a number in {bracket}{lo:g}, {hi:g}], got {value!r}")


def _check_int(name: str, value: Any, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < lo:
        raise InputError(f"{name} must be a whole number >= {lo}, got {value!r}")
    return int(value)


def frame_level(frame, binarize_options: dict | None = None) -> float | None:
    """The global binarization level of a grey frame (None for boolean frames or the
    ``adaptive`` method, which has no single level)."""
    from granpiv.image import threshold_level

    arr = np.asarray(frame)
    opts = dict(binarize_options or {})
    method = opts.get("method", "otsu")
    if arr.dtype == bool or method == "adaptive":
        return None
    return float(
        threshold_level(
            arr, method, threshold=opts.get("threshold"), background=opts.get("background")
        )
    )


def prepare_frame(
    frame,
    settings: PIVSettings | None = None,
    binarize_options: dict | None = None,
    level: float | None = None,
    need_binary: bool = True,
    reuse: PreparedFrame | None = None,
    floor: float | None = None,
    near: PreparedFrame | None = None,
) -> PreparedFrame:
    """Binary, soft, coarse and smoothed images of one frame, as used by :func:`piv_pair`.

    A boolean frame is its own soft image.  A grey frame is binarized with
    :func:`granpiv.image.binarize` (``binarize_options`` passed on) at ``level`` (default: the
    method's level for this frame, :func:`frame_level`) and mapped by :func:`soft_image`
    around that level.  ``need_binary=False`` skips the binary clean-up (frame b of a pair).
    ``reuse``: a prepared frame no longer needed, whose image buffers are overwritten (a video
    loop recycles them: fresh 6 MB arrays cost their page faults, ~2 ms a 1200 x 1200 frame).
    ``floor``: the plate's grey value for :func:`soft_image` (default: this frame's).

    With ``level`` and ``floor`` given (a video), an 8/16-bit frame without a background frame
    gets its soft and smoothed images only near white pixels, of this frame and of ``near``
    (frame a, when this is frame b of a pair), and zero elsewhere: :func:`_prepare_active`.
    """
    import cv2

    from granpiv.image import binarize, roi_mask

    st = settings or PIVSettings()
    arr = np.asarray(frame)
    if arr.ndim != 2:
        raise InputError(f"frames must be 2-D grey or boolean images, got shape {arr.shape}")
    opts = dict(binarize_options or {})
    roi = opts.get("roi")
    if arr.dtype == bool:
        binary = arr & roi_mask(roi, arr.shape) if roi is not None else arr
        soft = binary.astype(np.float32)
    elif opts.get("method", "otsu") == "adaptive":
        binary = binarize(arr, **opts)
        soft = binary.astype(np.float32)
    elif (
        arr.dtype in (np.uint8, np.uint16)
        and opts.get("background") is None
        and st.blur > 0
        and level is not None
        and floor is not None
    ):
        return _prepare_active(arr, st, opts, level, floor, need_binary, reuse, near)
    else:
        if level is None:
            level = frame_level(arr, opts)
        bg = opts.get("background")
        out = reuse.soft if reuse is not None else None
        soft = soft_image(arr, level, bg, out=out, floor=floor)
        if roi is not None:
            soft *= roi_mask(roi, arr.shape)
        if need_binary:
            raw = soft > 0.5
            keys = ("opening_radius", "fill_holes", "max_hole_area", "min_area")
            clean = {k: opts[k] for k in keys if k in opts}
            binary = binarize(raw, **clean)
        else:
            binary = np.zeros(arr.shape, bool)
    if st.blur > 0:
        k = 2 * int(math.ceil(3 * st.blur)) + 1
        smooth = _buffer(reuse.smooth if reuse is not None else None, arr.shape)
        if smooth is soft:  # the recycled frame had no blur
            smooth = np.empty_like(soft)
        cv2.GaussianBlur(soft, (k, k), st.blur, dst=smooth, borderType=cv2.BORDER_CONSTANT)
    else:
        smooth = soft
    return PreparedFrame(binary, soft, smooth, st.downsample)


#: tile size (px) of the active-region bookkeeping of :func:`_prepare_active`
ACTIVE_TILE = 32


def _white_tiles(integ: np.ndarray) -> np.ndarray:
    """Which :data:`ACTIVE_TILE` px tiles hold a white pixel, from the integral image of the
    white pixels; bool, shape (ceil(h / tile), ceil(w / tile))."""
    h, w = integ.shape[0] - 1, integ.shape[1] - 1
    t = ACTIVE_TILE
    rows = np.minimum(np.arange(-(-h // t) + 1) * t, h)
    cols = np.minimum(np.arange(-(-w // t) + 1) * t, w)
    c = integ[np.ix_(rows, cols)]
    return (c[1:, 1:] - c[:-1, 1:] - c[1:, :-1] + c[:-1, :-1]) > 0


def _active_spans(tiles: np.ndarray, shape: tuple[int, int], radius: int) -> np.ndarray:
    """Columns ``[c0, c1)`` within ``radius`` px (rounded up to whole tiles) of a white tile,
    one span per row of tiles, shape (rows of tiles, 2), int64 (``c0 == c1``: nothing there)."""
    import cv2

    t = ACTIVE_TILE
    cols = np.minimum(np.arange(tiles.shape[1] + 1) * t, shape[1])
    k = -(-int(radius) // t)
    if k > 0 and tiles.any():
        kernel = np.ones((2 * k + 1, 2 * k + 1), np.uint8)
        tiles = cv2.dilate(tiles.view(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT) > 0
    spans = np.zeros((tiles.shape[0], 2), np.int64)
    for i in np.flatnonzero(tiles.any(axis=1)):
        on = np.flatnonzero(tiles[i])
        spans[i] = cols[on[0]], cols[on[-1] + 1]
    return spans


def _rectangles(spans: np.ndarray, h: int, slack: float = 1.3) -> list[tuple[int, int, int, int]]:
    """Consecutive rows of tiles merged into rectangles (r0, r1, c0, c1) spanning the union of
    their columns while that adds at most ``slack`` - 1 of area (fewer, larger filter calls).
    Every span lies inside one rectangle."""
    t = ACTIVE_TILE
    out = []
    i, n = 0, spans.shape[0]
    while i < n:
        if spans[i, 1] <= spans[i, 0]:
            i += 1
            continue
        j, c0, c1, area = i + 1, spans[i, 0], spans[i, 1], spans[i, 1] - spans[i, 0]
        while j < n and spans[j, 1] > spans[j, 0]:
            u0, u1 = min(c0, spans[j, 0]), max(c1, spans[j, 1])
            a = area + spans[j, 1] - spans[j, 0]
            if (u1 - u0) * (j + 1 - i) > slack * a:
                break
            c0, c1, area, j = u0, u1, a, j + 1
        out.append((i * t, min(j * t, h), int(c0), int(c1)))
        i = j
    return out


def _cleans(opts: dict) -> bool:
    """Whether the binarization options ask for any clean-up of the thresholded frame."""
    return bool(opts.get("opening_radius") or opts.get("fill_holes") or opts.get("min_area"))


_SCRATCH = threading.local()


def _scratch(shape: tuple[int, int]) -> np.ndarray:
    """A float32 work image of ``shape`` for this thread (kept between calls)."""
    buf = getattr(_SCRATCH, "buf", None)
    if buf is None or buf.shape != shape:
        buf = _SCRATCH.buf = np.empty(shape, np.float32)
    return buf


def _soft_lut(dtype, level: float, floor: float) -> np.ndarray:
    """The lookup table of :func:`soft_image` for 8- or 16-bit frames (float32)."""
    levels = np.arange(256 if dtype == np.uint8 else 65536, dtype=np.float32)
    span = 2.0 * (float(level) - float(floor))
    if span > 0:
        return np.clip((levels - np.float32(floor)) * np.float32(1.0 / span), 0.0, 1.0)
    return (levels > level).astype(np.float32)


def _prepare_active(arr, st, opts, level, floor, need_binary, reuse, near) -> PreparedFrame:
    """:func:`prepare_frame` for 8/16-bit frames at a known level and floor, computing the soft
    and smoothed images only near white pixels of this frame and of ``near`` (zero elsewhere):
    in a frame of two clusters on a dark plate that is a few tenths of it.

    The radius covers everything a fit of a window with mass reads: the window, the largest
    displacement, the blur and the derivative; with frame a's particles in frame b's region
    too, the fields equal those of full frames even where a particle dims below the level in
    frame b.  (The coarse correlation, run only on cold pairs, also sees zeros far from any
    particle, where full frames have the plate's noise: ``peak_ratio`` may differ there.)
    """
    import cv2

    from granpiv.image import binarize, roi_mask

    h, w = arr.shape
    arr = np.ascontiguousarray(arr)  # (bottom-up .cine frames are views with negative strides)
    roi = opts.get("roi")
    if arr.dtype == np.uint8:  # x > level; OpenCV compares with floor(level) for 8-bit data
        white = cv2.threshold(arr, float(level), 1, cv2.THRESH_BINARY)[1].view(bool)
    else:
        white = arr > level
    if roi is not None:
        roi = roi_mask(roi, arr.shape)
        white &= roi
    kr = int(math.ceil(3 * st.blur))
    radius = st.window + 2 * int(math.ceil(st.max_displacement)) + kr + 4
    integ = cv2.integral(white.view(np.uint8), sdepth=cv2.CV_32S)
    tiles = _white_tiles(integ)
    near_tiles = tiles
    if near is not None and near.tiles is not None and near.tiles.shape == tiles.shape:
        near_tiles = tiles | near.tiles  # frame b of a pair is read around frame a's particles
    rects = _rectangles(_active_spans(near_tiles, (h, w), radius), h)
    # each rectangle with a halo of the blur's radius: the soft image is computed there
    halo = np.array(
        [
            (max(r0 - kr, 0), min(r1 + kr, h), max(c0 - kr, 0), min(c1 + kr, w))
            for r0, r1, c0, c1 in rects
        ],
        dtype=np.int64,
    ).reshape(-1, 4)
    if reuse is not None and reuse.soft.shape == (h, w) and reuse.smooth is not reuse.soft:
        soft, smooth = reuse.soft, reuse.smooth
        old = reuse.spans
        if old is None:
            soft.fill(0.0)
            smooth.fill(0.0)
        elif not np.array_equal(old, halo):  # clear what the recycled frame wrote
            for r0, r1, c0, c1 in old:
                soft[r0:r1, c0:c1] = 0.0
                smooth[r0:r1, c0:c1] = 0.0
    else:
        soft = np.zeros((h, w), np.float32)
        smooth = np.zeros((h, w), np.float32)
    lut = _soft_lut(arr.dtype, level, floor)
    for r0, r1, c0, c1 in halo:  # overlapping halos get the same exact values
        if arr.dtype == np.uint8:
            cv2.LUT(arr[r0:r1, c0:c1], lut.reshape(1, 256), dst=soft[r0:r1, c0:c1])
        else:
            np.take(lut, arr[r0:r1, c0:c1], out=soft[r0:r1, c0:c1])
        if roi is not None:
            soft[r0:r1, c0:c1] *= roi[r0:r1, c0:c1]
    k = 2 * kr + 1
    scratch = _scratch((h, w))
    for (r0, r1, c0, c1), (hr0, hr1, hc0, hc1) in zip(rects, halo, strict=True):
        # blurred with zeros beyond the halo (as beyond the image): exact inside the rectangle
        tmp = scratch[: hr1 - hr0, : hc1 - hc0]
        cv2.GaussianBlur(
            soft[hr0:hr1, hc0:hc1], (k, k), st.blur, dst=tmp, borderType=cv2.BORDER_CONSTANT
        )
        smooth[r0:r1, c0:c1] = tmp[r0 - hr0 : r1 - hr0, c0 - hc0 : c1 - hc0]
    binary = white
    if need_binary and _cleans(opts):
        keys = ("opening_radius", "fill_holes", "max_hole_area", "min_area")
        binary = binarize(white, **{k: opts[k] for k in keys if k in opts})
    return PreparedFrame(
        binary,
        soft,
        smooth,
        st.downsample,
        spans=halo,
        integral=integ if binary is white else None,
        tiles=tiles,
    )


def _coarse(pa: PreparedFrame, pb: PreparedFrame, grid: Grid, st: PIVSettings):
    """Predictor on every k-th grid point: (dr, dc) in full-res px, and peak ratios."""
    factor = st.downsample
    if pa.downsample == factor and pb.downsample == factor:
        ca, cb = pa.coarse, pb.coarse
    else:  # frames prepared with other settings
        ca, cb = _reduce(pa.soft, factor), _reduce(pb.soft, factor)
    cwin = max(8, int(round(_coarse_window(grid.window) / factor)))
    radius = int(math.ceil(st.max_displacement / factor))
    k = _coarse_stride(grid.window, grid.step)
    rows = grid.r0[::k] + grid.window / 2.0
    cols = grid.c0[::k] + grid.window / 2.0
    rr = np.round(rows / factor - cwin / 2.0).astype(np.int64)
    cc = np.round(cols / factor - cwin / 2.0).astype(np.int64)
    r0 = np.repeat(rr, len(cc))
    c0 = np.tile(cc, len(rr))
    planes = correlation_planes(ca, cb, r0, c0, cwin, radius, engine=st.engine)
    peaks = fit_peaks(planes)
    shape = (len(rr), len(cc))
    dr = peaks[:, 0].reshape(shape) * factor
    dc = peaks[:, 1].reshape(shape) * factor
    ratio = peaks[:, 3].reshape(shape)
    height = peaks[:, 2].reshape(shape)
    dr[height <= 0] = np.nan
    dc[height <= 0] = np.nan
    ok = normalized_median_test(dc, -dr, threshold=MEDIAN_THRESHOLD, eps=0.5)
    dr, dc = _replace(dr, dc, ~ok, max_radius=3)
    dr = np.nan_to_num(dr)
    dc = np.nan_to_num(dc)
    return dr, dc, ratio


def _to_fine(f: np.ndarray, shape: tuple[int, int], k: int) -> np.ndarray:
    """Bilinear interpolation of a field on every k-th grid point to the full grid."""
    ny, nx = shape
    iy = np.minimum(np.arange(ny) / k, f.shape[0] - 1)
    ix = np.minimum(np.arange(nx) / k, f.shape[1] - 1)
    y0 = np.floor(iy).astype(int)
    x0 = np.floor(ix).astype(int)
    y1 = np.minimum(y0 + 1, f.shape[0] - 1)
    x1 = np.minimum(x0 + 1, f.shape[1] - 1)
    ty = (iy - y0)[:, None]
    tx = (ix - x0)[None, :]
    top = f[y0][:, x0] * (1 - tx) + f[y0][:, x1] * tx
    bot = f[y1][:, x0] * (1 - tx) + f[y1][:, x1] * tx
    return top * (1 - ty) + bot * ty


def _lk(pa: PreparedFrame, pb: PreparedFrame, r0, c0, window, dr, dc, n_iter, margin, step=None):
    """Gradient refinement of the windows with top-left corners (r0, c0), all (n,).

    With a grid step, windows are assembled from shared blocks of ``gcd(window, step)`` px
    (the same numbers, computed ~2x faster for overlapping windows).
    """
    from granpiv.piv import _kernels

    r0 = np.ascontiguousarray(r0, np.int64)
    c0 = np.ascontiguousarray(c0, np.int64)
    dr = np.ascontiguousarray(dr, np.float64)
    dc = np.ascontiguousarray(dc, np.float64)
    out = np.empty((r0.size, 5), np.float64)
    if r0.size == 0:
        return out[:, 0], out[:, 1], out[:, 2], out[:, 4] > 0
    imgs = (pa.smooth, pb.smooth)
    g = math.gcd(int(window), int(step)) if step else 0
    if g >= 8:
        org_r = int(r0[0] % g)
        org_c = int(c0[0] % g)
        _kernels.lk_refine_blocks(
            *imgs, r0, c0, int(window), g, org_r, org_c, dr, dc, int(n_iter), int(margin), out
        )
    else:
        _kernels.lk_refine(*imgs, r0, c0, int(window), dr, dc, int(n_iter), int(margin), out)
    return out[:, 0], out[:, 1], out[:, 2], out[:, 4] > 0


#: a predictor (e.g. the previous pair's field) is accepted when at most this share of the
#: windows with mass fail validation after the fit started from it, beyond the share that
#: fails anyway (``expected_rejected``); otherwise the pair is done from the coarse
#: correlation (a cold start) as without a predictor
WARM_MAX_REJECTED = 0.05


def _fill_predictor(u: np.ndarray, v: np.ndarray, need: np.ndarray):
    """Predictor (u, v) with its NaN windows among ``need`` filled by the median of their
    neighbours (else 0); the other windows are not fitted and may stay NaN."""
    u = np.asarray(u, np.float64)
    v = np.asarray(v, np.float64)
    hole = need & ~(np.isfinite(u) & np.isfinite(v))
    if hole.any():
        u, v = _replace(u, v, hole, max_radius=3)
        hole = need & ~(np.isfinite(u) & np.isfinite(v))
        if hole.any():
            u = np.where(hole, 0.0, u)
            v = np.where(hole, 0.0, v)
    return u, v


def _validate(u, v, lam, ratio, st):
    """Windows whose fit is regular, whose peak ratio passes and that pass the median test."""
    fit_ok = np.isfinite(u) & (np.nan_to_num(lam) >= MIN_GRADIENT_EIGEN)
    valid = fit_ok & (ratio >= st.min_peak_ratio) if ratio is not None else fit_ok
    valid &= normalized_median_test(
        np.where(valid, u, np.nan),
        np.where(valid, v, np.nan),
        threshold=st.median_threshold,
        eps=st.median_eps,
    )
    return valid


def piv_prepared(
    pa: PreparedFrame,
    pb: PreparedFrame,
    settings: PIVSettings,
    predictor: tuple[np.ndarray, np.ndarray] | None = None,
    *,
    stats: dict | None = None,
    expected_rejected: float = 0.0,
) -> VelocityField:
    """:func:`piv_pair` on two prepared frames (see :func:`prepare_frame`).

    Parameters
    ----------
    pa, pb : PreparedFrame
        Frames a and b (frame b needs no binary image).
    settings : PIVSettings
    predictor : (u, v) of ndarrays of shape (ny, nx), px per frame, optional
        A field expected to be close to this pair's, e.g. the previous pair's field of a video
        scaled by the ratio of the time steps (``u`` right, ``v`` up, NaN allowed: filled from
        the neighbours).  The fine fit then starts from it and the coarse correlation is
        skipped, if the result validates: at most :data:`WARM_MAX_REJECTED` more than
        ``expected_rejected`` of the windows with mass fail the checks (they get the usual
        second chance from their neighbours).  Otherwise the pair is done as without a
        predictor.  Ignored when
        ``min_peak_ratio > 1`` (that test needs the coarse correlation).  A field from an
        accepted predictor has ``peak_ratio`` NaN (no correlation was computed).
    stats : dict, optional
        Receives ``"warm"`` (True when the predictor was accepted), ``"rejected"`` (share of
        the windows with mass that failed the first validation of the path taken) and, with a
        predictor, ``"rejected_predictor"`` (that share for the fit from the predictor).
    expected_rejected : float
        The share of windows that fail validation whatever the start (noise, windows at the
        edges of particles), e.g. ``stats["rejected"]`` of the video's last cold pair: a
        predictor is not blamed for them.
    """
    from granpiv.piv.energy import mass_and_weights

    st = settings
    if pa.shape != pb.shape:
        raise InputError(f"frames differ in shape: {pa.shape} and {pb.shape}")
    grid = make_grid(pa.shape, st.window, st.step)
    ny, nx = grid.n
    mass, weight = mass_and_weights(pa.binary, grid, pa.integral)
    has_mass = mass > 0
    n_mass = max(int(has_mass.sum()), 1)
    r0 = np.repeat(grid.r0, nx)
    c0 = np.tile(grid.c0, ny)
    # pixels this close to the border see the blur's and derivative's zero/replicated outside
    margin = int(math.ceil(3 * st.blur)) + 2

    # only windows with mass are fitted: the others get no vector anyway
    sel = np.flatnonzero(has_mass.ravel())

    def fit(dr0, dc0):
        dr, dc, lam, conv = _lk(
            pa, pb, r0[sel], c0[sel], st.window, dr0[sel], dc0[sel], st.n_iter, margin, st.step
        )
        u = np.full(ny * nx, np.nan)
        v = np.full(ny * nx, np.nan)
        lam_all = np.full(ny * nx, np.nan)
        conv_all = np.zeros(ny * nx, bool)
        u[sel] = dc
        v[sel] = -dr
        lam_all[sel] = lam
        conv_all[sel] = conv
        shape = (ny, nx)
        return u.reshape(shape), v.reshape(shape), lam_all.reshape(shape), conv_all.reshape(shape)

    warm = False
    if predictor is not None and st.min_peak_ratio <= 1.0:
        pu, pv = (np.asarray(f) for f in predictor)
        if pu.shape != (ny, nx) or pv.shape != (ny, nx):
            raise InputError(f"predictor must have the grid's shape {(ny, nx)}, got {pu.shape}")
        pu, pv = _fill_predictor(pu, pv, has_mass)
        u, v, lam, conv = fit(-pv.ravel(), pu.ravel())
        ratio = np.full((ny, nx), np.nan)
        # a fit that did not converge from the predictor is not trusted (a uniformly wrong
        # predictor would give a uniformly wrong field that passes the median test)
        valid = _validate(np.where(conv, u, np.nan), v, lam, None, st)
        rejected = float((has_mass & ~valid).sum()) / n_mass
        warm = rejected <= WARM_MAX_REJECTED + max(float(expected_rejected), 0.0)
        if stats is not None:
            stats["rejected_predictor"] = rejected
    if not warm:
        dr_c, dc_c, ratio_c = _coarse(pa, pb, grid, st)
        k = _coarse_stride(grid.window, grid.step)
        dr0 = _to_fine(dr_c, (ny, nx), k).ravel()
        dc0 = _to_fine(dc_c, (ny, nx), k).ravel()
        ratio = ratio_c[np.minimum(np.arange(ny) // k, ratio_c.shape[0] - 1)][
            :, np.minimum(np.arange(nx) // k, ratio_c.shape[1] - 1)
        ]
        u, v, lam, _ = fit(dr0, dc0)
        valid = _validate(u, v, lam, ratio, st)
        rejected = float((has_mass & ~valid).sum()) / n_mass
    if stats is not None:
        stats["warm"] = warm
        stats["rejected"] = rejected
    ratio_ok = np.ones((ny, nx), bool) if warm else ratio >= st.min_peak_ratio
    bad = has_mass & ~valid
    if bad.any():
        # second chance: re-fit the rejected windows from the median of their good neighbours
        ru, rv = _replace(np.where(valid, u, np.nan), np.where(valid, v, np.nan), bad)
        idx = np.flatnonzero(bad & np.isfinite(ru))
        seed_r = -rv.ravel()[idx]
        seed_c = ru.ravel()[idx]
        dr2, dc2, lam2, _ = _lk(
            pa, pb, r0[idx], c0[idx], st.window, seed_r, seed_c, st.n_iter, margin, st.step
        )
        u2 = u.copy().ravel()
        v2 = v.copy().ravel()
        ok2 = np.zeros(u2.shape, bool)
        u2[idx] = dc2
        v2[idx] = -dr2
        ok2[idx] = np.isfinite(dc2) & (np.nan_to_num(lam2) >= MIN_GRADIENT_EIGEN)
        ok2 = ok2.reshape(ny, nx) | valid
        u2 = u2.reshape(ny, nx)
        v2 = v2.reshape(ny, nx)
        ok2 &= normalized_median_test(  # only the re-fitted windows' verdicts are used
            np.where(ok2, u2, np.nan),
            np.where(ok2, v2, np.nan),
            threshold=st.median_threshold,
            eps=st.median_eps,
            where=bad,
        )
        rescued = bad & ok2 & ratio_ok
        u = np.where(rescued, u2, u)
        v = np.where(rescued, v2, v)
        valid |= rescued
        bad &= ~rescued
        ru, rv = _replace(np.where(valid, u, np.nan), np.where(valid, v, np.nan), bad)
        u = np.where(bad, ru, u)
        v = np.where(bad, rv, v)
    valid &= has_mass
    u = np.where(has_mass, u, np.nan)
    v = np.where(has_mass, v, np.nan)
    return VelocityField(
        x=grid.x.astype(np.float64),
        y=grid.y.astype(np.float64),
        u=u.astype(np.float64),
        v=v.astype(np.float64),
        mass=mass,
        peak_ratio=ratio.astype(np.float64),
        valid=valid,
        weight=weight,
    )


def piv_pair(
    frame_a,
    frame_b,
    *,
    window: int = 32,
    step: int = 16,
    max_displacement: float = 10.0,
    engine: str = "direct",
    downsample: int = 4,
    blur: float = 1.0,
    n_iter: int = 6,
    median_threshold: float = MEDIAN_THRESHOLD,
    median_eps: float = MEDIAN_EPS,
    min_peak_ratio: float = 1.0,
    binarize_options: dict | None = None,
) -> VelocityField:
    """Mass-weighted PIV of one frame pair (DESIGN section 4; method in the module docstring).

    Parameters
    ----------
    frame_a, frame_b : array_like of shape (h, w)
        Frames n and n+1.  Boolean frames are used as they are; other arrays are binarized
        with :func:`granpiv.image.binarize` (``binarize_options``; the level of frame a is used
        for both frames) and refined on their grey levels.
    window : int
        Interrogation window size, px.
    step : int
        Grid spacing, px (``step < window`` overlaps the windows).
    max_displacement : float
        Largest displacement searched by the coarse pass, px per frame.
    engine : {"direct", "fft"}
        Correlation engine of the coarse pass (:mod:`granpiv.piv.correlate`).
    downsample : int
        Reduction factor of the coarse pass (1 = full resolution).
    blur : float
        Gaussian blur (standard deviation, px) of the images of the fine fit; widens the edges
        so that the linearized fit holds over half a pixel (0 = none).
    n_iter : int
        Maximum iterations of the fine fit (each re-centres the integer window offset).
    median_threshold, median_eps : float
        Normalized median test threshold and noise level (px).
    min_peak_ratio : float
        Vectors whose coarse correlation peak ratio is below this are invalid (1 = no test).
    binarize_options : dict, optional
        Keyword arguments of :func:`granpiv.image.binarize` for grey frames.

    Returns
    -------
    VelocityField
        In pixel units: ``x`` window-centre columns, ``y`` heights from the bottom edge; ``u``,
        ``v`` displacement in px per frame (``u > 0`` right, ``v > 0`` up); ``mass`` white
        pixels of the window in frame a; ``weight`` each window's share of the mass such that
        every white pixel counts once (:func:`granpiv.piv.energy.window_weights`); ``valid``
        False where a vector was replaced; ``peak_ratio`` of the coarse correlation at the
        nearest coarse window.  Windows without mass have NaN ``u``, ``v``, zero mass and
        ``valid`` False.
    """
    st = PIVSettings(
        window,
        step,
        max_displacement,
        engine,
        downsample,
        blur,
        n_iter,
        median_threshold,
        median_eps,
        min_peak_ratio,
    )
    a = np.asarray(frame_a)
    b = np.asarray(frame_b)
    if a.shape != b.shape:
        raise InputError(f"frames differ in shape: {a.shape} and {b.shape}")
    make_grid(a.shape, window, step)  # size checks before any work
    level = frame_level(a, binarize_options) if b.dtype != bool else None
    pa = prepare_frame(a, st, binarize_options, level)
    pb = prepare_frame(b, st, binarize_options, level, need_binary=False)
    return piv_prepared(pa, pb, st)
