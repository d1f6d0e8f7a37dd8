"""Numba kernels of the per-body fit (private: call them through :mod:`granpiv.piv.bodies`).

A *body* is an 8-connected set of white pixels of the binary frame a.  Conventions as in
:mod:`granpiv.piv._kernels`: row-major images, ``r`` = row (down), ``c`` = column (right), a
displacement is ``(dr, dc)`` in px, a window is given by its top-left corner and size.

Bodies and zones are kept as *runs*: (row, first column, end column) of consecutive pixels.
The label buffer ``lab`` (int32, the frame's shape) is zero on entry and on exit (only the
pixels labelled during a call are written, and cleared again).  Labels: 0 not seen,
``L >= 1`` small body ``L``, -1 part of a large body (more than ``cap`` pixels, or wider
than :data:`MAX_RECT` with its zone).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numba.cpython.unsafe.numbers import trailing_zeros

import granpiv._numba  # noqa: F401 - numba's target without scipy.linalg: see there
from granpiv.piv._kernels import (
    _DETERMINISTIC_FASTMATH,
    _column_terms8,
    _lk_step,
    _match_residual,
    _pixel_terms,
)
from granpiv.piv._simd import HAS_FMA, fma8, load8, select_in8, splat8, store8

#: a small body's bounding box plus its zone's reach on both sides is at most this many px on
#: a side; a wider body is fitted window by window, as a large body
MAX_RECT = 160
#: a small body whose fit matches badly is tried again from the starts of the next windows
#: that hold it, up to this many fits in all
MAX_TRIES = 1
#: starts whose integer displacements differ by at most this (px, each direction) from one
#: tried already are not tried; the match of a start is measured on every SSD_ROWS-th row
SAME_START = 1
SSD_ROWS = 3
#: labelling works in tiles of this many px (each tile is scanned for new bodies once)
TILE = 8
#: bodies are indexed by the cells of this many px that their bounding boxes overlap, at most
#: CELL_SLOTS a cell (a window touching a fuller cell finds its bodies pixel by pixel)
CELL = 16
CELL_SLOTS = 14


@njit(cache=True, nogil=True)
def _run_at(white, lab, y, x, w):
    """The unlabelled white run through (y, x): (first, end) columns, and whether a pixel
    just beyond either end is white and labelled -1 (a large body)."""
    wrow = white[y]
    lrow = lab[y]
    one = np.uint64(1)
    ua = np.uint64(x)  # (unsigned indices: no negative-index test on each load)
    while ua > 0 and wrow[ua - one] and lrow[ua - one] == 0:
        ua -= one
    ub = np.uint64(x + 1)
    while ub < w and wrow[ub] and lrow[ub] == 0:
        ub += one
    a = np.int64(ua)
    b = np.int64(ub)
    touch = (a > 0 and white[y, a - 1] and lab[y, a - 1] == -1) or (
        b < w and white[y, b] and lab[y, b] == -1
    )
    return a, b, touch


@njit(cache=True, nogil=True)
def _flood(white, lab, runs, n_runs, r, c, label, cap):
    """Label the 8-connected white component of the unlabelled pixel (r, c) with ``label``,
    run by run, the runs appended to ``runs`` ((3, m): row, first, end) from ``n_runs``.
    Stops early, and labels what it found -1, when the component turns out large: more than
    ``cap`` pixels, or touching a pixel labelled -1.  Returns (n_runs, pixels, is_large)."""
    h, w = white.shape
    start = n_runs
    a, b, large = _run_at(white, lab, r, c, w)
    lab[r, a:b] = label
    runs[0, n_runs], runs[1, n_runs], runs[2, n_runs] = r, a, b
    n_runs += 1
    npx = b - a
    head = start
    while head < n_runs and not large:
        y, a, b = runs[0, head], runs[1, head], runs[2, head]
        head += 1
        for y2 in (y - 1, y + 1):
            if y2 < 0 or y2 >= h:
                continue
            x = max(a - 1, 0)
            xend = min(b + 1, w)
            while x < xend:
                v = lab[y2, x] if white[y2, x] else 1
                if v == -1:
                    large = True
                    break
                if v != 0:  # background, or this body
                    x += 1
                    continue
                a2, b2, touch = _run_at(white, lab, y2, x, w)
                large |= touch
                lab[y2, a2:b2] = label
                runs[0, n_runs], runs[1, n_runs], runs[2, n_runs] = y2, a2, b2
                n_runs += 1
                npx += b2 - a2
                x = b2
        if npx > cap:
            large = True
    if large:
        _relabel(lab, runs, start, n_runs, -1)
    return n_runs, npx, large


@njit(cache=True, nogil=True)
def _relabel(lab, runs, start, stop, label):
    """``lab`` = ``label`` on the runs ``start:stop``."""
    for q in range(start, stop):
        lab[runs[0, q], runs[1, q] : runs[2, q]] = label


@njit(cache=True, nogil=True)
def _label_rect(white, lab, done, runs, n_runs, bodies, n_bodies, r0, r1, c0, c1, cap, rz):
    """Label the white pixels of the tiles covering [r0, r1) x [c0, c1) not scanned before
    (``done``: one flag a :data:`TILE`-px tile), the small bodies appended to ``bodies``
    (rows: first run, end run, pixels, bounding box r0, r1, c0, c1, fit tries).  Returns
    (n_runs, n_bodies)."""
    h, w = white.shape
    for ti in range(max(r0, 0) // TILE, (min(r1, h) - 1) // TILE + 1):
        for tj in range(max(c0, 0) // TILE, (min(c1, w) - 1) // TILE + 1):
            if done[ti, tj]:
                continue
            done[ti, tj] = True
            j0 = np.uint64(tj * TILE)
            j1 = np.uint64(min(tj * TILE + TILE, w))
            for i in range(ti * TILE, min(ti * TILE + TILE, h)):
                wrow = white[i]
                lrow = lab[i]
                new = False
                for j in range(j0, j1):  # (unsigned: no negative-index test on each load)
                    new |= wrow[j] & (lrow[j] == 0)
                if not new:  # (most rows: branch-free)
                    continue
                for j in range(tj * TILE, min(tj * TILE + TILE, w)):
                    if white[i, j] and lab[i, j] == 0:
                        n_runs, n_bodies = _new_body(
                            white, lab, runs, n_runs, bodies, n_bodies, i, j, cap, rz
                        )
    return n_runs, n_bodies


@njit(cache=True, nogil=True)
def _new_body(white, lab, runs, n_runs, bodies, n_bodies, i, j, cap, rz):
    """Flood the body of (i, j) and append it to ``bodies`` (a small one) or label it -1 (a
    large one).  Returns (n_runs, n_bodies)."""
    start = n_runs
    n_runs, npx, large = _flood(white, lab, runs, start, i, j, n_bodies + 1, cap)
    if large:
        return n_runs, n_bodies
    br0, br1 = runs[0, start], runs[0, start] + 1
    bc0, bc1 = runs[1, start], runs[2, start]
    for q in range(start + 1, n_runs):
        br0 = min(br0, runs[0, q])
        br1 = max(br1, runs[0, q] + 1)
        bc0 = min(bc0, runs[1, q])
        bc1 = max(bc1, runs[2, q])
    if max(br1 - br0, bc1 - bc0) + 4 * rz > MAX_RECT:  # too wide: a large body
        _relabel(lab, runs, start, n_runs, -1)
        return n_runs, n_bodies
    row = bodies[n_bodies]
    row[0], row[1], row[2] = start, n_runs, npx
    row[3], row[4], row[5], row[6] = br0, br1, bc0, bc1
    row[7] = 0
    return n_runs, n_bodies + 1


@njit(cache=True, nogil=True)
def _scan_runs(white, lab, r0, r1, c0, c1, label, include, out):
    """The runs (into ``out``, (3, m)) of the white pixels of [r0, r1) x [c0, c1) (clipped to
    the image) labelled ``label`` (``include``) or not labelled ``label`` (not
    ``include``); returns their count.  Each row is read 64 pixels a word, branch-free
    (:func:`_row_word`), and its runs are read off the words' bits."""
    h, w = white.shape
    n = 0
    xs = max(c0, 0)
    xe = min(c1, w)
    for y in range(max(r0, 0), min(r1, h)):
        wrow = white[y]
        lrow = lab[y]
        a = -1  # the first column of a run not yet ended (it may go on in the next word)
        for base in range(xs, xe, 64):
            nb = min(64, xe - base)
            m = _row_word(wrow, lrow, base, nb, label, include)
            pos = 0
            while pos < nb:
                if a < 0:  # find the next run's first pixel
                    mm = m >> np.uint64(pos)
                    if mm == 0:
                        break
                    pos += int(trailing_zeros(mm))
                    a = base + pos
                rest = ~m >> np.uint64(pos)  # (bits past nb are clear in m: set here)
                if rest == 0:  # the run fills the word: it goes on in the next one
                    break
                pos = min(pos + int(trailing_zeros(rest)), nb)
                out[0, n], out[1, n], out[2, n] = y, a, base + pos
                n += 1
                a = -1
        if a >= 0:
            out[0, n], out[1, n], out[2, n] = y, a, xe
            n += 1
    return n


@njit(cache=True, nogil=True, inline="always")
def _row_word(wrow, lrow, base, nb, label, include):
    """Bit j (j < nb <= 64) set where pixel base + j of a row (``wrow``, ``lrow``: its white
    and label rows) is white and labelled ``label`` (``include``) or not (not
    ``include``).  Unsigned indices: no negative-index test on each load (the loop is then
    vectorized, ~5x faster)."""
    m = np.uint64(0)
    b0 = np.uint64(base)
    for j in range(np.uint64(nb)):
        x = b0 + j
        bit = wrow[x] & ((lrow[x] == label) == include)
        m |= np.uint64(bit) << j
    return m


@njit(cache=True, nogil=True)
def _paint_rows(runs, q0, q1, hr0, zc0, rz, hd):
    """``hd[y - hr0, x - zc0]`` lowered to the distance along row y from column x to the
    runs ``q0:q1`` of that row (capped at rz + 1; rows and columns outside ``hd`` ignored)."""
    nr, nw = hd.shape
    for q in range(q0, q1):
        y = runs[0, q] - hr0
        if y < 0 or y >= nr:
            continue
        a = runs[1, q] - zc0
        b = runs[2, q] - zc0
        row = hd[y]
        # the distance max(a - x, x - b + 1, 0): rz .. 1 before the run, 0 on it, 1 .. rz
        # after it (three branch-free loops)
        for x in range(max(a - rz, 0), min(a, nw)):
            row[x] = min(row[x], np.uint8(a - x))
        for x in range(max(a, 0), min(b, nw)):
            row[x] = 0
        for x in range(max(b, 0), min(b + rz, nw)):
            row[x] = min(row[x], np.uint8(x - b + 1))


@njit(cache=True, nogil=True)
def _zone_min(hf, nzr, nw, rz, d):
    """``d[r * nw + x]`` = the chessboard distance from zone row r, column x to the pixels
    behind ``hf`` (the row distances of :func:`_paint_rows`, flat, ``nzr + 2 rz`` rows of
    ``nw``, the zone's rows from ``rz`` before its first to ``rz`` after its last): the least of
    max(|dy|, h[r + rz + dy, x]), |dy| <= rz, for the zone's ``nzr`` rows at once."""
    n = nzr * nw
    far = np.uint8(rz + 1)
    for i in range(n):
        d[i] = far
    for dy in range(-rz, rz + 1):
        ady = np.uint8(abs(dy))
        src = hf[(dy + rz) * nw : (dy + rz) * nw + n]
        # uint8 throughout, the whole zone in one loop: 32 pixels a vector instruction
        for i in range(n):
            d[i] = min(d[i], max(ady, src[i]))


@njit(cache=True, nogil=True)
def _zone_general(mine, m0, m1, other, n_other, zr0, zr1, zc0, zc1, rz, hm, ho, dm, do, z):
    """The zone's runs (into ``z``) over rows [zr0, zr1), columns [zc0, zc1): the pixels at
    chessboard distance <= rz from the runs ``mine[:, m0:m1]`` and nearer to them than to
    ``other[:, :n_other]`` (ties: nobody's).  ``hm``, ``ho``, ``dm``, ``do``: uint8 scratch
    (C-contiguous), at least (zr1 - zr0 + 2 rz) * (zc1 - zc0) values each."""
    nw = zc1 - zc0
    nzr = zr1 - zr0
    nr = nzr + 2 * rz
    hr0 = zr0 - rz
    # the rows nw apart: the distances of the whole zone are one flat loop (_zone_min)
    hmf = hm.reshape(-1)[: nr * nw]
    hof = ho.reshape(-1)[: nr * nw]
    hmf[:] = rz + 1
    hof[:] = rz + 1
    _paint_rows(mine, m0, m1, hr0, zc0, rz, hmf.reshape((nr, nw)))
    _paint_rows(other, 0, n_other, hr0, zc0, rz, hof.reshape((nr, nw)))
    dmf = dm.reshape(-1)
    dof = do.reshape(-1)
    _zone_min(hmf, nzr, nw, rz, dmf)
    _zone_min(hof, nzr, nw, rz, dof)
    nz = 0
    for r in range(nzr):
        base = r * nw
        x = 0
        while x < nw:
            if dmf[base + x] <= rz and dmf[base + x] < dof[base + x]:
                a = x
                while x < nw and dmf[base + x] <= rz and dmf[base + x] < dof[base + x]:
                    x += 1
                z[0, nz], z[1, nz], z[2, nz] = zr0 + r, zc0 + a, zc0 + x
                nz += 1
            else:
                x += 1
    return nz


@njit(cache=True, nogil=True)
def _zone_small(white, lab, runs, body, label, rz, h, w, other, hm, ho, dm, do, z):
    """The zone of small body ``label`` (``body``: its row of the bodies table): runs of the
    pixels within ``rz`` of it and nearer to it than to any other white pixel.  A body alone
    within twice ``rz`` with one run a row (a disk) takes the fast way: each zone row is one
    interval, the body's extent over the rows within ``rz`` widened by ``rz``."""
    q0, q1 = body[0], body[1]
    br0, br1, bc0, bc1 = body[3], body[4], body[5], body[6]
    zr0, zr1 = max(br0 - rz, 0), min(br1 + rz, h)
    zc0, zc1 = max(bc0 - rz, 0), min(bc1 + rz, w)
    n_other = _scan_runs(
        white, lab, br0 - 2 * rz, br1 + 2 * rz, bc0 - 2 * rz, bc1 + 2 * rz, label, False, other
    )
    if n_other > 0 or q1 - q0 != br1 - br0:
        return _zone_general(
            runs, q0, q1, other, n_other, zr0, zr1, zc0, zc1, rz, hm, ho, dm, do, z
        )
    nz = 0
    for y in range(zr0, zr1):
        a = w
        b = 0
        for q in range(q0, q1):
            if abs(runs[0, q] - y) <= rz:
                a = min(a, runs[1, q])
                b = max(b, runs[2, q])
        if b > a:
            z[0, nz], z[1, nz], z[2, nz] = y, max(a - rz, 0), min(b + rz, w)
            nz += 1
    return nz


@njit(cache=True, nogil=True, inline="always")
def _span(z, t, h, w, ir, ic, margin):
    """Columns [x0, x1) of zone run t whose pixels, and their partners (ir, ic) away in frame
    b, are inside the margin (empty if the row or its partner is not)."""
    y = z[0, t]
    if not (margin <= y < h - margin and margin <= y + ir < h - margin):
        return 0, 0
    x0 = max(z[1, t], margin, margin - ic)
    x1 = min(z[2, t], w - margin, w - margin - ic)
    return x0, x1


@njit(cache=True, nogil=True, fastmath=_DETERMINISTIC_FASTMATH)
def _zone_ssd(af, bf, h, w, srow, scol, z, nz, ir, ic, margin):
    """Mean squared difference b(p + (ir, ic)) - a(p) over every SSD_ROWS-th row of the zone
    (inf if empty): enough to tell a start that is pixels off.  ``srow``, ``scol``: the flat-index
    steps of a row and a column of the images (``w, 1``, or ``1, h`` for transposed ones)."""
    s = 0.0
    n = 0
    for t in range(0, nz, SSD_ROWS):
        x0, x1 = _span(z, t, h, w, ir, ic, margin)
        if x1 <= x0:
            continue
        # unsigned indices: no negative-index wrap-around test on each load
        pa = np.uint64(z[0, t] * srow + x0 * scol)
        pb = np.uint64((z[0, t] + ir) * srow + (x0 + ic) * scol)
        step = np.uint64(scol)
        for x in range(np.uint64(x1 - x0)):
            d = bf[pb + x * step] - af[pa + x * step]
            s += d * d
        n += x1 - x0
    return s / n if n > 0 else np.inf


@njit(cache=True, nogil=True, fastmath=_DETERMINISTIC_FASTMATH)
def _zone_sums(af, bf, h, w, srow, scol, z, nz, ir, ic, margin):
    """Gradient-fit sums (srr, src, scc, srt, sct, stt, pixel count) of the zone at the integer
    displacement (ir, ic): frame a at each zone pixel p, frame b at p + (ir, ic).  Each run's
    sums in float32 (as the window kernels' rows), added up in float64.  ``srow``, ``scol``: as
    :func:`_zone_ssd` (the same numbers either way).  On transposed images (``srow`` 1),
    eight runs of consecutive rows are summed side by side (:func:`_rows_sums8`; where the
    processor fuses multiply-adds, as the scalar sums then do)."""
    off = ir * srow + ic * scol
    cnt = 0
    srr = src = scc = srt = sct = stt = 0.0
    lim = np.zeros(64, np.float32)  # the eight runs' first and end columns, their sums
    t = 0
    while t < nz:
        if HAS_FMA and srow == 1 and t + 8 <= nz and _consecutive8(z, t):
            cnt += _rows_sums8(af, bf, h, w, z, t, ir, ic, margin, lim)
            for q in range(8):
                if lim[8 + q] > lim[q]:  # (an empty run adds nothing, as below)
                    srr += lim[16 + q]
                    src += lim[24 + q]
                    scc += lim[32 + q]
                    srt += lim[40 + q]
                    sct += lim[48 + q]
                    stt += lim[56 + q]
            t += 8
            continue
        x0, x1 = _span(z, t, h, w, ir, ic, margin)
        if x1 > x0:
            cnt += x1 - x0
            p0 = z[0, t] * srow
            prr = prc = pcc = prt = pct = ptt = np.float32(0.0)
            for x in range(x0, x1):
                gr, gc, it = _pixel_terms(af, bf, p0 + x * scol, p0 + x * scol + off, srow, scol)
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
        t += 1
    return srr, src, scc, srt, sct, stt, float(cnt)


@njit(cache=True, nogil=True, inline="always")
def _consecutive8(z, t):
    """Whether zone runs t .. t + 7 are on consecutive rows."""
    ok = True
    for q in range(1, 8):
        ok &= z[0, t + q] == z[0, t] + q
    return ok


@njit(cache=True, nogil=True, fastmath=_DETERMINISTIC_FASTMATH)
def _rows_sums8(af, bf, h, w, z, t, ir, ic, margin, lim):
    """The float32 sums of :func:`_zone_sums` of the zone runs t .. t + 7 (consecutive rows,
    transposed images: a column of the eight rows is contiguous), one SIMD lane a run: each
    lane's sums over its own columns in order (:func:`_pixel_terms`' expressions, as
    :func:`granpiv.piv._kernels._block_sums_t`), the lanes outside their run left as they
    were.  ``lim`` (64 float32) receives the runs' first and end columns (``lim[q]``,
    ``lim[8 + q]``; equal for an empty run) and their six sums (``lim[16 + 8 t + q]`` for
    sum t, when not empty).  Returns the pixels summed."""
    n = 0
    xs = w
    xe = 0
    for q in range(8):
        x0, x1 = _span(z, t + q, h, w, ir, ic, margin)
        if x1 <= x0:
            x0 = x1 = 0
        lim[q] = x0
        lim[8 + q] = x1
        if x1 > x0:
            n += x1 - x0
            xs = min(xs, x0)
            xe = max(xe, x1)
    if xe <= xs:
        return n
    lo = load8(lim, 0)
    hi = load8(lim, 8)
    c8 = splat8(np.float32(8.0))
    k = splat8(np.float32(1.0 / 24.0))
    s0 = s1 = s2 = s3 = s4 = s5 = splat8(np.float32(0.0))
    uh = np.uint64(h)
    h2 = np.uint64(2) * uh
    # every load stays inside the images: the columns xs - 2 .. xe + 1 (and their partners)
    # are inside the margin (>= 2), the rows at most 2 + |ir| outside a column's
    pa = np.uint64(xs * h + z[0, t])
    pb = np.uint64((xs + ic) * h + z[0, t] + ir)
    am2 = load8(af, pa - h2)
    am1 = load8(af, pa - uh)
    a0 = load8(af, pa)
    ap1 = load8(af, pa + uh)
    bm2 = load8(bf, pb - h2)
    bm1 = load8(bf, pb - uh)
    b0 = load8(bf, pb)
    bp1 = load8(bf, pb + uh)
    for j in range(xe - xs):
        qa = pa + np.uint64(j) * uh
        qb = pb + np.uint64(j) * uh
        ap2 = load8(af, qa + h2)
        bp2 = load8(bf, qb + h2)
        ac1, ac2, ar1, ar2 = _column_terms8(af, qa, am2, am1, ap1, ap2)
        bc1, bc2, br1, br2 = _column_terms8(bf, qb, bm2, bm1, bp1, bp2)
        gc = (ac1 + c8 * ac2 + bc1 + c8 * bc2) * k
        gr = (ar1 + c8 * ar2 + br1 + c8 * br2) * k
        it = b0 - a0
        x = np.float32(xs + j)
        s0 = select_in8(lo, hi, x, fma8(gr, gr, s0), s0)
        s1 = select_in8(lo, hi, x, fma8(gr, gc, s1), s1)
        s2 = select_in8(lo, hi, x, fma8(gc, gc, s2), s2)
        s3 = select_in8(lo, hi, x, fma8(gr, it, s3), s3)
        s4 = select_in8(lo, hi, x, fma8(gc, it, s4), s4)
        s5 = select_in8(lo, hi, x, fma8(it, it, s5), s5)
        am2, am1, a0, ap1 = am1, a0, ap1, ap2
        bm2, bm1, b0, bp1 = bm1, b0, bp1, bp2
    store8(lim, 16, s0)
    store8(lim, 24, s1)
    store8(lim, 32, s2)
    store8(lim, 40, s3)
    store8(lim, 48, s4)
    store8(lim, 56, s5)
    return n


@njit(cache=True, nogil=True, fastmath=_DETERMINISTIC_FASTMATH)
def _zone_lk(af, bf, h, w, srow, scol, z, nz, er, ec, n_iter, margin):
    """Lucas-Kanade fit of the zone from (er, ec) (:func:`_zone_sums`: the symmetric fit of
    :mod:`granpiv.piv._kernels`, its window given in frame a).  Returns (dr, dc, match
    residual; NaN if singular or not converged)."""
    q = np.nan
    conv = 0.0
    for _ in range(n_iter):
        if not (np.isfinite(er) and np.isfinite(ec)):
            return np.nan, np.nan, np.nan
        ir = int(math.floor(er + 0.5))
        ic = int(math.floor(ec + 0.5))
        srr, src, scc, srt, sct, stt, cnt = _zone_sums(
            af, bf, h, w, srow, scol, z, nz, ir, ic, margin
        )
        er, ec, lam, conv, done = _lk_step(srr, src, scc, srt, sct, cnt, ir, ic, conv)
        q = _match_residual(srr, src, scc, srt, sct, stt, er - ir, ec - ic)
        if done:
            break
    if conv == 0.0:
        q = np.nan
    return er, ec, q


@njit(cache=True, nogil=True)
def _best_start(af, bf, h, w, srow, scol, z, nz, starts, ns, margin):
    """The start (``starts[:ns]``, (dr, dc)) whose integer displacement matches the zone best
    (:func:`_zone_ssd`; starts within :data:`SAME_START` of one tried before are skipped, and
    a lone start is not measured); NaN if none."""
    if ns <= 1:
        return (starts[0, 0], starts[0, 1]) if ns == 1 else (np.nan, np.nan)
    best = np.inf
    sr = np.nan
    sc = np.nan
    for s in range(ns):
        ir = math.floor(starts[s, 0] + 0.5)
        ic = math.floor(starts[s, 1] + 0.5)
        dup = False  # within a pixel of a start tried: the fit covers both
        for t in range(s):
            if abs(math.floor(starts[t, 0] + 0.5) - ir) <= SAME_START and (
                abs(math.floor(starts[t, 1] + 0.5) - ic) <= SAME_START
            ):
                dup = True
        if dup:
            continue
        e = _zone_ssd(af, bf, h, w, srow, scol, z, nz, int(ir), int(ic), margin)
        if e < best:
            best = e
            sr = starts[s, 0]
            sc = starts[s, 1]
    return sr, sc


@njit(cache=True, nogil=True)
def _starts(g, nx, fu, fv, good, pu, pv, out):
    """The starts (dr, dc) of flat window g of a grid nx wide into ``out`` ((10, 2)): its own
    fit (``fu``, ``fv``: u right, v up), its predictor (``pu``, ``pv``) and the fits of its 8
    neighbours that match well (``good``); the finite ones.  Returns their count."""
    ny = fu.shape[0]
    j, i = g // nx, g % nx
    n = 0
    for x, y in ((fu[j, i], fv[j, i]), (pu[j, i], pv[j, i])):
        if np.isfinite(x) and np.isfinite(y):
            out[n, 0], out[n, 1] = -y, x
            n += 1
    for jj in range(max(j - 1, 0), min(j + 2, ny)):
        for ii in range(max(i - 1, 0), min(i + 2, nx)):
            if (jj != j or ii != i) and good[jj, ii]:
                out[n, 0], out[n, 1] = -fv[jj, ii], fu[jj, ii]
                n += 1
    return n


@njit(cache=True, nogil=True)
def body_fit(
    white, a, b, tr, lab, r0, c0, win, wmass, q_fit, grid, rz, cap, n_iter, margin, q_good, out
):
    """Per-body fit of the windows with top-left corners (r0, c0), all (n,).

    Each body with white pixels in window k (the 8-connected components of ``white``, frame
    a's binary image) is fitted alone: a gradient fit (:func:`_zone_lk`) of its zone (the
    pixels within ``rz`` px of it and nearer to it than to any other white pixel; a small
    body's whole zone, once for all windows; a large body's part in the window) from the
    best of window k's starts (:func:`_starts`).  ``wmass``: the white pixels of each window;
    ``q_fit``: the match residual of each window's own fit (NaN: none; a window whose result
    cannot beat it or ``q_good`` is not fitted further, :func:`_window_result`); ``grid``:
    (flat index of each window in a grid of nx columns, nx, the grid's fit u, v, its good
    fits, the predictor's u, v), the fields (ny, nx).  A small body
    whose fit matches worse than ``q_good`` is tried again from the starts of the next
    windows that hold it (at most 3 tries).

    ``out[k] = (dr, dc, q, n_bodies, fitted)``: the mean displacement of the bodies weighted
    by their white pixels in the window, the same mean of their match residuals, the number
    of bodies and the share of the window's white pixels whose body fit converged (the mean
    is over those; NaN when the share is under 3/4, for a window of one large body only, or
    for a window that would be refused).
    ``lab``: zeros of ``white``'s shape (left as zeros).  ``a``, ``b``: the smoothed frames,
    transposed (shape (w, h), what the fine fit reads on 8-16 px blocks) when ``tr``.
    """
    h, w = white.shape
    af = a.reshape(-1)
    bf = b.reshape(-1)
    srow, scol = (1, h) if tr else (w, 1)
    cap_runs = h * ((w + 1) // 2) + 1
    runs = np.empty((3, cap_runs), np.int32)
    # bodies are found in the windows' tiles: at most one per 2 px of them
    crop = win + 2 * TILE
    cap_bodies = min(cap_runs, r0.shape[0] * crop * crop // 2 + 1)
    bodies = np.empty((cap_bodies, 10), np.int64)
    fit = np.empty((cap_bodies, 3))
    done = np.zeros(((h + TILE - 1) // TILE, (w + TILE - 1) // TILE), np.bool_)
    side = max(MAX_RECT, win + 4 * rz + 2)
    scratch = (
        np.empty((3, side * side), np.int32),  # other runs
        np.empty((3, side * side), np.int32),  # zone runs
        np.empty((3, side * side), np.int32),  # a large body's runs in the window
        np.empty((side, side), np.uint8),
        np.empty((side, side), np.uint8),
        np.empty(side * side, np.uint8),
        np.empty(side * side, np.uint8),
    )
    # cells[0, i, j]: the count, cells[1:, i, j] its bodies (only the counts are cleared, one
    # plane of ~20 kB: the others are written where bodies are entered)
    cells = np.empty((CELL_SLOTS + 1, (h + CELL - 1) // CELL, (w + CELL - 1) // CELL), np.int32)
    cells[0] = 0
    gidx, nx, fu, fv, good, pu, pv = grid
    starts = np.empty((10, 2))
    units = np.empty((win * win + 1, 3))
    wl = np.empty(win * win + 1, np.int64)
    wm = np.zeros(win * win + 1, np.float64)
    ctx = (
        white,
        lab,
        af,
        bf,
        srow,
        scol,
        runs,
        bodies,
        fit,
        starts,
        rz,
        n_iter,
        margin,
        q_good,
        scratch,
    )
    n_runs = 0
    n_bodies = 0
    for k in range(r0.shape[0]):
        wr0, wc0 = r0[k], c0[k]
        wr1, wc1 = min(wr0 + win, h), min(wc0 + win, w)
        n_runs, nb = _label_rect(
            white, lab, done, runs, n_runs, bodies, n_bodies, wr0, wr1, wc0, wc1, cap, rz
        )
        for t in range(n_bodies, nb):
            fit[t, :] = np.nan
            bodies[t, 8] = -1
            _register(cells, bodies[t], t)
        n_bodies = nb
        # a window of one large body only: its part is the window's own content, fitted
        # already (the second chance re-fits it from its neighbours if it fails); told from
        # its pixels (cheaper than counting its bodies' pixels, the same answer)
        if _no_small_cells(cells, wr0, wr1, wc0, wc1) or _large_only(
            white, lab, wr0, wr1, wc0, wc1
        ):
            _window_result(ctx, k, wr0, wr1, wc0, wc1, 0, wl, wm, 0, q_fit[k], units, out[k])
            continue
        nl = _window_bodies(
            white, lab, runs, bodies, cells, k, wr0, wr1, wc0, wc1, wmass[k], wl, wm
        )
        ns = _starts(gidx[k], nx, fu, fv, good, pu, pv, starts)
        nu = nl if nl > 1 or wl[0] != -1 else 0
        _window_result(ctx, k, wr0, wr1, wc0, wc1, ns, wl, wm, nu, q_fit[k], units, out[k])
    _relabel(lab, runs, 0, n_runs, 0)
    return out


@njit(cache=True, nogil=True)
def _no_small_cells(cells, r0, r1, c0, c1):
    """Whether no small body is entered in the cells (:func:`_register`) that [r0, r1) x
    [c0, c1) overlaps: then none has a pixel there (a body is entered in every cell its
    bounding box overlaps), and the window's only unit, if any, is the large bodies' part
    (as :func:`_large_only` finds pixel by pixel; a full cell, count -1, does not say)."""
    for ci in range(r0 // CELL, (r1 - 1) // CELL + 1):
        for cj in range(c0 // CELL, (c1 - 1) // CELL + 1):
            if cells[0, ci, cj] != 0:
                return False
    return True


@njit(cache=True, nogil=True)
def _large_only(white, lab, r0, r1, c0, c1):
    """Whether no white pixel of [r0, r1) x [c0, c1) (labelled) belongs to a small body:
    the window's only unit, if any, is the large bodies' part (:func:`_window_bodies`)."""
    for i in range(r0, r1):
        wrow = white[i]
        lrow = lab[i]
        small = False
        for j in range(np.uint64(c0), np.uint64(c1)):  # branch-free, unsigned indices
            small |= wrow[j] & (lrow[j] != -1)
        if small:
            return False
    return True


@njit(cache=True, nogil=True, inline="always")
def _window_result(ctx, k, wr0, wr1, wc0, wc1, ns, wl, wm, nu, q_own, units, res):
    """``res`` = (dr, dc, q, units, fitted share) of window k from its first ``nu`` units
    (``wl``, ``wm``: see :func:`_window_bodies`; ``units``: scratch of (dr, dc, q) a unit).

    The small bodies are fitted first (in order: their fits are kept for the next windows);
    the large bodies' part (fitted for this window alone) only if the window can still be
    taken: its result is the mass-weighted mean q over its fitted units, so once the small
    bodies' share of ``sum m_i q_i`` exceeds the window's mass times min(``q_good``,
    ``q_own``, its own fit's residual) the result is rejected whatever the large part gives;
    likewise once more than 1/4 of its mass failed to fit.  Such a window's result is NaN.
    """
    q_good = ctx[13]
    tot = 0.0
    for t in range(nu):
        tot += wm[t]
    bound = min(q_good, q_own) if q_own == q_own else q_good
    sq = lost = 0.0
    big = -1
    for t in range(nu):
        if wl[t] == -1:
            big = t
            continue
        dr, dc, q = _unit_fit(ctx, wl[t], k, wr0, wr1, wc0, wc1, ns)
        units[t, 0], units[t, 1], units[t, 2] = dr, dc, q
        if np.isfinite(q) and np.isfinite(dr) and np.isfinite(dc):
            sq += wm[t] * q
        else:
            lost += wm[t]
    # the margin covers the rounding of the sums (a rejection here is certain)
    doomed = lost > 0.25 * tot or sq > bound * tot * (1.0 + 1e-9)
    if big >= 0:
        units[big, :] = np.nan
        if not doomed:
            dr, dc, q = _unit_fit(ctx, -1, k, wr0, wr1, wc0, wc1, ns)
            units[big, 0], units[big, 1], units[big, 2] = dr, dc, q
    sm = sr = sc = sq = 0.0
    for t in range(nu):
        dr, dc, q = units[t, 0], units[t, 1], units[t, 2]
        if np.isfinite(q) and np.isfinite(dr) and np.isfinite(dc):
            sm += wm[t]
            sr += wm[t] * dr
            sc += wm[t] * dc
            sq += wm[t] * q
    ok = tot > 0.0 and sm >= 0.75 * tot and not doomed
    res[0] = sr / sm if ok else np.nan
    res[1] = sc / sm if ok else np.nan
    res[2] = sq / sm if ok else np.nan
    res[3] = nu
    res[4] = sm / tot if tot > 0.0 else 0.0


@njit(cache=True, nogil=True, inline="always")
def _unit_fit(ctx, v, k, wr0, wr1, wc0, wc1, ns):
    """(dr, dc, q) of body ``v`` of window k (``v == -1``: the large bodies' part of the
    window, fitted for this window only; a small body's fit is kept in ``fit`` and tried
    again from this window's starts when it matched badly, up to MAX_TRIES fits).  ``ctx``:
    the frame's arrays and settings (see :func:`body_fit`)."""
    (
        white,
        lab,
        af,
        bf,
        srow,
        scol,
        runs,
        bodies,
        fit,
        starts,
        rz,
        n_iter,
        margin,
        q_good,
        scratch,
    ) = ctx
    h, w = white.shape
    other, z, mine, hm, ho, dm, do = scratch
    if v == -1:
        nm = _scan_runs(white, lab, wr0, wr1, wc0, wc1, -1, True, mine)
        n_other = _scan_runs(
            white, lab, wr0 - 2 * rz, wr1 + 2 * rz, wc0 - 2 * rz, wc1 + 2 * rz, -1, False, other
        )
        nz = _zone_general(
            mine,
            0,
            nm,
            other,
            n_other,
            max(wr0 - rz, 0),
            min(wr1 + rz, h),
            max(wc0 - rz, 0),
            min(wc1 + rz, w),
            rz,
            hm,
            ho,
            dm,
            do,
            z,
        )
        s_r, s_c = _best_start(af, bf, h, w, srow, scol, z, nz, starts, ns, margin)
        return _zone_lk(af, bf, h, w, srow, scol, z, nz, s_r, s_c, n_iter, margin)
    row = bodies[v - 1]
    if row[7] < MAX_TRIES and not (fit[v - 1, 2] <= q_good):
        nz = _zone_small(white, lab, runs, row, v, rz, h, w, other, hm, ho, dm, do, z)
        s_r, s_c = _best_start(af, bf, h, w, srow, scol, z, nz, starts, ns, margin)
        dr, dc, q = _zone_lk(af, bf, h, w, srow, scol, z, nz, s_r, s_c, n_iter, margin)
        row[7] += 1
        if np.isfinite(q) and not (fit[v - 1, 2] <= q):
            fit[v - 1, 0] = dr
            fit[v - 1, 1] = dc
            fit[v - 1, 2] = q
    return fit[v - 1, 0], fit[v - 1, 1], fit[v - 1, 2]


@njit(cache=True, nogil=True)
def _register(cells, body, t):
    """Enter body t in the cells its bounding box overlaps (a full cell: count -1)."""
    for ci in range(body[3] // CELL, (body[4] - 1) // CELL + 1):
        for cj in range(body[5] // CELL, (body[6] - 1) // CELL + 1):
            m = cells[0, ci, cj]
            if m < 0:
                continue
            if m >= CELL_SLOTS:
                cells[0, ci, cj] = -1
                continue
            cells[m + 1, ci, cj] = t
            cells[0, ci, cj] = m + 1


@njit(cache=True, nogil=True)
def _window_bodies(white, lab, runs, bodies, cells, k, wr0, wr1, wc0, wc1, wmass, wl, wm):
    """The units of window k into ``wl`` (body label; -1: the large bodies' part) and their
    white pixels in the window into ``wm``; returns their count.  The small bodies come from
    the cells (their runs give their pixels in the window), the large part is the rest of
    the window's white pixels (``wmass``); a window touching a full cell is scanned pixel by
    pixel.  A body's columns 8, 9: the last window that counted it, and its slot there."""
    full = False
    for ci in range(wr0 // CELL, (wr1 - 1) // CELL + 1):
        for cj in range(wc0 // CELL, (wc1 - 1) // CELL + 1):
            full |= cells[0, ci, cj] < 0
    if full:
        return _window_bodies_scan(white, lab, bodies, k, wr0, wr1, wc0, wc1, wl, wm)
    nl = 0
    small = 0.0
    for ci in range(wr0 // CELL, (wr1 - 1) // CELL + 1):
        for cj in range(wc0 // CELL, (wc1 - 1) // CELL + 1):
            for e in range(1, cells[0, ci, cj] + 1):
                t = cells[e, ci, cj]
                row = bodies[t]
                if row[8] == k:
                    continue
                row[8] = k
                m = 0
                for q in range(row[0], row[1]):
                    if wr0 <= runs[0, q] < wr1:
                        m += max(min(runs[2, q], wc1) - max(runs[1, q], wc0), 0)
                if m > 0:
                    wl[nl], wm[nl] = t + 1, m
                    small += m
                    nl += 1
    if wmass > small:
        wl[nl], wm[nl] = -1, wmass - small
        nl += 1
    return nl


@njit(cache=True, nogil=True)
def _window_bodies_scan(white, lab, bodies, k, wr0, wr1, wc0, wc1, wl, wm):
    """:func:`_window_bodies` pixel by pixel."""
    nl = 0
    large = -1  # the slot of the large part
    for i in range(wr0, wr1):
        for j in range(wc0, wc1):
            if not white[i, j]:
                continue
            v = lab[i, j]
            if v == -1:
                if large < 0:
                    large = nl
                    wl[nl], wm[nl] = -1, 0.0
                    nl += 1
                wm[large] += 1.0
                continue
            row = bodies[v - 1]
            if row[8] != k:
                row[8], row[9] = k, nl
                wl[nl], wm[nl] = v, 0.0
                nl += 1
            wm[row[9]] += 1.0
    return nl
