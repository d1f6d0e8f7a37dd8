"""Regenerate sample_frames/: a short MD collision of two clusters, rendered as PNG frames.

Two hexagonal clusters of 55 dry-ice-like disks (σ = 0.8 cm, area fraction 0.75, slightly
disordered) meet head-on at ±50 cm/s in a 56 σ × 32 σ box (44.8 cm × 25.6 cm) with specular walls,
simulated by granpiv.md with the paper's contact model (A = 10, β = 1, μ = 0.5), and filmed
at the paper's scale (12.5 px/cm, so a disk is 10 px in radius) and frame rate (100 frames/s):
80 frames of 560 × 320 px, 8-bit, with the ``paper`` realism except sensor noise (noise does not
compress and would take the folder from ~4 MB to ~9 MB).  Beside the frames: ``granpiv.toml``
(fps, px_per_cm), ``truth.h5`` (per-frame ground truth, granpiv.io.truth layout) and
``SHA256SUMS`` (of the frames and granpiv.toml).

    python scripts/make_sample_frames.py            # rewrite sample_frames/
    python scripts/make_sample_frames.py --check    # regenerate into a temporary folder and
                                                    # compare with sample_frames/SHA256SUMS
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

N_PER_CLUSTER = 55
PHI0 = 0.75
DISORDER = 0.3
GAP_SIGMA = 8.0  # edge-to-edge gap at t = 0: first contact after 0.064 s (frame 6.4)
V0_CM_S = 50.0
BOX_SIGMA = (56.0, 32.0)
N_FRAMES = 80
MD_SEED = 7
RENDER_SEED = 2026
CHECKSUMS = "SHA256SUMS"


def build(out: Path, quiet: bool = False) -> None:
    from granpiv.md import Box, ContactModel, Units, simulate
    from granpiv.md.clusters import two_cluster_collision
    from granpiv.synth import Camera, make_video
    from granpiv.synth.realism import PAPER

    units = Units()  # σ = 0.8 cm, c = 3e5 cm/s
    v0 = float(units.velocity_from_cm_per_s(V0_CM_S))  # 1.67e-4 c
    w, h = BOX_SIGMA
    state = two_cluster_collision(
        N_PER_CLUSTER,
        PHI0,
        v0,
        gap=GAP_SIGMA,
        disorder=DISORDER,
        rng=np.random.default_rng(MD_SEED),
        center=(w / 2, h / 2),
    )
    camera = Camera.centered_on(w, h, width=560, height=320, px_per_cm=12.5, fps=100.0)
    times = camera.md_snapshot_times(N_FRAMES, units)
    model = ContactModel()
    box = Box(w, h)
    t0 = time.perf_counter()
    traj = simulate(
        state, box=box, model=model, t_end=float(times[-1]), snapshot_times=times, threads=1
    )
    if not quiet:
        print(f"MD: {traj.steps} steps of dt = {traj.dt:g} in {time.perf_counter() - t0:.1f} s")
    realism = PAPER.replace(noise=0.0, shot_noise=0.0)
    out.mkdir(parents=True, exist_ok=True)
    res = make_video(
        traj,
        camera,
        out,
        fmt="png",
        realism=realism,
        truth_path=out / "truth.h5",
        units=units,
        seed=RENDER_SEED,
        overwrite=True,
        truth_attrs={
            "description": "two-cluster head-on collision simulated by granpiv.md",
            "n_per_cluster": N_PER_CLUSTER,
            "phi0": PHI0,
            "v0_cm_per_s": V0_CM_S,
            "gap_sigma": GAP_SIGMA,
            "t_contact_s": GAP_SIGMA / (2 * v0) * units.time_s,
            "box_sigma": list(BOX_SIGMA),
            "contact_model": str(model.to_dict()),
            "md_dt": traj.dt,
            "md_seed": MD_SEED,
            "E_T_md": traj.E_T,
            "E_R_md": traj.E_R,
        },
    )
    if not quiet:
        print(f"rendered {res.n_frames} frames of {res.shape[1]} x {res.shape[0]} px "
              f"in {res.seconds:.1f} s")  # fmt: skip


def checksums(folder: Path) -> dict[str, str]:
    files = sorted(folder.glob("frame_*.png")) + [folder / "granpiv.toml"]
    return {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in files}


def write_checksums(folder: Path) -> None:
    lines = [f"{h}  {name}" for name, h in checksums(folder).items()]
    (folder / CHECKSUMS).write_text("\n".join(lines) + "\n")


def read_checksums(folder: Path) -> dict[str, str]:
    out = {}
    for line in (folder / CHECKSUMS).read_text().splitlines():
        h, name = line.split()
        out[name] = h
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "sample_frames")
    ap.add_argument("--check", action="store_true", help="regenerate and compare checksums")
    ap.add_argument("-q", "--quiet", action="store_true")
    args = ap.parse_args(argv)
    if args.check:
        want = read_checksums(args.out)
        with tempfile.TemporaryDirectory() as tmp:
            build(Path(tmp) / "s", quiet=args.quiet)
            got = checksums(Path(tmp) / "s")
        bad = sorted(set(want) ^ set(got)) + [k for k in want if k in got and want[k] != got[k]]
        if bad:
            print(f"sample_frames differ from a fresh build: {', '.join(bad[:5])}", file=sys.stderr)
            return 1
        print(f"sample_frames reproduced exactly ({len(got)} files)")
        return 0
    if args.out.exists():
        for p in list(args.out.glob("frame_*.png")) + [args.out / "truth.h5"]:
            p.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory(dir=args.out.parent) as tmp:
        build(Path(tmp) / "s", quiet=args.quiet)
        write_checksums(Path(tmp) / "s")
        shutil.rmtree(args.out, ignore_errors=True)
        shutil.move(str(Path(tmp) / "s"), args.out)
    total = sum(f.stat().st_size for f in args.out.iterdir())
    if not args.quiet:
        print(f"wrote {args.out} ({total / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
