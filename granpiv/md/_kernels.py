"""Numba kernels of the MD engine (private: call them through :mod:`granpiv.md.engine`).

Design, for speed and determinism on a few cores:

* Verlet lists in CSR form, built from a cell grid with cells at least one cut-off
  ``2 + skin`` wide: O(N) for dilute gases and dense packings alike.  Each pair's force is
  computed once (half list, pass 1, into a per-pair buffer); pass 2 sums, for each particle,
  its pairs' forces with the right sign in the order of its full list.  Each thread writes
  only what it owns: no atomics, no races, and results that do not depend on the number of
  threads.  Newton's third law holds bit for bit (momentum is conserved to round-off).
* Two parallel loops per time step (the pair pass runs on one thread below
  PAIR_PARALLEL_MIN pairs): the pair forces at x(t+dt), then per particle the sum,
  the closing half kick and the opening half kick and drift of the next step (fused);
  positions and predicted velocities are double-buffered because neighbours read them.
* The velocity-dependent forces (viscous normal, friction) are evaluated with the predicted
  velocity v(t+dt) ≈ v(t+dt/2) + dt/2 · a(t): second order, unlike the half-step velocity.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

import granpiv._numba  # noqa: F401 - numba's target without scipy.linalg: see there

INERTIA = 0.5  # ½ m σ² with m = σ = 1


# --------------------------------------------------------------------------- neighbour lists
@njit(cache=True, error_model="numpy")
def _cell_grid(x, rc):
    n = x.shape[0]
    xmin = x[0, 0]
    xmax = x[0, 0]
    ymin = x[0, 1]
    ymax = x[0, 1]
    for i in range(1, n):
        xmin = min(xmin, x[i, 0])
        xmax = max(xmax, x[i, 0])
        ymin = min(ymin, x[i, 1])
        ymax = max(ymax, x[i, 1])
    cell = rc
    ncx = int((xmax - xmin) / cell) + 1
    ncy = int((ymax - ymin) / cell) + 1
    # a sparse gas in a huge region: larger cells, so that memory stays O(N)
    while ncx * ncy > 4 * n + 64:
        cell *= 2.0
        ncx = int((xmax - xmin) / cell) + 1
        ncy = int((ymax - ymin) / cell) + 1
    ncell = ncx * ncy
    cstart = np.zeros(ncell + 1, np.int64)
    cid = np.empty(n, np.int64)
    for i in range(n):
        cx = min(int((x[i, 0] - xmin) / cell), ncx - 1)
        cy = min(int((x[i, 1] - ymin) / cell), ncy - 1)
        c = cy * ncx + cx
        cid[i] = c
        cstart[c + 1] += 1
    for c in range(ncell):
        cstart[c + 1] += cstart[c]
    fill = cstart[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):  # stable: particles of a cell in index order
        c = cid[i]
        order[fill[c]] = i
        fill[c] += 1
    return ncx, ncy, cstart, order, cid


@njit(cache=True, error_model="numpy")
def _scan(i, x, rc2, ncx, ncy, cstart, order, cid, out, off, write):
    c = cid[i]
    cx = c % ncx
    cy = c // ncx
    xi = x[i, 0]
    yi = x[i, 1]
    k = 0
    for gy in range(max(cy - 1, 0), min(cy + 2, ncy)):
        for gx in range(max(cx - 1, 0), min(cx + 2, ncx)):
            g = gy * ncx + gx
            for m in range(cstart[g], cstart[g + 1]):
                j = order[m]
                if j == i:
                    continue
                dx = xi - x[j, 0]
                dy = yi - x[j, 1]
                if dx * dx + dy * dy < rc2:
                    if write:
                        out[off + k] = j
                    k += 1
    return k


@njit(parallel=True, cache=True, error_model="numpy")
def build_neighbours(x, rc):
    """Verlet lists of pairs closer than ``rc``.

    Returns ``(start, idx, hstart, hidx, hown, pid, sgn)``: the full list in CSR form (each
    pair in both particles' lists, in a deterministic order), the half list (pairs i < j in
    the same order: ``hown[q] = i``, ``hidx[q] = j``, grouped by i from ``hstart``) and, for
    every full-list entry, the half-list pair it is and the sign (+1 when the particle is
    the pair's first member, −1 otherwise).
    """
    n = x.shape[0]
    ncx, ncy, cstart, order, cid = _cell_grid(x, rc)
    rc2 = rc * rc
    cnt = np.empty(n, np.int64)
    dummy = np.empty(1, np.int64)
    for i in prange(n):
        cnt[i] = _scan(i, x, rc2, ncx, ncy, cstart, order, cid, dummy, 0, False)
    start = np.empty(n + 1, np.int64)
    start[0] = 0
    for i in range(n):
        start[i + 1] = start[i] + cnt[i]
    idx = np.empty(start[n], np.int64)
    for i in prange(n):
        _scan(i, x, rc2, ncx, ncy, cstart, order, cid, idx, start[i], True)
    hcnt = np.zeros(n, np.int64)
    for i in prange(n):
        k = 0
        for m in range(start[i], start[i + 1]):
            if idx[m] > i:
                k += 1
        hcnt[i] = k
    hstart = np.empty(n + 1, np.int64)
    hstart[0] = 0
    for i in range(n):
        hstart[i + 1] = hstart[i] + hcnt[i]
    # uint32 pair members: indexing with unsigned ints skips numba's negative-index wrap
    hidx = np.empty(hstart[n], np.uint32)
    hown = np.empty(hstart[n], np.uint32)
    pid = np.empty(start[n], np.int64)
    sgn = np.empty(start[n], np.float64)
    for i in prange(n):
        q = hstart[i]
        for m in range(start[i], start[i + 1]):
            j = idx[m]
            if j > i:
                hidx[q] = j
                hown[q] = i
                pid[m] = q
                sgn[m] = 1.0
                q += 1
    for i in prange(n):
        for m in range(start[i], start[i + 1]):
            j = idx[m]
            if j < i:
                for q in range(hstart[j], hstart[j + 1]):
                    if hidx[q] == i:
                        pid[m] = q
                        sgn[m] = -1.0
                        break
    return start, idx, hstart, hidx, hown, pid, sgn


# --------------------------------------------------------------------------- forces
@njit(cache=True, inline="always", error_model="numpy")
def _pair(i, j, x, v, w, A, beta, mu, clip):
    """Force (fx, fy) on i from j, the torque on either (the same number) and 1 if touching.

    Branch-free: a pair that does not touch (r ≥ 2) gets h = 0 and so exactly zero force.
    """
    dx = x[i, 0] - x[j, 0]
    dy = x[i, 1] - x[j, 1]
    r2 = dx * dx + dy * dy
    touch = r2 < 4.0
    r = math.sqrt(min(max(r2, 1e-300), 4.0))
    inv = 1.0 / r
    nx = dx * inv
    ny = dy * inv
    h = 1.0 - 0.5 * r  # ξ/2 (0 when not touching)
    sh = math.sqrt(h)
    dvx = v[i, 0] - v[j, 0]
    dvy = v[i, 1] - v[j, 1]
    xidot = -(dvx * nx + dvy * ny)
    fn = sh * (0.5 * h + A * 0.375 * xidot)
    if clip:
        fn = max(fn, 0.0)
    # tangent t = z × n = (-ny, nx); contact point at r/2 from both centres
    vt = dvy * nx - dvx * ny - 0.5 * r * (w[i] + w[j])
    ft = -math.copysign(min(beta * abs(vt), mu * abs(fn)), vt)
    return fn * nx - ft * ny, fn * ny + ft * nx, -0.5 * r * ft, touch


@njit(cache=True, error_model="numpy")
def _count(pc):
    """Number of True flags (a plain loop: see run_block on parfor reductions)."""
    k = 0
    for q in range(pc.size):
        k += pc[q]
    return k


#: Fewer pairs than this are computed by one thread: a second parallel region per step would
#: cost more than the work (the gas phase of a collision has almost no listed pairs).
PAIR_PARALLEL_MIN = 4096


@njit(parallel=True, cache=True, error_model="numpy")
def _pair_pass_parallel(hown, hidx, x, v, w, pf, pc, A, beta, mu, clip):
    for q in prange(hidx.size):
        fx, fy, t, c = _pair(hown[q], hidx[q], x, v, w, A, beta, mu, clip)
        pf[q, 0] = fx
        pf[q, 1] = fy
        pf[q, 2] = t
        pc[q] = c


@njit(cache=True, error_model="numpy")
def _pair_pass_serial(hown, hidx, x, v, w, pf, pc, A, beta, mu, clip):
    for q in range(hidx.size):
        fx, fy, t, c = _pair(hown[q], hidx[q], x, v, w, A, beta, mu, clip)
        pf[q, 0] = fx
        pf[q, 1] = fy
        pf[q, 2] = t
        pc[q] = c


@njit(cache=True, error_model="numpy")
def _pair_pass(hown, hidx, x, v, w, pf, pc, A, beta, mu, clip):
    """Pass 1: every half-list pair's force into ``pf`` (pairs, 3), contact flag into ``pc``."""
    if hidx.size < PAIR_PARALLEL_MIN:
        _pair_pass_serial(hown, hidx, x, v, w, pf, pc, A, beta, mu, clip)
    else:
        _pair_pass_parallel(hown, hidx, x, v, w, pf, pc, A, beta, mu, clip)


@njit(cache=True, inline="always", error_model="numpy")
def _gather(i, start, pid, sgn, pf):
    """Pass 2: total contact force and torque on i, summed in its full-list order."""
    fx = 0.0
    fy = 0.0
    tq = 0.0
    for m in range(start[i], start[i + 1]):
        q = pid[m]
        s = sgn[m]
        fx += s * pf[q, 0]
        fy += s * pf[q, 1]
        tq += pf[q, 2]
    return fx, fy, tq


@njit(cache=True, inline="always", error_model="numpy")
def _external(xi, yi, walls, W, H, rw, ra, gx, gy):
    ax = 0.0
    ay = 0.0
    if walls:
        ax = gx
        ay = gy
        if rw > 0.0:
            lo = 1.0 + rw
            if xi < lo:
                ax += ra
            elif xi > W - lo:
                ax -= ra
            if yi < lo:
                ay += ra
            elif yi > H - lo:
                ay -= ra
    return ax, ay


@njit(cache=True, inline="always", error_model="numpy")
def _advance_one(i, dt, x, v, w, f, tq, xo, vho, who, vpo, wpo, walls, W, H):
    """Opening half kick and drift of particle i from a synchronized (x, v, w, f, tq)."""
    c = 0.5 * dt
    cI = c / INERTIA
    vx = v[i, 0] + c * f[i, 0]
    vy = v[i, 1] + c * f[i, 1]
    wh = w[i] + cI * tq[i]
    px = x[i, 0] + dt * vx
    py = x[i, 1] + dt * vy
    pvx = vx + c * f[i, 0]
    pvy = vy + c * f[i, 1]
    if walls:  # specular reflection where the disk's edge meets the wall
        if px < 1.0:
            px = 2.0 - px
            vx = -vx
            pvx = -pvx
        elif px > W - 1.0:
            px = 2.0 * (W - 1.0) - px
            vx = -vx
            pvx = -pvx
        if py < 1.0:
            py = 2.0 - py
            vy = -vy
            pvy = -pvy
        elif py > H - 1.0:
            py = 2.0 * (H - 1.0) - py
            vy = -vy
            pvy = -pvy
    xo[i, 0] = px
    xo[i, 1] = py
    vho[i, 0] = vx
    vho[i, 1] = vy
    who[i] = wh
    vpo[i, 0] = pvx
    vpo[i, 1] = pvy
    wpo[i] = wh + cI * tq[i]


@njit(parallel=True, cache=True, error_model="numpy")
def compute_forces(x, v, w, start, idx, hstart, hidx, hown, pid, sgn, A, beta, mu, clip, walls,
                   W, H, rw, ra, gx, gy):  # fmt: skip
    """Forces (N, 2), torques (N,) and the number of contacts (pairs) at one instant."""
    n = x.shape[0]
    f = np.empty((n, 2))
    tq = np.empty(n)
    pf = np.empty((hidx.size, 3))
    pc = np.empty(hidx.size, np.bool_)
    _pair_pass(hown, hidx, x, v, w, pf, pc, A, beta, mu, clip)
    for i in prange(n):
        fx, fy, t = _gather(i, start, pid, sgn, pf)
        ax, ay = _external(x[i, 0], x[i, 1], walls, W, H, rw, ra, gx, gy)
        f[i, 0] = fx + ax
        f[i, 1] = fy + ay
        tq[i] = t
    return f, tq, _count(pc)


@njit(parallel=True, cache=True, error_model="numpy")
def _max_disp2(x, xref):
    n = x.shape[0]
    d2 = np.empty(n)
    for i in prange(n):
        dx = x[i, 0] - xref[i, 0]
        dy = x[i, 1] - xref[i, 1]
        d2[i] = dx * dx + dy * dy
    return d2.max()


@njit(parallel=True, cache=True, error_model="numpy")
def run_block(
    nsteps, dt, x, xb, v, vp, vpb, w, wp, wpb, f, tq, xref, start, idx, hstart, hidx, hown, pid,
    sgn, skin, A, beta, mu, clip, walls, W, H, rw, ra, gx, gy,
):  # fmt: skip
    """Advance a synchronized state by ``nsteps`` steps of velocity Verlet.

    On entry and exit ``x, v, w`` are positions, velocities and angular velocities at the
    same instant and ``f, tq`` the forces and torques there.  ``xb, vp, vpb, wp, wpb`` are
    work buffers.  Returns the arrays now holding (x, xb, vp, vpb, wp, wpb), the neighbour
    lists, the number of rebuilds and the number of contacts at the end.
    """
    n = x.shape[0]
    c = 0.5 * dt
    cI = c / INERTIA
    rc = 2.0 + skin
    lim2 = (0.5 * skin) ** 2
    flag = np.zeros(1, np.int64)
    nrebuild = 0
    pf = np.empty((hidx.size, 3))
    pc = np.empty(hidx.size, np.bool_)
    for i in prange(n):
        _advance_one(i, dt, x, v, w, f, tq, xb, v, w, vpb, wpb, walls, W, H)
        dx = xb[i, 0] - xref[i, 0]
        dy = xb[i, 1] - xref[i, 1]
        if dx * dx + dy * dy > lim2:
            flag[0] = 1  # benign: every writer stores the same value
    x, xb = xb, x
    vp, vpb = vpb, vp
    wp, wpb = wpb, wp
    for s in range(nsteps):
        if flag[0] != 0:
            start, idx, hstart, hidx, hown, pid, sgn = build_neighbours(x, rc)
            pf = np.empty((hidx.size, 3))
            pc = np.empty(hidx.size, np.bool_)
            xref[:, :] = x
            nrebuild += 1
        flag[0] = 0
        last = s == nsteps - 1
        _pair_pass(hown, hidx, x, vp, wp, pf, pc, A, beta, mu, clip)
        for i in prange(n):
            fx, fy, t = _gather(i, start, pid, sgn, pf)
            ax, ay = _external(x[i, 0], x[i, 1], walls, W, H, rw, ra, gx, gy)
            fx += ax
            fy += ay
            f[i, 0] = fx
            f[i, 1] = fy
            tq[i] = t
            # closing half kick: v(t+dt)
            v[i, 0] = v[i, 0] + c * fx
            v[i, 1] = v[i, 1] + c * fy
            w[i] = w[i] + cI * t
            if not last:
                _advance_one(i, dt, x, v, w, f, tq, xb, v, w, vpb, wpb, walls, W, H)
                dx = xb[i, 0] - xref[i, 0]
                dy = xb[i, 1] - xref[i, 1]
                if dx * dx + dy * dy > lim2:
                    flag[0] = 1
        if not last:
            x, xb = xb, x
            vp, vpb = vpb, vp
            wp, wpb = wpb, wp
    # (a parfor reduction ``pc.sum()`` here read a stale array after pc was reallocated)
    return (x, xb, vp, vpb, wp, wpb, start, idx, hstart, hidx, hown, pid, sgn, nrebuild,
            _count(pc))  # fmt: skip


@njit(cache=True, error_model="numpy")
def probe(
    h, x, v, w, f, tq, xref, start, idx, hstart, hidx, hown, pid, sgn, skin, A, beta, mu, clip,
    walls, W, H, rw, ra, gx, gy,
):  # fmt: skip
    """State a time ``h`` (0 < h ≤ dt) after the synchronized one, without changing it.

    One velocity-Verlet step of length h; the neighbour list is rebuilt for the probe alone
    when the probe positions moved more than skin/2 from the list's reference.
    Returns (x, v, w, contacts).
    """
    n = x.shape[0]
    xs = np.empty_like(x)
    vs = np.empty_like(v)
    ws = np.empty_like(w)
    vps = np.empty_like(v)
    wps = np.empty_like(w)
    for i in range(n):
        _advance_one(i, h, x, v, w, f, tq, xs, vs, ws, vps, wps, walls, W, H)
    if _max_disp2(xs, xref) > (0.5 * skin) ** 2:
        start, idx, hstart, hidx, hown, pid, sgn = build_neighbours(xs, 2.0 + skin)
    fs, ts, ncont = compute_forces(xs, vps, wps, start, idx, hstart, hidx, hown, pid, sgn, A, beta,
                                   mu, clip, walls, W, H, rw, ra, gx, gy)  # fmt: skip
    c = 0.5 * h
    for i in range(n):
        vs[i, 0] += c * fs[i, 0]
        vs[i, 1] += c * fs[i, 1]
        ws[i] += c / INERTIA * ts[i]
    return xs, vs, ws, ncont
