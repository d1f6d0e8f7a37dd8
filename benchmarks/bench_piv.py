"""Benchmark: granpiv.piv against OpenPIV 0.26 and fluidimage 0.5 on one paper-like pair.

One 1200 x 1200 pair of radius-10-px disks (two dense clusters, area fractions 0.70 and 0.55,
moving rigidly toward each other, plus a sparse gas in a vortex), rendered with anti-aliased
coverage and quantized to 8 bits.  Every method runs in this process with the thread variables
set to 1.  Reported: milliseconds per pair (best of ``--repeat``), inlier RMS error and outlier
fraction against the known truth (the coverage-weighted mean displacement of each 32 px window
holding at least MIN_COVERAGE px of particle; an outlier is an error above ``--outlier`` px; a
missing vector counts as zero displacement), and the ratios to fluidimage's two-pass.
Then the throughput of ``piv_video`` over a short 1200 x 1200 video of this scene drifting, on
1 and ``--workers`` threads, at 32/16 and at the analyze defaults 16/8.

Run:  python benchmarks/bench_piv.py [--repeat 3] [--video-frames 161] [--workers 2]
The peers are in the ``bench`` extra: pip install 'openpiv==0.26.*' 'fluidimage==0.5.*'.
"""

from __future__ import annotations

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
    from granpiv.piv.passes import (
        PIVSettings,
        frame_level,
        piv_prepared,
        prepare_frame,
        soft_floor,
    )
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
            "run": {"workers": nw, "warm_start": warm},
        }
        t = time.perf_counter()
        run = piv_video(src, cfg)
        rates[nw] = (n_frames - 1) / (time.perf_counter() - t)
    return rates, cpu, run


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--outlier", type=float, default=1.0, help="outlier threshold, px")
    ap.add_argument("--video-frames", type=int, default=161)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-peers", action="store_true")
    args = ap.parse_args(argv)

    import cv2

    cv2.setNumThreads(1)
    rng = np.random.default_rng(2024)
    scene = _scenes.paper_scene(rng)
    a = np.round(scene.a * 255).astype(np.uint8)
    b = np.round(scene.b * 255).astype(np.uint8)
    print(
        f"scene: {a.shape[1]} x {a.shape[0]} px, {len(scene.centers)} disks of radius "
        f"{_scenes.RADIUS:g} px; outlier = error > {args.outlier} px; best of {args.repeat}"
    )

    runs = [("granpiv piv_pair 32/16", run_granpiv)]
    if not args.skip_peers:
        runs += [
            ("fluidimage 0.5 two-pass 64->32", run_fluidimage),
            ("OpenPIV 0.26 windef 64->32", run_openpiv_windef),
            ("OpenPIV 0.26 ext. search 32/16", run_openpiv_esa),
        ]
    results = {}
    for name, fn in runs:
        try:
            t, e = fn(a, b, scene, args.repeat)
        except Exception as exc:  # a peer failing must not hide the others
            print(f"{name:34s} FAILED: {type(exc).__name__}: {exc}")
            continue
        rms, out = _score(e, args.outlier)
        rms05, out05 = _score(e, 0.5)
        results[name] = (t, rms, out, _time.cpu)
        print(
            f"{name:34s} {t * 1e3:8.1f} ms/pair (CPU {_time.cpu * 1e3:7.1f} ms)   "
            f"inlier RMS {rms:.3f} px   outliers {out * 100:5.2f} %   "
            f"(|e|>0.5 px: {out05 * 100:5.2f} %, RMS {rms05:.3f})"
        )
    ours = results.get("granpiv piv_pair 32/16")
    for name, (t, rms, out, cpu) in results.items():
        if ours and name != "granpiv piv_pair 32/16":
            print(
                f"  vs {name:34s} speed x{t / ours[0]:6.1f} wall, x{cpu / ours[3]:6.1f} CPU   "
                f"RMS ratio {ours[1] / rms:5.2f}   outlier ratio {ours[2] / max(out, 1e-9):5.2f}"
            )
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
