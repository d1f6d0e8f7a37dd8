"""Disk detection speed and accuracy: granpiv.image.detect_disks vs cv2.HoughCircles, same run.

1200 × 1200 px frames at the paper's scale (radius 10 px), paper realism with sensor noise:
``experiment``: two clusters of 150 touching disks each (rows of touching disks at φ ≈ 0.7,
the size of the paper's collisions); ``dense``: ~2000 disks in two large touching clusters
(a worst case for the per-disk refinement).  For each detector: ms per frame (median and
range of ``--repeat`` runs), the ratio to HoughCircles, recall, precision and the median
centre error against the rendered truth.  Target (issue 14): ≤ 50 ms per 1200² frame.

    python benchmarks/bench_detect.py [--repeat 7]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
from tests.helpers.disk_scenes import render_scene, touching_chains  # noqa: E402

from granpiv.image import detect_disks, match_disks  # noqa: E402

SHAPE = (1200, 1200)
RADIUS = 10.0


def hough(frame):
    """cv2.HoughCircles tuned for this scale (radius 8-12 px, centres ≥ 1.5 r apart)."""
    import cv2

    blur = cv2.GaussianBlur(frame, (0, 0), 1.0)
    c = cv2.HoughCircles(blur, cv2.HOUGH_GRADIENT, dp=1, minDist=1.5 * RADIUS, param1=80,
                         param2=12, minRadius=8, maxRadius=12)  # fmt: skip
    if c is None:
        return np.zeros((0, 2))
    xy = c[0, :, :2].astype(np.float64)
    return np.column_stack([xy[:, 0], frame.shape[0] - xy[:, 1]])  # y up, pixel centres


def dt_peaks(frame):
    """Baseline without refinement: distance-transform peaks of the Otsu binary image."""
    import cv2

    from granpiv.image import threshold_otsu

    f = frame.astype(np.float32)
    b = (cv2.GaussianBlur(f, (0, 0), 1.0) > threshold_otsu(f)).astype(np.uint8)
    d = cv2.distanceTransform(b, cv2.DIST_L2, 5)
    pk = (d >= cv2.dilate(d, np.ones((5, 5), np.uint8))) & (d >= 0.5 * RADIUS)
    r, c = np.nonzero(pk)
    from granpiv.image.detect import _nms

    keep = _nms(c + 0.5, r + 0.5, d[r, c], 1.2 * RADIUS)
    return np.column_stack([c[keep] + 0.5, frame.shape[0] - r[keep] - 0.5])


def scene(kind, seed=0):
    if kind == "experiment":
        x = touching_chains(n_rows=10, per_row=15, seed=seed)
    else:
        x = touching_chains(n_rows=36, per_row=28, seed=seed)
    return render_scene(x, size=SHAPE, realism="paper", seed=seed)


def timed(fn, frame, repeat):
    fn(frame)  # compile / warm
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn(frame)
        ts.append(time.perf_counter() - t)
    return np.array(ts) * 1e3, out


def accuracy(xy, truth):
    ia, ib = match_disks(xy, truth, 0.5 * RADIUS)
    err = np.hypot(*(xy[ia] - truth[ib]).T)
    return ia.size / len(truth), ia.size / max(len(xy), 1), float(np.median(err))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    for kind in ("experiment", "dense"):
        frame, truth = scene(kind)
        print(f"{kind}: {len(truth)} disks in a {SHAPE[1]} x {SHAPE[0]} px frame (paper realism)")
        rows = {
            "granpiv detect_disks": lambda f: detect_disks(f, radius_px=RADIUS).xy_px,
            "granpiv (radius estimated)": lambda f: detect_disks(f).xy_px,
            "distance-transform peaks": dt_peaks,
            "cv2.HoughCircles": hough,
        }
        res = {}
        for name, fn in rows.items():
            ms, xy = timed(fn, frame, args.repeat)
            res[name] = (ms, accuracy(xy, truth))
        ref = np.median(res["cv2.HoughCircles"][0])
        for name, (ms, (rec, prec, med)) in res.items():
            print(f"  {name:28s} {np.median(ms):7.1f} ms [{ms.min():.1f}, {ms.max():.1f}]"
                  f"  x{np.median(ms) / ref:5.2f} of Hough   recall {rec:.3f}"
                  f"  precision {prec:.3f}  median centre error {med:.3f} px")  # fmt: skip


if __name__ == "__main__":
    main()
