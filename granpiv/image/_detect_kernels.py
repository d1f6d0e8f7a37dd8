"""Numba kernels of the disk detector.  Private: call them through granpiv.image.detect.

Image coordinates here: x = column + 0.5 at a pixel's centre, y = row + 0.5 (y **down**);
granpiv.image.detect converts to x right, y up at the edge.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

import granpiv._numba  # noqa: F401 - numba's target without scipy.linalg: see there


@nb.njit(cache=True)
def owners(shape_h, shape_w, cx, cy, reach, owner, owner2):
    """Nearest and second-nearest centres of the pixels within ``reach[k]`` of disk k.

    ``owner`` / ``owner2`` (H, W) int32 get the indices (-1: none) of the nearest and the
    second-nearest centre.  Only the disks' boxes are written (first reset to -1), so the
    arrays need no initialisation and the cost is O(N r²); the distances to the current
    owners are recomputed from the centres rather than stored.
    """
    n = cx.shape[0]
    for k in range(n):
        r = reach[k]
        c0 = max(int(math.floor(cx[k] - r)), 0)
        c1 = min(int(math.floor(cx[k] + r)), shape_w - 1)
        r0 = max(int(math.floor(cy[k] - r)), 0)
        r1 = min(int(math.floor(cy[k] + r)), shape_h - 1)
        for rr in range(r0, r1 + 1):
            for cc in range(c0, c1 + 1):
                owner[rr, cc] = -1
                owner2[rr, cc] = -1
    for k in range(n):
        r = reach[k]
        r2 = r * r
        c0 = max(int(math.floor(cx[k] - r)), 0)
        c1 = min(int(math.floor(cx[k] + r)), shape_w - 1)
        r0 = max(int(math.floor(cy[k] - r)), 0)
        r1 = min(int(math.floor(cy[k] + r)), shape_h - 1)
        for rr in range(r0, r1 + 1):
            py = rr + 0.5
            dy = py - cy[k]
            for cc in range(c0, c1 + 1):
                px = cc + 0.5
                dx = px - cx[k]
                d2 = dx * dx + dy * dy
                if d2 > r2:
                    continue
                o1 = owner[rr, cc]
                if o1 < 0:
                    owner[rr, cc] = k
                    continue
                d1 = (px - cx[o1]) ** 2 + (py - cy[o1]) ** 2
                if d2 < d1:
                    owner2[rr, cc] = o1
                    owner[rr, cc] = k
                    continue
                o2 = owner2[rr, cc]
                if o2 < 0 or d2 < (px - cx[o2]) ** 2 + (py - cy[o2]) ** 2:
                    owner2[rr, cc] = k


@nb.njit(cache=True, inline="always")
def _share(k, rr, cc, cx, cy, owner, owner2):
    """Disk k's share of pixel (rr, cc): the part of the pixel on its side of the bisector
    with the other of the pixel's two nearest centres (linear in the pixel centre's distance
    from it, exact for an axis-aligned bisector); 0 when k is neither."""
    o1 = owner[rr, cc]
    o2 = owner2[rr, cc]
    if o1 == k:
        other = o2
    elif o2 == k:
        other = o1
    else:
        return 0.0
    if other < 0:
        return 1.0
    px = cc + 0.5
    py = rr + 0.5
    ax = cx[k]
    ay = cy[k]
    bx = cx[other]
    by = cy[other]
    sep = math.sqrt((ax - bx) ** 2 + (ay - by) ** 2)
    if sep <= 0.0:
        return 0.5
    s = (((px - bx) ** 2 + (py - by) ** 2) - ((px - ax) ** 2 + (py - ay) ** 2)) / (2.0 * sep)
    f = 0.5 + s
    if f < 0.0:
        return 0.0
    if f > 1.0:
        return 1.0
    return f


@nb.njit(cache=True, inline="always")
def _box(x, y, r, h, w):
    """Rows r0..r1 and columns c0..c1 of the pixels whose index is within ``r`` of (x, y)."""
    r0 = max(int(math.floor(y - r)), 0)
    r1 = min(int(math.floor(y + r)), h - 1)
    c0 = max(int(math.floor(x - r)), 0)
    c1 = min(int(math.floor(x + r)), w - 1)
    return r0, r1, c0, c1


@nb.njit(cache=True)
def _brightness(img, owner, k, x, y, inner):
    """Disk k's brightness ``b + gx dx + gy dy + b2 (rho² − <rho²>)``, least squares over its
    own pixels closer than ``inner`` to (x, y) (a symmetric region, so the normal equations
    decouple).  Returns (pixels used, b, gx, gy, b2, <rho²>)."""
    h, w = img.shape
    inner2 = inner * inner
    sb = sxi = sxx = syi = syy = sq = sqq = sqi = 0.0
    n = 0
    i0, i1, j0, j1 = _box(x, y, inner, h, w)
    for rr in range(i0, i1 + 1):
        dy = rr + 0.5 - y
        for cc in range(j0, j1 + 1):
            if owner[rr, cc] != k:
                continue
            dx = cc + 0.5 - x
            q = dx * dx + dy * dy
            if q <= inner2:
                v = float(img[rr, cc])
                sb += v
                n += 1
                sxi += v * dx
                sxx += dx * dx
                syi += v * dy
                syy += dy * dy
                sq += q
                sqq += q * q
                sqi += q * v
    if n < 3:
        return n, 0.0, 0.0, 0.0, 0.0, 0.0
    b = sb / n
    gx = sxi / sxx if sxx > 0 else 0.0
    gy = syi / syy if syy > 0 else 0.0
    mq = sq / n
    vq = sqq / n - mq * mq
    b2 = (sqi / n - mq * b) / vq if vq > 0 else 0.0
    return n, b, gx, gy, b2, mq


@nb.njit(cache=True, inline="always")
def _coverage(v, g, b, gx, gy, b2, mq, dx, dy, span):
    """Soft coverage of a pixel of grey level ``v``: (v − plate) / (local brightness − plate),
    clipped to [0, 1] (the local brightness no lower than a quarter of the span)."""
    loc = b + b2 * (dx * dx + dy * dy - mq) + gx * dx + gy * dy - g
    if loc < 0.25 * span:
        loc = 0.25 * span
    c = (v - g) / loc
    if c < 0.0:
        return 0.0
    if c > 1.0:
        return 1.0
    return c


@nb.njit(cache=True)
def _soft_iou(cov, wts, ex, ey, m, ox, oy, rk):
    """Soft intersection-over-union of the ``m`` buffered coverages (weights ``wts``, offsets
    ``ex, ey`` from the old centre) with an ideal disk of radius ``rk`` at offset (ox, oy)."""
    inter = 0.0
    union = 0.0
    for t in range(m):
        dx = ex[t] - ox
        dy = ey[t] - oy
        ideal = rk + 0.5 - math.sqrt(dx * dx + dy * dy)
        if ideal < 0.0:
            ideal = 0.0
        elif ideal > 1.0:
            ideal = 1.0
        c = cov[t]
        if c < ideal:
            inter += wts[t] * c
            union += wts[t] * ideal
        else:
            inter += wts[t] * ideal
            union += wts[t] * c
    return inter / union if union > 0 else 0.0


@nb.njit(cache=True)
def refine_step(img, bg, owner, owner2, cx, cy, rad, reach, core_px, use_core, scored, out):
    """One refinement step of every disk: centroid and area of its soft coverage.

    For disk k, over its share of the pixels within ``reach[k]`` (:func:`_share`): its
    brightness ``b(p) = b0 + g·d + b2 (|d|² − <|d|²>)`` (d = p − centre) is fitted to the
    grey levels inside radius − 1.5 px (a brightness gradient across the particle would
    otherwise shift the centroid, a darker rim shrink the radius); a pixel's coverage is
    ``clip((I − bg)/(b(p) − bg), 0, 1)``, and exactly 1 closer than ``rad[k] − core_px`` to
    the centre when ``use_core`` (so the inner brightness pattern does not pull the
    centroid).  ``bg[k]`` is the plate's level at disk k.  Writes ``out[k]`` = (x, y,
    radius, score, brightness); radius 0 marks a disk that could not be measured.  With
    ``scored``, the score is the soft intersection-over-union of the (uncored) coverage with
    an ideal disk of the measured radius at the new centre; otherwise it is left as it was.
    """
    h, w = img.shape
    n = cx.shape[0]
    m = 1
    for k in range(n):
        side = 2 * int(math.ceil(reach[k])) + 2
        m = max(m, side * side)
    cov = np.empty(m)
    wts = np.empty(m)
    ex = np.empty(m)
    ey = np.empty(m)
    for k in range(n):
        out[k, 0] = cx[k]
        out[k, 1] = cy[k]
        out[k, 2] = 0.0
        if scored:
            out[k, 3] = 0.0
        inner = min(max(rad[k] - 1.5, 0.6 * rad[k]), reach[k])
        nb_, b, gx, gy, b2, mq = _brightness(img, owner, k, cx[k], cy[k], inner)
        if nb_ < 3:
            out[k, 4] = 0.0
            continue
        out[k, 4] = b
        g = bg[k]
        span = b - g
        if span <= 1e-12:
            continue
        core = rad[k] - core_px
        core2 = core * core if (use_core and core > 0) else -1.0
        s = 0.0
        sx = 0.0
        sy = 0.0
        nbuf = 0
        r0, r1, c0, c1 = _box(cx[k], cy[k], reach[k], h, w)
        for rr in range(r0, r1 + 1):
            dy = rr + 0.5 - cy[k]
            for cc in range(c0, c1 + 1):
                wk = _share(k, rr, cc, cx, cy, owner, owner2)
                if wk <= 0.0:
                    continue
                dx = cc + 0.5 - cx[k]
                cored = dx * dx + dy * dy < core2
                c = 1.0
                if scored or not cored:
                    c = _coverage(float(img[rr, cc]), g, b, gx, gy, b2, mq, dx, dy, span)
                if scored:
                    cov[nbuf] = c
                    wts[nbuf] = wk
                    ex[nbuf] = dx
                    ey[nbuf] = dy
                    nbuf += 1
                if cored:
                    c = 1.0
                s += c * wk
                sx += c * wk * dx
                sy += c * wk * dy
        if s <= 0:
            continue
        rk = math.sqrt(s / math.pi)
        out[k, 0] = cx[k] + sx / s
        out[k, 1] = cy[k] + sy / s
        out[k, 2] = rk
        if scored:
            out[k, 3] = _soft_iou(cov, wts, ex, ey, nbuf, sx / s, sy / s, rk)


@nb.njit(cache=True)
def nms(x, y, height, dmin, order):
    """Greedy non-maximum suppression: visit ``order`` (highest first), keep a point unless a
    kept one is closer than ``dmin``.  A grid of ``dmin`` cells makes it O(N).  Returns a
    boolean keep mask."""
    n = x.shape[0]
    keep = np.zeros(n, np.bool_)
    if n == 0:
        return keep
    x0 = x.min()
    y0 = y.min()
    nxc = int((x.max() - x0) / dmin) + 1
    nyc = int((y.max() - y0) / dmin) + 1
    head = np.full(nxc * nyc, -1, np.int64)
    nxt = np.full(n, -1, np.int64)
    d2 = dmin * dmin
    for t in range(n):
        i = order[t]
        cxi = int((x[i] - x0) / dmin)
        cyi = int((y[i] - y0) / dmin)
        ok = True
        for gy in range(max(cyi - 1, 0), min(cyi + 2, nyc)):
            for gx in range(max(cxi - 1, 0), min(cxi + 2, nxc)):
                j = head[gy * nxc + gx]
                while j >= 0:
                    if (x[j] - x[i]) ** 2 + (y[j] - y[i]) ** 2 < d2:
                        ok = False
                        break
                    j = nxt[j]
                if not ok:
                    break
            if not ok:
                break
        if ok:
            keep[i] = True
            c = cyi * nxc + cxi
            nxt[i] = head[c]
            head[c] = i
    return keep


@nb.njit(cache=True)
def local_maxima(dist, idx, half):
    """Which flat indices ``idx`` of ``dist`` are maxima of their (2 half + 1)² neighbourhood
    (ties count as maxima; NMS thins plateaus later)."""
    h, w = dist.shape
    out = np.zeros(idx.shape[0], np.bool_)
    for t in range(idx.shape[0]):
        r = idx[t] // w
        c = idx[t] - r * w
        v = dist[r, c]
        ok = True
        for rr in range(max(r - half, 0), min(r + half + 1, h)):
            for cc in range(max(c - half, 0), min(c + half + 1, w)):
                if dist[rr, cc] > v:
                    ok = False
                    break
            if not ok:
                break
        out[t] = ok
    return out
