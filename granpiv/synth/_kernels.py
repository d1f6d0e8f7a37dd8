"""Numba kernels for disk rendering.  Private: call them through granpiv.synth.render.

Coordinates follow DESIGN section 2: x to the right, y up from the bottom edge; the pixel at
(row r, column c) of an H-row image covers x in [c, c+1), y in [H-r-1, H-r).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

import granpiv._numba  # noqa: F401 - numba's target without scipy.linalg: see there


@nb.njit(cache=True, inline="always")
def _prim(x, r):
    """Integral of sqrt(r^2 - t^2) dt from 0 to x, for |x| <= r."""
    q = x / r
    if q > 1.0:
        q = 1.0
    elif q < -1.0:
        q = -1.0
    s = r * r - x * x
    s = math.sqrt(s) if s > 0.0 else 0.0
    return 0.5 * (x * s + r * r * math.asin(q))


@nb.njit(cache=True, inline="always")
def _int_clip(y, a, b, r):
    """Integral over x in [a, b] (inside [-r, r]) of clip(y, -s(x), s(x)), s = sqrt(r^2-x^2)."""
    if y >= r:
        return _prim(b, r) - _prim(a, r)
    if y <= -r:
        return _prim(a, r) - _prim(b, r)
    big_x = math.sqrt(r * r - y * y)
    out = 0.0
    lo = a if a > -big_x else -big_x
    hi = b if b < big_x else big_x
    if hi > lo:
        out += y * (hi - lo)
    sgn = 1.0 if y > 0.0 else -1.0
    if y == 0.0:
        sgn = 0.0
    if a < -big_x:
        e = b if b < -big_x else -big_x
        out += sgn * (_prim(e, r) - _prim(a, r))
    if b > big_x:
        s0 = a if a > big_x else big_x
        out += sgn * (_prim(b, r) - _prim(s0, r))
    return out


@nb.njit(cache=True)
def circle_rect_area(x0, x1, y0, y1, r):
    """Exact area of the disk of radius r centred at the origin inside [x0,x1] x [y0,y1]."""
    a = x0 if x0 > -r else -r
    b = x1 if x1 < r else r
    if b <= a:
        return 0.0
    return _int_clip(y1, a, b, r) - _int_clip(y0, a, b, r)


@nb.njit(cache=True, inline="always")
def _pixel_cover(x0, y0, r, r2):
    """Exact coverage of the unit pixel [x0,x0+1] x [y0,y0+1] (relative to the centre)."""
    x1 = x0 + 1.0
    y1 = y0 + 1.0
    fx = max(abs(x0), abs(x1))
    fy = max(abs(y0), abs(y1))
    if fx * fx + fy * fy <= r2:
        return 1.0
    nx = 0.0
    if x0 > 0.0:
        nx = x0
    elif x1 < 0.0:
        nx = -x1
    ny = 0.0
    if y0 > 0.0:
        ny = y0
    elif y1 < 0.0:
        ny = -y1
    if nx * nx + ny * ny >= r2:
        return 0.0
    return circle_rect_area(x0, x1, y0, y1, r)


@nb.njit(cache=True)
def coverage_add(img, cx, cy, r):
    """Add the exact anti-aliased coverage of disks (centres cx, cy in px, y up) to ``img``."""
    h, w = img.shape
    r2 = r * r
    for k in range(cx.shape[0]):
        xc = cx[k]
        yc = cy[k]
        c_lo = max(int(math.floor(xc - r)), 0)
        c_hi = min(int(math.floor(xc + r)), w - 1)
        # row rr covers y in [h-rr-1, h-rr)
        r_lo = max(h - 1 - int(math.floor(yc + r)), 0)
        r_hi = min(h - 1 - int(math.floor(yc - r)), h - 1)
        for rr in range(r_lo, r_hi + 1):
            y0 = (h - rr - 1) - yc
            for cc in range(c_lo, c_hi + 1):
                a = _pixel_cover(cc - xc, y0, r, r2)
                if a > 0.0:
                    img[rr, cc] += a


@nb.njit(cache=True)
def clip_unit(img):
    """Clip in place to [0, 1] (overlapping disks add up to more than one)."""
    flat = img.ravel()
    for i in range(flat.shape[0]):
        v = flat[i]
        if v > 1.0:
            flat[i] = 1.0
        elif v < 0.0:
            flat[i] = 0.0


@nb.njit(cache=True)
def particles_add(
    layer, alpha, cx, cy, r, theta, bright, opac, out_amp, out_phase, tex_amp, tex_phase, limb
):
    """Render textured, non-circular, partly transparent disks.

    ``layer`` accumulates emitted light (coverage * opacity * brightness * texture) and ``alpha``
    the covered opacity.  The outline of disk k is R(phi) = r (1 + sum_m out_amp[k, m]
    cos((m + 2)(phi - theta_k) + out_phase[k, m])); the coverage of a pixel is the exact coverage
    of a circle with the local radius R(phi) at the pixel centre's polar angle, which is accurate
    to second order in the (small) outline amplitudes.  The texture is 1 + sum_m tex_amp[k, m]
    (rho/R)^(m+1) cos((m + 1)(phi - theta_k) + tex_phase[k, m]) - limb (rho/R)^2, so it turns
    with the particle.  The harmonics are powers of the unit complex number e^{i(phi - theta)}
    (no trigonometric calls per pixel).
    """
    h, w = layer.shape
    n_out = out_amp.shape[1]
    n_tex = tex_amp.shape[1]
    for k in range(cx.shape[0]):
        xc = cx[k]
        yc = cy[k]
        ssum = 0.0
        for m in range(n_out):
            ssum += abs(out_amp[k, m])
        rmax = r * (1.0 + ssum) + 1.0
        rmin = r * (1.0 - ssum) - 1.0
        rmin2 = rmin * rmin if rmin > 0.0 else 0.0
        c_lo = max(int(math.floor(xc - rmax)), 0)
        c_hi = min(int(math.floor(xc + rmax)), w - 1)
        r_lo = max(h - 1 - int(math.floor(yc + rmax)), 0)
        r_hi = min(h - 1 - int(math.floor(yc - rmax)), h - 1)
        ct = math.cos(theta[k])
        st = math.sin(theta[k])
        gain = opac[k] * bright[k]
        # e^{i p_m} of each harmonic's phase
        ocos = np.empty(n_out)
        osin = np.empty(n_out)
        for m in range(n_out):
            ocos[m] = math.cos(out_phase[k, m])
            osin[m] = math.sin(out_phase[k, m])
        tcos = np.empty(n_tex)
        tsin = np.empty(n_tex)
        for m in range(n_tex):
            tcos[m] = math.cos(tex_phase[k, m])
            tsin[m] = math.sin(tex_phase[k, m])
        for rr in range(r_lo, r_hi + 1):
            y0 = (h - rr - 1) - yc
            py = y0 + 0.5
            for cc in range(c_lo, c_hi + 1):
                x0 = cc - xc
                px = x0 + 0.5
                rho2 = px * px + py * py
                rho = math.sqrt(rho2)
                if rho > 0.0:
                    ex = px / rho
                    ey = py / rho
                else:
                    ex = 1.0
                    ey = 0.0
                # z = e^{i(phi - theta)}
                zr = ex * ct + ey * st
                zi = ey * ct - ex * st
                rloc = r
                if n_out > 0:
                    # z^2, then multiply up: Re(z^(m+2) e^{i p}) = cos((m+2)(phi-theta) + p)
                    qr = zr * zr - zi * zi
                    qi = 2.0 * zr * zi
                    f = 1.0
                    for m in range(n_out):
                        f += out_amp[k, m] * (qr * ocos[m] - qi * osin[m])
                        qr, qi = qr * zr - qi * zi, qr * zi + qi * zr
                    rloc = r * f
                if rho2 < rmin2:
                    a = 1.0
                else:
                    a = _pixel_cover(x0, y0, rloc, rloc * rloc)
                if a <= 0.0:
                    continue
                q = rho / rloc
                if q > 1.0:
                    q = 1.0
                t = 1.0 - limb * q * q
                qm = 1.0
                pr = zr
                pi_ = zi
                for m in range(n_tex):
                    qm *= q
                    t += tex_amp[k, m] * qm * (pr * tcos[m] - pi_ * tsin[m])
                    pr, pi_ = pr * zr - pi_ * zi, pr * zi + pi_ * zr
                if t < 0.0:
                    t = 0.0
                layer[rr, cc] += a * gain * t
                alpha[rr, cc] += a * opac[k]


@nb.njit(cache=True)
def composite(background, layer, alpha, out):
    """out = background * (1 - min(alpha, 1)) + layer (all float32, same shape)."""
    b = background.ravel()
    la = layer.ravel()
    al = alpha.ravel()
    o = out.ravel()
    for i in range(o.shape[0]):
        a = al[i]
        if a > 1.0:
            a = 1.0
        o[i] = b[i] * (1.0 - a) + la[i]


@nb.njit(cache=True, inline="always")
def _splitmix64(x):
    x = (x + np.uint64(0x9E3779B97F4A7C15)) & np.uint64(0xFFFFFFFFFFFFFFFF)
    z = x
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x, z ^ (z >> np.uint64(31))


@nb.njit(cache=True)
def add_noise_clip(img, noise, shot, key):
    """In place: img += sqrt(noise^2 + shot^2 clip(img)) * g, then clip to [0, 1].

    g is zero-mean, unit-variance noise, independent between pixels: the sum of four 16-bit
    uniforms of one splitmix64 draw (Irwin-Hall, n = 4), scaled by sqrt(3); its tails stop at
    3.46 standard deviations.  ``key`` (uint64) fixes the stream: same key, same noise.
    """
    flat = img.ravel()
    n2 = noise * noise
    s2 = shot * shot
    state = np.uint64(key)
    mask = np.uint64(0xFFFF)
    scale = math.sqrt(3.0) / 65536.0
    for i in range(flat.shape[0]):
        state, z = _splitmix64(state)
        u = (
            float(z & mask)
            + float((z >> np.uint64(16)) & mask)
            + float((z >> np.uint64(32)) & mask)
            + float(z >> np.uint64(48))
        )
        g = (u + 2.0) * scale - 2.0 * math.sqrt(3.0)  # (sum of 4 U(0,1)) - 2, times sqrt 3
        v = flat[i]
        c = v
        if c < 0.0:
            c = 0.0
        elif c > 1.0:
            c = 1.0
        v += math.sqrt(n2 + s2 * c) * g
        if v > 1.0:
            v = 1.0
        elif v < 0.0:
            v = 0.0
        flat[i] = v


def _warm() -> None:  # pragma: no cover - only used to pre-compile in benchmarks
    img = np.zeros((8, 8), np.float32)
    coverage_add(img, np.array([4.0]), np.array([4.0]), 2.0)
