"""One frame pair -> one velocity field: coarse correlation, then gradient refinement.

Where the sub-pixel estimate comes from (DESIGN section 4 asks to decide it deliberately):

1. **Mass** comes from the binary frames: a window's mass is its count of white pixels in
   frame a, as in the paper.
2. **Coarse pass**: both frames are reduced ``downsample`` times (area average) and correlated
   over windows twice the final size (normalized direct or FFT correlation, ``engine=``), on
   every other grid point; a 3-point Gaussian peak fit, the normalized median test and
   replacement give a predictor good to about a pixel, robust to large displacements.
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
from typing import Any

import numpy as np

from granpiv.errors import InputError
from granpiv.piv.correlate import ENGINES, correlation_planes, fit_peaks
from granpiv.piv.field import VelocityField
from granpiv.piv.grid import Grid, make_grid
from granpiv.piv.validate import MEDIAN_EPS, MEDIAN_THRESHOLD, normalized_median_test
from granpiv.piv.validate import replace_outliers as _replace

#: smallest eigenvalue of the gradient matrix per pixel below which a window's fit is singular
MIN_GRADIENT_EIGEN = 1e-5


def soft_image(frame: np.ndarray, level: float, background=None) -> np.ndarray:
    """Grey frame -> float32 image with the background at 0, ``level`` at 1/2, bright at 1.

    The background grey value is the frame's 1st percentile (after subtracting ``background``
    when given); pixels above ``2 level - background`` saturate at 1, so unevenly bright
    particles look alike while their anti-aliased edges keep their sub-pixel profile.
    """
    img = np.asarray(frame, dtype=np.float32)
    if background is not None:
        img = img - np.asarray(background, dtype=np.float32)
    lo = float(np.percentile(img[::4, ::4], 1.0))
    span = 2.0 * (float(level) - lo)
    if not span > 0:
        return (img > level).astype(np.float32)
    out = (img - np.float32(lo)) * np.float32(1.0 / span)
    np.clip(out, 0.0, 1.0, out=out)
    return out


def _window_sums(img: np.ndarray, grid: Grid) -> np.ndarray:
    cs = np.zeros((img.shape[0] + 1, img.shape[1] + 1), np.float64)
    np.cumsum(np.cumsum(img, axis=0, dtype=np.float64), axis=1, out=cs[1:, 1:])
    r = grid.r0[:, None]
    c = grid.c0[None, :]
    w = grid.window
    return cs[r + w, c + w] - cs[r, c + w] - cs[r + w, c] + cs[r, c]


def _gradients(img: np.ndarray):
    gr = np.zeros_like(img)
    gc = np.zeros_like(img)
    gr[1:-1] = 0.5 * (img[2:] - img[:-2])
    gc[:, 1:-1] = 0.5 * (img[:, 2:] - img[:, :-2])
    return gr, gc


def _coarse(sa, sb, grid: Grid, factor: int, max_disp: float, engine: str):
    """Predictor on every other grid point: (dr, dc) in full-res px, and peak ratios."""
    import cv2

    h, w = sa.shape
    hc, wc = h // factor, w // factor
    if factor > 1:
        ca = cv2.resize(sa[: hc * factor, : wc * factor], (wc, hc), interpolation=cv2.INTER_AREA)
        cb = cv2.resize(sb[: hc * factor, : wc * factor], (wc, hc), interpolation=cv2.INTER_AREA)
    else:
        ca, cb = sa, sb
    cwin = max(8, int(round(2 * grid.window / factor)))
    radius = int(math.ceil(max_disp / factor)) + 1
    rows = grid.r0[::2] + grid.window / 2.0
    cols = grid.c0[::2] + grid.window / 2.0
    rr = np.round(rows / factor - cwin / 2.0).astype(np.int64)
    cc = np.round(cols / factor - cwin / 2.0).astype(np.int64)
    r0 = np.repeat(rr, len(cc))
    c0 = np.tile(cc, len(rr))
    planes = correlation_planes(ca, cb, r0, c0, cwin, radius, engine=engine)
    peaks = fit_peaks(planes)
    shape = (len(rr), len(cc))
    dr = peaks[:, 0].reshape(shape) * factor
    dc = peaks[:, 1].reshape(shape) * factor
    ratio = peaks[:, 3].reshape(shape)
    height = peaks[:, 2].reshape(shape)
    dr[height <= 0] = np.nan
    dc[height <= 0] = np.nan
    ok = normalized_median_test(dc, -dr, threshold=MEDIAN_THRESHOLD, eps=0.5)
    dr, dc = _replace(dr, dc, ~ok, max_radius=4)
    dr = np.nan_to_num(dr)
    dc = np.nan_to_num(dc)
    return dr, dc, ratio


def _to_fine(f: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Bilinear interpolation of a field on every other grid point to the full grid."""
    ny, nx = shape
    iy = np.minimum(np.arange(ny) / 2.0, f.shape[0] - 1)
    ix = np.minimum(np.arange(nx) / 2.0, f.shape[1] - 1)
    y0 = np.floor(iy).astype(int)
    x0 = np.floor(ix).astype(int)
    y1 = np.minimum(y0 + 1, f.shape[0] - 1)
    x1 = np.minimum(x0 + 1, f.shape[1] - 1)
    ty = (iy - y0)[:, None]
    tx = (ix - x0)[None, :]
    top = f[y0][:, x0] * (1 - tx) + f[y0][:, x1] * tx
    bot = f[y1][:, x0] * (1 - tx) + f[y1][:, x1] * tx
    return top * (1 - ty) + bot * ty


def _lk(ga, gb, grads, grid: Grid, dr, dc, n_iter):
    from granpiv.piv import _kernels

    ny, nx = grid.n
    r0 = np.repeat(grid.r0, nx)
    c0 = np.tile(grid.c0, ny)
    out = np.empty((r0.size, 4), np.float64)
    _kernels.lk_refine(
        ga,
        gb,
        grads[0],
        grads[1],
        grads[2],
        grads[3],
        r0,
        c0,
        grid.window,
        np.ascontiguousarray(dr.ravel(), np.float64),
        np.ascontiguousarray(dc.ravel(), np.float64),
        int(n_iter),
        out,
    )
    return (out[:, 0].reshape(ny, nx), out[:, 1].reshape(ny, nx), out[:, 2].reshape(ny, nx))


def _check_int(name: str, value: Any, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < lo:
        raise InputError(f"{name} must be a whole number >= {lo}, got {value!r}")
    return int(value)


def prepare_frame(frame, binarize_options: dict | None = None):
    """(binary, soft) images of one frame, as used by :func:`piv_pair`.

    A boolean frame is its own soft image; a grey frame is binarized with
    :func:`granpiv.image.binarize` (``binarize_options`` passed on) and mapped by
    :func:`soft_image` around the binarization level.
    """
    from granpiv.image import binarize, threshold_level

    arr = np.asarray(frame)
    if arr.ndim != 2:
        raise InputError(f"frames must be 2-D grey or boolean images, got shape {arr.shape}")
    if arr.dtype == bool:
        return arr, arr.astype(np.float32)
    opts = dict(binarize_options or {})
    method = opts.get("method", "otsu")
    bg = opts.get("background")
    if method == "adaptive":
        binary = binarize(arr, **opts)
        soft = binary.astype(np.float32)
        return binary, soft
    level = threshold_level(arr, method, threshold=opts.get("threshold"), background=bg)
    binary = binarize(arr, **{**opts, "method": "fixed", "threshold": level})
    soft = soft_image(arr, level, bg)
    roi = opts.get("roi")
    if roi is not None:
        from granpiv.image import roi_mask

        soft *= roi_mask(roi, arr.shape)
    return binary, soft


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
    """Mass-weighted PIV of one frame pair (DESIGN section 4).

    Parameters
    ----------
    frame_a, frame_b : array_like of shape (h, w)
        Frames n and n+1.  Boolean frames are used as they are; other arrays are binarized
        with :func:`granpiv.image.binarize` (``binarize_options``) and refined on their grey
        levels (module docstring).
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
        ``v`` displacement in px per frame (``v > 0`` up); ``mass`` white pixels of the window in
        frame a; ``weight`` each window's share of the mass such that every white pixel counts
        once (see :func:`granpiv.piv.energy.window_weights`); ``valid`` False where a vector was
        replaced; ``peak_ratio`` of the coarse correlation at the nearest coarse window.
        Windows without mass have NaN ``u``, ``v``, zero mass and ``valid`` False.
    """
    import cv2

    from granpiv.piv.energy import window_weights

    window = _check_int("window", window, 4)
    step = _check_int("step", step, 1)
    downsample = _check_int("downsample", downsample, 1)
    n_iter = _check_int("n_iter", n_iter, 1)
    if engine not in ENGINES:
        raise InputError(f"unknown correlation engine {engine!r}; choose one of {ENGINES}")
    if not (np.isfinite(max_displacement) and 0 < max_displacement <= 256):
        raise InputError(f"max_displacement must be in (0, 256] px, got {max_displacement!r}")
    if not (np.isfinite(blur) and 0 <= blur <= 10):
        raise InputError(f"blur must be in [0, 10] px, got {blur!r}")
    a = np.asarray(frame_a)
    b = np.asarray(frame_b)
    if a.shape != b.shape:
        raise InputError(f"frames differ in shape: {a.shape} and {b.shape}")
    binary_a, sa = prepare_frame(a, binarize_options)
    _, sb = prepare_frame(b, binarize_options)
    grid = make_grid(a.shape, window, step)
    ny, nx = grid.n

    mass = _window_sums(binary_a, grid)
    weight = window_weights(binary_a, grid)

    dr_c, dc_c, ratio_c = _coarse(sa, sb, grid, downsample, float(max_displacement), engine)
    dr0 = _to_fine(dr_c, (ny, nx))
    dc0 = _to_fine(dc_c, (ny, nx))
    ratio = ratio_c[np.arange(ny) // 2][:, np.arange(nx) // 2]

    if blur > 0:
        k = 2 * int(math.ceil(3 * blur)) + 1
        ga = cv2.GaussianBlur(sa, (k, k), blur, borderType=cv2.BORDER_CONSTANT)
        gb = cv2.GaussianBlur(sb, (k, k), blur, borderType=cv2.BORDER_CONSTANT)
    else:
        ga, gb = sa, sb
    grads = (*_gradients(ga), *_gradients(gb))
    dr, dc, lam = _lk(ga, gb, grads, grid, dr0, dc0, n_iter)

    has_mass = mass > 0
    u = np.where(has_mass, dc, np.nan)
    v = np.where(has_mass, -dr, np.nan)
    fit_ok = np.isfinite(u) & (np.nan_to_num(lam) >= MIN_GRADIENT_EIGEN)
    valid = fit_ok & (ratio >= min_peak_ratio)
    valid &= normalized_median_test(
        np.where(valid, u, np.nan),
        np.where(valid, v, np.nan),
        threshold=median_threshold,
        eps=median_eps,
    )
    bad = has_mass & ~valid
    if bad.any():
        # second chance: re-fit from the median of the good neighbours
        ru, rv = _replace(np.where(valid, u, np.nan), np.where(valid, v, np.nan), bad)
        seed_r = np.where(bad, -np.nan_to_num(rv), dr)
        seed_c = np.where(bad, np.nan_to_num(ru), dc)
        dr2, dc2, lam2 = _lk(ga, gb, grads, grid, seed_r, seed_c, n_iter)
        u2 = np.where(bad, dc2, u)
        v2 = np.where(bad, -dr2, v)
        ok2 = np.isfinite(u2) & (np.nan_to_num(np.where(bad, lam2, lam)) >= MIN_GRADIENT_EIGEN)
        ok2 &= normalized_median_test(
            np.where(ok2, u2, np.nan),
            np.where(ok2, v2, np.nan),
            threshold=median_threshold,
            eps=median_eps,
        )
        rescued = bad & ok2 & (ratio >= min_peak_ratio)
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
        mass=mass.astype(np.float64),
        peak_ratio=ratio.astype(np.float64),
        valid=valid,
        weight=weight,
    )
