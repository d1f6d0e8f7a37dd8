"""Numba kernels of the MD engine (private: call them through :mod:`granpiv.md.engine`).

Design, for speed and determinism on a few cores:

* Verlet lists in CSR form (``start`` (N+1,), ``idx``), built from a cell grid with cells at
  least one cut-off ``2 + skin`` wide: O(N) for dilute gases and dense packings alike.  The
  list is *full* (each pair appears for both particles), so the force on particle i is
  accumulated by the thread that owns i from its own list, in list order: no atomics, no
  races, and results that do not depend on the number of threads.
* The pair force is written so that evaluating it from j's side gives exactly the negative
  force and the same torque (momentum is conserved to round-off).
* One parallel loop per time step: forces at x(t+dt), the closing half kick, and the opening
  half kick and drift of the next step are fused; positions and predicted velocities are
  double-buffered because neighbours read them.
* The velocity-dependent forces (viscous normal, friction) are evaluated with the predicted
  velocity v(t+dt) ≈ v(t+dt/2) + dt/2 · a(t): second order, unlike the half-step velocity.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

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
    """Full Verlet list of pairs closer than ``rc``: CSR arrays ``(start (N+1,), idx)``."""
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
    return start, idx


# --------------------------------------------------------------------------- forces
@njit(cache=True, inline="always", error_model="numpy")
def _force_on(i, x, v, w, start, idx, A, beta, mu, clip):
    """Contact force (fx, fy), torque and number of contacts of particle i."""
    xi = x[i, 0]
    yi = x[i, 1]
    vxi = v[i, 0]
    vyi = v[i, 1]
    wi = w[i]
    fx = 0.0
    fy = 0.0
    tq = 0.0
    nc = 0
    for m in range(start[i], start[i + 1]):
        j = idx[m]
        dx = xi - x[j, 0]
        dy = yi - x[j, 1]
        r2 = dx * dx + dy * dy
        if r2 >= 4.0 or r2 == 0.0:
            continue
        r = math.sqrt(r2)
        inv = 1.0 / r
        nx = dx * inv
        ny = dy * inv
        h = 1.0 - 0.5 * r  # ξ/2
        sh = math.sqrt(h)
        dvx = vxi - v[j, 0]
        dvy = vyi - v[j, 1]
        xidot = -(dvx * nx + dvy * ny)
        fn = sh * (0.5 * h + A * 0.375 * xidot)
        if clip:
            fn = max(fn, 0.0)
        vt = dvy * nx - dvx * ny - 0.5 * r * (wi + w[j])
        ft = -math.copysign(min(beta * abs(vt), mu * abs(fn)), vt)
        fx += fn * nx - ft * ny
        fy += fn * ny + ft * nx
        tq -= 0.5 * r * ft
        nc += 1
    return fx, fy, tq, nc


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
def compute_forces(x, v, w, start, idx, A, beta, mu, clip, walls, W, H, rw, ra, gx, gy):
    """Forces (N, 2), torques (N,) and the number of contacts (pairs) at one instant."""
    n = x.shape[0]
    f = np.empty((n, 2))
    tq = np.empty(n)
    nc = np.empty(n, np.int64)
    for i in prange(n):
        fx, fy, t, k = _force_on(i, x, v, w, start, idx, A, beta, mu, clip)
        ax, ay = _external(x[i, 0], x[i, 1], walls, W, H, rw, ra, gx, gy)
        f[i, 0] = fx + ax
        f[i, 1] = fy + ay
        tq[i] = t
        nc[i] = k
    return f, tq, nc.sum() // 2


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
    nsteps, dt, x, xb, v, vp, vpb, w, wp, wpb, f, tq, xref, start, idx, skin,
    A, beta, mu, clip, walls, W, H, rw, ra, gx, gy,
):  # fmt: skip
    """Advance a synchronized state by ``nsteps`` steps of velocity Verlet.

    On entry and exit ``x, v, w`` are positions, velocities and angular velocities at the
    same instant and ``f, tq`` the forces and torques there.  ``xb, vp, vpb, wp, wpb`` are
    work buffers.  Returns the arrays now holding (x, xb, vp, vpb, wp, wpb), the neighbour
    list (start, idx), the number of rebuilds and the number of contacts at the end.
    """
    n = x.shape[0]
    c = 0.5 * dt
    cI = c / INERTIA
    rc = 2.0 + skin
    lim2 = (0.5 * skin) ** 2
    flag = np.zeros(1, np.int64)
    nc = np.zeros(n, np.int64)
    nrebuild = 0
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
            start, idx = build_neighbours(x, rc)
            xref[:, :] = x
            nrebuild += 1
        flag[0] = 0
        last = s == nsteps - 1
        for i in prange(n):
            fx, fy, t, k = _force_on(i, x, vp, wp, start, idx, A, beta, mu, clip)
            ax, ay = _external(x[i, 0], x[i, 1], walls, W, H, rw, ra, gx, gy)
            fx += ax
            fy += ay
            f[i, 0] = fx
            f[i, 1] = fy
            tq[i] = t
            nc[i] = k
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
    return x, xb, vp, vpb, wp, wpb, start, idx, nrebuild, nc.sum() // 2


@njit(cache=True, error_model="numpy")
def probe(
    h, x, v, w, f, tq, xref, start, idx, skin, A, beta, mu, clip, walls, W, H, rw, ra, gx, gy
):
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
        start, idx = build_neighbours(xs, 2.0 + skin)
    fs, ts, ncont = compute_forces(xs, vps, wps, start, idx, A, beta, mu, clip, walls, W, H,
                                   rw, ra, gx, gy)  # fmt: skip
    c = 0.5 * h
    for i in range(n):
        vs[i, 0] += c * fs[i, 0]
        vs[i, 1] += c * fs[i, 1]
        ws[i] += c / INERTIA * ts[i]
    return xs, vs, ws, ncont
