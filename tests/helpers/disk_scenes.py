"""Synthetic frames of dense disk clusters with known centres, for the detector's tests.

``touching_chains``: two clusters at area fraction ~0.7 whose disks touch along rows (centres
exactly one diameter apart along x, so the binary image has no gap between them), as in a
pre-contact frame of the paper's collisions.  Rendered by granpiv.synth (paper realism with
its sensor noise) at the paper's scale, 10 px per radius.
"""

from __future__ import annotations

import numpy as np

from granpiv.synth import Camera, render_disks

RADIUS_PX = 10.0


def touching_chains(n_rows=8, per_row=8, phi0=0.7, seed=0, gap_clusters=0.4):
    """Centres (σ) of two clusters of rows of touching disks, area fraction ``phi0``."""
    rng = np.random.default_rng(seed)
    hrow = np.pi / (2 * phi0)  # row spacing that gives phi0 for disks 2 σ apart in a row
    clusters = []
    for _ in range(2):
        pts = []
        for j in range(n_rows):
            x0 = (j % 2) * 1.0 + rng.uniform(-0.3, 0.3)
            y = j * hrow + rng.uniform(-0.1, 0.1)
            pts += [(x0 + 2.0 * i, y) for i in range(per_row)]
        clusters.append(np.array(pts))
    left, right = clusters
    left[:, 0] -= left[:, 0].max() + 1 + gap_clusters / 2
    right[:, 0] -= right[:, 0].min() - 1 - gap_clusters / 2
    x = np.vstack([left, right])
    return x - x.mean(axis=0)


def render_scene(x_sigma, *, size=(360, 640), realism="paper", seed=0, radius_px=RADIUS_PX):
    """8-bit frame of disks at ``x_sigma`` (σ, centred in the frame) and their px centres."""
    h, w = size
    pts = np.asarray(x_sigma) * radius_px + np.array([w / 2, h / 2])
    angles = np.random.default_rng(seed + 100).uniform(0, 2 * np.pi, len(pts))
    img = render_disks(pts, radius_px, (h, w), realism=realism, seed=seed, angles=angles)
    return Camera(width=w, height=h).to_counts(img), pts
