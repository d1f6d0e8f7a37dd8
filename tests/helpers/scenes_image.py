"""A fixed field of non-overlapping radius-10 disks inside a 320 x 320 frame (x right, y up)."""

import numpy as np


def disk_field(n=70, size=320, radius=10.0, seed=0):
    rng = np.random.default_rng(seed)
    pts = []
    while len(pts) < n:
        p = rng.uniform(radius + 2, size - radius - 2, 2)
        if all(np.hypot(*(p - q)) > 2 * radius + 2 for q in pts):
            pts.append(p)
    return np.array(pts)
