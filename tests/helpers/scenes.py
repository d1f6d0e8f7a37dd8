"""Private synthetic scenes for the PIV tests (to be swapped for ``granpiv.synth``).

Disks are rendered with an anti-aliased coverage ``clip(R + 1/2 - d, 0, 1)`` where ``d`` is the
distance from the pixel centre to the disk centre.  Coordinates follow DESIGN section 2: centres
in px, ``x`` to the right from the left edge, ``y`` UP from the bottom edge; the pixel at
(row r, column c) of an H-row image has its centre at ``(c + 0.5, H - r - 0.5)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RADIUS = 10.0


def render(centers: np.ndarray, radius: float, shape: tuple[int, int], disp=None):
    """Coverage image of shape ``shape`` (float32 in [0, 1]).

    With ``disp`` (n, 2) (px, x right / y up) also return the coverage-weighted displacement
    images ``(cov, cov * dx, cov * dy)`` used for the ground truth of each window.
    """
    h, w = shape
    img = np.zeros(shape, np.float32)
    if disp is not None:
        ux = np.zeros(shape, np.float64)
        uy = np.zeros(shape, np.float64)
    rr = int(np.ceil(radius + 1))
    for k, (cx, cy) in enumerate(np.asarray(centers, float)):
        col = cx - 0.5
        row = h - cy - 0.5
        c0, c1 = max(int(col) - rr, 0), min(int(col) + rr + 2, w)
        r0, r1 = max(int(row) - rr, 0), min(int(row) + rr + 2, h)
        if c0 >= c1 or r0 >= r1:
            continue
        cc, rw = np.meshgrid(np.arange(c0, c1), np.arange(r0, r1))
        d = np.hypot(cc - col, rw - row)
        cov = np.clip(radius + 0.5 - d, 0.0, 1.0)
        img[r0:r1, c0:c1] += cov
        if disp is not None:
            ux[r0:r1, c0:c1] += cov * disp[k, 0]
            uy[r0:r1, c0:c1] += cov * disp[k, 1]
    np.clip(img, 0.0, 1.0, out=img)
    if disp is None:
        return img
    return img, ux, uy


def random_disks(rng, n, shape, radius=RADIUS, gap=1.0, margin=0.0, max_tries=200000):
    """Non-overlapping random disk centres (random sequential addition), x right / y up."""
    h, w = shape
    pts = []
    grid = {}
    cell = 2 * radius + gap
    tries = 0
    while len(pts) < n and tries < max_tries:
        tries += 1
        x = rng.uniform(margin, w - margin)
        y = rng.uniform(margin, h - margin)
        gx, gy = int(x // cell), int(y // cell)
        ok = True
        for i in (gx - 1, gx, gx + 1):
            for j in (gy - 1, gy, gy + 1):
                for px, py in grid.get((i, j), ()):
                    if (px - x) ** 2 + (py - y) ** 2 < cell**2:
                        ok = False
                        break
        if ok:
            pts.append((x, y))
            grid.setdefault((gx, gy), []).append((x, y))
    return np.array(pts, float).reshape(-1, 2)


def translation_pair(rng, shape, shift, n=None, radius=RADIUS):
    """Two frames of randomly placed disks, frame b = frame a moved by ``shift`` (dx, dy)."""
    h, w = shape
    if n is None:
        n = int(0.35 * h * w / (np.pi * radius**2))
    pts = random_disks(rng, n, (h + 40, w + 40), radius) - 20.0
    a = render(pts, radius, shape)
    b = render(pts + np.asarray(shift, float), radius, shape)
    return a, b


def hex_cluster(rng, center, semi_axes, phi, radius=RADIUS, jitter=True):
    """Disk centres of an elliptical cluster at area fraction ``phi`` (jittered hexagonal)."""
    s = np.sqrt(2 * np.pi * radius**2 / (np.sqrt(3) * phi))
    ax, ay = semi_axes
    pts = []
    nrow = int(2 * ay / (s * np.sqrt(3) / 2)) + 2
    ncol = int(2 * ax / s) + 2
    for j in range(-nrow, nrow + 1):
        for i in range(-ncol, ncol + 1):
            x = (i + 0.5 * (j % 2)) * s
            y = j * s * np.sqrt(3) / 2
            if (x / ax) ** 2 + (y / ay) ** 2 <= 1.0:
                pts.append((x, y))
    pts = np.array(pts, float)
    if jitter:
        amp = max((s - 2 * radius) / 2 - 0.05, 0.0)
        ang = rng.uniform(0, 2 * np.pi, len(pts))
        rad = amp * np.sqrt(rng.uniform(0, 1, len(pts)))
        pts += np.c_[rad * np.cos(ang), rad * np.sin(ang)]
    return pts + np.asarray(center, float)


@dataclass
class Scene:
    """Frames a, b (coverage) and per-pixel truth images."""

    a: np.ndarray
    b: np.ndarray
    cov: np.ndarray
    ux: np.ndarray
    uy: np.ndarray
    centers: np.ndarray
    disp: np.ndarray


def paper_scene(rng, size=1200, speed=3.3, radius=RADIUS, n_gas=None, omega=0.004):
    """Two dense clusters (phi 0.7 and 0.55) moving rigidly toward each other, plus a sparse
    gas in a vortex, on a ``size`` x ``size`` frame.  Displacements in px per frame."""
    h = w = size
    c1 = hex_cluster(rng, (0.30 * w, 0.52 * h), (0.20 * w, 0.25 * h), 0.70, radius)
    c2 = hex_cluster(rng, (0.72 * w, 0.46 * h), (0.17 * w, 0.22 * h), 0.55, radius)
    d1 = np.tile([speed, 0.35 * speed / 3.3], (len(c1), 1))
    d2 = np.tile([-0.9 * speed, -0.6 * speed / 3.3], (len(c2), 1))
    occupied = np.vstack([c1, c2])
    if n_gas is None:
        n_gas = int(150 * (size / 1200) ** 2)
    gas = random_disks(rng, 20 * n_gas, (h, w), radius, gap=4.0, margin=radius)
    keep = []
    for p in gas:
        if np.min(np.hypot(*(occupied - p).T)) > 2 * radius + 4 * speed:
            keep.append(p)
        if len(keep) >= n_gas:
            break
    gas = np.array(keep).reshape(-1, 2)
    cen = np.array([0.5 * w, 0.5 * h])
    rel = gas - cen
    dg = omega * np.c_[-rel[:, 1], rel[:, 0]]
    centers = np.vstack([c1, c2, gas])
    disp = np.vstack([d1, d2, dg])
    a, cov_ux, cov_uy = render(centers, radius, (h, w), disp)
    b = render(centers + disp, radius, (h, w))
    cov = render(centers, radius, (h, w))
    return Scene(a, b, cov.astype(np.float64), cov_ux, cov_uy, centers, disp)


def window_truth(scene: Scene, x, y, window, return_coverage=False):
    """Coverage-weighted mean displacement (dx, dy) of the window centred at (x, y)
    (and, with ``return_coverage``, the window's summed coverage, px)."""
    h = scene.a.shape[0]
    half = window // 2
    out_u = np.full((len(y), len(x)), np.nan)
    out_v = np.full((len(y), len(x)), np.nan)
    out_c = np.zeros((len(y), len(x)))
    cs = [
        np.pad(np.cumsum(np.cumsum(m, 0), 1), ((1, 0), (1, 0)))
        for m in (scene.cov, scene.ux, scene.uy)
    ]
    for j, yc in enumerate(y):
        r0 = int(round(h - yc - half))
        for i, xc in enumerate(x):
            c0 = int(round(xc - half))
            s = [
                c[r0 + window, c0 + window] - c[r0, c0 + window] - c[r0 + window, c0] + c[r0, c0]
                for c in cs
            ]
            out_c[j, i] = s[0]
            if s[0] > 1e-6:
                out_u[j, i] = s[1] / s[0]
                out_v[j, i] = s[2] / s[0]
    if return_coverage:
        return out_u, out_v, out_c
    return out_u, out_v
