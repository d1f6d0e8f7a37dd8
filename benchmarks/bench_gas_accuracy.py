"""Accuracy of cold 32/16 pairs, cluster and gas windows apart, with and without the per-body
fit (``[piv] body_fit``; issue 17's accuracy point).

Pairs: the three of ``bench_piv.py`` and, made the same way but not tuned on, ``three`` with
seeds 12 and 13, ``spin`` with seeds 100 and 101, and ``three`` variants: disks of radius 7
(300 gas disks) and 14 (100), gas moving +-6 px (220 disks), 400 gas disks.  Scores as in
``bench_piv.py`` (inlier RMS and share of errors above 1 px against each window's
coverage-weighted displacement); "gas 2+": gas windows holding two or more gas disks.

``--noise K``: K times the ``paper`` realism preset's sensor noise (read 0.015, shot 0.01 of
full scale) added to both frames (the match threshold then rises with the pair's residual
floor, ``bodies.match_good``).

Run:  python benchmarks/bench_gas_accuracy.py [--only three,spin] [--noise 3]   (~1 min)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import bench_piv as bp  # noqa: E402

from tests.helpers import scenes as S  # noqa: E402


def three_variant(rng, radius=S.RADIUS, gas_amp=4.0, n_gas=180, size=1200):
    """``bench_piv.three_scene`` with other disk radii, gas motions or gas counts."""
    specs = [
        ((0.27, 0.70), (0.17, 0.15), 0.70, (3.6, -1.3), 0.0),
        ((0.70, 0.68), (0.14, 0.18), 0.72, (-3.1, -2.2), 0.008),
        ((0.46, 0.26), (0.20, 0.13), 0.68, (0.6, 3.8), 0.0),
    ]
    pts, disp = [], []
    for c, ax, phi, shift, om in specs:
        p = S.hex_cluster(rng, np.multiply(c, size), np.multiply(ax, size), phi, radius)
        pts.append(p)
        disp.append(bp._cluster_motion(p, shift, om))
    occ = np.vstack(pts)
    gas = S.random_disks(rng, 20 * n_gas, (size, size), radius, gap=4.0, margin=radius + 2)
    keep = [p for p in gas if np.min(np.hypot(*(occ - p).T)) > 2 * radius + 4 * gas_amp]
    gas = np.array(keep[:n_gas]).reshape(-1, 2)
    pts.append(gas)
    disp.append(rng.uniform(-gas_amp, gas_amp, gas.shape))
    centers, d = np.vstack(pts), np.vstack(disp)
    a, ux, uy = S.render(centers, radius, (size, size), d)
    b = S.render(centers + d, radius, (size, size))
    cov = S.render(centers, radius, (size, size)).astype(np.float64)
    sc = S.Scene(a, b, cov, ux, uy, centers, d)
    sc.n_cluster, sc.radius = len(occ), radius
    return sc


def scenes() -> dict:
    rng = np.random.default_rng
    out = {"project": S.paper_scene(rng(2024))}
    out.update({f"three{s}": bp.three_scene(rng(s)) for s in (11, 12, 13)})
    out.update({f"spin{s}": bp.spin_scene(rng(s)) for s in (99, 100, 101)})
    out["three_r7"] = three_variant(rng(21), radius=7.0, n_gas=300)
    out["three_r14"] = three_variant(rng(22), radius=14.0, n_gas=100)
    out["three_fast"] = three_variant(rng(23), gas_amp=6.0, n_gas=220)
    out["three_dense"] = three_variant(rng(24), n_gas=400)
    return out


def masks(sc, x, y):
    """Scored windows and, for scenes with a gas, cluster / gas / gas 2+ masks."""
    tu, _, cov = S.window_truth(sc, x, y, bp.WINDOW, return_coverage=True)
    scored = np.isfinite(tu) & (cov >= bp.MIN_COVERAGE)
    if not hasattr(sc, "n_cluster"):
        return {"all": scored}
    radius = getattr(sc, "radius", S.RADIUS)
    covs = []
    for sel in (slice(0, sc.n_cluster), slice(sc.n_cluster, None)):
        img = S.render(sc.centers[sel], radius, sc.a.shape).astype(np.float64)
        part = S.Scene(sc.a, sc.b, img, img, img, sc.centers[sel], sc.disp[sel])
        covs.append(S.window_truth(part, x, y, bp.WINDOW, return_coverage=True)[2])
    xx, yy = np.meshgrid(x, y)
    reach = bp.WINDOW / 2 + radius - 2
    n_gas = sum(
        (np.abs(xx - cx) < reach) & (np.abs(yy - cy) < reach)
        for cx, cy in sc.centers[sc.n_cluster :]
    )
    gas = scored & (covs[0] < 1.0)
    return {
        "all": scored,
        "cluster": scored & (covs[1] < 1.0),
        "gas": gas,
        "gas 2+": gas & (n_gas >= 2),
    }


def noisy(img, rng, k):
    """``img`` (coverage, 0-1) with k x the paper preset's read and shot noise, 8 bits."""
    from granpiv.synth.realism import PAPER

    sd = np.sqrt((k * PAPER.noise) ** 2 + (k * PAPER.shot_noise) ** 2 * np.clip(img, 0, 1))
    return bp._u8(np.clip(img + rng.normal(0.0, 1.0, img.shape) * sd, 0, 1))


def main(argv=None) -> None:
    from granpiv.piv import piv_pair

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=None, help="comma-separated pair names")
    ap.add_argument("--noise", type=float, default=0.0, help="x the paper preset's noise")
    args = ap.parse_args(argv)
    for name, sc in scenes().items():
        if args.only and name not in args.only.split(","):
            continue
        if args.noise > 0:
            rng = np.random.default_rng(7)
            a, b = noisy(sc.a, rng, args.noise), noisy(sc.b, rng, args.noise)
        else:
            a, b = bp._u8(sc.a), bp._u8(sc.b)
        for body_fit in (False, True):
            f = piv_pair(a, b, window=bp.WINDOW, step=16, body_fit=body_fit)
            tu, tv = S.window_truth(sc, f.x, f.y, bp.WINDOW)
            e = np.hypot(np.nan_to_num(f.u) - tu, np.nan_to_num(f.v) - tv)
            parts = []
            for label, m in masks(sc, f.x, f.y).items():
                rms, out = bp._score(e[m], 1.0) if m.any() else (np.nan, np.nan)
                parts.append(f"{label} {rms:.3f} px {100 * out:5.2f} % ({m.sum()})")
            print(f"{name:12s} body_fit={body_fit!s:5s} " + " | ".join(parts), flush=True)


if __name__ == "__main__":
    main()
