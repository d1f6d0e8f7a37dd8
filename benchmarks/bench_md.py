"""Benchmark of the MD engine against LAMMPS on the paper's cluster collision.

Two circular clusters of 5000 disks each, φ0 = 0.71, v0 = 1.6e-4, A = 10, β = 1, μ = 0.5,
started at first contact (gap 0) and run for ``--steps`` steps (default 20 000) in a box with
specular walls.  Prints particle-steps per second of granpiv on 1 and 2 threads and, when
LAMMPS is importable, of LAMMPS on the identical system (serial and 2 MPI ranks), then the
ratios.  The LAMMPS runs are subprocesses of this same script (``--lammps-worker``).

Also prints an estimate of the full paper-speed circular collision until the jamming front
has crossed the clusters (time ≈ 2a (φ_J − φ0)/(φ_J v0), in steps of the engine's dt).

    python benchmarks/bench_md.py            # full
    python benchmarks/bench_md.py --steps 2000 --repeat 1   # quick
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time

N_PER_CLUSTER = 5000
PHI0 = 0.71
V0 = 1.6e-4
PHI_J = math.pi / math.sqrt(12)
MARGIN = 40.0  # σ between the clusters and the walls


def make_system(dt_override=None):
    from granpiv.md import Box, ContactModel, State, auto_dt
    from granpiv.md.clusters import semi_axes, two_cluster_collision

    st = two_cluster_collision(N_PER_CLUSTER, PHI0, V0, gap=0.0)
    x = st.positions - st.positions.min(axis=0) + MARGIN
    box = Box(float(x[:, 0].max() + MARGIN), float(x[:, 1].max() + MARGIN))
    state = State(x, st.velocities)
    model = ContactModel(A=10.0, beta=1.0, mu=0.5)
    dt = auto_dt(state, model, box) if dt_override is None else dt_override
    a, _ = semi_axes(N_PER_CLUSTER, PHI0)
    return state, box, model, dt, a


def run_granpiv(steps: int, threads: int, repeat: int, dt: float | None, skin: float):
    from granpiv.md import simulate

    state, box, model, dt, _ = make_system(dt)
    simulate(state, box=box, model=model, t_end=5 * dt, dt=dt, threads=threads, skin=skin)
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        traj = simulate(state, box=box, model=model, t_end=steps * dt, dt=dt,
                        snapshot_times=[0.0, steps * dt], threads=threads,
                        skin=skin)  # fmt: skip
        best = min(best, time.perf_counter() - t0)
    return state.n * steps / best, traj


LAMMPS_INPUT = """
units lj
dimension 2
atom_style sphere
boundary f f p
comm_modify vel yes
newton off
read_data {data}
set type 1 mass 1.0
pair_style granular
pair_coeff * * hertz 0.25 7.5 damping viscoelastic tangential linear_nohistory 1.0 0.5
neighbor {skin} bin
neigh_modify delay 0 every 1 check yes
fix 1 all nve/sphere disc
fix 2 all enforce2d
fix 3 all wall/reflect xlo EDGE xhi EDGE ylo EDGE yhi EDGE
timestep {dt}
thermo 0
run 0
"""


def lammps_worker(data: str, steps: int, dt: float, repeat: int, skin: float) -> None:
    from lammps import lammps

    best = math.inf
    ke = None
    for _ in range(repeat):  # each repeat from the same initial state
        lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
        lmp.commands_string(LAMMPS_INPUT.format(data=data, dt=dt, skin=skin))
        n = lmp.get_natoms()
        t0 = time.perf_counter()
        lmp.command(f"run {steps} pre no post no")
        best = min(best, time.perf_counter() - t0)
        ke = lmp.get_thermo("ke")
        me = lmp.extract_setting("world_rank")
        lmp.close()
    if me == 0:
        print(json.dumps({"rate": n * steps / best, "ke": ke}), flush=True)


def write_lammps_data(path: str, state, box) -> None:
    x, v = state.positions, state.velocities
    with open(path, "w") as fh:
        fh.write("granpiv bench_md\n\n")
        fh.write(f"{len(x)} atoms\n1 atom types\n\n")
        fh.write(f"0 {box.width} xlo xhi\n0 {box.height} ylo yhi\n-1 1 zlo zhi\n\n")
        fh.write("Atoms # sphere\n\n")
        for i, (px, py) in enumerate(x, 1):
            fh.write(f"{i} 1 2.0 1.0 {float(px)!r} {float(py)!r} 0.0\n")
        fh.write("\nVelocities\n\n")
        for i, (vx, vy) in enumerate(v, 1):
            fh.write(f"{i} {float(vx)!r} {float(vy)!r} 0.0 0.0 0.0 0.0\n")


def lammps_available() -> bool:
    try:
        import lammps  # noqa: F401
    except Exception:
        return False
    return True


def run_lammps(steps: int, ranks: int, repeat: int, dt: float, skin: float):
    state, box, *_ = make_system(dt)
    env = dict(os.environ)
    libdir = sysconfig.get_config_var("LIBDIR") or os.path.join(sys.prefix, "lib")
    env["LD_LIBRARY_PATH"] = libdir + os.pathsep + env.get("LD_LIBRARY_PATH", "")
    env["OMP_NUM_THREADS"] = "1"
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "system.data")
        write_lammps_data(data, state, box)
        cmd = [sys.executable, os.path.abspath(__file__), "--lammps-worker", data,
               "--steps", str(steps), "--dt", repr(dt), "--repeat", str(repeat),
               "--skin", repr(skin)]  # fmt: skip
        if ranks > 1:
            mpiexec = shutil.which("mpiexec") or shutil.which("mpirun")
            if mpiexec is None:
                return None
            cmd = [mpiexec, "-n", str(ranks)] + cmd
        out = subprocess.run(cmd, env=env, capture_output=True, text=True)
        if out.returncode != 0:
            print(f"  LAMMPS ({ranks} rank) failed: {out.stderr.strip()[-400:]}")
            return None
        line = [ln for ln in out.stdout.splitlines() if ln.startswith("{")][-1]
        return json.loads(line)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--repeat", type=int, default=2, help="best of this many runs")
    ap.add_argument("--dt", type=float, default=None, help="default: the engine's auto dt")
    ap.add_argument(
        "--skin",
        type=float,
        default=None,
        help="Verlet skin for both engines (default: granpiv's automatic skin)",
    )
    ap.add_argument("--no-lammps", action="store_true")
    ap.add_argument("--lammps-worker", metavar="DATA", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.lammps_worker:
        lammps_worker(args.lammps_worker, args.steps, args.dt, args.repeat, args.skin)
        return

    from granpiv.md.engine import auto_skin

    state, box, model, dt, a = make_system(args.dt)
    skin = auto_skin(state, dt) if args.skin is None else args.skin
    print(f"system: {state.n} disks, box {box.width:.1f} x {box.height:.1f} σ, dt = {dt:.4g},"
          f" skin = {skin:.3g},"
          f" {args.steps} steps from first contact (best of {args.repeat})")  # fmt: skip
    ours = {}
    for th in (1, 2):
        rate, traj = run_granpiv(args.steps, th, args.repeat, dt, skin)
        ours[th] = rate
        e0, e1, nc = traj.E_T[0], traj.E_T[-1], traj.contacts[-1]
        print(f"granpiv  {th} thread(s): {rate / 1e6:7.2f} M particle-steps/s"
              f"  (E_T {e0:.4e} -> {e1:.4e}, {nc} contacts)")  # fmt: skip
    if args.no_lammps:
        pass
    elif lammps_available():
        for ranks in (1, 2):
            res = run_lammps(args.steps, ranks, args.repeat, dt, skin)
            if res is None:
                continue
            ratio = ours[ranks] / res["rate"]
            print(f"LAMMPS   {ranks} rank(s):   {res['rate'] / 1e6:7.2f} M particle-steps/s"
                  f"  (E_T {res['ke'] * state.n:.4e});  granpiv/LAMMPS = {ratio:.2f}")  # fmt: skip
    else:
        print("LAMMPS not importable: no ratio (pip install 'lammps[mpi]==2025.7.22.4.0')")
    # the full paper-speed collision: the front sweeps 2a at speed v0 φ_J/(φ_J − φ0)
    t_cross = 2 * a * (PHI_J - PHI0) / (PHI_J * V0)
    nsteps = t_cross / dt
    for th in (1, 2):
        secs = state.n * nsteps / ours[th]
        print(f"full collision until the front has crossed (t = {t_cross:.3g}, dt = {dt:.3g}):"
              f" {nsteps:.3g} steps, ≈ {secs:.0f} s at the {th}-thread rate of this"
              " early-collision workload (an underestimate: later, more pairs touch)")  # fmt: skip
    print("note: run on a 2-core machine shared with other jobs; rates are best-of-N.")


if __name__ == "__main__":
    main()
