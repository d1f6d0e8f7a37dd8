"""Disk rendering speed: granpiv.synth (numba, exact coverage) vs plain NumPy, same run.

1200 × 1200 px frames with 200 disks of radius 10 px (the paper's camera and particle size).
Prints frames/s of each renderer, the ratios, and each NumPy peer's coverage error against the
exact coverage.  Target (issue 4): >= 200 frames/s for the ideal renderer.

    python benchmarks/bench_render.py [--frames 200]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

SHAPE = (1200, 1200)
N_DISKS = 200
RADIUS = 10.0


def numpy_linear(centers, r, shape):
    """Plain NumPy: per-disk bounding box, coverage = clip(r - d + 0.5, 0, 1) (linear ramp)."""
    h, w = shape
    img = np.zeros(shape, np.float32)
    for cx, cy in centers:
        c0, c1 = max(int(cx - r) - 1, 0), min(int(cx + r) + 2, w)
        r0, r1 = max(int(h - cy - r) - 1, 0), min(int(h - cy + r) + 2, h)
        xx = np.arange(c0, c1) + 0.5 - cx
        yy = (h - np.arange(r0, r1) - 0.5) - cy
        d = np.sqrt(xx[None, :] ** 2 + yy[:, None] ** 2)
        img[r0:r1, c0:c1] += np.clip(r - d + 0.5, 0, 1)
    return np.minimum(img, 1, out=img)


def numpy_supersampled(centers, r, shape, n=4):
    """Plain NumPy: per-disk bounding box, n × n point samples per pixel."""
    h, w = shape
    img = np.zeros(shape, np.float32)
    off = (np.arange(n) + 0.5) / n
    for cx, cy in centers:
        c0, c1 = max(int(cx - r) - 1, 0), min(int(cx + r) + 2, w)
        r0, r1 = max(int(h - cy - r) - 1, 0), min(int(h - cy + r) + 2, h)
        xs = (np.arange(c0, c1)[:, None] + off[None, :]).ravel() - cx
        ys = ((h - 1 - np.arange(r0, r1))[:, None] + off[None, :]).ravel() - cy
        inside = (xs[None, :] ** 2 + ys[:, None] ** 2) < r * r
        cov = inside.reshape(r1 - r0, n, c1 - c0, n).mean(axis=(1, 3))
        img[r0:r1, c0:c1] += cov
    return np.minimum(img, 1, out=img)


def rate(fn, frames, n):
    fn(frames[0])  # compile / warm
    t = time.perf_counter()
    for k in range(n):
        fn(frames[k % len(frames)])
    return n / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=200)
    args = ap.parse_args()
    from granpiv.synth import Renderer, render_disks

    rng = np.random.default_rng(0)
    frames = [rng.uniform(20, 1180, (N_DISKS, 2)) for _ in range(16)]
    exact = render_disks(frames[0], RADIUS, SHAPE).astype(np.float64)
    area = N_DISKS * np.pi * RADIUS**2
    ren = Renderer(SHAPE, RADIUS, N_DISKS, realism="paper", seed=1)
    n = args.frames
    few, m = max(n // 10, 5), max(n // 20, 3)
    rows = [
        ("granpiv ideal (exact, numba)", rate(lambda c: render_disks(c, RADIUS, SHAPE), frames, n)),
        ("granpiv paper realism", rate(lambda c: ren.render(c), frames, few)),
        ("numpy linear ramp", rate(lambda c: numpy_linear(c, RADIUS, SHAPE), frames, few)),
        ("numpy 4x4 supersampled", rate(lambda c: numpy_supersampled(c, RADIUS, SHAPE), frames, m)),
    ]
    base = rows[2][1]
    print(f"{SHAPE[1]} x {SHAPE[0]} px, {N_DISKS} disks of radius {RADIUS} px, 1 thread")
    for name, fps in rows:
        print(f"  {name:32s} {fps:8.1f} frames/s   x{fps / base:6.2f} vs numpy linear")
    print(f"  target: ideal >= 200 frames/s: {'met' if rows[0][1] >= 200 else 'NOT met'}")
    for name, fn in (("numpy linear ramp", numpy_linear), ("numpy 4x4", numpy_supersampled)):
        img = fn(frames[0], RADIUS, SHAPE).astype(np.float64)
        print(
            f"  {name:18s} coverage error: max pixel {np.abs(img - exact).max():.3f}, "
            f"summed {img.sum() / exact.sum() - 1:+.2e} (exact sums to N pi r^2 "
            f"{exact.sum() / area - 1:+.1e} off, overlaps clipped)"
        )


if __name__ == "__main__":
    main()
