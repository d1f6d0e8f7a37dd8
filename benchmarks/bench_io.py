"""Read throughput of granpiv's .cine reader against pims, on the same files in the same run.

    python benchmarks/bench_io.py [--frames 2000] [--size 1200] [--dir DIR] [--keep]

Writes a 1200 x 1200, 2000-frame 8-bit .cine and a packed 10-bit one with granpiv's writer
(2.9 GB and 3.6 GB: make sure the page cache can hold them), reads each once to warm the page
cache (through a separate reader, so the timed ones still map their pages on first touch),
then times sequential and random-order reads with granpiv and with pims.  "Reading" a
frame means having all its pixels in memory: both readers' frames are copied into one reused
buffer, so a zero-copy view is not counted as free.  pims decodes packed 10-bit in NumPy and is
slow, so it is timed on a prefix of the file (frames/s and GB/s are per frame, comparable).

Targets (issue 2): 8-bit sequential >= 2 GB/s from the page cache; P10 decoding >= 3x pims.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from granpiv.io.cine import CineReader
from granpiv.io.cine_writer import CineWriter

RNG_SEED = 2024


def make_file(path: Path, n: int, size: int, packing: str | None) -> None:
    rng = np.random.default_rng(RNG_SEED)
    top = 256 if packing is None else 1024
    dtype = np.uint8 if packing is None else np.uint16
    base = rng.integers(0, top, size=(8, size, size)).astype(dtype)
    with CineWriter(path, size, size, bit_depth=8 if packing is None else 16, packing=packing,
                    fps=2000.0, frame_count=n, trigger_time=1.7e9) as w:  # fmt: skip
        for i in range(n):
            w.append(base[i % 8])


def timed(read, indices, buf) -> float:
    t0 = time.perf_counter()
    for i in indices:
        np.copyto(buf, read(i))
    return time.perf_counter() - t0


def report(label: str, n: int, frame_bytes: int, seconds: float) -> float:
    fps = n / seconds
    print(f"  {label:<34s} {fps:10.1f} frames/s  {fps * frame_bytes / 1e9:7.3f} GB/s")
    return fps


def bench(path: Path, title: str, pims_frames: int | None, random_frames: int) -> dict:
    import pims

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = pims.Cine(str(path))
    src = CineReader(path)
    n = len(src)
    h, w = src.shape
    frame_bytes = src.header.frame_bytes
    buf = np.empty((h, w), dtype=src.dtype)
    print(f"{title}: {n} frames {w} x {h}, {frame_bytes / 1e6:.2f} MB/frame stored")
    # Warm the page cache (and compile kernels) through a *separate* reader, so the timed
    # readers below pay the first-touch cost of their own memory map, as a pipeline would.
    warm = CineReader(path)
    timed(warm.read, range(n), buf)
    warm.close()
    rng = np.random.default_rng(RNG_SEED)
    rnd = rng.permutation(n)[:random_frames]
    out = {}
    out["granpiv seq"] = report("granpiv sequential read()", n, frame_bytes,
                                timed(src.read, range(n), buf))  # fmt: skip

    chunk = 32
    block = np.empty((chunk, h, w), dtype=src.dtype)
    t0 = time.perf_counter()
    for a in range(0, n - chunk + 1, chunk):
        src.read_range(a, a + chunk, out=block)
    n_chunked = (n // chunk) * chunk
    out["granpiv chunks"] = report(f"granpiv read_range({chunk}, out=)", n_chunked, frame_bytes,
                                   time.perf_counter() - t0)  # fmt: skip
    out["granpiv rnd"] = report("granpiv random read()", len(rnd), frame_bytes,
                                timed(src.read, rnd, buf))  # fmt: skip

    def pims_read(i):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return ref.get_frame(int(i))

    m = n if pims_frames is None else min(n, pims_frames)
    out["pims seq"] = report(f"pims sequential ({m} frames)", m, frame_bytes,
                             timed(pims_read, range(m), buf))  # fmt: skip
    mr = min(len(rnd), m)
    out["pims rnd"] = report(f"pims random ({mr} frames)", mr, frame_bytes,
                             timed(pims_read, rnd[:mr], buf))  # fmt: skip
    print(f"  ratio granpiv / pims: sequential {out['granpiv seq'] / out['pims seq']:.2f}x, "
          f"random {out['granpiv rnd'] / out['pims rnd']:.2f}x")  # fmt: skip
    ok = all(np.array_equal(src.read(i), pims_read(i)) for i in (0, n // 2, n - 1))
    print(f"  frames identical to pims: {ok}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--size", type=int, default=1200)
    ap.add_argument("--random", type=int, default=500, help="frames read in random order")
    ap.add_argument("--pims-p10-frames", type=int, default=200)
    ap.add_argument("--dir", type=Path, default=None, help="where to write the test files")
    ap.add_argument("--keep", action="store_true", help="keep the files (reused next time)")
    args = ap.parse_args()
    folder = args.dir or Path(tempfile.mkdtemp(prefix="granpiv_bench_"))
    folder.mkdir(parents=True, exist_ok=True)
    try:
        results = {}
        for packing, name in ((None, "8bit"), ("P10", "p10")):
            path = folder / f"bench_{name}_{args.size}_{args.frames}.cine"
            if not path.exists():
                t0 = time.perf_counter()
                make_file(path, args.frames, args.size, packing)
                dt = time.perf_counter() - t0
                print(f"wrote {path.name}: {path.stat().st_size / 1e9:.2f} GB in {dt:.1f} s "
                      f"({args.frames / dt:.0f} frames/s)")  # fmt: skip
            pf = None if packing is None else args.pims_p10_frames
            results[name] = bench(path, name, pf, args.random)
        seq8 = results["8bit"]["granpiv seq"] * args.size**2 / 1e9
        p10 = results["p10"]["granpiv seq"] / results["p10"]["pims seq"]
        print("\nSUMMARY")
        print(f"  8-bit sequential: {seq8:.2f} GB/s (target >= 2)  "
              f"{'OK' if seq8 >= 2 else 'BELOW TARGET'}")  # fmt: skip
        print(f"  P10 decode vs pims: {p10:.1f}x (target >= 3)  {'OK' if p10 >= 3 else 'BELOW'}")
    finally:
        if not args.keep and args.dir is None:
            shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
