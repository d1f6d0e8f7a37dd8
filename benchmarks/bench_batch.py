"""``granpiv batch`` benchmark: a campaign of small synthetic videos, serial vs parallel.

Makes N (default 20) toy collisions (tests/analysis/toy.py, rendered with granpiv.synth:
240 x 400 px, 60 frames, different seeds) as .cine files and one manifest, then times the
whole command (``granpiv batch`` in a subprocess, start-up included) in four ways, each
into a fresh folder, interleaved so that the machine's load drifts over all of them alike:

* ``serial-1``: one video at a time, 1 PIV thread, the whole command pinned to one core
  (``sched_setaffinity``: the input's hash and the contact scan run beside the PIV in
  threads, so an unpinned "serial" run uses more than one core): the one-core peer, ideal for
  P workers is its time / P;
* ``serial``: one video at a time, PIV on all cores (the default);
* ``jobs-2``: ``--jobs 2`` (two videos at once, 1 PIV thread each);
* ``dask-2``: ``--scheduler local --jobs 2`` (a 2-worker LocalCluster on loopback);
* ``split-2``: two independent ``granpiv batch`` commands of 1 PIV thread, each on half of
  the videos, started together (wall = the later one's end).  No coordination at all: what
  this machine gives any two-way parallelism of the same work, start-up included (shared
  caches and memory bandwidth make two concurrent processes slower than one alone).

Prints each run's wall time, the median, videos/s, and the parallel efficiency
``T(serial-1) / (P x T)`` (1.0 = ideal) and against ``split-2`` (the machine's ceiling),
and checks that every mode gave the same numbers.

Usage::

    python benchmarks/bench_batch.py                  # 20 videos, 3 rounds
    python benchmarks/bench_batch.py --videos 24 --rounds 5 --plots

Dask is the optional ``dask`` extra (``pip install -e '.[dask]'``); without it the Dask
mode is skipped.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # the repo root: tests.helpers

NUMBERS = ("t0", "E0", "t_jam", "sigma_exponent", "gamma", "phi0", "a_cm", "v0_cm_s", "n_pairs")


def make_campaign(folder: Path, n: int, n_frames: int, scene: str) -> tuple[Path, Path]:
    from granpiv.io.cine_writer import write_cine

    vids = folder / "videos"
    vids.mkdir()
    if scene == "paper":  # bench_analyze's 1200 x 1200 collision, rendered once, copied
        import shutil

        sys.path.insert(0, str(REPO / "benchmarks"))
        from bench_analyze import make_cine

        make_cine(vids / "v000.cine", n_frames)
        for s in range(1, n):
            shutil.copy(vids / "v000.cine", vids / f"v{s:03d}.cine")
    else:
        from tests.helpers.toy import make_toy

        for s in range(n):
            toy = make_toy(cols=6, front_speed=60.0, n_frames=n_frames, seed=100 + s)
            write_cine(vids / f"v{s:03d}.cine", toy.frames, fps=100.0)
    body = "[defaults]\npx_per_cm = 12.5\n"
    body += "".join(f'[[video]]\npath = "videos/v{s:03d}.cine"\n' for s in range(n))
    m = folder / "campaign.toml"
    m.write_text(body)
    m1 = folder / "campaign_1thread.toml"  # [pipeline] jobs changes no number (not in the key)
    one_thread = "px_per_cm = 12.5\n[defaults.settings.pipeline]\njobs = 1\n"
    m1.write_text(body.replace("px_per_cm = 12.5\n", one_thread, 1))
    return m, m1


def run(args: list[str]) -> float:
    return run_cpu(args)[0]


def run_cpu(args: list[str], one_core: bool = False) -> tuple[float, float]:
    """``granpiv ARGS`` in a subprocess (pinned to one core with ``one_core``): (wall s, CPU
    s of its whole process tree: user + system of every reaped descendant, workers
    included)."""
    import resource

    cmd = [sys.executable, "-c", "import sys; from granpiv.cli import main; sys.exit(main())"]
    core = min(os.sched_getaffinity(0))
    pin = (lambda: os.sched_setaffinity(0, {core})) if one_core else None
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    res = subprocess.run([*cmd, *args], capture_output=True, text=True, preexec_fn=pin)
    dt = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode != 0:
        raise SystemExit(f"granpiv {' '.join(args)} failed:\n{res.stderr[-3000:]}")
    return dt, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def run_split_cpu(halves: list[list[str]]) -> tuple[float, float]:
    """Several ``granpiv ARGS`` started together: (wall s until the last ends, CPU s of all)."""
    import resource

    cmd = [sys.executable, "-c", "import sys; from granpiv.cli import main; sys.exit(main())"]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    procs = [subprocess.Popen([*cmd, *a], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for a in halves]  # fmt: skip
    outs = [p.communicate() for p in procs]
    dt = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    for p, (_, err) in zip(procs, outs, strict=True):
        if p.returncode != 0:
            raise SystemExit(f"granpiv {' '.join(p.args[3:])} failed:\n{err[-3000:]}")
    return dt, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def split_manifest(m1: Path, parts: int) -> list[Path]:
    """``m1``'s videos in ``parts`` manifests of (nearly) equal length."""
    head, *videos = m1.read_text().split("[[video]]")
    out = []
    for k in range(parts):
        q = m1.with_name(f"{m1.stem}_part{k}.toml")
        q.write_text(head + "".join("[[video]]" + v for v in videos[k::parts]))
        out.append(q)
    return out


def numbers(*outs: Path) -> list:
    rows = [r for out in outs for r in json.loads((out / "summary.json").read_text())["videos"]]
    return sorted([r["label"], r["status"]] + [r[k] for k in NUMBERS] for r in rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--videos", type=int, default=20)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument(
        "--scene",
        choices=("toy", "paper"),
        default="toy",
        help="toy: 240 x 400 px toy collisions (different seeds); paper: bench_analyze's "
        "1200 x 1200 collision (one video copied N times)",
    )
    ap.add_argument("--plots", action="store_true", help="also write each video's PNG plots")
    ap.add_argument(
        "--large",
        type=int,
        default=0,
        metavar="FRAMES",
        help="instead: per-video figures of 2 paper-size videos (1200 x 1200, FRAMES frames, "
        "bench_analyze's scene) run by granpiv batch serially with plots: seconds, pairs/s, "
        "hash time, result size (for the 500-video estimate in docs/campaigns.md)",
    )
    opt = ap.parse_args()
    if opt.large:
        return large(opt.large)
    ncores = len(os.sched_getaffinity(0))
    with tempfile.TemporaryDirectory(prefix="bench_batch_") as tmp:
        tmp = Path(tmp)
        t = time.perf_counter()
        m, m1 = make_campaign(tmp, opt.videos, opt.frames, opt.scene)
        size = "240 x 400" if opt.scene == "toy" else "1200 x 1200"
        print(f"{opt.videos} {opt.scene} videos ({size} px, {opt.frames} frames) made in "
              f"{time.perf_counter() - t:.1f} s; {ncores} cores; load average "
              f"{os.getloadavg()[0]:.2f}")  # fmt: skip
        plots = [] if opt.plots else ["--no-plots"]
        modes = {
            "serial-1": (1, [str(m1), *plots]),
            "serial": (1, [str(m), *plots]),
            "jobs-2": (2, [str(m), "--jobs", "2", *plots]),
        }
        if importlib.util.find_spec("distributed") is not None:
            modes["dask-2"] = (2, [str(m), "--scheduler", "local", "--jobs", "2", *plots])
        else:
            print("dask-2: skipped (pip install -e '.[dask]')")
        halves = split_manifest(m1, 2)
        modes["split-2"] = (2, [[str(q), *plots] for q in halves])
        # warm-up (not timed): numba's cache and the file system's, for every mode alike
        warm = tmp / "warm.toml"  # one video is enough
        head, first, *_ = m1.read_text().split("[[video]]")
        warm.write_text(head + "[[video]]" + first)
        run(["batch", str(warm), "--no-plots", "--out", str(tmp / "warm")])
        times: dict[str, list[float]] = {k: [] for k in modes}
        cpu: dict[str, list[float]] = {k: [] for k in modes}
        ref = None
        for r in range(opt.rounds):
            for name, (_, args) in modes.items():
                out = tmp / f"out_{name}_{r}"
                if name == "split-2":
                    outs = [out.with_name(f"{out.name}_{k}") for k in range(len(args))]
                    wall, c = run_split_cpu(
                        [["batch", *a, "--out", str(o)] for a, o in zip(args, outs, strict=True)]
                    )
                else:
                    outs = [out]
                    wall, c = run_cpu(["batch", *args, "--out", str(out)], name == "serial-1")
                times[name].append(wall)
                cpu[name].append(c)
                got = numbers(*outs)
                if ref is None:
                    ref = got
                elif got != ref:
                    raise SystemExit(f"{name}: numbers differ from the first run")
                print(f"round {r + 1} {name:9s} {wall:7.1f} s wall, {c:7.1f} s CPU  "
                      f"(load {os.getloadavg()[0]:.2f})", flush=True)  # fmt: skip
        print()
        print(f"{'mode':10s} {'runs (s)':28s} {'median':>7s} {'videos/s':>9s} {'efficiency':>22s}"
              f" {'vs split-2':>10s} {'CPU s':>7s} {'CPU ratio':>9s}")  # fmt: skip
        c1 = sorted(cpu["serial-1"])[len(cpu["serial-1"]) // 2]
        base = sorted(times["serial-1"])
        t1 = base[len(base) // 2]
        split = sorted(times["split-2"])[len(times["split-2"]) // 2]
        for name, (p, _) in modes.items():
            ts = sorted(times[name])
            med = ts[len(ts) // 2]
            runs = ", ".join(f"{x:.1f}" for x in times[name])
            # efficiency of each round against the same round's serial-1 run (same load)
            effs = [a / (p * b) for a, b in zip(times["serial-1"], times[name], strict=True)]
            eff = f"{t1 / (p * med):.2f} ({min(effs):.2f}-{max(effs):.2f})"
            cmed = sorted(cpu[name])[len(cpu[name]) // 2]
            ceil = f"{split / med:.2f}" if p > 1 else ""
            print(f"{name:10s} {runs:28s} {med:7.1f} {opt.videos / med:9.2f} {eff:>22s}"
                  f" {ceil:>10s} {cmed:7.1f} {cmed / c1:9.2f}")  # fmt: skip
        print("\nefficiency = T(serial-1) / (workers x T): 1.00 is ideal; in brackets the range "
              "of per-round ratios (each against the same round's serial-1); vs split-2 = "
              "T(split-2) / T: 1.00 = as fast as two independent commands on halves (what "
              "this machine allows).")  # fmt: skip
        print("CPU s: user + system of the command's process tree (median); CPU ratio = that /"
              " serial-1's: the work parallelism adds, far less load-dependent than wall time"
              " (on idle cores the wall-time efficiency is at best 1 / CPU ratio).")  # fmt: skip
        print("all modes gave the same numbers for every video (summary.json).")


def large(n_frames: int) -> None:
    """Per-video figures at the paper's frame size (see --large)."""
    sys.path.insert(0, str(REPO / "benchmarks"))
    from bench_analyze import make_cine

    from granpiv.io.provenance import input_sha256

    with tempfile.TemporaryDirectory(prefix="bench_batch_large_") as tmp:
        tmp = Path(tmp)
        vids = tmp / "videos"
        vids.mkdir()
        t = time.perf_counter()
        for k in range(2):
            make_cine(vids / f"big{k}.cine", n_frames)
        print(f"2 videos of 1200 x 1200 x {n_frames} frames made in "
              f"{time.perf_counter() - t:.0f} s; load {os.getloadavg()[0]:.2f}")  # fmt: skip
        size = (vids / "big0.cine").stat().st_size
        t = time.perf_counter()
        input_sha256(vids / "big0.cine")
        th = time.perf_counter() - t
        print(f"input_sha256: {size / 1e6:.0f} MB in {th:.2f} s = {size / th / 1e6:.0f} MB/s")
        out = tmp / "out"
        wall, cpu = run_cpu(["batch", str(vids), "--px-per-cm", "12.5", "--out", str(out)])
        rows = json.loads((out / "summary.json").read_text())["videos"]
        pairs = sum(r["n_pairs"] for r in rows)
        print(f"CPU of the whole batch (user + system): {cpu:.1f} s = {1e3 * cpu / pairs:.1f} ms "
              f"per pair (less load-dependent than the wall times)")  # fmt: skip
        for r in rows:
            res = out / r["result"]
            print(f"{r['label']}: {r['seconds']:.1f} s ({r['n_pairs'] / r['seconds']:.1f} pairs/s "
                  f"incl. hash and plots), result {res.stat().st_size / 1e6:.1f} MB = "
                  f"{res.stat().st_size / r['n_pairs'] / 1e3:.1f} kB/pair")  # fmt: skip
        print(f"whole batch (start-up, 2 videos, summary, page): {wall:.1f} s")
        t = time.perf_counter()
        run(["batch", str(vids), "--px-per-cm", "12.5", "--out", str(out)])
        print(f"rerun (every result reused: hash + check): {time.perf_counter() - t:.1f} s")


if __name__ == "__main__":
    main()
