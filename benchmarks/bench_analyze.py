"""End-to-end ``granpiv analyze`` benchmark: pairs/s and peak memory.

Makes a synthetic 1200 x 1200 .cine of two colliding clusters (a kinematic collision: two
hexagonal clusters of radius-10-px disks approach at +-50 cm/s = 4 px per frame, a jamming front
stops them, then a slow drift; rendered with granpiv.synth.render_disks, the paper's 12.5 px/cm
and 100 fps), then runs ``granpiv analyze`` on it in a subprocess and reports

* end-to-end pairs/s and wall time (``--jobs``, default 2),
* peak RSS of the whole process tree (main + workers) and of the largest single process,
* the same for shorter and longer videos (``--rss-frames``), to show memory does not grow,
* the peer in the same process: a bare loop of ``granpiv.piv.piv_pair`` over the same pairs
  (what the PIV alone costs), so the pipeline's overhead is the ratio of the two.

* the simulated experiment film (issue 17): ``granpiv simulate configs/paper-experiment.toml
  --video film.cine`` (two clusters of 100 dry-ice disks colliding at +-50 cm/s, then
  spreading to the walls; ``--film-seconds`` of it, 10 s = 1001 frames by default), analysed
  with ``granpiv analyze film.cine -c paper --jobs 2``: end-to-end pairs/s, the CPU time of
  the process per pair, and the start-up (process start to the first PIV pair, several runs).

Usage::

    python benchmarks/bench_analyze.py                       # 1000 frames; RSS at 300 and 3000
    python benchmarks/bench_analyze.py --frames 200 --rss-frames 100,400   # a quick run
    python benchmarks/bench_analyze.py --film-only --film-runs 3   # the experiment film only
    python benchmarks/bench_analyze.py --startup-only --startup-runs 5 --startup-peer /work/main

Needs psutil (``pip install -e '.[bench]'``).  Targets (issue 6): >= 100 pairs/s on 2 cores,
<= 1 GB peak RSS, and no growth of peak RSS with the video's length.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SIZE = 1200
RADIUS = 10.0
PX_PER_CM = 12.5
FPS = 100.0
V0 = 50.0  # cm/s
FRONT = 90.0  # cm/s, lab frame
PRE_FRAMES = 10


def _clusters(n_side=10):
    d = 2.2 * RADIUS
    pts = []
    for i in range(n_side + 4):
        for j in range(n_side):
            y = (i - (n_side + 3) / 2) * d * np.sqrt(3) / 2
            x = -(RADIUS + j * d + (i % 2) * d / 2)
            pts.append((x, y))
    left = np.array(pts)
    right = left * np.array([-1.0, 1.0])
    return np.concatenate([left, right]), np.r_[np.ones(len(left)), -np.ones(len(right))]


def positions(k: int, p0: np.ndarray, sgn: np.ndarray, rng_dir: np.ndarray) -> np.ndarray:
    """Centres (px, y up) at frame k of the kinematic collision."""
    t = (k - PRE_FRAMES) / FPS + 0.3 / FPS
    v0 = V0 * PX_PER_CM
    dist = np.abs(p0[:, 0]) - RADIUS
    t_stop = dist / (FRONT * PX_PER_CM + v0)
    tt = np.minimum(t, t_stop)
    x = p0[:, 0] + sgn * v0 * tt
    ta = np.clip(t - t_stop, 0.0, None)
    y = p0[:, 1] + rng_dir * 3.0 * PX_PER_CM * 0.05 * (np.sqrt(1 + ta / 0.05) - 1) * 2
    return np.stack([x, y], axis=1) + SIZE / 2


def make_cine(path: Path, n_frames: int) -> None:
    from granpiv.io.cine_writer import CineWriter
    from granpiv.synth import Renderer

    p0, sgn = _clusters()
    rng = np.random.default_rng(1)
    dirs = rng.choice([-1.0, 1.0], size=p0.shape[0])
    ren = Renderer((SIZE, SIZE), RADIUS, p0.shape[0])
    with CineWriter(path, SIZE, SIZE, fps=FPS, bit_depth=8, frame_count=n_frames) as wr:
        for k in range(n_frames):
            img = ren.render(positions(k, p0, sgn, dirs), frame_index=k)
            wr.append(np.round(20 + 200 * img).astype(np.uint8))


ROOT = Path(__file__).resolve().parents[1]

#: measures the start-up of ``granpiv analyze``: runs the CLI in this fresh process and exits
#: at the first call of the PIV of a pair (time since the process was created, s)
_STARTUP = """
import os, sys, time
t_start = time.time()
with open("/proc/self/stat") as f:
    ticks = int(f.read().rsplit(")", 1)[1].split()[19])
with open("/proc/uptime") as f:
    up = float(f.read().split()[0])
t_start -= up - ticks / os.sysconf("SC_CLK_TCK")  # back to the process's creation
import granpiv.piv.video as video

def first_pair(*args, **kwargs):
    cpu = sum(os.times()[:2])  # user + system of every thread so far
    os.write(1, f"FIRST_PAIR {time.time() - t_start:.3f} {cpu:.3f}\\n".encode())  # atomic
    os._exit(0)

video.piv_prepared = first_pair
from granpiv.cli import main
sys.argv = ["granpiv", "analyze", *sys.argv[1:]]
main()
"""


def make_film(path: Path, seconds: float) -> None:
    """The simulated experiment (configs/paper-experiment.toml), ``seconds`` of it, filmed."""
    text = (ROOT / "configs" / "paper-experiment.toml").read_text()
    lines = []
    for line in text.splitlines():
        if line.split("=")[0].strip() == "t_end":
            line = f"t_end = {seconds!r}"
        lines.append(line)
    cfg = path.with_suffix(".toml")
    cfg.write_text("\n".join(lines) + "\n")
    cmd = [sys.executable, "-m", "granpiv", "simulate", str(cfg), "--video", str(path), "-q"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def startup(cine: Path, out: Path, jobs: int, code: Path | None = None) -> tuple[float, float]:
    """``(wall, cpu)`` seconds from process start to the first PIV pair of ``granpiv analyze
    -c paper`` (``code``: the granpiv checkout to run, default this one)."""
    for p in (out, Path(str(out) + ".partial")):
        p.unlink(missing_ok=True)
    cmd = [sys.executable, "-c", _STARTUP, str(cine), "-c", "paper", "--out", str(out)]
    cmd += ["--jobs", str(jobs), "-q"]
    env = _env()
    env["PYTHONPATH"] = str(code or ROOT)
    res = subprocess.run(cmd, capture_output=True, text=True, env=env)
    for p in (out, Path(str(out) + ".partial")):
        p.unlink(missing_ok=True)
    for line in res.stdout.splitlines():
        if line.startswith("FIRST_PAIR"):
            return float(line.split()[1]), float(line.split()[2])
    raise SystemExit(f"start-up probe failed:\n{res.stdout}\n{res.stderr}")


#: the floor of any start-up whose first pair runs numba kernels: a fresh interpreter that
#: imports numba, loads its CPU target as granpiv's kernels do (granpiv/_numba.py: without
#: scipy.linalg) and calls one cached kernel, timed like :data:`_STARTUP`
_FLOOR = (
    _STARTUP.split("import granpiv.piv.video")[0]
    + """
import granpiv._numba
import numba

@numba.njit(cache=True, nogil=True)
def one(x):
    return x + 1

one(1)
cpu = sum(os.times()[:2])
os.write(1, f"FIRST_PAIR {time.time() - t_start:.3f} {cpu:.3f}\\n".encode())
"""
)


def startup_floor(tmp: Path) -> tuple[float, float]:
    """``(wall, cpu)`` of :data:`_FLOOR` (its kernel compiled and cached by a first run)."""
    script = tmp / "startup_floor.py"
    if not script.exists() or script.read_text() != _FLOOR:
        script.write_text(_FLOOR)
        subprocess.run([sys.executable, str(script)], check=True, capture_output=True, env=_env())
    res = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=_env())
    wall, cpu = res.stdout.split()[1:3]
    return float(wall), float(cpu)


def startups(tmp: Path, cine: Path, args) -> None:
    """Start-up of this checkout, alternated with the floor and a peer checkout
    (``--startup-peer``, e.g. the main branch's), ``--startup-runs`` rounds."""
    rows: dict[str, list] = {"this checkout": [], "numba floor": []}
    if args.startup_peer:
        rows[f"peer {args.startup_peer}"] = []
    for _ in range(args.startup_runs):
        rows["this checkout"].append(startup(cine, tmp / "startup.result.h5", args.jobs))
        rows["numba floor"].append(startup_floor(tmp))
        if args.startup_peer:
            peer = startup(cine, tmp / "startup.result.h5", args.jobs, Path(args.startup_peer))
            rows[f"peer {args.startup_peer}"].append(peer)
    print(
        f"start-up, process start to the first PIV pair ({cine.name}, -c paper --jobs "
        f"{args.jobs}), {args.startup_runs} alternating rounds, wall (CPU of the process):"
    )
    for name, vals in rows.items():
        w = [v[0] for v in vals]
        c = [v[1] for v in vals]
        print(
            f"  {name:28s} {min(w):.2f}-{max(w):.2f} s ({min(c):.2f}-{max(c):.2f} s CPU); "
            f"target <= 0.5 s: {'met' if max(w) <= 0.5 else 'NOT met'}"
        )
    if args.startup_peer:  # same-round ratios: the VM's speed moves between rounds
        ratios = sorted(
            p[0] / t[0]
            for p, t in zip(rows[f"peer {args.startup_peer}"], rows["this checkout"], strict=True)
        )
        print(
            f"  peer / this checkout, same round: {ratios[0]:.2f}-{ratios[-1]:.2f} "
            f"(median {ratios[len(ratios) // 2]:.2f})"
        )
    print(f"  load average now {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")


def _env() -> dict:
    """The environment of a timed run: one thread per library, and bytecode caches written
    and read as in a user's install (a shell with ``PYTHONDONTWRITEBYTECODE`` would make every
    run compile granpiv's ~70 modules again: ~0.15 s of start-up no user pays)."""
    env = dict(os.environ, OMP_NUM_THREADS="1", NUMBA_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def run_analyze(
    cine: Path, out: Path, jobs: int, extra=("--px-per-cm", str(PX_PER_CM)), code=None
) -> dict:
    """One ``granpiv analyze`` process (``code``: the granpiv checkout to run, default the
    installed one): wall time, CPU time of all its threads, peak memory, its output."""
    import psutil

    env = _env()
    if code is not None:
        env["PYTHONPATH"] = str(code)
    cmd = [sys.executable, "-m", "granpiv", "analyze", str(cine), "--out", str(out)]
    cmd += [*extra, "--jobs", str(jobs)]
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
    )
    ps = psutil.Process(proc.pid)
    peak_tree = peak_one = peak_private = 0
    cpu = 0.0
    while proc.poll() is None:
        try:
            t = ps.cpu_times()
            cpu = max(cpu, t.user + t.system)
        except psutil.Error:
            pass
        try:
            procs = [ps, *ps.children(recursive=True)]
            mem = [p.memory_info() for p in procs]
        except psutil.Error:
            mem = []
        if mem:
            rss = [m.rss for m in mem]
            peak_tree = max(peak_tree, sum(rss))
            peak_one = max(peak_one, max(rss))
            # resident minus file-backed/shared pages: what the run itself allocated
            peak_private = max(peak_private, sum(m.rss - m.shared for m in mem))
        time.sleep(0.1)
    wall = time.perf_counter() - t0
    stdout = proc.stdout.read()
    proc.stdout.close()
    if proc.returncode != 0:
        raise SystemExit(f"granpiv analyze failed ({proc.returncode}):\n{stdout}")
    return {
        "wall": wall,
        "peak_tree": peak_tree,
        "peak_one": peak_one,
        "peak_private": peak_private,
        "cpu": cpu,
        "stdout": stdout,
    }


def bare_piv(cine: Path, n_pairs: int) -> float:
    """Pairs/s of a plain piv_pair loop over the first pairs (one thread, the analyze
    defaults' windows; each frame prepared twice, no warm start)."""
    from granpiv.io import open_frames
    from granpiv.pipeline import load_config
    from granpiv.piv.passes import piv_pair

    opts = dict(load_config()[0]["piv"])
    src = open_frames(cine)
    a = src.read(0)
    piv_pair(a, src.read(1), **opts)  # compile
    t0 = time.perf_counter()
    for i in range(1, n_pairs + 1):
        b = src.read(i)
        piv_pair(a, b, **opts)
        a = b
    src.close()
    return n_pairs / (time.perf_counter() - t0)


def video_piv(cine: Path, n_pairs: int, workers: int = 1) -> float:
    """Pairs/s of the pipeline's PIV alone (granpiv.piv.iter_piv_video, as analyze runs it:
    each frame read and prepared once, the previous pair's field as the predictor)."""
    from granpiv.io import open_frames
    from granpiv.pipeline import load_config
    from granpiv.piv.video import iter_piv_video

    cfg = load_config()[0]
    run = {"stop": 3}
    pipe = {"jobs": workers, "chunk_pairs": int(cfg["pipeline"]["chunk_pairs"])}
    src = open_frames(cine)
    for _ in iter_piv_video(src, {"piv": cfg["piv"], "pipeline": pipe, "run": run}):  # compile
        pass
    run["stop"] = n_pairs + 1
    t0 = time.perf_counter()
    for _ in iter_piv_video(src, {"piv": cfg["piv"], "pipeline": pipe, "run": run}):
        pass
    src.close()
    return n_pairs / (time.perf_counter() - t0)


def pipeline_inprocess(cine: Path, n_pairs: int, out: Path) -> float:
    """Pairs/s of analyze_video in this process (jobs=1) over the first n_pairs pairs."""
    from granpiv.pipeline import analyze_video

    t0 = time.perf_counter()
    analyze_video(cine, out=out, frames=(0, n_pairs + 1), px_per_cm=PX_PER_CM, jobs=1)
    return n_pairs / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument(
        "--rss-frames",
        default="300,3000",
        help="comma-separated video lengths for the memory check ('' = skip)",
    )
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--bare-pairs", type=int, default=64)
    ap.add_argument("--keep", default=None, help="folder for the videos (default: temporary)")
    ap.add_argument("--film-seconds", type=float, default=10.0, help="0 = no film")
    ap.add_argument("--film-runs", type=int, default=2)
    ap.add_argument("--film-only", action="store_true")
    ap.add_argument("--film-peer", default=None, help="another granpiv checkout to alternate")
    ap.add_argument("--startup-runs", type=int, default=0, help="start-up rounds on the film")
    ap.add_argument("--startup-peer", default=None, help="another granpiv checkout to alternate")
    ap.add_argument("--startup-only", action="store_true")
    args = ap.parse_args()
    tmp = Path(args.keep or tempfile.mkdtemp(prefix="bench_analyze_"))
    tmp.mkdir(parents=True, exist_ok=True)
    if args.startup_runs > 0:
        cine = tmp / f"experiment_{args.film_seconds:g}s.cine"
        if not cine.exists():
            make_film(cine, args.film_seconds)
        startups(tmp, cine, args)
    if args.startup_only:
        return
    if args.film_seconds > 0:
        film(tmp, args)
    if args.film_only:
        return
    lengths = [args.frames] + [int(s) for s in args.rss_frames.split(",") if s.strip()]
    print(
        f"# {SIZE}x{SIZE} synthetic .cine, {2 * 140} disks of r = {RADIUS:g} px, "
        f"jobs = {args.jobs}, {os.cpu_count()} CPUs (shared with other work)"
    )
    rows = []
    for n in dict.fromkeys(lengths):
        cine = tmp / f"collision_{n}.cine"
        if not cine.exists():
            t0 = time.perf_counter()
            make_cine(cine, n)
            print(f"made {cine.name}: {n} frames in {time.perf_counter() - t0:.1f} s")
        r = run_analyze(cine, tmp / f"result_{n}.h5", args.jobs)
        rate = (n - 1) / r["wall"]
        rows.append((n, r))
        print(
            f"frames {n:5d}: {r['wall']:7.1f} s wall, {rate:6.1f} pairs/s end to end, "
            f"peak RSS tree {r['peak_tree'] / 2**20:6.0f} MiB (private "
            f"{r['peak_private'] / 2**20:5.0f} MiB), largest process "
            f"{r['peak_one'] / 2**20:6.0f} MiB"
        )
        if cine.exists() and args.keep is None and n != args.frames:
            cine.unlink()
    cine = tmp / f"collision_{args.frames}.cine"
    k = min(args.bare_pairs, (args.frames - 1) // 2)
    bare = bare_piv(cine, k)
    inproc = pipeline_inprocess(cine, 2 * k, tmp / "inprocess.h5")
    vid = video_piv(cine, k)
    vid2 = video_piv(cine, 2 * k, workers=args.jobs)
    bare2 = bare_piv(cine, k)  # again, to bracket the load of the shared machine
    main_rate = (args.frames - 1) / rows[0][1]["wall"]
    print(f"peer: bare piv_pair loop, 1 thread: {bare:.1f} / {bare2:.1f} pairs/s (before/after)")
    print(
        f"pipeline PIV alone (iter_piv_video: frames prepared once, warm start), 1 thread: "
        f"{vid:.1f} pairs/s = {vid / (0.5 * (bare + bare2)):.2f} x bare piv_pair; "
        f"{args.jobs} threads: {vid2:.1f} pairs/s = x{vid2 / vid:.2f} of 1 thread"
    )
    print(
        f"pipeline in this process, jobs=1, {2 * k} pairs (contact scan, PIV, stages, HDF5, "
        f"montage): {inproc:.1f} pairs/s = {inproc / (0.5 * (bare + bare2)):.2f} x bare"
    )
    print(
        f"ratio end-to-end (jobs={args.jobs}) / bare piv_pair (1 process): {main_rate / bare:.2f}"
    )
    if len(rows) > 1:
        rs = sorted(rows, key=lambda x: x[0])
        lo, hi = rs[0], rs[-1]
        print(
            f"peak RSS {hi[0]} frames / {lo[0]} frames: "
            f"{hi[1]['peak_tree'] / lo[1]['peak_tree']:.2f} (tree), "
            f"{hi[1]['peak_private'] / lo[1]['peak_private']:.2f} (private)"
        )
    print(
        f"pairs/s over a video: {main_rate:.1f} (granpiv analyze end to end, {args.frames} "
        f"frames of {SIZE} x {SIZE}, jobs={args.jobs}; load average now "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs)"
    )
    print(
        f"target >= 100 pairs/s: {'met' if main_rate >= 100 else 'NOT met'}; "
        f"<= 1 GiB: {'met' if max(r['peak_tree'] for _, r in rows) <= 2**30 else 'NOT met'}"
    )
    print("summary of the main run:\n" + rows[0][1]["stdout"])


def film(tmp: Path, args) -> None:
    """The simulated experiment film, analysed end to end (issue 17: >= 150 pairs/s)."""
    cine = tmp / f"experiment_{args.film_seconds:g}s.cine"
    if not cine.exists():
        t0 = time.perf_counter()
        make_film(cine, args.film_seconds)
        print(f"made {cine.name} in {time.perf_counter() - t0:.1f} s")
    from granpiv.io import open_frames

    with open_frames(cine) as src:
        n = len(src)
    rates, cpus, starts = [], [], []
    peer: dict = {"rates": [], "cpus": []}
    for _ in range(args.film_runs):
        out = tmp / "experiment.result.h5"
        out.unlink(missing_ok=True)
        starts.append(startup(cine, tmp / "startup.result.h5", args.jobs)[0])
        r = run_analyze(cine, out, args.jobs, extra=("-c", "paper"), code=ROOT)
        rates.append((n - 1) / r["wall"])
        cpus.append(r["cpu"] / (n - 1))
        if args.film_peer:  # the peer right after, on the same machine state
            out.unlink(missing_ok=True)
            r = run_analyze(cine, out, args.jobs, extra=("-c", "paper"), code=args.film_peer)
            peer["rates"].append((n - 1) / r["wall"])
            peer["cpus"].append(r["cpu"] / (n - 1))
    print(
        f"experiment film ({n} frames of 1200 x 1200, 200 disks), granpiv analyze -c paper "
        f"--jobs {args.jobs}, {args.film_runs} runs: {min(rates):.1f}-{max(rates):.1f} pairs/s "
        f"end to end (target >= 150: {'met' if min(rates) >= 150 else 'NOT met'}); CPU "
        f"{min(cpus) * 1e3:.1f}-{max(cpus) * 1e3:.1f} ms a pair (all threads; "
        f"{args.jobs / max(cpus):.0f}-{args.jobs / min(cpus):.0f} pairs/s if {args.jobs} cores "
        f"were free for it)"
    )
    if args.film_peer:
        pr, pc = peer["rates"], peer["cpus"]
        ratio = [a / b for a, b in zip(rates, pr, strict=True)]
        print(
            f"  peer {args.film_peer}, alternated: {min(pr):.1f}-{max(pr):.1f} pairs/s, CPU "
            f"{min(pc) * 1e3:.1f}-{max(pc) * 1e3:.1f} ms a pair; this checkout / peer "
            f"{min(ratio):.2f}-{max(ratio):.2f}x in wall time"
        )
    print(
        f"start-up (process start to the first PIV pair): {min(starts):.2f}-{max(starts):.2f} s "
        f"(target <= 0.5 s: {'met' if max(starts) <= 0.5 else 'NOT met'}); load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs"
    )


if __name__ == "__main__":
    main()
