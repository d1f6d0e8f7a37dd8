"""One frame pair -> one velocity field: coarse predictor, fine fit, validation, second chance.

The frames are prepared (binary, soft, smooth and coarse images) by
:mod:`granpiv.piv.prepare`; this module holds the PIV proper.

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
4. **Bodies** (``body_fit``, :mod:`granpiv.piv.bodies`): a window whose fit matches its
   images badly (the mismatch left per unit of gradient energy, from the same sums, above
   the pair's threshold, which rises with its noise: ``bodies.match_good``) is
   re-fitted body by body, each 8-connected white component of frame a alone, and gets the
   bodies' mean displacement weighted by their white pixels in the window (its momentum over
   its mass): one displacement cannot match gas disks moving independently.
5. **Validation**: vectors whose fit is singular, whose coarse peak ratio is too low, or that
   fail the normalized median test (unless their fit matches well: then they are a
   measurement, however unlike their neighbours) are re-fitted once from the median of their
   neighbours, and replaced by it (``valid`` False) if they still fail.
"""

from __future__ import annotations

import functools
import itertools
import math
import threading
from dataclasses import dataclass, field

import numpy as np

from granpiv.errors import InputError
from granpiv.piv.correlate import correlation_planes, fit_peaks
from granpiv.piv.field import VelocityField
from granpiv.piv.grid import Grid, make_grid
from granpiv.piv.prepare import (  # noqa: F401  (re-exported: the preparation lived here)
    PreparedFrame,
    _reduce,
    frame_level,
    prepare_frame,
    soft_floor,
    soft_image,
)
from granpiv.piv.settings import PIVSettings  # the [piv] settings: one definition
from granpiv.piv.validate import MEDIAN_THRESHOLD, normalized_median_test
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


def _lk(
    pa: PreparedFrame,
    pb: PreparedFrame,
    r0,
    c0,
    window,
    dr,
    dc,
    n_iter,
    margin,
    step=None,
    stamp=None,
):
    """Gradient refinement of the windows with top-left corners (r0, c0), all (n,).

    With a grid step, windows are assembled from shared blocks of ``gcd(window, step)`` px
    (the same numbers, computed ~2x faster for overlapping windows), through this thread's
    block cache: ``stamp`` (from :func:`_new_stamp`) names the pair, so the fits of one pair
    given the same stamp reuse each other's block sums (the same frames and grid only);
    None: a new stamp.
    """
    out = _lk_rows(pa, pb, r0, c0, window, dr, dc, n_iter, margin, step, stamp)
    return out[:, 0], out[:, 1], out[:, 2], out[:, 4] > 0, out[:, 5]


def _lk_rows(pa, pb, r0, c0, window, dr, dc, n_iter, margin, step=None, stamp=None):
    """:func:`_lk`'s fits as the kernel's rows, (n, 6): dr, dc, the smallest eigenvalue,
    the pixels used, converged (1.0 or 0.0) and the match residual."""
    from granpiv.piv import _kernels

    r0 = np.ascontiguousarray(r0, np.int64)
    c0 = np.ascontiguousarray(c0, np.int64)
    dr = np.ascontiguousarray(dr, np.float64)
    dc = np.ascontiguousarray(dc, np.float64)
    out = np.empty((r0.size, 6), np.float64)
    if r0.size == 0:
        return out
    g = math.gcd(int(window), int(step)) if step else 0
    if g >= 8:
        org_r = int(r0[0] % g)
        org_c = int(c0[0] % g)
        tr = g <= 16  # the same numbers from the transposed images, ~4x faster
        a, b = (pa.smooth_t, pb.smooth_t) if tr else (pa.smooth, pb.smooth)
        h, w = a.shape[::-1] if tr else a.shape
        cache = _block_cache(h, w, g, org_r, org_c, tr)
        stamp = _new_stamp() if stamp is None else stamp
        args = (int(window), g, org_r, org_c, dr, dc, int(n_iter), int(margin))
        _kernels.lk_refine_blocks_cached(a, b, tr, r0, c0, *args, *cache, stamp, out)
    else:
        imgs = (pa.smooth, pb.smooth)
        _kernels.lk_refine(*imgs, r0, c0, int(window), dr, dc, int(n_iter), int(margin), out)
    return out


#: stamps of the block caches' entries: one a pair (:func:`_lk`)
_STAMPS = itertools.count(1)


def _new_stamp() -> int:
    """A stamp no block cache has seen (unique in the process: each thread's cache may take
    it)."""
    return next(_STAMPS)


def _block_cache(h, w, g, org_r, org_c, transposed):
    """This thread's block cache of the fine fit (:func:`_kernels.block_cache`) for this frame
    size and block grid: kept between pairs (a fresh one costs ~1000 page faults and a clear
    of 4 MB a call; stale entries have other stamps)."""
    from granpiv.piv import _kernels

    spec = (h, w, g, org_r, org_c, bool(transposed))
    held = getattr(_CACHES, "block", None)
    if held is None or held[0] != spec:
        held = _CACHES.block = (spec, _kernels.block_cache(h, w, g, org_r, org_c, transposed))
    return held[1]


#: this thread's block cache of the fine fit (:func:`_block_cache`)
_CACHES = threading.local()


#: a predictor (e.g. the previous pair's field) is accepted when at most this share of the
#: windows with mass fail validation after the fit started from it, beyond the share that
#: fails anyway (``expected_rejected``); otherwise the pair is done from the coarse
#: correlation (a cold start) as without a predictor
WARM_MAX_REJECTED = 0.05


def _fill_predictor(u: np.ndarray, v: np.ndarray, need: np.ndarray):
    """Predictor (u, v) with its NaN windows among ``need`` (flat indices, in order) filled
    by the median of their neighbours (else 0); the other windows are not fitted and may
    stay NaN."""
    from granpiv.piv import _kernels

    u = np.ascontiguousarray(u, np.float64)
    v = np.ascontiguousarray(v, np.float64)
    ou, ov = np.empty_like(u), np.empty_like(v)
    if _kernels.fill_holes(u, v, np.ascontiguousarray(need, np.int64), ou, ov):
        return ou, ov
    return u, v


def _validate(
    u, v, lam, st, sel, *, ratio=None, keep=None, where=None, q=None, q_good=None, conv=None
):
    """Windows whose fit is regular (finite, smallest gradient eigenvalue at least
    :data:`MIN_GRADIENT_EIGEN`), whose peak ratio passes (``ratio``, when given) and that pass
    the normalized median test among the windows that passed so far, or whose fit matches
    its images (match residual ``q`` at most ``q_good``, the pair's threshold
    :func:`granpiv.piv.bodies.match_good`, when given): a good match is a measurement, however
    it differs from its neighbours (a gas disk's random motion).

    ``keep``: windows accepted whatever their fit (the valid ones of an earlier round, when
    ``u``, ``v`` hold a re-fit of the others); ``where``: only these windows are tested by the
    median test (the others pass it); ``conv``: windows whose fit converged (u is taken as
    NaN elsewhere).  All arrays of shape (ny, nx); ``sel``: the flat indices of the windows
    fitted (u is NaN, and ``keep`` False, elsewhere).  One kernel
    (:func:`granpiv.piv._kernels.validate_fit`); only the windows whose verdict depends on
    it face the median test (the neighbours it compares with are all the valid ones).
    """
    from granpiv.piv import _kernels

    use_good = q is not None and st.body_fit
    opt, flags = _validate_options(u.shape, conv, ratio, keep, where, q)
    limits = (
        MIN_GRADIENT_EIGEN,
        float(st.min_peak_ratio),
        float(q_good) if use_good else 0.0,
        float(st.median_threshold),
        float(st.median_eps),
    )
    out = np.empty(u.shape, bool)
    c = np.ascontiguousarray
    _kernels.validate_fit(c(u, np.float64), c(v, np.float64), c(lam, np.float64), opt,
                          (*flags[:4], use_good), limits, c(sel, np.int64), out)  # fmt: skip
    return out


def _validate_options(shape, conv, ratio, keep, where, q):
    """:func:`granpiv.piv._kernels.validate_fit`'s optional fields (a 1 x 1 stand-in for
    those not given) and whether each is given."""
    spare_b = np.zeros((1, 1), bool)
    spare_f = np.zeros((1, 1))
    given = (conv, ratio, keep, where, q)
    kinds = (bool, np.float64, bool, bool, np.float64)
    opt = tuple(
        (spare_b if k is bool else spare_f) if f is None else np.ascontiguousarray(f, k)
        for f, k in zip(given, kinds, strict=True)
    )
    for f in opt:
        if f.shape not in (shape, (1, 1)):
            raise InputError(f"validation fields must have the grid's shape {shape}")
    return opt, tuple(f is not None for f in given)


def _grid_windows(shape, window, step):
    """The grid of (h, w) frames and its windows' top-left corners, flat ((ny * nx,), row
    by row; read-only, shared by the calls with these arguments)."""
    return _grid_and_corners(tuple(int(n) for n in shape), int(window), int(step))


@functools.lru_cache(maxsize=16)  # (a handful of grids in a process)
def _grid_and_corners(shape, window, step):
    grid = make_grid(shape, window, step)
    ny, nx = grid.n
    r0, c0 = np.repeat(grid.r0, nx), np.tile(grid.c0, ny)
    for a in (grid.r0, grid.c0, r0, c0):
        a.flags.writeable = False
    return grid, r0, c0


@dataclass(frozen=True)
class _Windows:
    """The windows of one pair: grid, top-left corners (flat, (ny * nx,)), the flat indices
    of the windows with mass (the only ones fitted), the border margin of the fit (px) and
    the white pixels of each window, (ny, nx); ``stamp``: this pair's entries in the fine
    fit's block cache (:func:`_lk`: the windows of one pair share it)."""

    grid: Grid
    r0: np.ndarray
    c0: np.ndarray
    sel: np.ndarray
    margin: int
    mass: np.ndarray
    stamp: int = field(default_factory=_new_stamp)

    @property
    def shape(self) -> tuple[int, int]:
        return self.grid.n


@dataclass
class _Fit:
    """A fine fit of the windows: displacement (u right, v up; px per frame), the smallest
    eigenvalue of the gradient matrix per pixel, whether the fit converged and its match
    residual (px^2, :func:`granpiv.piv.bodies.match_good`), each (ny, nx) (NaN / False where
    not fitted); ``q_good``: the pair's match threshold (set by the body pass); ``start``:
    the starting displacements (dr, dc), (2, ny, nx); ``body``: the windows that took the
    body pass's result instead (None: none)."""

    u: np.ndarray
    v: np.ndarray
    lam: np.ndarray
    conv: np.ndarray
    q: np.ndarray
    q_good: float = 0.0
    start: np.ndarray | None = None
    body: np.ndarray | None = None


def _fit(pa, pb, st: PIVSettings, win: _Windows, dr0, dc0, idx=None) -> _Fit:
    """Fine fit of the windows ``idx`` (flat indices, default: those with mass) from the
    starting displacements ``dr0``, ``dc0`` (rows down, columns right; px, given for those
    windows: shape (len(idx),))."""
    from granpiv.piv import _kernels

    idx = np.ascontiguousarray(win.sel if idx is None else idx, np.int64)
    dr0 = np.ascontiguousarray(dr0, np.float64)
    dc0 = np.ascontiguousarray(dc0, np.float64)
    rows = _lk_rows(
        pa, pb, win.r0[idx], win.c0[idx], st.window, dr0, dc0, st.n_iter, win.margin, st.step,
        win.stamp,
    )  # fmt: skip
    f = np.empty((6, *win.shape))
    conv = np.empty(win.shape, bool)
    _kernels.fit_fields(rows, idx, dr0, dc0, f.reshape(6, -1), conv.reshape(-1))
    return _Fit(f[0], f[1], f[2], conv, f[3], start=f[4:])


def _body_pass(pa, pb, st, win, fit: _Fit, predictor) -> None:
    """Re-fit body by body (:mod:`granpiv.piv.bodies`) the windows with mass whose fit
    matches badly (or is singular), in place: a window takes the per-body result when that
    matches well (``q`` at most the pair's threshold, :func:`granpiv.piv.bodies.match_good`)
    and better than its own fit."""
    from granpiv.piv import bodies

    if not st.body_fit:
        return
    q_sel = fit.q.ravel()[win.sel]
    fit.q_good = q_good = bodies.match_good(q_sel)
    good = fit.q <= q_good
    bad = ~(q_sel <= q_good)
    idx = win.sel[bad]  # (in order)
    if idx.size == 0:
        return
    old = q_sel[bad]
    dr, dc, q = bodies.body_fit(
        pa,
        pb,
        st,
        win.r0[idx],
        win.c0[idx],
        win.mass.ravel()[idx],
        idx,
        (fit.u, fit.v),
        good,
        predictor,
        win.margin,
        q_good,
        old,
    )
    # taken only where the bodies explain the images as a good rigid fit does: a window
    # whose bodies match badly too keeps its own fit (and faces the median test as before)
    better = (q <= q_good) & ~(old <= q)
    k = idx[better]
    fit.body = np.zeros(fit.q.shape, bool)
    fit.body.ravel()[k] = True
    for name, val in (("u", dc), ("v", -dr), ("q", q)):
        getattr(fit, name).ravel()[k] = val[better]
    fit.conv.ravel()[k] = True
    fit.lam.ravel()[k] = np.inf  # regular: every body's fit converged


def _warm_fit(pa, pb, st, win, predictor):
    """The fit from a predictor field (u, v), its validity and its share of rejected windows
    with mass."""
    ny, nx = win.shape
    pu, pv = (np.asarray(f) for f in predictor)
    if pu.shape != (ny, nx) or pv.shape != (ny, nx):
        raise InputError(f"predictor must have the grid's shape {(ny, nx)}, got {pu.shape}")
    pu, pv = _fill_predictor(pu, pv, win.sel)
    fit = _fit(pa, pb, st, win, -pv.ravel()[win.sel], pu.ravel()[win.sel])
    _body_pass(pa, pb, st, win, fit, (pu, pv))
    # a fit that did not converge from the predictor is not trusted (a uniformly wrong
    # predictor would give a uniformly wrong field that passes the median test)
    valid = _validate(fit.u, fit.v, fit.lam, st, win.sel, q=fit.q, q_good=fit.q_good, conv=fit.conv)
    return fit, valid


def _cold_fit(pa, pb, st, win):
    """The fit from the coarse correlation, the peak ratios (each window's nearest coarse
    window) and the validity."""
    ny, nx = win.shape
    dr_c, dc_c, ratio_c = _coarse(pa, pb, win.grid, st)
    k = _coarse_stride(win.grid.window, win.grid.step)
    dr0 = _to_fine(dr_c, (ny, nx), k).ravel()
    dc0 = _to_fine(dc_c, (ny, nx), k).ravel()
    ratio = ratio_c[np.minimum(np.arange(ny) // k, ratio_c.shape[0] - 1)][
        :, np.minimum(np.arange(nx) // k, ratio_c.shape[1] - 1)
    ]
    fit = _fit(pa, pb, st, win, dr0[win.sel], dc0[win.sel])
    _body_pass(pa, pb, st, win, fit, (dc0.reshape(ny, nx), -dr0.reshape(ny, nx)))
    valid = _validate(fit.u, fit.v, fit.lam, st, win.sel, ratio=ratio, q=fit.q, q_good=fit.q_good)
    return fit, ratio, valid


def _second_chance(pa, pb, st, win, fit: _Fit, valid, bad, ratio_ok):
    """Re-fit the rejected windows ``bad`` of ``fit`` from the median of their valid
    neighbours; keep the re-fits that validate (and whose peak ratio passes, ``ratio_ok``),
    replace the others by that median.  Returns (u, v, valid).

    A fit depends on its start only through the start's integer displacement (its first
    step is taken from there), so a window whose median rounds as its first start would
    repeat its first fit: that fit is taken again instead of re-computed (the same numbers).
    """
    from granpiv.piv import _kernels

    valid = np.ascontiguousarray(valid, bool)
    bad = np.flatnonzero(bad)  # (not valid)
    body = fit.body is not None
    idx, dr0, dc0, same = _kernels.refit_starts(
        fit.u, fit.v, valid, bad, fit.start, fit.body if body else valid, body
    )
    rows = _refit_rows(pa, pb, st, win, dr0, dc0, idx)
    # the re-fits' (u, v, lambda, q) at the rejected windows (the only ones read): the
    # re-fits, the first fits taken again (``same``), NaN for the others
    ru, rv, rlam, rq = refit = np.empty((4, *valid.shape))
    f = (fit.u, fit.v, fit.lam, fit.q)
    _kernels.refit_fields(rows, idx, same, bad, f, refit.reshape(4, -1))
    # the re-fits validated among the valid windows (only their verdicts are used), the
    # rescued ones taken, the others replaced by their valid neighbours' median
    limits = (
        MIN_GRADIENT_EIGEN,
        float(st.min_peak_ratio),
        float(fit.q_good),
        float(st.median_threshold),
        float(st.median_eps),
    )
    out = np.empty((2, *valid.shape)), np.empty(valid.shape, bool)
    _kernels.second_chance_merge(
        (fit.u, fit.v, valid, np.ascontiguousarray(ratio_ok, bool)),
        bad,
        (ru, rv, rlam, rq),
        bool(st.body_fit),
        limits,
        *out,
    )
    return out[0][0], out[0][1], out[1]


def _refit_rows(pa, pb, st, win, dr0, dc0, idx):
    """The fine fit's rows (:func:`_lk_rows`) of the windows ``idx`` (flat indices) from the
    starts (``dr0``, ``dc0``), for the second chance."""
    return _lk_rows(
        pa, pb, win.r0[idx], win.c0[idx], st.window, dr0, dc0, st.n_iter, win.margin, st.step,
        win.stamp,
    )  # fmt: skip


def piv_prepared(
    pa: PreparedFrame,
    pb: PreparedFrame,
    settings: PIVSettings,
    predictor: tuple[np.ndarray, np.ndarray] | None = None,
    *,
    stats: dict | None = None,
    expected_rejected: float = 0.0,
) -> VelocityField:
    """:func:`piv_pair` on two prepared frames (see :func:`granpiv.piv.prepare.prepare_frame`).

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
    grid, r0, c0 = _grid_windows(pa.shape, st.window, st.step)
    ny, nx = grid.n
    mass, weight = mass_and_weights(pa.binary, grid, pa.integral)
    has_mass = mass > 0
    n_mass = max(int(np.count_nonzero(has_mass)), 1)
    win = _Windows(
        grid=grid,
        r0=r0,
        c0=c0,
        # only windows with mass are fitted: the others get no vector anyway
        sel=np.flatnonzero(has_mass.ravel()),
        # pixels this close to the border see the blur's and derivative's zero/replicated
        # outside
        margin=int(math.ceil(3 * st.blur)) + 2,
        mass=mass,
    )
    warm = False
    if predictor is not None and st.min_peak_ratio <= 1.0:
        fit, valid = _warm_fit(pa, pb, st, win, predictor)
        ratio = np.full((ny, nx), np.nan)
        rejected = float((has_mass & ~valid).sum()) / n_mass
        warm = rejected <= WARM_MAX_REJECTED + max(float(expected_rejected), 0.0)
        if stats is not None:
            stats["rejected_predictor"] = rejected
    if not warm:
        fit, ratio, valid = _cold_fit(pa, pb, st, win)
        rejected = float((has_mass & ~valid).sum()) / n_mass
    if stats is not None:
        stats["warm"] = warm
        stats["rejected"] = rejected
    u, v = fit.u, fit.v
    bad = has_mass & ~valid
    if bad.any():
        ratio_ok = np.ones((ny, nx), bool) if warm else ratio >= st.min_peak_ratio
        u, v, valid = _second_chance(pa, pb, st, win, fit, valid, bad, ratio_ok)
    valid &= has_mass
    u = np.where(has_mass, u, np.nan)
    v = np.where(has_mass, v, np.nan)
    return VelocityField(
        x=grid.x.astype(np.float64),
        y=grid.y.astype(np.float64),
        u=u.astype(np.float64, copy=False),  # (new arrays)
        v=v.astype(np.float64, copy=False),
        mass=mass,
        peak_ratio=ratio.astype(np.float64, copy=False),
        valid=valid,
        weight=weight,
    )


#: the keyword defaults of :func:`piv_pair` (one source: the [piv] settings)
_PIV = PIVSettings()


def piv_pair(
    frame_a,
    frame_b,
    *,
    window: int = _PIV.window,
    step: int = _PIV.step,
    max_displacement: float = _PIV.max_displacement,
    engine: str = _PIV.engine,
    downsample: int = _PIV.downsample,
    blur: float = _PIV.blur,
    n_iter: int = _PIV.n_iter,
    median_threshold: float = _PIV.median_threshold,
    median_eps: float = _PIV.median_eps,
    min_peak_ratio: float = _PIV.min_peak_ratio,
    body_fit: bool = _PIV.body_fit,
    binarize_options: dict | None = None,
) -> VelocityField:
    """Mass-weighted PIV of one frame pair (DESIGN section 4; method in the module docstring).

    The keyword defaults are the ``[piv]`` settings' (:class:`PIVSettings`: 16-px windows on
    an 8-px grid).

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
    body_fit : bool
        Windows whose fit matches their images badly are re-fitted body by body and get the
        bodies' mass-weighted mean displacement (:mod:`granpiv.piv.bodies`); a vector whose
        fit matches well is valid whatever its neighbours.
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
        body_fit,
    )
    a = np.asarray(frame_a)
    b = np.asarray(frame_b)
    if a.shape != b.shape:
        raise InputError(f"frames differ in shape: {a.shape} and {b.shape}")
    make_grid(a.shape, window, step)  # size checks before any work
    level = frame_level(a, binarize_options) if b.dtype != bool else None
    spare = getattr(_PAIR_BUFFERS, "frames", None) or (None, None)
    pa = prepare_frame(a, st, binarize_options, level, True, spare[0])
    pb = prepare_frame(b, st, binarize_options, level, False, spare[1])
    field = piv_prepared(pa, pb, st)
    _PAIR_BUFFERS.frames = (pa, pb)
    return field


#: this thread's last two prepared frames of :func:`piv_pair`, recycled by its next call:
#: fresh frame-sized arrays cost page faults (~4000 a pair, 8-16 ms of system time once the
#: allocator returns freed memory to the system, as it does after other large work in the
#: process; issue 17), and their values never reach a result
_PAIR_BUFFERS = threading.local()
