"""Numba kernels of the disk detector.  Private: call them through granpiv.image.detect.

Image coordinates here: x = column + 0.5 at a pixel's centre, y = row + 0.5 (y **down**);
granpiv.image.detect converts to x right, y up at the edge.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True)
def owners(shape_h, shape_w, cx, cy, reach, owner, owner2, dist2, dist2b):
    """Nearest and second-nearest centres of the pixels within ``reach[k]`` of disk k.

    ``owner`` / ``owner2`` (H, W) int32 get the indices (-1: none) of the nearest and the
    second-nearest centre, ``dist2`` / ``dist2b`` are scratch of the same shape.  Only the
    disks' boxes are touched, so the cost is O(N r²).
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
                dist2[rr, cc] = np.inf
                dist2b[rr, cc] = np.inf
    for k in range(n):
        r = reach[k]
        r2 = r * r
        c0 = max(int(math.floor(cx[k] - r)), 0)
        c1 = min(int(math.floor(cx[k] + r)), shape_w - 1)
        r0 = max(int(math.floor(cy[k] - r)), 0)
        r1 = min(int(math.floor(cy[k] + r)), shape_h - 1)
        for rr in range(r0, r1 + 1):
            dy = rr + 0.5 - cy[k]
            for cc in range(c0, c1 + 1):
                dx = cc + 0.5 - cx[k]
                d2 = dx * dx + dy * dy
                if d2 > r2:
                    continue
                if d2 < dist2[rr, cc]:
                    dist2b[rr, cc] = dist2[rr, cc]
                    owner2[rr, cc] = owner[rr, cc]
                    dist2[rr, cc] = d2
                    owner[rr, cc] = k
                elif d2 < dist2b[rr, cc]:
                    dist2b[rr, cc] = d2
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


@nb.njit(cache=True)
def refine_step(img, bg, owner, owner2, cx, cy, rad, reach, core_px, use_core, scored, out):
    """One refinement step of every disk: centroid and area of its soft coverage.

    For disk k, over its share of the pixels within ``reach[k]`` (:func:`_share`): its
    brightness ``b(p) = b0 + g·d + b2 (|d|² − <|d|²>)`` (d = p − centre) is fitted to the
    grey levels inside radius − 1.5 px (a brightness gradient across the particle would
    otherwise shift the centroid, a darker rim shrink the radius); a pixel's coverage is
    ``clip((I − bg)/(b(p) − bg), 0, 1)``, and exactly 1 closer than ``rad[k] − core_px`` to
    the centre when ``use_core`` (so the inner brightness pattern does not pull the
    centroid).  Writes ``out[k]`` = (x, y, radius, score, brightness); the score is the soft
    intersection-over-union of the coverage with an ideal disk of the measured radius.
    """
    h, w = img.shape
    n = cx.shape[0]
    for k in range(n):
        r = reach[k]
        c0 = max(int(math.floor(cx[k] - r)), 0)
        c1 = min(int(math.floor(cx[k] + r)), w - 1)
        r0 = max(int(math.floor(cy[k] - r)), 0)
        r1 = min(int(math.floor(cy[k] + r)), h - 1)
        inner = rad[k] - 1.5
        if inner < 0.6 * rad[k]:
            inner = 0.6 * rad[k]
        inner2 = inner * inner
        sb = 0.0
        nb_ = 0
        sxi = 0.0
        sxx = 0.0
        syi = 0.0
        syy = 0.0
        sq = 0.0
        sqq = 0.0
        sqi = 0.0
        g = bg[k]
        i0 = max(int(math.floor(cy[k] - inner)), 0)
        i1 = min(int(math.floor(cy[k] + inner)), h - 1)
        j0 = max(int(math.floor(cx[k] - inner)), 0)
        j1 = min(int(math.floor(cx[k] + inner)), w - 1)
        for rr in range(i0, i1 + 1):
            dy = rr + 0.5 - cy[k]
            for cc in range(j0, j1 + 1):
                if owner[rr, cc] != k:
                    continue
                dx = cc + 0.5 - cx[k]
                if dx * dx + dy * dy <= inner2:
                    v = float(img[rr, cc])
                    sb += v
                    nb_ += 1
                    sxi += v * dx
                    sxx += dx * dx
                    syi += v * dy
                    syy += dy * dy
                    q = dx * dx + dy * dy
                    sq += q
                    sqq += q * q
                    sqi += q * v
        if nb_ < 3:
            out[k, 0] = cx[k]
            out[k, 1] = cy[k]
            out[k, 2] = 0.0
            out[k, 3] = 0.0
            out[k, 4] = 0.0
            continue
        # brightness: b + gx dx + gy dy + b2 (rho² - <rho²>) fitted inside (a symmetric
        # region, so the normal equations decouple); gradient and radial fall-off (limb
        # darkening) are divided out of the edge pixels
        b = sb / nb_
        gx = sxi / sxx if sxx > 0 else 0.0
        gy = syi / syy if syy > 0 else 0.0
        # radial term (limb darkening): b + b2 (rho² - <rho²>)
        mq = sq / nb_
        vq = sqq / nb_ - mq * mq
        b2 = (sqi / nb_ - mq * b) / vq if vq > 0 else 0.0
        span = b - g
        if span <= 1e-12:
            out[k, 0] = cx[k]
            out[k, 1] = cy[k]
            out[k, 2] = 0.0
            out[k, 3] = 0.0
            out[k, 4] = b
            continue
        core = rad[k] - core_px
        core2 = core * core if core > 0 else 0.0
        s = 0.0
        sx = 0.0
        sy = 0.0
        for rr in range(r0, r1 + 1):
            dy = rr + 0.5 - cy[k]
            for cc in range(c0, c1 + 1):
                wk = _share(k, rr, cc, cx, cy, owner, owner2)
                if wk <= 0.0:
                    continue
                dx = cc + 0.5 - cx[k]
                d2 = dx * dx + dy * dy
                if use_core and d2 < core2:
                    c = 1.0
                else:
                    loc = b + b2 * (d2 - mq) + gx * dx + gy * dy - g
                    if loc < 0.25 * span:
                        loc = 0.25 * span
                    c = (img[rr, cc] - g) / loc
                    if c < 0.0:
                        c = 0.0
                    elif c > 1.0:
                        c = 1.0
                c *= wk
                s += c
                sx += c * dx
                sy += c * dy
        if s <= 0:
            out[k, 0] = cx[k]
            out[k, 1] = cy[k]
            out[k, 2] = 0.0
            out[k, 3] = 0.0
            out[k, 4] = b
            continue
        nx = cx[k] + sx / s
        ny = cy[k] + sy / s
        rk = math.sqrt(s / math.pi)
        out[k, 0] = nx
        out[k, 1] = ny
        out[k, 2] = rk
        out[k, 4] = b
        if not scored:
            continue
        # score: soft IoU against an ideal disk of radius rk at the new centre
        inter = 0.0
        union = 0.0
        for rr in range(r0, r1 + 1):
            dy = rr + 0.5 - ny
            for cc in range(c0, c1 + 1):
                wk = _share(k, rr, cc, cx, cy, owner, owner2)
                if wk <= 0.0:
                    continue
                dx = cc + 0.5 - nx
                d = math.sqrt(dx * dx + dy * dy)
                ideal = rk + 0.5 - d
                if ideal < 0.0:
                    ideal = 0.0
                elif ideal > 1.0:
                    ideal = 1.0
                ex = cc + 0.5 - cx[k]
                ey = rr + 0.5 - cy[k]
                loc = b + b2 * (ex * ex + ey * ey - mq) + gx * ex + gy * ey - g
                if loc < 0.25 * span:
                    loc = 0.25 * span
                c = (img[rr, cc] - g) / loc
                if c < 0.0:
                    c = 0.0
                elif c > 1.0:
                    c = 1.0
                if c < ideal:
                    inter += wk * c
                    union += wk * ideal
                else:
                    inter += wk * ideal
                    union += wk * c
        out[k, 0] = nx
        out[k, 1] = ny
        out[k, 2] = rk
        out[k, 3] = inter / union if union > 0 else 0.0
        out[k, 4] = b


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
