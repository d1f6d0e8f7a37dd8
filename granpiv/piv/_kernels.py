"""Numba kernels of the PIV passes (private: call them through granpiv.piv.correlate / passes).

Conventions inside this file: images are row-major, ``r`` = row (down), ``c`` = column (right);
a displacement is ``(dr, dc)`` in px.  A window is given by its top-left corner ``(r0, c0)`` and
its size ``win``.  Pixels outside the image are zero (correlation) or excluded (gradient fit):
nothing wraps around.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

import granpiv._numba  # noqa: F401 - numba's target without scipy.linalg: see there
from granpiv.piv._simd import HAS_FMA, data_ptr, fma8, load8, prefetch, splat8, store8

# fastmath without "reassoc" (all kernels here): LLVM may not reorder float sums, so results
# do not depend on how the arrays happen to be aligned in memory (with reassociation the vectorized
# loop's peeling changed the last bit of peak ratios from one process to the next, and a
# resumed analysis differed from an uninterrupted one).
#: how far ahead (float32 values down a column of a transposed image) the fine fit asks for
#: the next blocks' data: the blocks of a block column are visited in order, and without it the
#: loads of each new column wait for memory (measured 1.3x on the whole fit kernel)
_PREFETCH_AHEAD = np.uint64(32)
_DETERMINISTIC_FASTMATH = {"nnan", "ninf", "nsz", "arcp", "contract", "afn"}


@njit(cache=True, nogil=True, fastmath=_DETERMINISTIC_FASTMATH)
def corr_planes(a, b, r0, c0, oar, oac, obr, obc, win, radius, pad, out):
    """Normalized direct cross-correlation planes on zero-padded frames.

    ``a`` and ``b`` are the frames padded with ``pad`` zeros on every side (``pad`` large enough
    for every window and shift).  For window k, the frame-a window has its top-left at
    ``(r0 - oar, c0 - oac)``, the frame-b window at ``(r0 + obr + sr, c0 + obc + sc)`` (unpadded
    coordinates) for every search shift ``sr, sc`` in ``[-radius, radius]``;
    ``out[k, sr + radius, sc + radius] = sum(A B) / sqrt(sum A^2 sum B^2)`` (0 where either
    window is empty).
    """
    n = r0.shape[0]
    m = 2 * radius + 1
    if win == 16 and m == 7:  # the coarse pass of the default settings
        return _corr_planes_16_7(a, b, r0, c0, oar, oac, obr, obc, pad, out)
    wp = a.shape[1]
    # flat views and explicit offsets: 2-D indexing inside the inner loop costs ~5x here
    af = a.reshape(-1)
    bf = b.reshape(-1)
    wa = np.zeros(win * win, np.float32)
    ls = np.zeros(16, np.float32)
    lb = np.zeros(16, np.float32)
    for k in range(n):
        ra = r0[k] - oar[k] + pad
        ca = c0[k] - oac[k] + pad
        saa = np.float32(0.0)
        for i in range(win):
            pa = (ra + i) * wp + ca
            for j in range(win):
                v = af[pa + j]
                wa[i * win + j] = v
                saa += v * v
        for si in range(m):
            for sj in range(m):
                rb = r0[k] + obr[k] + si - radius + pad
                cb = c0[k] + obc[k] + sj - radius + pad
                s = np.float32(0.0)
                sbb = np.float32(0.0)
                if win == 16:
                    # 16 independent per-column sums, added up in a fixed order at the end:
                    # they vectorize without reassociating any sum
                    for j in range(16):
                        ls[j] = 0.0
                        lb[j] = 0.0
                    for i in range(16):
                        pb = (rb + i) * wp + cb
                        pw = i * 16
                        for j in range(16):
                            v = bf[pb + j]
                            ls[j] += wa[pw + j] * v
                            lb[j] += v * v
                    for j in range(16):
                        s += ls[j]
                        sbb += lb[j]
                else:
                    for i in range(win):
                        pb = (rb + i) * wp + cb
                        pw = i * win
                        for j in range(win):
                            v = bf[pb + j]
                            s += wa[pw + j] * v
                            sbb += v * v
                den = np.float64(saa) * np.float64(sbb)
                out[k, si, sj] = s / math.sqrt(den) if den > 1e-20 else 0.0
    return out


@njit(cache=True, nogil=True, fastmath=_DETERMINISTIC_FASTMATH)
def _corr_planes_16_7(a, b, r0, c0, oar, oac, obr, obc, pad, out):
    """:func:`corr_planes` for 16 px windows and a 7 x 7 search (radius 3), with the same
    sums in the same order (so the same numbers): every sum over a window is a sum over its
    16 columns (in order) of sums over its 16 rows (in order).

    The rows' sums of B^2 are shared by every window and shift (``vert``, made once), and the
    7 column shifts of one row shift are accumulated together in 7 scalars, which stay in
    registers, instead of one shift at a time through memory.
    """
    n = r0.shape[0]
    hp, wp = b.shape
    af = a.reshape(-1)
    bf = b.reshape(-1)
    # vert[r, c] = sum_{i < 16} b[r + i, c]^2, in the order of the generic kernel's loop
    nv = max(hp - 15, 0)
    vert = np.zeros(nv * wp, np.float32)
    for r in range(nv):
        for c in range(wp):
            acc = np.float32(0.0)
            for i in range(16):
                v = bf[(r + i) * wp + c]
                acc += v * v
            vert[r * wp + c] = acc
    wa = np.zeros(256, np.float32)
    for k in range(n):
        ra = r0[k] - oar[k] + pad
        ca = c0[k] - oac[k] + pad
        saa = np.float32(0.0)
        for i in range(16):
            pa = (ra + i) * wp + ca
            for j in range(16):
                v = af[pa + j]
                wa[i * 16 + j] = v
                saa += v * v
        if saa == 0.0:  # an empty window correlates with nothing (den = 0 below)
            for si in range(7):
                for sj in range(7):
                    out[k, si, sj] = 0.0
            continue
        rb0 = r0[k] + obr[k] - 3 + pad
        cb0 = c0[k] + obc[k] - 3 + pad
        for si in range(7):
            s0 = s1 = s2 = s3 = s4 = s5 = s6 = np.float32(0.0)
            for j in range(16):
                t0 = t1 = t2 = t3 = t4 = t5 = t6 = np.float32(0.0)
                for i in range(16):
                    x = wa[i * 16 + j]
                    q = (rb0 + si + i) * wp + cb0 + j
                    t0 += x * bf[q]
                    t1 += x * bf[q + 1]
                    t2 += x * bf[q + 2]
                    t3 += x * bf[q + 3]
                    t4 += x * bf[q + 4]
                    t5 += x * bf[q + 5]
                    t6 += x * bf[q + 6]
                s0 += t0
                s1 += t1
                s2 += t2
                s3 += t3
                s4 += t4
                s5 += t5
                s6 += t6
            pv = (rb0 + si) * wp + cb0
            for sj in range(7):
                sbb = np.float32(0.0)
                for j in range(16):
                    sbb += vert[pv + sj + j]
                if sj == 0:
                    s = s0
                elif sj == 1:
                    s = s1
                elif sj == 2:
                    s = s2
                elif sj == 3:
                    s = s3
                elif sj == 4:
                    s = s4
                elif sj == 5:
                    s = s5
                else:
                    s = s6
                den = np.float64(saa) * np.float64(sbb)
                out[k, si, sj] = s / math.sqrt(den) if den > 1e-20 else 0.0
    return out


@njit(cache=True, nogil=True, inline="always")
def _lk_step(srr, src, scc, srt, sct, cnt, ir, ic, conv):
    """One Lucas-Kanade step from a window's gradient sums at integer offset (ir, ic).

    Returns ``(er, ec, lam, conv, done)``: the new estimate, the smaller eigenvalue of G per
    used pixel, 1.0 when the residual was within 1 px, and whether to stop iterating (the
    residual is within 1/2 px, or G is singular: then er, ec, lam are NaN and ``conv`` is
    returned as it was).
    """
    det = srr * scc - src * src
    if cnt == 0 or det <= 1e-12 * (srr + scc) ** 2 or srr + scc <= 0.0:
        return np.nan, np.nan, np.nan, conv, True
    e_r = -(scc * srt - src * sct) / det
    e_c = -(-src * srt + srr * sct) / det
    tr = 0.5 * (srr + scc)
    lam = (tr - math.sqrt(max(tr * tr - det, 0.0))) / cnt
    # a step larger than 2 px is not trusted: move at most 2 px and look again
    e_r = min(max(e_r, -2.0), 2.0)
    e_c = min(max(e_c, -2.0), 2.0)
    # converged: within the fit's linear range (a residual near 1/2 px may alternate
    # between two neighbouring offsets until n_iter)
    conv = 1.0 if abs(e_r) <= 1.0 and abs(e_c) <= 1.0 else 0.0
    return ir + e_r, ic + e_c, lam, conv, abs(e_r) <= 0.5 and abs(e_c) <= 0.5


@njit(cache=True, nogil=True, inline="always", fastmath=_DETERMINISTIC_FASTMATH)
def _pixel_terms(af, bf, qa, qb, sr, sc):
    """At flat index ``qa`` of frame a and ``qb`` of frame b: the mean of both frames'
    derivatives along rows and columns, ``(f[-2] - 8 f[-1] + 8 f[1] - f[2]) / 12``
    (4th-order central differences: the 3-point one underestimates the slope of a blurred edge
    by ~5 %, which would inflate every sub-pixel residual by as much), and ``b - a``.  Computed
    here rather than stored: two images read instead of six.

    ``sr``, ``sc``: the flat-index steps to the next row and the next column (``w, 1`` for
    row-major images of width ``w``; ``1, h`` for transposed ones of height ``h``, where a
    column is contiguous): the same expressions in the same order either way, so the same
    numbers."""
    c8 = np.float32(8.0)
    k = np.float32(1.0 / 24.0)  # 1/12 of the difference, 1/2 of the mean of both frames
    # unsigned indices (all are >= 0 here): numba then skips its negative-index wrap-around
    # test on each of the 18 loads, which otherwise costs several times the arithmetic
    a0 = np.uint64(qa)
    b0 = np.uint64(qb)
    c1 = np.uint64(sc)
    c2 = np.uint64(2 * sc)
    r1 = np.uint64(sr)
    r2 = np.uint64(2 * sr)
    gc = (
        (af[a0 - c2] - af[a0 + c2])
        + c8 * (af[a0 + c1] - af[a0 - c1])
        + (bf[b0 - c2] - bf[b0 + c2])
        + c8 * (bf[b0 + c1] - bf[b0 - c1])
    ) * k
    gr = (
        (af[a0 - r2] - af[a0 + r2])
        + c8 * (af[a0 + r1] - af[a0 - r1])
        + (bf[b0 - r2] - bf[b0 + r2])
        + c8 * (bf[b0 + r1] - bf[b0 - r1])
    ) * k
    return gr, gc, bf[b0] - af[a0]


@njit(cache=True, nogil=True, fastmath=_DETERMINISTIC_FASTMATH)
def lk_refine(a, b, r0, c0, win, dr, dc, n_iter, margin, out):
    """Symmetric gradient (Lucas-Kanade) refinement with integer window offsets.

    Window k of frame a is taken at ``(r0, c0) - lo`` and of frame b at ``(r0, c0) + hi`` with
    ``lo = floor(D / 2)``, ``hi = D - lo`` and ``D = round(d)`` the integer part of the current
    estimate ``d = (dr[k], dc[k])``.  The residual ``e`` (|e| <= 1/2 at convergence) solves
    ``G e = -sum g (B' - A')`` with ``g`` the mean gradient of both windows (see
    :func:`_pixel_terms`); pixels where either sample is within ``margin`` (>= 2) px of the
    image border (where the blur and the derivative see beyond the image) are left out.
    ``out[k] = (dr, dc, lambda_min, n_used, converged)``, where ``lambda_min`` is the smaller
    eigenvalue of ``G`` per used pixel (NaN when singular) and ``converged`` is 1 when the
    last residual was within 1 px, else 0 (``out`` has shape (n, 5)); with a sixth column,
    ``out[k, 5]`` is the fit's match residual (:func:`_match_residual`).
    """
    h, w = a.shape
    n = r0.shape[0]
    af = a.reshape(-1)
    bf = b.reshape(-1)
    tmp = np.zeros(7)
    for k in range(n):
        er = dr[k]
        ec = dc[k]
        lam = np.nan
        used = 0.0
        conv = 0.0
        for _ in range(n_iter):
            ir = int(math.floor(er + 0.5))
            ic = int(math.floor(ec + 0.5))
            # the window is one block of its own size
            _block_sums(af, bf, h, w, r0[k], c0[k], win, ir, ic, margin, tmp)
            used = tmp[5]
            er, ec, lam, conv, done = _lk_step(
                tmp[0], tmp[1], tmp[2], tmp[3], tmp[4], tmp[5], ir, ic, conv
            )
            if done:
                break
        out[k, 0] = er
        out[k, 1] = ec
        out[k, 2] = lam
        out[k, 3] = used
        out[k, 4] = conv
        if out.shape[1] > 5:
            out[k, 5] = _match_residual(
                tmp[0], tmp[1], tmp[2], tmp[3], tmp[4], tmp[6], er - ir, ec - ic
            )
    return out


@njit(cache=True, nogil=True, inline="always")
def _match_residual(srr, src, scc, srt, sct, stt, er, ec):
    """The linearized mismatch ``sum (B' - A' + g . e)^2`` left at the residual ``e = (er,
    ec)`` from the gradient-fit sums of the last integer offset, over ``srr + scc`` (px^2:
    about the squared displacement error of the share of the gradient the fit does not
    explain; ~1e-3 for a clean rigid match).  NaN if singular."""
    tr = srr + scc
    if not (tr > 0.0 and np.isfinite(er) and np.isfinite(ec)):
        return np.nan
    res = stt + 2.0 * (er * srt + ec * sct) + er * er * srr + 2.0 * er * ec * src
    return max(res + ec * ec * scc, 0.0) / tr


@njit(cache=True, nogil=True)
def peak_fit(planes, out):
    """Integer peak, 3-point Gaussian sub-pixel offset and peak ratio of each plane.

    ``out[k] = (dr, dc, peak, ratio)`` with ``dr, dc`` measured from the plane centre; the ratio is
    the primary peak over the highest local maximum outside the primary's 3 x 3 neighbourhood
    (inf when there is none).  Peaks on the plane border get no sub-pixel offset.
    """
    n, m, _ = planes.shape
    c = m // 2
    for k in range(n):
        best = -1.0
        bi = c
        bj = c
        for i in range(m):
            for j in range(m):
                if planes[k, i, j] > best:
                    best = planes[k, i, j]
                    bi = i
                    bj = j
        sec = 0.0
        for i in range(m):
            for j in range(m):
                if abs(i - bi) <= 1 and abs(j - bj) <= 1:
                    continue
                v = planes[k, i, j]
                ismax = True
                for di in range(-1, 2):
                    for dj in range(-1, 2):
                        ii = i + di
                        jj = j + dj
                        if 0 <= ii < m and 0 <= jj < m and planes[k, ii, jj] > v:
                            ismax = False
                if ismax and v > sec:
                    sec = v
        fr = 0.0
        fc = 0.0
        if 0 < bi < m - 1 and best > 0.0:
            fr = _gauss3(planes[k, bi - 1, bj], best, planes[k, bi + 1, bj])
        if 0 < bj < m - 1 and best > 0.0:
            fc = _gauss3(planes[k, bi, bj - 1], best, planes[k, bi, bj + 1])
        out[k, 0] = bi - c + fr
        out[k, 1] = bj - c + fc
        out[k, 2] = best
        out[k, 3] = best / sec if sec > 0.0 else np.inf
    return out


@njit(cache=True, nogil=True)
def _gauss3(lo, mid, hi):
    eps = 1e-6 * mid
    lo = max(lo, eps)
    hi = max(hi, eps)
    ll = math.log(lo)
    lm = math.log(mid)
    lh = math.log(hi)
    den = 2.0 * (ll - 2.0 * lm + lh)
    if den >= 0.0:
        return 0.0
    f = (ll - lh) / den
    return min(max(f, -0.5), 0.5)


@njit(cache=True, nogil=True)
def _median(buf, n):
    # insertion sort of the first n values (n <= 48)
    for i in range(1, n):
        v = buf[i]
        j = i - 1
        while j >= 0 and buf[j] > v:
            buf[j + 1] = buf[j]
            j -= 1
        buf[j + 1] = v
    if n % 2 == 1:
        return buf[n // 2]
    return 0.5 * (buf[n // 2 - 1] + buf[n // 2])


@njit(cache=True, nogil=True, inline="always")
def _sort2(a, b):
    return min(a, b), max(a, b)


@njit(cache=True, nogil=True)
def _median8(x0, x1, x2, x3, x4, x5, x6, x7):
    """Median of 8 numbers (mean of the 4th and 5th smallest): a branch-free sorting network
    (Batcher's odd-even merge sort, 19 compare-exchanges)."""
    x0, x1 = _sort2(x0, x1)
    x2, x3 = _sort2(x2, x3)
    x4, x5 = _sort2(x4, x5)
    x6, x7 = _sort2(x6, x7)
    x0, x2 = _sort2(x0, x2)
    x1, x3 = _sort2(x1, x3)
    x4, x6 = _sort2(x4, x6)
    x5, x7 = _sort2(x5, x7)
    x1, x2 = _sort2(x1, x2)
    x5, x6 = _sort2(x5, x6)
    x0, x4 = _sort2(x0, x4)
    x1, x5 = _sort2(x1, x5)
    x2, x6 = _sort2(x2, x6)
    x3, x7 = _sort2(x3, x7)
    x2, x4 = _sort2(x2, x4)
    x3, x5 = _sort2(x3, x5)
    x1, x2 = _sort2(x1, x2)
    x3, x4 = _sort2(x3, x4)
    x5, x6 = _sort2(x5, x6)
    return 0.5 * (x3 + x4)


@njit(cache=True, nogil=True)
def _residual8(b, f, eps):
    """|f - median(b)| / (median(|b - median(b)|) + eps) for the 8 values of ``b``."""
    med = _median8(b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7])
    fl = _median8(
        abs(b[0] - med),
        abs(b[1] - med),
        abs(b[2] - med),
        abs(b[3] - med),
        abs(b[4] - med),
        abs(b[5] - med),
        abs(b[6] - med),
        abs(b[7] - med),
    )
    return abs(f - med) / (fl + eps)


@njit(cache=True, nogil=True)
def median_test(u, v, threshold, eps, where, out):
    """Normalized median test on the 3 x 3 neighbourhood (see granpiv.piv.validate), at the
    points where ``where`` is True (``out`` True elsewhere): :func:`median_test_at`."""
    ny, nx = u.shape
    at = np.empty((2, ny * nx), np.int64)
    n = 0
    for i in range(ny):
        for j in range(nx):
            out[i, j] = True
            if where[i, j]:
                at[0, n], at[1, n] = i, j
                n += 1
    return median_test_at(u, v, threshold, eps, at, n, out)


@njit(cache=True, nogil=True)
def median_test_at(u, v, threshold, eps, at, n, out):
    """:func:`median_test` of the points ``at[:, :n]`` (rows, columns) into ``out`` (the
    other points untouched).

    A point with all 8 neighbours finite (the common case) goes through a branch-free
    sorting network; the others through an insertion sort of their finite neighbours.
    """
    ny, nx = u.shape
    bu = np.empty(8)
    bv = np.empty(8)
    res = np.empty(8)
    for k in range(n):
        i, j = at[0, k], at[1, k]
        if not (np.isfinite(u[i, j]) and np.isfinite(v[i, j])):
            out[i, j] = False
            continue
        m = 0
        for di in range(-1, 2):
            for dj in range(-1, 2):
                if di == 0 and dj == 0:
                    continue
                ii = i + di
                jj = j + dj
                if 0 <= ii < ny and 0 <= jj < nx:
                    a = u[ii, jj]
                    b = v[ii, jj]
                    if np.isfinite(a) and np.isfinite(b):
                        bu[m] = a
                        bv[m] = b
                        m += 1
        if m < 2:
            out[i, j] = True
            continue
        if m == 8:
            ru = _residual8(bu, u[i, j], eps)
            rv = _residual8(bv, v[i, j], eps)
            out[i, j] = math.sqrt(ru * ru + rv * rv) <= threshold
            continue
        r2 = 0.0
        for comp in range(2):
            buf = bu if comp == 0 else bv
            f = u[i, j] if comp == 0 else v[i, j]
            for q in range(m):
                res[q] = buf[q]
            med = _median(res, m)
            for q in range(m):
                res[q] = abs(buf[q] - med)
            fl = _median(res, m)
            r = abs(f - med) / (fl + eps)
            r2 += r * r
        out[i, j] = math.sqrt(r2) <= threshold
    return out


@njit(cache=True, nogil=True)
def replace_median(u, v, bad, max_radius, ou, ov):
    """Bad vectors -> median of the good finite neighbours in a growing square (NaN if none)."""
    ny, nx = u.shape
    m = (2 * max_radius + 1) ** 2
    bu = np.empty(m)
    bv = np.empty(m)
    for i in range(ny):
        for j in range(nx):
            ou[i, j] = u[i, j]
            ov[i, j] = v[i, j]
            if not bad[i, j]:
                continue
            ou[i, j], ov[i, j] = _replace_point(u, v, i, j, max_radius, bu, bv, bad, True)
    return ou, ov


@njit(cache=True, nogil=True)
def _replace_point(u, v, i, j, max_radius, bu, bv, bad, use_bad):
    """:func:`replace_median`'s value at (i, j): the median of the finite neighbours (both
    components; not ``bad`` ones if ``use_bad``, else the other bad points must be NaN) in
    the smallest square of radius up to ``max_radius`` that holds one, NaN if none; ``bu``,
    ``bv``: scratch."""
    ny, nx = u.shape
    for rad in range(1, max_radius + 1):
        n = 0
        for ii in range(max(0, i - rad), min(ny, i + rad + 1)):
            for jj in range(max(0, j - rad), min(nx, j + rad + 1)):
                if use_bad and bad[ii, jj]:
                    continue
                a = u[ii, jj]
                b = v[ii, jj]
                if np.isfinite(a) and np.isfinite(b):
                    bu[n] = a
                    bv[n] = b
                    n += 1
        if n > 0:
            return _median(bu, n), _median(bv, n)
    return np.nan, np.nan


@njit(cache=True, nogil=True)
def grid_points(flat, nx):
    """(rows, columns), (2, n), of the flat indices ``flat`` of a grid nx wide (a division
    only where the row changes: the indices of a grid's windows come row by row)."""
    out = np.empty((2, flat.shape[0]), np.int64)
    r0 = r1 = 0
    i = 0
    for k in range(flat.shape[0]):
        p = flat[k]
        if not r0 <= p < r1:
            i = p // nx
            r0 = i * nx
            r1 = r0 + nx
        out[0, k] = i
        out[1, k] = p - r0
    return out


@njit(cache=True, nogil=True)
def fill_holes(u, v, sel, ou, ov):
    """The predictor (u, v) with its non-finite points among ``sel`` (flat indices, in
    order) replaced by the median of their finite neighbours (as :func:`replace_median`,
    radius 3), else 0, into (ou, ov).  Returns False (``ou``, ``ov`` untouched) when there
    is no such point."""
    ny, nx = u.shape
    holes = np.empty(sel.shape[0], np.int64)
    n = 0
    rc = grid_points(sel, nx)
    for k in range(sel.shape[0]):
        i, j, p = rc[0, k], rc[1, k], sel[k]
        if not (np.isfinite(u[i, j]) and np.isfinite(v[i, j])):
            holes[n] = p
            n += 1
    if n == 0:
        return False
    ou[:, :] = u
    ov[:, :] = v
    bu = np.empty(49)
    bv = np.empty(49)
    nobad = np.zeros((1, 1), np.bool_)
    for k in range(n):
        i, j = holes[k] // nx, holes[k] % nx
        a, b = _replace_point(u, v, i, j, 3, bu, bv, nobad, False)
        if not (np.isfinite(a) and np.isfinite(b)):
            a = b = 0.0
        ou[i, j] = a
        ov[i, j] = b
    return True


@njit(cache=True, nogil=True, inline="always")
def _fit_row_at(res, k, f, i):
    """``f[:4, i]`` = u (dc), v (-dr), lambda and q of the fine fit's row ``res[k]``."""
    f[0, i] = res[k, 1]
    f[1, i] = -res[k, 0]
    f[2, i] = res[k, 2]
    f[3, i] = res[k, 5]


@njit(cache=True, nogil=True)
def fit_fields(res, idx, dr0, dc0, f, conv):
    """A fit's fields on the grid (flat, n points) from the fine fit's rows ``res`` ((m, 6):
    dr, dc, lambda, used, converged, q) of the points ``idx`` started at (dr0, dc0): ``f``
    ((6, n)) = u (dc), v (-dr), lambda, q, the start's dr and dc, NaN elsewhere; ``conv``
    ((n,)) the converged flags, False elsewhere."""
    f[:, :] = np.nan
    conv[:] = False
    for k in range(idx.shape[0]):
        i = idx[k]
        _fit_row_at(res, k, f, i)
        f[4, i] = dr0[k]
        f[5, i] = dc0[k]
        conv[i] = res[k, 4] > 0


@njit(cache=True, nogil=True)
def refit_fields(res, idx, same, bad, first, f):
    """The second chance's re-fits on the grid (flat, n points) at the rejected windows
    ``bad`` only (flat indices; ``f``'s other entries are left as they were): ``f`` ((4, n))
    = u (dc), v (-dr), lambda and q of the fine fit's rows ``res`` ((m, 6), as
    :func:`fit_fields`) at the windows ``idx``, the first fit's (``first`` = (u, v, lambda,
    q), each (ny, nx)) at the windows ``same``, NaN at the others."""
    fu, fv, flam, fq = first
    for k in range(bad.shape[0]):
        for t in range(4):
            f[t, bad[k]] = np.nan
    for k in range(idx.shape[0]):
        _fit_row_at(res, k, f, idx[k])
    nx = fu.shape[1]
    for k in range(same.shape[0]):
        s = same[k]
        i, j = s // nx, s % nx
        f[0, s] = fu[i, j]
        f[1, s] = fv[i, j]
        f[2, s] = flam[i, j]
        f[3, s] = fq[i, j]


@njit(cache=True, nogil=True)
def validate_fit(u, v, lam, opt, flags, limits, sel, out):
    """Validity of a fit's vectors (see :func:`granpiv.piv.passes._validate`) into ``out``.

    ``opt`` = (conv, ratio, keep, where, q), each (ny, nx), used as ``flags`` (5 booleans)
    say: u is NaN where not ``conv``; valid needs ``ratio >= min_ratio``; ``keep`` windows
    are valid; only ``where`` windows face the median test; a window with ``q <= q_good``
    passes it.  ``limits`` = (min_eigen, min_ratio, q_good, threshold, eps).  A window is
    valid when its u is finite, its eigenvalue at least ``min_eigen`` (and so on), and it
    passes the normalized median test (:func:`median_test`) among the valid ones.  Only the
    windows ``sel`` (flat indices) can be valid: u is NaN and ``keep`` False elsewhere."""
    conv, ratio, keep, where, q = opt
    use_conv, use_ratio, use_keep, use_where, use_good = flags
    min_eigen, min_ratio, q_good, threshold, eps = limits
    ny, nx = u.shape
    mu = np.full((ny, nx), np.nan)
    mv = np.full((ny, nx), np.nan)
    out[:, :] = False
    at = np.empty((2, sel.shape[0]), np.int64)
    n = 0
    rc = grid_points(sel, nx)
    for k in range(sel.shape[0]):
        i, j = rc[0, k], rc[1, k]
        uu = u[i, j] if not use_conv or conv[i, j] else np.nan
        ok = np.isfinite(uu) and lam[i, j] >= min_eigen
        if use_ratio:
            ok = ok and ratio[i, j] >= min_ratio
        if use_keep:
            ok = ok or keep[i, j]
        good = use_good and q[i, j] <= q_good
        if ok:
            mu[i, j] = uu
            mv[i, j] = v[i, j]
        if ok and not good and (not use_where or where[i, j]):
            at[0, n], at[1, n] = i, j
            n += 1
        out[i, j] = ok
    return median_test_at(mu, mv, threshold, eps, at, n, out)


@njit(cache=True, nogil=True)
def refit_starts(u, v, valid, bad, start, body, use_body):
    """The second chance's windows: of the rejected windows ``bad`` (flat indices), those
    whose valid neighbours' median (as :func:`replace_median` of the valid vectors, radius 3)
    is finite.  Those to re-fit with their starts (dr = -median v, dc = median u), and those
    whose start rounds as their first one (``start``, (2, ny, nx)) and did not take the body
    pass's result (``body``, if ``use_body``): their first fit is taken again.  Returns
    (refit, dr0, dc0, same)."""
    ny, nx = u.shape
    n = bad.shape[0]
    mu = np.full((ny, nx), np.nan)
    mv = np.full((ny, nx), np.nan)
    for i in range(ny):
        for j in range(nx):
            if valid[i, j]:
                mu[i, j] = u[i, j]
                mv[i, j] = v[i, j]
    idx = np.empty(n, np.int64)
    dr0 = np.empty(n)
    dc0 = np.empty(n)
    same = np.empty(n, np.int64)
    nr = ns = 0
    bu = np.empty(49)
    bv = np.empty(49)
    for k in range(n):
        i, j = bad[k] // nx, bad[k] % nx
        ru, rv = _replace_point(mu, mv, i, j, 3, bu, bv, valid, False)
        if not np.isfinite(ru):
            continue
        dr, dc = -rv, ru
        rep = np.floor(dr + 0.5) == np.floor(start[0, i, j] + 0.5)
        rep = rep and np.floor(dc + 0.5) == np.floor(start[1, i, j] + 0.5)
        if rep and not (use_body and body[i, j]):
            same[ns] = bad[k]
            ns += 1
        else:
            idx[nr], dr0[nr], dc0[nr] = bad[k], dr, dc
            nr += 1
    return idx[:nr], dr0[:nr], dc0[:nr], same[:ns]


@njit(cache=True, nogil=True)
def second_chance_merge(first, bad, refit, use_good, limits, uv, valid_out):
    """The second chance's result (see :func:`granpiv.piv.passes._second_chance`) into ``uv``
    ((2, ny, nx): u, v) and ``valid_out``.

    ``first`` = (u, v, valid, ratio_ok): the first fit, its validity and the windows whose
    peak ratio passes; ``bad``: the rejected windows (flat indices, not valid; no other
    window is re-fitted); ``refit`` = (u, v, lambda, q): their re-fit.  A re-fit is taken
    (rescued) when it validates among the valid windows (as :func:`validate_fit`, the valid
    windows kept, only the re-fits tested) and its peak ratio passes; the windows still
    rejected get the median of their valid neighbours (as :func:`replace_median`).
    """
    u, v, valid, ratio_ok = first
    ru, rv, rlam, rq = refit
    min_eigen, _, q_good, threshold, eps = limits
    ny, nx = u.shape
    # the valid vectors, with the re-fits that are regular
    mu = np.full((ny, nx), np.nan)
    mv = np.full((ny, nx), np.nan)
    for i in range(ny):
        for j in range(nx):
            uv[0, i, j] = u[i, j]
            uv[1, i, j] = v[i, j]
            valid_out[i, j] = valid[i, j]
            if valid[i, j]:
                mu[i, j] = u[i, j]
                mv[i, j] = v[i, j]
    n = bad.shape[0]
    state = np.zeros(n, np.int64)  # 1 regular, 2 rescued
    for k in range(n):
        i, j = bad[k] // nx, bad[k] % nx
        if np.isfinite(ru[i, j]) and rlam[i, j] >= min_eigen:
            state[k] = 1
            mu[i, j] = ru[i, j]
            mv[i, j] = rv[i, j]
    at = np.empty((2, n), np.int64)
    m = 0
    for k in range(n):
        i, j = bad[k] // nx, bad[k] % nx
        if state[k] == 1 and not (use_good and rq[i, j] <= q_good):
            at[0, m], at[1, m] = i, j
            m += 1
    passed = np.ones((ny, nx), np.bool_)
    median_test_at(mu, mv, threshold, eps, at, m, passed)
    for k in range(n):
        i, j = bad[k] // nx, bad[k] % nx
        if state[k] == 1 and passed[i, j] and ratio_ok[i, j]:
            state[k] = 2
    for k in range(n):
        i, j = bad[k] // nx, bad[k] % nx
        if state[k] == 2:
            uv[0, i, j] = ru[i, j]
            uv[1, i, j] = rv[i, j]
            valid_out[i, j] = True
        else:
            mu[i, j] = np.nan
            mv[i, j] = np.nan
    bu, bv = np.empty(49), np.empty(49)
    for k in range(n):
        if state[k] != 2:
            i, j = bad[k] // nx, bad[k] % nx
            uv[0, i, j], uv[1, i, j] = _replace_point(mu, mv, i, j, 3, bu, bv, valid, False)


@njit(cache=True, nogil=True, fastmath=_DETERMINISTIC_FASTMATH)
def _block_sums(af, bf, h, w, r, c, g, ir, ic, margin, s):
    """Gradient-fit sums of the g x g block at (r, c) for the integer displacement (ir, ic).

    The two images are flat views of (h, w) arrays (2-D indexing in the inner loop is ~5x
    slower); ``s`` receives (srr, src, scc, srt, sct, pixel count, stt).
    """
    lr = ir // 2
    lc = ic // 2
    hr = ir - lr
    hc = ic - lc
    srr = 0.0
    src = 0.0
    scc = 0.0
    srt = 0.0
    sct = 0.0
    stt = 0.0
    cnt = 0
    xa0 = c - lc
    xb0 = c + hc
    jlo = max(0, max(margin - xa0, margin - xb0))
    jhi = min(g, min(w - margin - xa0, w - margin - xb0))
    for i in range(g):
        ya = r + i - lr
        yb = r + i + hr
        if ya < margin or ya >= h - margin or yb < margin or yb >= h - margin:
            continue
        pa = ya * w + xa0
        pb = yb * w + xb0
        prr = np.float32(0.0)
        prc = np.float32(0.0)
        pcc = np.float32(0.0)
        prt = np.float32(0.0)
        pct = np.float32(0.0)
        ptt = np.float32(0.0)
        if jlo == 0 and jhi == 16:
            # literal trip count: unrolled and vectorized (a runtime 16 is not)
            for j in range(16):
                gr, gc, it = _pixel_terms(af, bf, pa + j, pb + j, w, 1)
                prr += gr * gr
                prc += gr * gc
                pcc += gc * gc
                prt += gr * it
                pct += gc * it
                ptt += it * it
        elif jlo == 0 and jhi == 8:  # the blocks of 16-px windows on an 8-px grid
            for j in range(8):
                gr, gc, it = _pixel_terms(af, bf, pa + j, pb + j, w, 1)
                prr += gr * gr
                prc += gr * gc
                pcc += gc * gc
                prt += gr * it
                pct += gc * it
                ptt += it * it
        else:
            for j in range(jlo, jhi):
                gr, gc, it = _pixel_terms(af, bf, pa + j, pb + j, w, 1)
                prr += gr * gr
                prc += gr * gc
                pcc += gc * gc
                prt += gr * it
                pct += gc * it
                ptt += it * it
        srr += prr
        src += prc
        scc += pcc
        srt += prt
        sct += pct
        stt += ptt
        cnt += max(jhi - jlo, 0)
    s[0] = srr
    s[1] = src
    s[2] = scc
    s[3] = srt
    s[4] = sct
    s[5] = cnt
    s[6] = stt


@njit(cache=True, nogil=True)
def lk_refine_blocks(a, b, r0, c0, win, g, org_r, org_c, dr, dc, n_iter, margin, out):
    """:func:`lk_refine` with the window sums assembled from g x g blocks.

    Overlapping windows share blocks; a block's sums for one integer displacement are computed
    once and reused by every window that needs them (a two-entry cache per block), so with
    4-fold overlap and a smooth displacement field most pixels are visited once instead of 4
    times.  Requires every ``r0 - org_r``, ``c0 - org_c`` and ``win`` to be multiples of ``g``.
    Same output as :func:`lk_refine` (to round-off).
    """
    h, w = a.shape
    cache = block_cache(h, w, g, org_r, org_c, False)
    args = (r0, c0, win, g, org_r, org_c, dr, dc, n_iter, margin, out)
    return _refine_blocks(a, b, h, w, False, *args, *cache, 1)


@njit(cache=True, nogil=True)
def lk_refine_blocks_t(at, bt, r0, c0, win, g, org_r, org_c, dr, dc, n_iter, margin, out):
    """:func:`lk_refine_blocks` on the transposed images ``at = a.T``, ``bt = b.T`` (C-contiguous,
    shape (w, h)): the same numbers (:func:`_block_sums_t`), several times faster; g <= 16."""
    w, h = at.shape
    cache = block_cache(h, w, g, org_r, org_c, True)
    args = (r0, c0, win, g, org_r, org_c, dr, dc, n_iter, margin, out)
    return _refine_blocks(at, bt, h, w, True, *args, *cache, 1)


@njit(cache=True, nogil=True)
def block_cache(h, w, g, org_r, org_c, transposed):
    """A fresh block cache of :func:`lk_refine_blocks_cached` for (h, w) images: two entries
    a block, each the block's 7 sums and, as the int64 bits of its 8th value, its key (stamp
    and integer offset, :func:`_block_key`; -1: nothing cached), so that a look-up reads one
    cache line; and which entry is replaced next.  The blocks are laid out as the images'
    memory, block rows first, or block columns first for transposed images."""
    nbr = (h - org_r) // g + 1
    nbc = (w - org_c) // g + 1
    n = nbr * nbc
    val = np.zeros((2 * n, 8))
    val.reshape(-1).view(np.int64)[7::8] = -1
    return val, np.zeros(n, np.uint8)


@njit(cache=True, nogil=True, inline="always")
def _block_key(stamp, ir, ic):
    """One int64 for (stamp, ir, ic), 1 <= stamp < 2^31, |ir|, |ic| < 2^15 (-1 when the
    offset is outside: such a block is computed, not cached)."""
    if abs(ir) >= 32768 or abs(ic) >= 32768:
        return -1
    return (stamp << 32) | ((ir + 32768) << 16) | (ic + 32768)


@njit(cache=True, nogil=True)
def lk_refine_blocks_cached(
    a,
    b,
    transposed,
    r0,
    c0,
    win,
    g,
    org_r,
    org_c,
    dr,
    dc,
    n_iter,
    margin,
    val,
    slot,
    stamp,
    out,
):
    """:func:`lk_refine_blocks` (or ``_t`` when ``transposed``) with the block cache given
    (:func:`block_cache`): entries stamped ``stamp`` (>= 1) are taken as computed on these
    images with these settings, so the fits of one pair may share one cache under one stamp
    (a new pair takes a new stamp: nothing is cleared).  The same numbers: a block's sums
    do not depend on when they are computed."""
    if transposed:
        w, h = a.shape
    else:
        h, w = a.shape
    args = (r0, c0, win, g, org_r, org_c, dr, dc, n_iter, margin, out)
    return _refine_blocks(a, b, h, w, transposed, *args, val, slot, stamp)


@njit(cache=True, nogil=True)
def _refine_blocks(
    a, b, h, w, transposed, r0, c0, win, g, org_r, org_c, dr, dc, n_iter, margin, out, val,
    slot, stamp
):  # fmt: skip
    """The body of :func:`lk_refine_blocks` (images of shape (h, w), or transposed; the
    block cache ``val``, ``slot`` as :func:`block_cache`, entries of ``stamp``)."""
    acc = np.zeros(96, np.float32)
    n = r0.shape[0]
    nb = win // g
    tmp = np.zeros(7)
    af = a.reshape(-1)
    bf = b.reshape(-1)
    nbr = (h - org_r) // g + 1
    nbc = (w - org_c) // g + 1
    key = val.reshape(-1).view(np.int64)  # an entry's key in its 8th value (one cache line)
    # windows in the order of the images' memory: for transposed images column by column
    # (along a grid row a block's columns are a frame height apart: ~3x the cache misses);
    # a window's numbers do not depend on the order (a block's sums are the same whenever
    # they are computed)
    order = _column_order(c0, org_c, g, w) if transposed else np.arange(n)
    for kk in range(n):
        k = order[kk]
        er = dr[k]
        ec = dc[k]
        lam = np.nan
        used = 0.0
        conv = 0.0
        p0 = (r0[k] - org_r) // g
        q0 = (c0[k] - org_c) // g
        if transposed and kk + 2 < n:  # ask for the cache entries of the window after next
            kn = order[kk + 2]
            pn = (r0[kn] - org_r) // g
            qn = (c0[kn] - org_c) // g
            for q in range(qn, qn + nb):
                for p in range(pn, pn + nb):
                    prefetch(val, 16 * (q * nbr + p))
                    prefetch(val, 16 * (q * nbr + p) + 8)
        for _ in range(n_iter):
            ir = int(math.floor(er + 0.5))
            ic = int(math.floor(ec + 0.5))
            srr = 0.0
            src = 0.0
            scc = 0.0
            srt = 0.0
            sct = 0.0
            cnt = 0.0
            stt = 0.0
            kv = _block_key(stamp, ir, ic)
            for p in range(p0, p0 + nb):
                for q in range(q0, q0 + nb):
                    b0 = q * nbr + p if transposed else p * nbc + q
                    # two cache entries per block: the predictor's and the converged offset
                    e = 2 * b0
                    if kv < 0 or (key[8 * e + 7] != kv and key[8 * e + 15] != kv):
                        e += slot[b0]
                        slot[b0] = 1 - slot[b0]
                        rb = org_r + p * g
                        cb = org_c + q * g
                        if transposed:
                            # (pointers taken here, where the arrays are in use: numba frees an
                            # array after its last use, and a pointer does not keep it)
                            ap, bp, accp = data_ptr(af), data_ptr(bf), data_ptr(acc)
                            sums = _block_sums_p(ap, bp, h, w, rb, cb, g, ir, ic, margin, accp)
                            for t in range(7):
                                val[e, t] = sums[t]
                        else:
                            _block_sums(af, bf, h, w, rb, cb, g, ir, ic, margin, tmp)
                            for t in range(7):
                                val[e, t] = tmp[t]
                        key[8 * e + 7] = kv
                    elif key[8 * e + 7] != kv:
                        e += 1
                    srr += val[e, 0]
                    src += val[e, 1]
                    scc += val[e, 2]
                    srt += val[e, 3]
                    sct += val[e, 4]
                    cnt += val[e, 5]
                    stt += val[e, 6]
            used = cnt
            er, ec, lam, conv, done = _lk_step(srr, src, scc, srt, sct, cnt, ir, ic, conv)
            if done:
                break
        out[k, 0] = er
        out[k, 1] = ec
        out[k, 2] = lam
        out[k, 3] = used
        out[k, 4] = conv
        if out.shape[1] > 5:
            out[k, 5] = _match_residual(srr, src, scc, srt, sct, stt, er - ir, ec - ic)
    return out


@njit(cache=True, nogil=True)
def _column_order(c0, org_c, g, w):
    """The indices of the windows sorted by block column ``(c0 - org_c) // g`` (stable: a
    counting sort, O(n))."""
    n = c0.shape[0]
    nbc = (w - org_c) // g + 2
    start = np.zeros(nbc + 1, np.int64)
    for k in range(n):
        start[(c0[k] - org_c) // g + 1] += 1
    for j in range(nbc):
        start[j + 1] += start[j]
    order = np.empty(n, np.int64)
    for k in range(n):
        j = (c0[k] - org_c) // g
        order[start[j]] = k
        start[j] += 1
    return order


@njit(cache=True, nogil=True, inline="always", fastmath=_DETERMINISTIC_FASTMATH)
def _column_terms8(f, q, m2, m1, p1, p2):
    """One frame's part of :func:`_pixel_terms` for 8 rows side by side (lanes) at flat index
    ``q .. q + 7`` of a transposed image ``f``: the column differences from the columns two
    and one before and after (``m2``, ``m1``, ``p1``, ``p2``, already loaded), the row
    differences read here, and the centre."""
    one = np.uint64(1)
    two = np.uint64(2)
    dc1 = m2 - p2
    dc2 = p1 - m1
    dr1 = load8(f, q - two) - load8(f, q + two)
    dr2 = load8(f, q + one) - load8(f, q - one)
    return dc1, dc2, dr1, dr2


@njit(cache=True, nogil=True, inline="always", fastmath=_DETERMINISTIC_FASTMATH)
def _lane_sums8(at, bt, pa, pb, h, ncol, acc, lane0):
    """The six float32 sums of :func:`_block_sums_t` of 8 rows side by side (lanes) over
    ``ncol`` columns in order, from flat indices ``pa``, ``pb`` (first column, first row)
    on, stored at ``acc[16 t + lane0 ...]`` for sum t: :func:`_pixel_terms`' expressions in
    its order, lane by lane (each column's centre is loaded once and kept for its
    neighbours' differences)."""
    c8 = splat8(np.float32(8.0))
    k = splat8(np.float32(1.0 / 24.0))
    z = splat8(np.float32(0.0))
    s0 = z
    s1 = z
    s2 = z
    s3 = z
    s4 = z
    s5 = z
    h2 = np.uint64(2) * h
    am2 = load8(at, pa - h2)
    am1 = load8(at, pa - h)
    a0 = load8(at, pa)
    ap1 = load8(at, pa + h)
    bm2 = load8(bt, pb - h2)
    bm1 = load8(bt, pb - h)
    b0 = load8(bt, pb)
    bp1 = load8(bt, pb + h)
    for j in range(ncol):
        qa = pa + np.uint64(j) * h
        qb = pb + np.uint64(j) * h
        ap2 = load8(at, qa + h2)
        bp2 = load8(bt, qb + h2)
        prefetch(at, qa + h2 + _PREFETCH_AHEAD)
        prefetch(bt, qb + h2 + _PREFETCH_AHEAD)
        ac1, ac2, ar1, ar2 = _column_terms8(at, qa, am2, am1, ap1, ap2)
        bc1, bc2, br1, br2 = _column_terms8(bt, qb, bm2, bm1, bp1, bp2)
        gc = (ac1 + c8 * ac2 + bc1 + c8 * bc2) * k
        gr = (ar1 + c8 * ar2 + br1 + c8 * br2) * k
        it = b0 - a0
        if HAS_FMA:  # the scalar kernels' contracted `s += x * y`, fused explicitly
            s0 = fma8(gr, gr, s0)
            s1 = fma8(gr, gc, s1)
            s2 = fma8(gc, gc, s2)
            s3 = fma8(gr, it, s3)
            s4 = fma8(gc, it, s4)
            s5 = fma8(it, it, s5)
        else:
            s0 = s0 + gr * gr
            s1 = s1 + gr * gc
            s2 = s2 + gc * gc
            s3 = s3 + gr * it
            s4 = s4 + gc * it
            s5 = s5 + it * it
        am2, am1, a0, ap1 = am1, a0, ap1, ap2
        bm2, bm1, b0, bp1 = bm1, b0, bp1, bp2
    store8(acc, lane0, s0)
    store8(acc, 16 + lane0, s1)
    store8(acc, 32 + lane0, s2)
    store8(acc, 48 + lane0, s3)
    store8(acc, 64 + lane0, s4)
    store8(acc, 80 + lane0, s5)


@njit(cache=True, nogil=True)
def _block_sums_t(at, bt, h, w, r, c, g, ir, ic, margin, s, acc):
    """:func:`_block_sums` reading the transposed images ``at``, ``bt`` (flat, ``x * h + y``).

    Each row's five float32 sums run over the block's columns in order, as in
    :func:`_block_sums`, but the rows are summed side by side (one SIMD lane a row: a column
    of the block is contiguous in the transposed image), and the rows' sums are then added up
    in row order: the same operations in the same order as the row-major kernel (so the same
    numbers), several times faster.  Needs g <= 16; ``acc``: float32 scratch of 96 values.
    (:func:`_block_sums_p` on the arrays' data.)
    """
    sums = _block_sums_p(data_ptr(at), data_ptr(bt), h, w, r, c, g, ir, ic, margin, data_ptr(acc))
    for t in range(7):
        s[t] = sums[t]


@njit(cache=True, nogil=True, fastmath=_DETERMINISTIC_FASTMATH)
def _block_sums_p(at, bt, h, w, r, c, g, ir, ic, margin, acc):
    """:func:`_block_sums_t` on the images' and the scratch's data pointers
    (:func:`granpiv.piv._simd.data_ptr`), returning the seven sums: a call passes no array
    (an array is 7 words and two atomic reference counts a call, ~1/3 of a block's time)."""
    lr = ir // 2
    lc = ic // 2
    hr = ir - lr
    hc = ic - lc
    ya0 = r - lr
    yb0 = r + hr
    xa0 = c - lc
    xb0 = c + hc
    jlo = max(0, max(margin - xa0, margin - xb0))
    jhi = min(g, min(w - margin - xa0, w - margin - xb0))
    ilo = max(0, max(margin - ya0, margin - yb0))
    ihi = min(g, min(h - margin - ya0, h - margin - yb0))
    for q in range(96):
        acc[q] = 0.0
    if ihi - ilo == 8 or ihi - ilo == 16:  # whole rows of 8 lanes: explicit vectors
        for i0 in range(0, ihi - ilo, 8):
            pa = np.uint64((xa0 + jlo) * h + ya0 + ilo + i0)
            pb = np.uint64((xb0 + jlo) * h + yb0 + ilo + i0)
            if jhi - jlo == 8:  # a literal trip count: unrolled, neighbouring columns' loads shared
                _lane_sums8(at, bt, pa, pb, np.uint64(h), 8, acc, i0)
            else:
                _lane_sums8(at, bt, pa, pb, np.uint64(h), jhi - jlo, acc, i0)
    elif ihi > ilo:
        n = np.uint64(ihi - ilo)
        ug = np.uint64(16)  # a literal stride: the loop below is vectorized
        for j in range(jlo, jhi):
            pa = np.uint64((xa0 + j) * h + ya0 + ilo)
            pb = np.uint64((xb0 + j) * h + yb0 + ilo)
            for i in range(n):
                gr, gc, it = _pixel_terms(at, bt, pa + i, pb + i, 1, h)
                acc[i] += gr * gr
                acc[ug + i] += gr * gc
                acc[2 * ug + i] += gc * gc
                acc[3 * ug + i] += gr * it
                acc[4 * ug + i] += gc * it
                acc[5 * ug + i] += it * it
    srr = 0.0
    src = 0.0
    scc = 0.0
    srt = 0.0
    sct = 0.0
    stt = 0.0
    for i in range(max(ihi - ilo, 0)):
        srr += acc[i]
        src += acc[16 + i]
        scc += acc[32 + i]
        srt += acc[48 + i]
        sct += acc[64 + i]
        stt += acc[80 + i]
    return srr, src, scc, srt, sct, float(max(ihi - ilo, 0) * max(jhi - jlo, 0)), stt


@njit(cache=True, nogil=True)
def block_mass_weights(integ, r00, c00, g, nb, sb, mass, weight):
    """White pixels and mass share of each window of a grid whose window and step are ``nb``
    and ``sb`` blocks of g x g px, the first window's top-left at (r00, c00), from the
    integral image ``integ`` (int32, (h + 1, w + 1)); into ``mass`` and ``weight``, (ny, nx).

    The same operations in the same order as the NumPy block path of
    :func:`granpiv.piv.energy.mass_and_weights` (block counts from the integral image's
    corners, each block's count shared among the windows over it, the windows' sums block
    by block in row order), so the same numbers, without the ~20 frame-grid temporaries."""
    ny, nx = mass.shape
    nr = (ny - 1) * sb + nb
    nc = (nx - 1) * sb + nb
    cover_r = np.zeros(nr)
    cover_c = np.zeros(nc)
    for k in range(nb):
        for j in range(ny):
            cover_r[k + sb * j] += 1.0
        for i in range(nx):
            cover_c[k + sb * i] += 1.0
    blocks = np.empty((nr, nc))
    share = np.empty((nr, nc))
    for i in range(nr):
        ra = r00 + g * i
        for j in range(nc):
            ca = c00 + g * j
            d = (
                np.float64(integ[ra + g, ca + g])
                - np.float64(integ[ra, ca + g])
                - np.float64(integ[ra + g, ca])
                + np.float64(integ[ra, ca])
            )
            blocks[i, j] = d
            cover = cover_r[i] * cover_c[j]  # 0 between windows when step > window
            share[i, j] = d / max(cover, 1.0) if cover > 0 else 0.0
    if nb == 2:  # (16/8, 24/12, 32/16): the same sums, unrolled (~3x faster)
        _window_sums2(blocks, share, sb, mass, weight)
        return
    for j in range(ny):
        for i in range(nx):
            m = 0.0
            s = 0.0
            for p in range(nb):
                for q in range(nb):
                    m += blocks[j * sb + p, i * sb + q]
                    s += share[j * sb + p, i * sb + q]
            mass[j, i] = m
            weight[j, i] = s


@njit(cache=True, nogil=True)
def _window_sums2(blocks, share, sb, mass, weight):
    """:func:`block_mass_weights`' window sums for windows of 2 x 2 blocks, in its order
    (block rows first, from 0.0)."""
    ny, nx = mass.shape
    for j in range(ny):
        b0, b1 = blocks[j * sb], blocks[j * sb + 1]
        s0, s1 = share[j * sb], share[j * sb + 1]
        for i in range(nx):
            q = i * sb
            mass[j, i] = (((0.0 + b0[q]) + b0[q + 1]) + b1[q]) + b1[q + 1]
            weight[j, i] = (((0.0 + s0[q]) + s0[q + 1]) + s1[q]) + s1[q + 1]
