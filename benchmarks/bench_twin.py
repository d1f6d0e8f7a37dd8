"""The twin's speed target (issue 14): a 300-disk experiment over 1 s of video in under a minute.

A collision of two 150-disk clusters at φ0 = 0.7, ±50 cm/s, is filmed by granpiv's camera
(1200 × 1200 px, 12.5 px/cm, 100 fps, paper realism) up to just after first contact; its
twin is built from the frames alone (detected disks, linked velocities) and run for 1 s of
the video's clock; then its jamming front (analyze's definitions) and the twin file.  Each
step's wall and CPU time, several runs; the peer timed in the same run is the truth's own
MD run over the same second (the twin can be no faster than the engine).

    python benchmarks/bench_twin.py [--repeat 3] [--seed 0] [--threads 2]

On a machine whose cores are busy with other jobs, use ``--threads 1``: the engine's
2-thread barrier then stalls (0.02 s of video took 38 s wall on 2 threads against 0.8 s on
one, load 15 over 2 cores, 2026-12-23).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from granpiv.io.base import FrameSource  # noqa: E402
from granpiv.md import Box, ContactModel, Units, simulate  # noqa: E402
from granpiv.md.clusters import two_cluster_collision  # noqa: E402
from granpiv.piv.grid import make_grid  # noqa: E402
from granpiv.synth import Camera, Renderer  # noqa: E402
from granpiv.synth import twin as T  # noqa: E402

PX_PER_CM, FPS, V0, SIDE_PX = 12.5, 100.0, 50.0, 1200


class Memory(FrameSource):
    def __init__(self, frames, times):
        self.frames, self.shape, self.dtype = frames, frames.shape[1:], frames.dtype
        self.bit_depth, self.times, self.fps, self.meta = 8, np.asarray(times), FPS, {}

    def __len__(self):
        return len(self.frames)

    def _read(self, i):
        return self.frames[i]


def scene(seed, n=150):
    units = Units()
    cam = Camera(width=SIDE_PX, height=SIDE_PX, px_per_cm=PX_PER_CM, fps=FPS)
    side = SIDE_PX / cam.radius_px  # σ
    rng = np.random.default_rng(seed)
    st = two_cluster_collision(n, 0.7, V0 / units.c_cm_per_s, gap=6.0, disorder=0.5, rng=rng,
                               center=(side / 2, side / 2))  # fmt: skip
    return st, Box(side, side), cam, units


def timed(fn):
    t, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t, time.process_time() - c


def one_run(seed, threads):
    st, box, cam, units = scene(seed)
    nf_pre = 8
    times = np.arange(nf_pre) / FPS
    traj, t_truth, c_truth = timed(lambda: simulate(
        st, box=box, model=ContactModel(), snapshot_times=cam.md_snapshot_times(101, units),
        threads=threads))  # fmt: skip
    ren = Renderer(cam.shape, cam.radius_px, st.n, realism="paper", seed=seed)
    pos_px = cam.to_px(traj.positions[:nf_pre])
    frames = np.stack([cam.to_counts(ren.render(pos_px[k], frame_index=k)) for k in range(nf_pre)])
    n = st.n // 2
    gap = np.array([np.min(np.linalg.norm(p[:n, None] - p[None, n:], axis=2)) for p in pos_px])
    k0 = int(np.flatnonzero(gap - 2 * cam.radius_px <= 0.5)[0])
    src = Memory(frames, times)
    t0 = times[k0]
    m, t_meas, c_meas = timed(lambda: T.measure_particles(src, k0 - 2, px_per_cm=PX_PER_CM,
                                                          last_frame=k0 - 1))  # fmt: skip
    setup = T.twin_setup(m, t0_s=t0, fps=FPS)
    t_end = setup.t_start_s + 1.0  # 1 s of video from the start frame
    run, t_run, c_run = timed(lambda: T.run_twin(setup, t_end_s=t_end, threads=threads))
    grid = make_grid(cam.shape, 32, 16)
    x_c = 0.5 * (pos_px[k0 - 2][:n, 0].max() + pos_px[k0 - 2][n:, 0].min()) / PX_PER_CM
    jam, t_jam, c_jam = timed(lambda: T.twin_jamming(
        run, x_contact_cm=x_c, velocity_fraction=0.5, jammed_fraction=0.95,
        grid_x_cm=grid.x / PX_PER_CM, grid_y_cm=grid.y / PX_PER_CM, window_cm=32 / PX_PER_CM,
        radius_cm=setup.units.sigma_cm))  # fmt: skip
    with tempfile.TemporaryDirectory() as d:
        _, t_w, c_w = timed(lambda: T.write_twin(Path(d) / "t.h5", run, jam, setup, m))
    total = t_meas + t_run + t_jam + t_w
    return {"disks": len(m), "samples": run.time.size, "span_s": run.time[-1] - run.time[0],
            "measure": (t_meas, c_meas), "md": (t_run, c_run), "jamming": (t_jam, c_jam),
            "write": (t_w, c_w), "twin total": (total, c_meas + c_run + c_jam + c_w),
            "truth MD (peer, 1 s)": (t_truth, c_truth)}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--warm", action="store_true", help="one untimed run first (compiles)")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()}, MD threads {args.threads}", flush=True)
    if args.warm:
        one_run(args.seed + 100, args.threads)
    rows = []
    for k in range(args.repeat):
        rows.append(one_run(args.seed + k, args.threads))
        print(f"run {k}: " + ", ".join(f"{key} {v[0]:.2f} s (CPU {v[1]:.2f})"
                                       for key, v in rows[-1].items() if isinstance(v, tuple)),
              flush=True)  # fmt: skip
    r0 = rows[0]
    print(f"{r0['disks']} disks measured, {r0['samples']} samples over {r0['span_s']:.3f} s")
    for key in ("measure", "md", "jamming", "write", "twin total", "truth MD (peer, 1 s)"):
        w = np.array([r[key][0] for r in rows])
        c = np.array([r[key][1] for r in rows])
        print(f"  {key:22s} wall {np.median(w):6.2f} s [{w.min():.2f}, {w.max():.2f}]"
              f"   CPU {np.median(c):6.2f} s")  # fmt: skip
    ratio = np.array([r["twin total"][0] / r["truth MD (peer, 1 s)"][0] for r in rows])
    print(
        f"  twin / truth MD: x{np.median(ratio):.2f} [{ratio.min():.2f}, {ratio.max():.2f}]"
        f"; target: twin total < 60 s"
    )


if __name__ == "__main__":
    main()
