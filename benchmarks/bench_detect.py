"""Disk detection speed and accuracy: granpiv.image.detect_disks vs cv2.HoughCircles, same run.

1200 × 1200 px frames at the paper's scale (radius 10 px), paper realism with sensor noise:
``experiment``: two clusters of 150 touching disks each (rows of touching disks at φ ≈ 0.7,
the size of the paper's collisions); ``dense``: ~2000 disks in two large touching clusters
(a worst case for the per-disk refinement).  For each detector: ms per frame (median and
range of ``--repeat`` runs, and the CPU time of the process -- with ``--cv2-threads 1`` and
one numba thread, the single-core cost, less sensitive to a loaded machine than the wall
time), the ratio to HoughCircles (per repeat, the detectors alternating), recall, precision
and the median centre error against the rendered truth.  Target (issue 14): ≤ 50 ms per 1200² frame.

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

from granpiv.image import detect_disks, match_disks  # noqa: E402
from granpiv.image.detect import _nms  # noqa: E402
from tests.helpers.disk_scenes import render_scene, touching_chains  # noqa: E402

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
    d = cv2.distanceTransform(b, cv2.DIST_L2, 3)
    pk = (d >= cv2.dilate(d, np.ones((5, 5), np.uint8))) & (d >= 0.5 * RADIUS)
    r, c = np.nonzero(pk)
    keep = _nms(c + 0.5, r + 0.5, d[r, c], 1.2 * RADIUS)
    return np.column_stack([c[keep] + 0.5, frame.shape[0] - r[keep] - 0.5])


def scene(kind, seed=0):
    if kind == "experiment":
        x = touching_chains(n_rows=10, per_row=15, seed=seed)
    else:
        x = touching_chains(n_rows=36, per_row=28, seed=seed)
    return render_scene(x, size=SHAPE, realism="paper", seed=seed)


def timed(fns, frame, repeat):
    """ms per call of each detector, the detectors alternating within every repeat (a load
    change on the shared machine then hits them all alike), and each one's last output."""
    outs = {name: fn(frame) for name, fn in fns.items()}  # compile / warm
    ts = {name: [] for name in fns}
    cpu = {name: [] for name in fns}
    for _ in range(repeat):
        for name, fn in fns.items():
            t, c = time.perf_counter(), time.process_time()
            outs[name] = fn(frame)
            ts[name].append(time.perf_counter() - t)
            cpu[name].append(time.process_time() - c)
    return {name: (np.array(ts[name]) * 1e3, np.array(cpu[name]) * 1e3, outs[name]) for name in fns}


def accuracy(xy, truth):
    ia, ib = match_disks(xy, truth, 0.5 * RADIUS)
    err = np.hypot(*(xy[ia] - truth[ib]).T)
    return ia.size / len(truth), ia.size / max(len(xy), 1), float(np.median(err))


def main() -> None:
    import cv2

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cv2-threads", type=int, default=None, help="default: OpenCV's own")
    args = ap.parse_args()
    if args.cv2_threads is not None:
        cv2.setNumThreads(args.cv2_threads)
    print(f"load average {os.getloadavg()}, cv2 threads {cv2.getNumThreads()}, "
          f"numba threads {os.environ['NUMBA_NUM_THREADS']}")  # fmt: skip
    for kind in ("experiment", "dense"):
        frame, truth = scene(kind, args.seed)
        print(f"{kind}: {len(truth)} disks in a {SHAPE[1]} x {SHAPE[0]} px frame (paper realism)")
        rows = {
            "granpiv detect_disks": lambda f: detect_disks(f, radius_px=RADIUS).xy_px,
            "granpiv (radius estimated)": lambda f: detect_disks(f).xy_px,
            "distance-transform peaks": dt_peaks,
            "cv2.HoughCircles": hough,
        }
        res = timed(rows, frame, args.repeat)
        ref = res["cv2.HoughCircles"][0]
        for name, (ms, cpu, xy) in res.items():
            rec, prec, med = accuracy(xy, truth)
            ratio = ms / ref  # per repeat: the two ran back to back
            print(f"  {name:28s} {np.median(ms):7.1f} ms [{ms.min():.1f}, {ms.max():.1f}]"
                  f" (CPU {np.median(cpu):6.1f} ms)"
                  f"  x{np.median(ratio):5.2f} [{ratio.min():.2f}, {ratio.max():.2f}] of Hough"
                  f"   recall {rec:.3f}  precision {prec:.3f}"
                  f"  median centre error {med:.3f} px")  # fmt: skip


if __name__ == "__main__":
    main()
