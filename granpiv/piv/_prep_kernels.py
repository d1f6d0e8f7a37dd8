"""Numba kernels of the frame preparation (private: called by :mod:`granpiv.piv.prepare`).

:func:`gauss7_t` is OpenCV's ``cv2.GaussianBlur`` of a float32 image with a 7-tap kernel and
``BORDER_CONSTANT`` (the fine fit's blur at ``blur`` in (2/3, 1]), bit for bit, written
transposed: the fit reads the transposed image, so the separate transpose pass goes.

OpenCV filters rows first (taps in order, a multiply then fused multiply-adds), then columns
(centre tap, then the symmetric pairs added before their multiply-add).  Its vector loop
(8 lanes with AVX2) fuses both; the columns past the last whole vector of a filtered region
are done by scalar code, compiled with other contractions: a 4-column block fuses the row
pass but not the column pass, the last 1-3 columns fuse neither, except the first of three,
whose row pass fuses its sixth tap only.  These were measured against ``cv2.GaussianBlur``
(opencv-python 5.1, AVX2 dispatch) on every region width 1-1207 (tests/piv/test_prep_kernels.py
compares them on each run); the fused steps are written as ``llvm.fma`` calls, so no compiler
flag can change them.

The binary frame is handled as white runs: :func:`threshold_tiles` thresholds (and copies) the
frame and marks the tiles holding white pixels in one pass, :func:`runs_in_tiles` lists each
row's runs over those tiles (8 pixels a load), :func:`drop_runs` drops the small 8-connected
components by union-find over the runs, and :func:`integral_of_runs` writes the integral image
from them (:func:`lattice_of_runs`: only its values at a lattice of points); each equals its
OpenCV counterpart (``cv2.threshold``, labelling with ``cv2.connectedComponentsWithStats``,
``cv2.integral``): tests/piv/test_prep_runs.py.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic, overload

import granpiv._numba  # noqa: F401 - numba's target without scipy.linalg: see there


@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (float32), always fused (``llvm.fma``)."""
    sig = types.float32(types.float32, types.float32, types.float32)

    def codegen(context, builder, signature, args):
        flt = ir.FloatType()
        fn = builder.module.declare_intrinsic("llvm.fma", [flt], ir.FunctionType(flt, [flt] * 3))
        return builder.call(fn, args)

    return sig, codegen


@intrinsic
def _tr8(typingctx, src, i0, j, dst, c, r):
    """``dst[c + q, r + p] = src[i0 + p, j + q]`` for p, q < 8 (float32, C-contiguous 2-D
    arrays; no bounds checks): an 8 x 8 block transposed in AVX registers."""
    if src.layout != "C" or dst.layout != "C":
        return None
    sig = types.void(src, i0, j, dst, c, r)

    def codegen(context, builder, signature, args):
        sa = context.make_array(signature.args[0])(context, builder, value=args[0])
        da = context.make_array(signature.args[3])(context, builder, value=args[3])
        i64 = ir.IntType(64)
        vt = ir.VectorType(ir.FloatType(), 8)
        ss = cgutils.unpack_tuple(builder, sa.strides)[0]
        ds = cgutils.unpack_tuple(builder, da.strides)[0]
        sb = builder.bitcast(sa.data, ir.IntType(8).as_pointer())
        db = builder.bitcast(da.data, ir.IntType(8).as_pointer())
        four = ir.Constant(i64, 4)

        def ptr(base, row, stride, col):
            off = builder.add(builder.mul(row, stride), builder.mul(col, four))
            return builder.bitcast(builder.gep(base, [off]), vt.as_pointer())

        rows = []
        for p in range(8):
            rp = builder.add(args[1], ir.Constant(i64, p))
            rows.append(builder.load(ptr(sb, rp, ss, args[2]), align=4))

        def shuf(a, b, idx):
            return builder.shuffle_vector(a, b, ir.Constant(ir.VectorType(ir.IntType(32), 8), idx))

        lo, hi = [0, 8, 1, 9, 4, 12, 5, 13], [2, 10, 3, 11, 6, 14, 7, 15]
        t = []
        for p in range(0, 8, 2):
            t += [shuf(rows[p], rows[p + 1], lo), shuf(rows[p], rows[p + 1], hi)]
        l2, h2 = [0, 1, 8, 9, 4, 5, 12, 13], [2, 3, 10, 11, 6, 7, 14, 15]
        # (t0, t2), (t1, t3), (t4, t6), (t5, t7), each low then high; then (u_i, u_i+4)
        u = [shuf(t[i], t[i + 2], m) for i in (0, 1, 4, 5) for m in (l2, h2)]
        l4, h4 = [0, 1, 2, 3, 8, 9, 10, 11], [4, 5, 6, 7, 12, 13, 14, 15]
        out = [shuf(u[i], u[i + 4], m) for m in (l4, h4) for i in range(4)]
        for q in range(8):
            cq = builder.add(args[4], ir.Constant(i64, q))
            builder.store(out[q], ptr(db, cq, ds, args[5]), align=4)
        return context.get_dummy_value()

    return sig, codegen


#: OpenCV's vector width for float32 (AVX2: 8 lanes)
LANES = 8


@njit(cache=True, nogil=True)
def _row_pass(x, k, n, e, special, out):
    """Row-filtered values ``out[j]``, ``0 <= j < n``, from the padded row ``x`` (``x[j + 3]``
    is output column j; indices from 0 so that no index can be negative).  OpenCV fuses every
    tap in its vector part and 4-column block (``j < e``), none in its scalar tail, except the
    sixth tap of column ``special`` (the first of a 3-column tail; -1: none)."""
    k0, k1, k2, k3, k4, k5, k6 = k[0], k[1], k[2], k[3], k[4], k[5], k[6]
    for j in range(max(min(e, n), 0)):
        s = x[j] * k0
        s = _fma(x[j + 1], k1, s)
        s = _fma(x[j + 2], k2, s)
        s = _fma(x[j + 3], k3, s)
        s = _fma(x[j + 4], k4, s)
        s = _fma(x[j + 5], k5, s)
        s = _fma(x[j + 6], k6, s)
        out[j] = s
    for j in range(max(e, 0), n):  # scalar tail
        s = x[j] * k0
        s = s + x[j + 1] * k1
        s = s + x[j + 2] * k2
        s = s + x[j + 3] * k3
        s = s + x[j + 4] * k4
        s = _fma(x[j + 5], k5, s) if j == special else s + x[j + 5] * k5
        s = s + x[j + 6] * k6
        out[j] = s


@njit(cache=True, nogil=True)
def _col_pass(m, p1, q1, p2, q2, p3, q3, c3, c4, c5, c6, n, e, out):
    """Column-filtered values ``out[j]``, ``0 <= j < n``, from the row-filtered rows r (``m``),
    r + i (``pi``) and r - i (``qi``): the pairs fused for ``j < e`` (OpenCV's vector part)."""
    for j in range(max(min(e, n), 0)):
        s = m[j] * c3
        s = _fma(p1[j] + q1[j], c4, s)
        s = _fma(p2[j] + q2[j], c5, s)
        s = _fma(p3[j] + q3[j], c6, s)
        out[j] = s
    for j in range(max(e, 0), n):
        s = m[j] * c3
        s = s + (p1[j] + q1[j]) * c4
        s = s + (p2[j] + q2[j]) * c5
        s = s + (p3[j] + q3[j]) * c6
        out[j] = s


def _direct(src):
    """Whether ``gauss7_t`` reads the rows of ``src`` in place (float32) rather than through
    its lookup table (8/16-bit frames)."""


@overload(_direct)
def _direct_impl(src):
    direct = isinstance(src.dtype, types.Float)
    return lambda src: direct


def _load_row(src, floor, inv, rr, lo, hi, x, off):
    """``x[off + c - lo]`` for ``lo <= c < hi``: ``src[rr, c]`` of a float32 ``src``; of an
    8/16-bit one, its soft value ``clip((v - floor) * inv, 0, 1)`` in float32 (the operations
    of :func:`granpiv.piv.prepare._soft_lut`: the same values)."""


@overload(_load_row)
def _load_row_impl(src, floor, inv, rr, lo, hi, x, off):
    if isinstance(src.dtype, types.Float):

        def copy(src, floor, inv, rr, lo, hi, x, off):
            x[off : off + hi - lo] = src[rr, lo:hi]

        return copy

    def mapped(src, floor, inv, rr, lo, hi, x, off):
        row, out = src[rr, lo:hi], x[off : off + hi - lo]  # (slices: a vectorized loop)
        f, s = np.float32(floor), np.float32(inv)
        zero, one = np.float32(0.0), np.float32(1.0)
        for j in range(row.size):
            out[j] = min(max((np.float32(row[j]) - f) * s, zero), one)

    return mapped


@njit(cache=True, nogil=True)
def soft_values(levels, floor, inv):
    """The soft value of every grey level in ``levels`` as :func:`gauss7_t` maps them
    (float32): compared with the lookup table before the kernel is trusted with a frame."""
    x = np.zeros(levels.size, np.float32)
    _load_row(levels.reshape(1, levels.size), floor, inv, 0, 0, levels.size, x, 0)
    return x


@njit(cache=True, nogil=True)
def gauss7_t(src, hr0, hr1, hc0, hc1, or0, or1, oc0, oc1, k, dst_t, floor=0.0, inv=1.0):
    """``cv2.GaussianBlur(src[hr0:hr1, hc0:hc1], (7, 7), ..., BORDER_CONSTANT)`` (the kernel
    ``k``, float32, 7 taps; zero beyond the region: OpenCV 5 filters a region of a larger image
    as if it stood alone) at the pixels ``or0 <= r < or1``, ``oc0 <= c < oc1`` (inside the
    region), written to ``dst_t[c, r]``.

    ``src`` float32, or an 8/16-bit frame read as its soft image ``clip((src - floor) * inv, 0,
    1)`` (float32, :func:`_load_row`): the blur of that image without making it."""
    width = hc1 - hc0
    nv = (width // LANES) * LANES
    nu = nv + 4 if width - nv >= 4 else nv
    special = nu - (oc0 - hc0) if width - nu == 3 else -1
    n = oc1 - oc0
    if n <= 0 or or1 <= or0:
        return
    e_row = nu - (oc0 - hc0)  # output columns with every row tap fused
    e_col = nv - (oc0 - hc0)  # ... with the column pairs fused
    x = np.zeros(n + 6, np.float32)  # x[j + 3]: column oc0 + j of the row
    lo, hi = max(oc0 - 3, hc0), min(oc1 + 3, hc1)  # the region's columns the row reads
    inner = lo == oc0 - 3 and hi == oc1 + 3 and _direct(src)
    ring = np.zeros((8, n), np.float32)  # row-filtered rows r - 3 .. r + 3 (slot r & 7)
    band = np.zeros((16, n), np.float32)  # 16 output rows, then stored transposed
    c3, c4, c5, c6 = k[3], k[4], k[5], k[6]
    for rr in range(or0 - 3, or1 + 3):
        slot = ring[rr & 7]
        if hr0 <= rr < hr1 and inner:  # the row's columns all inside the region: no copy
            _row_pass(src[rr, oc0 - 3 : oc1 + 3], k, n, e_row, special, slot)
        elif hr0 <= rr < hr1:  # (rows beyond the region: OpenCV's constant row, zeros)
            _load_row(src, floor, inv, rr, lo, hi, x, lo - oc0 + 3)
            _row_pass(x, k, n, e_row, special, slot)
        else:
            slot[:] = 0.0
        r = rr - 3  # the output row whose 7 rows are now in the ring
        if r < or0:
            continue
        i = (r - or0) & 15
        _col_pass(ring[r & 7], ring[(r + 1) & 7], ring[(r - 1) & 7], ring[(r + 2) & 7],
                  ring[(r - 2) & 7], ring[(r + 3) & 7], ring[(r - 3) & 7], c3, c4, c5, c6, n,
                  e_col, band[i])  # fmt: skip
        if i == 15 or r == or1 - 1:
            _store_t(band, i + 1, dst_t, oc0, r - i)


@njit(cache=True, nogil=True)
def _store_t(band, nb, dst_t, c0, r0):
    """``dst_t[c0 + j, r0 + i] = band[i, j]`` for ``i < nb`` (a full 16-row band by 8 x 8
    blocks transposed in registers)."""
    n = band.shape[1]
    j0 = 0
    if nb == 16:
        for j in range(0, n - 7, 8):
            _tr8(band, 0, j, dst_t, c0 + j, r0)
            _tr8(band, 8, j, dst_t, c0 + j, r0 + 8)
        j0 = (n // 8) * 8
    for j in range(j0, n):
        seg = dst_t[c0 + j, r0 : r0 + nb]
        for i in range(nb):
            seg[i] = band[i, j]


@njit(cache=True, nogil=True)
def active_regions(tiles, h, w, t, k, kr, slack):
    """The rectangles (r0, r1, c0, c1) to prepare and their halos (``kr`` px more, within the
    image), each shape (m, 4) int64: per row of ``t`` px tiles, the columns within ``k`` tiles
    of a white tile (``tiles``, bool), consecutive rows merged into one rectangle spanning the
    union of their columns while that adds at most ``slack`` - 1 of area."""
    nr, nc = tiles.shape
    lo = np.zeros(nr, np.int64)  # the row's span [lo, hi) in px (lo == hi: nothing there)
    hi = np.zeros(nr, np.int64)
    for i in range(nr):
        first, last = -1, -1
        for j in range(nc):
            hit = False
            for p in range(max(i - k, 0), min(i + k + 1, nr)):
                for q in range(max(j - k, 0), min(j + k + 1, nc)):
                    if tiles[p, q]:
                        hit = True
                        break
                if hit:
                    break
            if hit:
                if first < 0:
                    first = j
                last = j
        if first >= 0:
            lo[i], hi[i] = first * t, min((last + 1) * t, w)
    rects = np.zeros((nr, 4), np.int64)
    m = 0
    i = 0
    while i < nr:
        if hi[i] <= lo[i]:
            i += 1
            continue
        j, c0, c1, area = i + 1, lo[i], hi[i], hi[i] - lo[i]
        while j < nr and hi[j] > lo[j]:
            u0, u1 = min(c0, lo[j]), max(c1, hi[j])
            a = area + hi[j] - lo[j]
            if (u1 - u0) * (j + 1 - i) > slack * a:
                break
            c0, c1, area, j = u0, u1, a, j + 1
        rects[m, 0], rects[m, 1], rects[m, 2], rects[m, 3] = i * t, min(j * t, h), c0, c1
        m += 1
        i = j
    rects = rects[:m].copy()
    halo = np.empty_like(rects)
    for n in range(m):
        halo[n, 0] = max(rects[n, 0] - kr, 0)
        halo[n, 1] = min(rects[n, 1] + kr, h)
        halo[n, 2] = max(rects[n, 2] - kr, 0)
        halo[n, 3] = min(rects[n, 3] + kr, w)
    return rects, halo


@intrinsic
def _word(typingctx, a, i):
    """The 8 bytes ``a[i : i + 8]`` of a C-contiguous 1-D bool/uint8 array as one uint64
    (an unaligned load, no bounds checks)."""
    if not (isinstance(a, types.Array) and a.ndim == 1 and a.layout == "C"):
        return None
    if a.dtype not in (types.boolean, types.uint8):
        return None
    sig = types.uint64(a, i)

    def codegen(context, builder, signature, args):
        arr = context.make_array(signature.args[0])(context, builder, value=args[0])
        p = builder.gep(builder.bitcast(arr.data, ir.IntType(8).as_pointer()), [args[1]])
        return builder.load(builder.bitcast(p, ir.IntType(64).as_pointer()), align=1)

    return sig, codegen


@intrinsic
def _ctz(typingctx, x):
    """The number of trailing zero bits of ``x`` (uint64, non-zero)."""
    sig = types.uint64(types.uint64)

    def codegen(context, builder, signature, args):
        return builder.cttz(args[0], ir.Constant(ir.IntType(1), 1))

    return sig, codegen


#: eight white bytes (bool True is byte 1)
_ALL_WHITE = np.uint64(0x0101010101010101)
#: multiplies eight 0/1 bytes into one byte of their bits (byte i -> bit i) in the top byte
_GATHER = np.uint64(0x0102040810204080)


@njit(cache=True, nogil=True, inline="always")
def _row_runs(flat, base, c0, c1, starts, ends, n):
    """Write to ``starts[n:]``, ``ends[n:]`` (room for (c1 - c0 + 1) // 2 more) the white
    runs ``[start, end)`` of ``row[c0:c1]``, ``row = flat[base:]`` (a run touching c0 or c1
    stops there); return the new count.  Eight pixels at a time: skipped where all black
    outside a run or all white inside one, else their bits' edges (white after black: a
    start; black after white: an end)."""
    ns = ne = n
    c = c0
    inside = np.uint64(0)  # the pixel before c is white (in a run)
    zero, one, byte = np.uint64(0), np.uint64(1), np.uint64(0xFF)
    while c < c1:
        skip = _ALL_WHITE if inside else zero  # 8 pixels that change nothing
        while c + 8 <= c1 and _word(flat, base + c) == skip:
            c += 8
        if c >= c1:
            break
        if c + 8 <= c1:
            bits = (_word(flat, base + c) * _GATHER) >> np.uint64(56)
            last = (bits >> np.uint64(7)) & one
        else:  # the last 1-7 pixels; the black beyond ends an open run
            bits = zero
            for q in range(c1 - c):
                bits |= np.uint64(flat[base + c + q]) << np.uint64(q)
            last = zero
        before = ((bits << one) | inside) & byte
        up, down = bits & ~before & byte, ~bits & before & byte
        while up:
            starts[ns] = c + np.int64(_ctz(up))
            ns += 1
            up &= up - one
        while down:
            ends[ne] = c + np.int64(_ctz(down))
            ne += 1
            down &= down - one
        inside = last
        c += 8
    if inside:
        ends[ne] = c1
        ne += 1
    return ne


@njit(cache=True, nogil=True)
def _grown(a, need):
    """``a`` copied into an array of at least ``need`` values (twice as many, or more)."""
    out = np.empty(max(2 * a.size, need), a.dtype)
    out[: a.size] = a
    return out


@njit(cache=True, nogil=True)
def _root(parent, i):
    """The root of ``i`` in the union-find forest ``parent`` (paths halved on the way)."""
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@njit(cache=True, nogil=True)
def runs_in_tiles(white, tiles, t):
    """The white runs of every row of ``white`` scanned over the ``t`` px tiles marked in
    ``tiles`` (:func:`_row_runs`): starts, ends (int64) and the index of each row's first
    run (row r: ``first[r]`` .. ``first[r + 1] - 1``, in column order)."""
    h, w = white.shape
    flat = white.reshape(h * w)
    starts = np.empty(4096, np.int64)
    ends = np.empty(4096, np.int64)
    first = np.zeros(h + 1, np.int64)
    span = np.empty((tiles.shape[1], 2), np.int64)  # a row of tiles' stretches of marked tiles
    n = 0
    for ti in range(tiles.shape[0]):
        m = 0
        j = 0
        while j < tiles.shape[1]:
            if tiles[ti, j]:
                k = j
                while k < tiles.shape[1] and tiles[ti, k]:
                    k += 1
                span[m, 0], span[m, 1] = j * t, min(k * t, w)
                m += 1
                j = k
            j += 1
        rows = range(ti * t, min((ti + 1) * t, h))
        room = 0  # the most runs these rows can hold
        for q in range(m):
            room += (span[q, 1] - span[q, 0] + 1) // 2
        need = n + room * len(rows)
        if need > starts.size:  # (not in the loops below: no reference counting there)
            starts, ends = _grown(starts, need), _grown(ends, need)
        for r in rows:
            first[r] = n
            for q in range(m):
                n = _row_runs(flat, r * w, span[q, 0], span[q, 1], starts, ends, n)
    first[h] = n
    return starts, ends, first


@njit(cache=True, nogil=True)
def drop_small_runs(white, min_area, out, tiles, t):
    """Clear in ``out`` (``white`` itself or a copy) the white 8-connected components of
    ``white`` with fewer than ``min_area`` pixels, whose white pixels all lie in the ``t`` px
    tiles marked in ``tiles`` (shape (ceil(h / t), ceil(w / t))); return how many pixels were
    cleared (:func:`drop_runs` of :func:`runs_in_tiles`)."""
    starts, ends, first = runs_in_tiles(white, tiles, t)
    return drop_runs(starts, ends, first, min_area, out)


@njit(cache=True, nogil=True)
def drop_runs(starts, ends, first, min_area, out):
    """Clear in ``out`` the white 8-connected components of fewer than ``min_area`` pixels
    of the frame whose white runs are ``starts``, ``ends``, ``first`` (:func:`runs_in_tiles`),
    and empty their runs (``ends = starts``); return how many pixels were cleared.

    Labels runs, not pixels: each run joined by union-find to the runs of the row above it
    touches (8-connected: their columns overlap once each is widened by one); a component's
    area is the sum of its runs' lengths.  The same result as labelling every pixel
    (``cv2.connectedComponentsWithStats``, connectivity 8) and dropping the small
    components; the runs were all found before any is cleared, so ``out`` may be the frame."""
    h = first.size - 1
    n = first[h]
    parent = np.arange(n)
    for r in range(1, h):
        p, p1 = first[r - 1], first[r]  # runs of the row above, in column order
        for q in range(first[r], first[r + 1]):
            s, e = starts[q], ends[q]
            while p < p1 and ends[p] < s:  # ends left of s - 1: touches no later run either
                p += 1
            m = p
            while m < p1 and starts[m] <= e:  # (and ends at s - 1 or later): touches
                a, b = _root(parent, q), _root(parent, m)
                if a != b:
                    parent[max(a, b)] = min(a, b)
                m += 1
    area = np.zeros(n, np.int64)
    for q in range(n):
        area[_root(parent, q)] += ends[q] - starts[q]
    removed = 0
    for r in range(h):
        for q in range(first[r], first[r + 1]):
            if area[_root(parent, q)] < min_area:
                out[r, starts[q] : ends[q]] = False
                removed += ends[q] - starts[q]
                ends[q] = starts[q]
    return removed


@njit(cache=True, nogil=True, inline="always")
def _add(a, k, out):
    """``out[:] = a + k`` (int32; indices from 0: a vectorized loop)."""
    for j in range(out.size):
        out[j] = a[j] + k


@njit(cache=True, nogil=True)
def integral_of_runs(starts, ends, first, integ):
    """``cv2.integral`` (int32, shape (h + 1, w + 1)) of the binary frame whose white runs
    are ``starts``, ``ends``, ``first`` (:func:`runs_in_tiles`; empty runs skipped), written
    into ``integ``: row r + 1 is row r plus the white count of frame row r left of each
    column, which is constant between runs and rises by one a pixel along them; returns
    ``integ``."""
    h = integ.shape[0] - 1
    integ[0, :] = 0
    for r in range(h):
        prev, out = integ[r], integ[r + 1]
        out[0] = 0
        k = np.int32(0)  # white pixels of the row left of column c
        c = 0
        for q in range(first[r], first[r + 1]):
            s, e = starts[q], ends[q]
            if e <= s:
                continue
            _add(prev[c + 1 : s + 1], k, out[c + 1 : s + 1])
            ramp, base = out[s + 1 : e + 1], prev[s + 1 : e + 1]
            for j in range(ramp.size):
                ramp[j] = base[j] + k + np.int32(j + 1)
            k += np.int32(e - s)
            c = e
        _add(prev[c + 1 :], k, out[c + 1 :])
    return integ


@njit(cache=True, nogil=True)
def lattice_of_runs(starts, ends, first, r0, c0, g, out):
    """``cv2.integral`` of the binary frame whose white runs are ``starts``, ``ends``,
    ``first`` (:func:`runs_in_tiles`; empty runs skipped) at the lattice points only: ``out[i,
    j] = integral[r0 + g i, c0 + g j]`` (int32, shape (m, n); the points within the integral
    image, r0, c0 >= 0); returns ``out``.

    Down the frame rows above the last lattice row, a run [s, e) adds e - s to every lattice
    column at or right of e (a step, summed across the columns when a lattice row is written)
    and C - s to each lattice column C inside it: about a run's length / g operations, no
    frame-sized image."""
    m, n = out.shape
    h = first.size - 1
    steps = np.zeros(n, np.int64)  # runs' lengths, at the first column right of each run
    part = np.zeros(n, np.int64)  # the parts left of each column of runs reaching past it
    r = 0
    for i in range(m):
        last = min(r0 + g * i, h)  # integral row r0 + g i: frame rows above it
        while r < last:
            for q in range(first[r], first[r + 1]):
                s, e = starts[q], ends[q]
                if e <= s:
                    continue
                je = max(-((c0 - e) // g), 0)  # first lattice column at or right of e
                if je < n:
                    steps[je] += e - s
                js = max(-((c0 - s - 1) // g), 0)  # first lattice column right of s
                for j in range(js, min(je, n)):
                    part[j] += c0 + g * j - s
            r += 1
        acc = np.int64(0)
        for j in range(n):
            acc += steps[j]
            out[i, j] = acc + part[j]
    return out


@njit(cache=True, nogil=True)
def threshold_tiles(frame, flipped, thr, grey, white, t):
    """``grey[:] = frame`` (``frame[::-1]`` when ``flipped``: a bottom-up view) and ``white =
    grey > thr`` (``thr`` in the frame's dtype; all C-contiguous), and which ``t`` px tiles
    hold a white pixel (:func:`tiles_of`), in one pass."""
    h, w = grey.shape
    tiles = np.zeros((-(-h // t), -(-w // t)), np.bool_)
    seen = np.zeros(w, np.bool_)  # white anywhere in the column, in this row of tiles
    for r in range(h):
        f, g, out = frame[h - 1 - r if flipped else r], grey[r], white[r]
        for c in range(w):
            v = f[c]
            g[c] = v
            b = v > thr
            out[c] = b
            seen[c] |= b
        _close_tile_row(seen, r, h, t, tiles)
    return tiles


@njit(cache=True, nogil=True, inline="always")
def _close_tile_row(seen, r, h, t, tiles):
    """After the last row ``r`` of a row of ``t`` px tiles: mark its tiles from ``seen`` (the
    columns with a white pixel there) and clear ``seen``."""
    if r % t == t - 1 or r == h - 1:
        _mark_tiles(seen, t, tiles[r // t])
        seen[:] = False


@njit(cache=True, nogil=True)
def _mark_tiles(seen, t, marks):
    """``marks[j] = any(seen[j t : (j + 1) t])`` (bool; 8 pixels a load)."""
    zero = np.uint64(0)
    w = seen.size
    for j in range(marks.size):
        c, c1 = j * t, min((j + 1) * t, w)
        hit = False
        while c + 8 <= c1 and not hit:
            hit = _word(seen, c) != zero
            c += 8
        while c < c1 and not hit:
            hit = seen[c]
            c += 1
        marks[j] = hit


@njit(cache=True, nogil=True)
def tiles_of(white, t):
    """Which ``t`` px tiles of ``white`` (bool) hold a white pixel; bool, shape (ceil(h / t),
    ceil(w / t))."""
    h, w = white.shape
    tiles = np.zeros((-(-h // t), -(-w // t)), np.bool_)
    seen = np.zeros(w, np.bool_)
    for r in range(h):
        row = white[r]
        for c in range(w):
            seen[c] |= row[c]
        _close_tile_row(seen, r, h, t, tiles)
    return tiles


@njit(cache=True, nogil=True)
def drop_small(white, min_area, out):
    """Clear in ``out`` (``white`` itself or a copy; C-contiguous bool) the white 8-connected
    components of fewer than ``min_area`` pixels; return how many pixels were cleared
    (:func:`drop_small_runs` over the whole frame)."""
    h, w = white.shape
    return drop_small_runs(white, min_area, out, np.ones((1, 1), np.bool_), max(h, w, 1))


@njit(cache=True, nogil=True)
def coarse_of_grey(frame, spans, floor, inv):
    """``cv2.resize(soft[:4 hc, :4 wc], (wc, hc), interpolation=cv2.INTER_AREA)`` (``hc, wc =
    h // 4, w // 4``) of the soft image of the 8/16-bit ``frame`` (:func:`_load_row`'s map)
    inside the rectangles ``spans`` (r0, r1, c0, c1) and zero elsewhere, without making it:
    bit for bit, as OpenCV reduces 4 times (each row's four values summed in order, then the
    four rows' sums, times 1/16)."""
    h, w = frame.shape
    hc, wc = h // 4, w // 4
    out = np.zeros((hc, wc), np.float32)
    row = np.zeros(4 * wc, np.float32)  # one row of the soft image
    sixteenth = np.float32(1.0 / 16.0)
    for i in range(hc):
        acc = out[i]
        for sy in range(4):
            r = 4 * i + sy
            row[:] = 0.0
            for q in range(spans.shape[0]):
                lo, hi = max(spans[q, 2], 0), min(spans[q, 3], 4 * wc)
                if spans[q, 0] <= r < spans[q, 1] and lo < hi:
                    _load_row(frame, floor, inv, r, lo, hi, row, lo)
            for j in range(wc):
                s = ((row[4 * j] + row[4 * j + 1]) + row[4 * j + 2]) + row[4 * j + 3]
                acc[j] = s if sy == 0 else acc[j] + s
        for j in range(wc):
            acc[j] = acc[j] * sixteenth
    return out
