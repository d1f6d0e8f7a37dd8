"""Benchmark: granpiv.piv against fluidimage 0.5 (and OpenPIV 0.26) on three paper-like pairs.

Pairs (1200 x 1200, radius-10-px disks rendered with anti-aliased coverage, 8 bits):

* ``project``: the project's pair (tests/piv/_scenes.paper_scene, seed 2024): two dense
  clusters (area fractions 0.70 and 0.55) moving rigidly toward each other, a sparse gas in a
  vortex;
* ``three``: three clusters at phi ~ 0.7 (0.68-0.72) translating by 3-4 px in different
  directions, one of them also turning, plus a sparse gas with random +-4 px motions (seed 11);
* ``spin``: two elongated clusters at phi 0.70 approaching at +-3.5 px while rotating, plus a
  sparse gas (seed 99).

Every method runs in this process with the thread variables set to 1.  The timing alternates:
in each of ``--runs`` rounds, each pair is timed with granpiv then with fluidimage (best of
``--repeat`` each), so both see the same load; the speed ratio is computed per round and its
range over the rounds is printed.  Accuracy: inlier RMS error and outlier fraction against
the known truth (the coverage-weighted mean displacement of each 32 px window holding at least
MIN_COVERAGE px of particle; an outlier is an error above ``--outlier`` px; a missing vector
counts as zero displacement).  Then (unless ``--video-frames 0``) the throughput of
``piv_video`` over a short video of the project's scene drifting, on 1 and ``--workers``
threads, at 32/16 and at the analyze defaults 16/8, and the CPU time per stage of one pair.

fluidimage is configured as issue 17 asks: WorkPIV, 2 passes 64 -> 32, overlap 0.5,
use_tps False.

Run:  python benchmarks/bench_piv.py [--runs 4] [--repeat 3] [--video-frames 161] [--openpiv]
The peers are in the ``bench`` extra: pip install 'openpiv==0.26.*' 'fluidimage==0.5.*'.
"""

from __future__ import annotations

import dataclasses
import os

for _var in (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMBA_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "PYFFTW_NUM_THREADS",
):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repo root: tests.helpers
from tests.helpers import scenes as _scenes  # noqa: E402

WINDOW = 32
#: windows are scored where the truth holds at least this much particle coverage (px): a
#: window touched by the faint anti-aliased rim of one particle has no meaningful velocity
MIN_COVERAGE = 10.0


def _errors(x, y, u, v, scene):
    """Error statistics on the windows that hold particles (truth defined)."""
    tu, tv, cov = _scenes.window_truth(scene, x, y, WINDOW, return_coverage=True)
    ok = np.isfinite(tu) & (cov >= MIN_COVERAGE)
    eu = np.where(np.isfinite(u), u, 0.0) - tu
    ev = np.where(np.isfinite(v), v, 0.0) - tv
    return np.hypot(eu, ev)[ok]


def _score(e, thr):
    out = e > thr
    rms = float(np.sqrt(np.mean(e[~out] ** 2))) if (~out).any() else float("nan")
    return rms, float(out.mean())


def _time(fn, repeat):
    """Best wall time and best CPU time (this process, all threads) of ``repeat`` runs.

    On a machine shared with other work the CPU time is the steadier measure."""
    fn()  # warm-up (JIT, FFT plans)
    best = np.inf
    best_cpu = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        c = time.process_time()
        res = fn()
        best_cpu = min(best_cpu, time.process_time() - c)
        best = min(best, time.perf_counter() - t)
    _time.cpu = best_cpu
    return best, res


def _orient(x, y_top, u, v_down, scene):
    """Peers report rows downward or upward: pick the convention the truth confirms."""
    h = scene.a.shape[0]
    best = None
    for y_c, sv in ((h - y_top, -1.0), (h - y_top, 1.0), (y_top, 1.0), (y_top, -1.0)):
        order = np.argsort(y_c)[::-1]
        e = _errors(x, y_c[order], u[order], sv * v_down[order], scene)
        med = np.median(e)
        if best is None or med < best[0]:
            best = (med, e)
    return best[1]


def _gas(rng, occupied, n, size, reach):
    """Up to ``n`` gas disks at least ``reach`` px (beyond contact) from every cluster disk."""
    gas = _scenes.random_disks(rng, 20 * n, (size, size), _scenes.RADIUS, gap=4.0, margin=12.0)
    keep = [p for p in gas if np.min(np.hypot(*(occupied - p).T)) > 2 * _scenes.RADIUS + reach]
    return np.array(keep[:n]).reshape(-1, 2)


def _scene(centers, disp, size):
    a, ux, uy = _scenes.render(centers, _scenes.RADIUS, (size, size), disp)
    b = _scenes.render(centers + disp, _scenes.RADIUS, (size, size))
    cov = _scenes.render(centers, _scenes.RADIUS, (size, size))
    return _scenes.Scene(a, b, cov.astype(np.float64), ux, uy, centers, disp)


def _cluster_motion(pts, shift, omega):
    """Displacements (px per frame, x right / y up) of a cluster translating by ``shift`` and
    turning by ``omega`` rad per frame about its centroid."""
    rel = pts - pts.mean(axis=0)
    return np.asarray(shift, float) + omega * np.c_[-rel[:, 1], rel[:, 0]]


def three_scene(rng, size=1200):
    """Three clusters at phi 0.68-0.72 moving 3-4 px in different directions (one turning),
    plus 180 gas disks with random motions of up to 4 px in each direction."""
    specs = [  # centre (fraction of the frame), semi-axes (fraction), phi, shift (px), omega
        ((0.27, 0.70), (0.17, 0.15), 0.70, (3.6, -1.3), 0.0),
        ((0.70, 0.68), (0.14, 0.18), 0.72, (-3.1, -2.2), 0.008),
        ((0.46, 0.26), (0.20, 0.13), 0.68, (0.6, 3.8), 0.0),
    ]
    pts, disp = [], []
    for c, ax, phi, shift, om in specs:
        p = _scenes.hex_cluster(rng, np.multiply(c, size), np.multiply(ax, size), phi)
        pts.append(p)
        disp.append(_cluster_motion(p, shift, om))
    occupied = np.vstack(pts)
    gas = _gas(rng, occupied, int(180 * (size / 1200) ** 2), size, 4 * 4.0)
    n_cluster = len(occupied)
    pts.append(gas)
    disp.append(rng.uniform(-4.0, 4.0, gas.shape))
    sc = _scene(np.vstack(pts), np.vstack(disp), size)
    sc.n_cluster = n_cluster
    return sc


def spin_scene(rng, size=1200):
    """Two elongated clusters at phi 0.70 approaching at +-3.5 px per frame while turning in
    opposite senses (edge speeds up to ~1.5 px more), plus 120 gas disks drifting 1-3 px."""
    pts, disp = [], []
    for c, ax, shift, om in (
        ((0.30, 0.45), (0.12, 0.30), (3.5, 0.4), 0.005),
        ((0.71, 0.55), (0.13, 0.27), (-3.4, -0.5), -0.004),
    ):
        p = _scenes.hex_cluster(rng, np.multiply(c, size), np.multiply(ax, size), 0.70)
        pts.append(p)
        disp.append(_cluster_motion(p, shift, om))
    occupied = np.vstack(pts)
    gas = _gas(rng, occupied, int(120 * (size / 1200) ** 2), size, 4 * 4.0)
    ang = rng.uniform(0, 2 * np.pi, len(gas))
    speed = rng.uniform(1.0, 3.0, len(gas))
    n_cluster = len(occupied)
    pts.append(gas)
    disp.append(np.c_[speed * np.cos(ang), speed * np.sin(ang)])
    sc = _scene(np.vstack(pts), np.vstack(disp), size)
    sc.n_cluster = n_cluster
    return sc


def pairs():
    """The benchmark's three pairs: name -> Scene (the two made here with ``parts``: masks of
    the scored windows holding only cluster disks and only gas disks)."""
    out = {
        "project": _scenes.paper_scene(np.random.default_rng(2024)),
        "three": three_scene(np.random.default_rng(11)),
        "spin": spin_scene(np.random.default_rng(99)),
    }
    for sc in (out["three"], out["spin"]):
        sc.parts = _parts(sc)
    return out


def _parts(sc):
    """Masks over :func:`_errors`'s scored windows (32/16 grid): cluster disks only, gas only."""
    from granpiv.piv.grid import make_grid

    grid = make_grid(sc.a.shape, WINDOW, 16)
    tu, _, cov = _scenes.window_truth(sc, grid.x, grid.y, WINDOW, return_coverage=True)
    scored = np.isfinite(tu) & (cov >= MIN_COVERAGE)
    shape = sc.a.shape
    covs = []
    for sel in (slice(0, sc.n_cluster), slice(sc.n_cluster, None)):
        img = _scenes.render(sc.centers[sel], _scenes.RADIUS, shape).astype(np.float64)
        part = _scenes.Scene(sc.a, sc.b, img, img, img, sc.centers[sel], sc.disp[sel])
        covs.append(_scenes.window_truth(part, grid.x, grid.y, WINDOW, return_coverage=True)[2])
    cl, gas = (c[scored] for c in covs)
    return {
        "cluster windows": gas < 1.0,
        "gas windows (random motions)": cl < 1.0,
    }


def run_granpiv(a, b, scene, repeat):
    from granpiv.piv import piv_pair

    t, f = _time(lambda: piv_pair(a, b, window=WINDOW, step=16), repeat)
    return t, _errors(f.x, f.y, f.u, f.v, scene)


def run_openpiv_windef(a, b, scene, repeat):
    from openpiv import windef

    s = windef.PIVSettings()
    s.windowsizes = (64, 32)
    s.overlap = (32, 16)
    s.num_iterations = 2
    s.show_plot = False
    s.save_plot = False

    def go():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return windef.simple_multipass(a.astype(np.float64), b.astype(np.float64), s)

    t, (x, y, u, v, _) = _time(go, repeat)
    # simple_multipass returns physical coordinates: y up from the bottom, v > 0 up
    xs = x[0]
    ys = y[:, 0]
    order = np.argsort(ys)[::-1]
    return t, _errors(xs, ys[order], u[order], v[order], scene)


def run_openpiv_esa(a, b, scene, repeat):
    from openpiv import filters, pyprocess, validation

    def go():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fa = a.astype(np.int32)
            fb = b.astype(np.int32)
            u, v, s2n = pyprocess.extended_search_area_piv(
                fa,
                fb,
                window_size=32,
                overlap=16,
                search_area_size=32,
                sig2noise_method="peak2peak",
            )
            x, y = pyprocess.get_coordinates(fa.shape, 32, 16)
            flags = validation.sig2noise_val(s2n, threshold=1.05)
            u, v = filters.replace_outliers(
                u, v, flags, method="localmean", max_iter=3, kernel_size=2
            )
            return x, y, u, v

    t, (x, y, u, v) = _time(go, repeat)
    # image coordinates: y = row from the top, v > 0 downward (pyprocess convention)
    return t, _orient(x[0], y[:, 0], u, v, scene)


def run_fluidimage(a, b, scene, repeat):
    from fluidimage.works.piv import WorkPIV

    params = WorkPIV.create_default_params()
    params.piv0.shape_crop_im0 = 64
    params.piv0.grid.overlap = 0.5
    params.multipass.number = 2
    params.multipass.use_tps = False
    params.fix.displacement_max = 12
    work = WorkPIV(params=params)

    def go():
        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return work.calcul_from_arrays(a.astype(np.float32), b.astype(np.float32))

    t, res = _time(go, repeat)
    last = res.passes[-1] if hasattr(res, "passes") else res.piv1
    ix = np.asarray(last.ixvecs_final)
    iy = np.asarray(last.iyvecs_final)
    dx = np.asarray(last.deltaxs_final)
    dy = np.asarray(last.deltays_final)
    xs = np.unique(ix)
    ys = np.unique(iy)
    u = np.full((ys.size, xs.size), np.nan)
    v = np.full((ys.size, xs.size), np.nan)
    u[np.searchsorted(ys, iy), np.searchsorted(xs, ix)] = dx
    v[np.searchsorted(ys, iy), np.searchsorted(xs, ix)] = dy
    # vector positions are pixel indices of the window centres (row down); add half a pixel
    return t, _orient(xs + 0.5, ys + 0.5, u, v, scene)


class _MemorySource:
    """A FrameSource-like video in memory (the benchmark's scene, drifting)."""

    def __init__(self, frames, fps=100.0):
        from granpiv.io.base import FrameSource

        class Src(FrameSource):
            def __init__(s):
                s.shape = frames.shape[1:]
                s.dtype = frames.dtype
                s.bit_depth = 8
                s.fps = fps
                s.times = np.arange(len(frames)) / fps
                s.meta = {}

            def __len__(s):
                return len(frames)

            def _read(s, i):
                return frames[i]

        self.src = Src()


def run_video(scene_rng, n_frames, workers, warm=True, window=WINDOW, step=16):
    """Throughput of piv_video on a drifting paper-like scene, and the CPU time per pair.

    Returns pairs/s of ``piv_video`` (wall, including the worker start-up), and the median
    single-thread CPU time of one pair as a worker does it (each frame prepared once): cold
    (coarse correlation every pair) and warm (the previous pair's field as the predictor).
    """
    from granpiv.piv import piv_video
    from granpiv.piv.passes import PIVSettings, piv_prepared
    from granpiv.piv.prepare import frame_level, prepare_frame, soft_floor
    from granpiv.synth import render_disks

    sc = _scenes.paper_scene(scene_rng)
    h, w = sc.a.shape
    frames = np.empty((n_frames, h, w), np.uint8)
    for k in range(n_frames):
        img = render_disks(sc.centers + k * sc.disp, _scenes.RADIUS, (h, w))
        frames[k] = np.round(img * 255)
    src = _MemorySource(frames).src
    st = PIVSettings(window=window, step=step)
    level = frame_level(frames[0])
    cpu = {"cold": [], "warm": [], "prepare": []}
    floor = soft_floor(frames[0])  # as piv_video: one level and floor per video
    prev = prepare_frame(frames[0], st, None, level, floor=floor)
    spare = None
    field = None
    for k in range(1, min(n_frames, 12)):
        t = time.process_time()
        cur = prepare_frame(frames[k], st, None, level, reuse=spare, floor=floor)
        cpu["prepare"].append(time.process_time() - t)
        t = time.process_time()
        cold = piv_prepared(prev, cur, st)
        cpu["cold"].append(time.process_time() - t)
        if field is not None:
            t = time.process_time()
            piv_prepared(prev, cur, st, (field.u, field.v))
            cpu["warm"].append(time.process_time() - t)
        field = cold
        spare, prev = prev, cur
    cpu = {k: float(np.median(v[1:])) for k, v in cpu.items()}
    rates = {}
    for nw in sorted({1, workers}):
        cfg = {
            "piv": {"window": window, "step": step},
            "pipeline": {"jobs": nw},
            "run": {"warm_start": warm},
        }
        t = time.perf_counter()
        run = piv_video(src, cfg)
        rates[nw] = (n_frames - 1) / (time.perf_counter() - t)
    return rates, cpu, run


def _u8(img):
    return np.round(img * 255).astype(np.uint8)


def stage_times(a, b, repeat=7):
    """Median CPU time (s) of each stage of one cold 32/16 pair, one thread (CPU time: on a
    shared machine the wall time of a stage is mostly the other processes' turns)."""
    from granpiv.piv.energy import mass_and_weights
    from granpiv.piv.grid import make_grid
    from granpiv.piv.passes import PIVSettings, _cold_fit, _second_chance, _Windows
    from granpiv.piv.prepare import frame_level, prepare_frame

    st = PIVSettings(window=WINDOW, step=16)
    out = {}

    def t(name, fn):
        fn()
        ts = []
        for _ in range(repeat):
            t0 = time.process_time()
            r = fn()
            ts.append(time.process_time() - t0)
        out[name] = float(np.median(ts))
        return r

    level = t("level (Otsu)", lambda: frame_level(a))
    pa = t("prepare a", lambda: prepare_frame(a, st, None, level))
    pb = t("prepare b", lambda: prepare_frame(b, st, None, level, need_binary=False))
    grid = make_grid(a.shape, st.window, st.step)
    ny, nx = grid.n
    t(
        "coarse images",
        lambda: (
            pa.__setattr__("_coarse", None),
            pb.__setattr__("_coarse", None),
            pa.coarse,
            pb.coarse,
        ),
    )
    mass, _ = t("mass, weights", lambda: mass_and_weights(pa.binary, grid, pa.integral))
    win = _Windows(
        grid, np.repeat(grid.r0, nx), np.tile(grid.c0, ny), np.flatnonzero(mass.ravel() > 0), 5,
        mass,
    )  # fmt: skip
    from granpiv.piv import passes

    def fresh():  # each call a new pair's stamp: the block cache does not carry over
        return dataclasses.replace(win, stamp=passes._new_stamp())

    t("coarse predictor", lambda: passes._coarse(pa, pb, grid, st))
    fit, ratio, valid = t("fine fit + validation", lambda: _cold_fit(pa, pb, st, fresh()))
    out["fine fit + validation"] -= out["coarse predictor"]
    bad = (mass > 0) & ~valid
    t(
        "second chance",
        lambda: _second_chance(pa, pb, st, fresh(), fit, valid, bad, ratio >= 1.0),
    )
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=4, help="alternating rounds")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many, per round")
    ap.add_argument("--outlier", type=float, default=1.0, help="outlier threshold, px")
    ap.add_argument("--video-frames", type=int, default=161)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-peers", action="store_true")
    ap.add_argument("--openpiv", action="store_true", help="also time OpenPIV (once)")
    ap.add_argument("--target", type=float, default=15.0, help="speed ratio target")
    args = ap.parse_args(argv)

    import cv2

    cv2.setNumThreads(1)
    scenes = {k: (sc, _u8(sc.a), _u8(sc.b)) for k, sc in pairs().items()}
    load0 = os.getloadavg()[0]
    print(
        f"3 pairs of 1200 x 1200 px, disks of radius {_scenes.RADIUS:g} px; outlier = error > "
        f"{args.outlier} px; {args.runs} alternating rounds, best of {args.repeat} per round; "
        f"load average {load0:.1f} on {os.cpu_count()} CPUs (shared machine)"
    )
    methods = [("granpiv", run_granpiv)]
    if not args.skip_peers:
        methods.append(("fluidimage", run_fluidimage))
    times = {(p, m): [] for p in scenes for m, _ in methods}
    cpus = {(p, m): [] for p in scenes for m, _ in methods}
    acc = {}
    for _ in range(args.runs):
        for pname, (sc, a, b) in scenes.items():
            for mname, fn in methods:
                t, e = fn(a, b, sc, args.repeat)
                times[pname, mname].append(t)
                cpus[pname, mname].append(_time.cpu)
                acc[pname, mname] = e
    for pname, (sc, _a, _b) in scenes.items():
        n_disks = len(sc.centers)
        print(f"pair {pname!r} ({n_disks} disks, |d| <= {np.abs(sc.disp).max():.1f} px):")
        for mname, _ in methods:
            ts = np.array(times[pname, mname]) * 1e3
            rms, out = _score(acc[pname, mname], args.outlier)
            cs = np.array(cpus[pname, mname]) * 1e3
            print(
                f"  {mname:11s} {ts.min():7.1f}-{ts.max():7.1f} ms/pair (CPU {cs.min():6.1f}-"
                f"{cs.max():6.1f})   inlier RMS {rms:.3f} px   outliers {out * 100:5.2f} %   "
                f"({acc[pname, mname].size} windows)"
            )
            parts = getattr(sc, "parts", {}) if mname == "granpiv" else {}
            for part, mask in parts.items():
                rms_p, out_p = _score(acc[pname, mname][mask], args.outlier)
                print(
                    f"    {part:22s} inlier RMS {rms_p:.3f} px   outliers {out_p * 100:5.2f} %"
                    f"   ({int(mask.sum())} windows)"
                )
        if len(methods) > 1:
            ratio = np.array(times[pname, "fluidimage"]) / np.array(times[pname, "granpiv"])
            ok = "met" if ratio.min() >= args.target else "NOT met"
            print(
                "  speed ratio fluidimage / granpiv per round (wall): "
                + ", ".join(f"{x:.1f}" for x in ratio)
                + f"  -> {ratio.min():.1f}-{ratio.max():.1f}x (target >= {args.target:g}x: {ok})"
            )
            cr = np.array(cpus[pname, "fluidimage"]) / np.array(cpus[pname, "granpiv"])
            print(
                "  speed ratio fluidimage / granpiv per round (CPU time): "
                + ", ".join(f"{x:.1f}" for x in cr)
                + f"  -> {cr.min():.1f}-{cr.max():.1f}x"
            )
    print(f"  load average after the pairs: {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    if args.openpiv:
        sc, a, b = scenes["project"]
        for name, fn in (
            ("OpenPIV 0.26 windef 64->32", run_openpiv_windef),
            ("OpenPIV 0.26 ext. search 32/16", run_openpiv_esa),
        ):
            t, e = fn(a, b, sc, args.repeat)
            rms, out = _score(e, args.outlier)
            print(
                f"{name:34s} {t * 1e3:8.1f} ms/pair   inlier RMS {rms:.3f} px   "
                f"outliers {out * 100:5.2f} % (project pair)"
            )
    sc, a, b = scenes["project"]
    st = stage_times(a, b)
    total = sum(st.values())
    print("stages of one cold 32/16 pair (project pair, one thread, median CPU time):")
    for k, v in st.items():
        print(f"  {k:24s} {v * 1e3:6.2f} ms  ({v / total * 100:4.1f} %)")
    print(f"  {'sum':24s} {total * 1e3:6.2f} ms")
    # the video: this dense scene drifting (942 disks over the whole frame, every window
    # fitted: the worst case; a real collision of two clusters on a dark plate leaves most
    # of the frame empty, see bench_analyze.py), at the 32/16 grid and at the
    # analyze defaults (16/8)
    for window, step in ((WINDOW, 16), (16, 8)) if args.video_frames > 1 else ():
        rates, cpu, _ = run_video(
            np.random.default_rng(7), args.video_frames, args.workers, window=window, step=step
        )
        cold = cpu["prepare"] + cpu["cold"]
        warm = cpu["prepare"] + cpu["warm"]
        print(
            f"{window}/{step}: CPU per 1200 x 1200 pair in one thread (each frame prepared "
            f"once: {cpu['prepare'] * 1e3:.1f} ms): cold {cold * 1e3:.1f} ms, warm start "
            f"{warm * 1e3:.1f} ms (x{cold / warm:.2f}) -> {args.workers / warm:.0f} pairs/s "
            f"on {args.workers} idle cores"
        )
        for nw, rate in rates.items():
            print(
                f"{window}/{step}: pairs/s over a video: {rate:.1f} (piv_video, "
                f"{args.video_frames} frames of 1200 x 1200, {nw} thread(s), wall; "
                f"x{rate / rates[min(rates)]:.2f} vs 1 thread)"
            )
        print(f"  load average during the run: {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")


if __name__ == "__main__":
    main()
