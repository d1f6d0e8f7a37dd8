#!/usr/bin/env python3
"""Mutation testing of granpiv's core: plant hand-written one-line bugs, one at a time, and check
that the tests relevant to the mutated module fail.

Usage (from the repository root; not in CI, it takes several minutes)::

    python scripts/mutate.py                 # every mutant
    python scripts/mutate.py -k pipeline     # mutants whose id contains "pipeline"
    python scripts/mutate.py --list          # list them
    python scripts/mutate.py --timeout 300 --json mutation.json
    python scripts/mutate.py --report a.json b.json   # the score of several runs together

The ids start with the module's short name (``piv-``, ``prep-``, ``ana-``, ``stage-``,
``pipe-``, ``cine-``, ``md-``), so ``-k prep-`` runs one module's mutants (docs/testing.md).

Each mutant replaces one exact, unique snippet of one file.  The file is restored from the copy
read before mutating (in a ``finally``, with its original timestamps), and the script checks at
the end that ``git diff`` of ``granpiv/`` is what it was at the start.  Per mutant only the test
files mapped to its module run (``-x``, ``-p no:cacheprovider``, ``-m "not slow"``), with a
timeout; a timeout counts as killed (the mutant made the tests hang) and is reported apart.
Byte code is not written and numba's cache goes to a folder outside the worktree
(``--numba-cache``, kept between runs: numba keys its cache on the source file's size and
modification time, so a restored file finds its original kernels and a mutated one compiles its
own), so a mutant never leaves a compiled trace in the worktree.  Mutants listed in
:data:`EQUIVALENT` are not run: they are kept with the reason they cannot be told apart from
the original by any test.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Mutant:
    id: str
    path: str
    old: str
    new: str


#: module prefix -> test files run for its mutants (fastest and most specific first: -x stops
#: at the first failure)
PIPE_TESTS = [
    "tests/analysis/test_pipeline_conventions.py",
    "tests/analysis/test_stage_conventions.py",
    "tests/analysis/test_stages.py",
    "tests/analysis/test_pipeline.py",
]
TESTS = {
    "granpiv/piv/grid.py": ["tests/piv/test_conventions.py", "tests/piv/test_piv_pair.py"],
    "granpiv/piv/energy.py": [
        "tests/piv/test_conventions.py",
        "tests/piv/test_piv_energy.py",
        "tests/analysis/test_energy.py",
        "tests/piv/test_piv_pair.py",
    ],
    "granpiv/piv/validate.py": ["tests/piv/test_validate.py", "tests/piv/test_piv_pair.py"],
    "granpiv/piv/prepare.py": [
        "tests/piv/test_prepare_conventions.py",
        "tests/piv/test_prepare.py",
        "tests/piv/test_active_region.py",
        "tests/piv/test_conventions.py",
        "tests/piv/test_piv_pair.py",
        "tests/piv/test_piv_video.py",
    ],
    "granpiv/piv/video.py": [
        "tests/piv/test_video_conventions.py",
        "tests/piv/test_piv_video.py",
        "tests/piv/test_warm.py",
        "tests/piv/test_active_region.py",
        "tests/analysis/test_pipeline_conventions.py",
    ],
    "granpiv/piv/passes.py": ["tests/piv/test_pass_conventions.py", "tests/piv"],
    "granpiv/piv/": ["tests/piv"],
    "granpiv/analysis/stages/": [PIPE_TESTS[1], PIPE_TESTS[0], *PIPE_TESTS[2:]],
    "granpiv/analysis/energy.py": ["tests/analysis/test_energy.py"],
    "granpiv/analysis/": [
        "tests/analysis/test_energy.py",
        "tests/analysis/test_geometry_jamming.py",
        "tests/analysis/test_jamming_time.py",
        "tests/analysis/test_jamming_front.py",
        "tests/analysis/test_decay_distributions.py",
        "tests/analysis/test_fits.py",
        *PIPE_TESTS,
        "tests/analysis/test_synthetic_collision.py",
        "tests/analysis/test_golden.py",
    ],
    "granpiv/io/cine.py": [
        "tests/io/test_cine_independent.py",
        "tests/io/test_cine.py",
        "tests/io/test_cine_real_files.py",
        "tests/io/test_reader_contract.py",
        "tests/io/test_bad_input.py",
    ],
    "granpiv/md/_kernels.py": [
        "tests/md/test_md_forces.py",
        "tests/md/test_md_ramps.py",
        "tests/md/test_md_convergence.py",
        "tests/md/test_md_collisions.py",
        "tests/md/test_md_dynamics.py",
        "tests/md/test_md_clusters.py",
    ],
    "granpiv/pipeline.py": [*PIPE_TESTS, "tests/test_analyze_cli.py"],
}

M = Mutant
# fmt: off
MUTANTS = [
    # ------------------------------------------------------------------ piv
    M("piv-centre-x-half-px", "granpiv/piv/grid.py",
      "return self.c0 + self.window / 2.0", "return self.c0 + (self.window - 1) / 2.0"),
    M("piv-centre-y-half-px", "granpiv/piv/grid.py",
      "return self.shape[0] - self.r0 - self.window / 2.0",
      "return self.shape[0] - self.r0 - (self.window + 1) / 2.0"),
    M("piv-centre-y-from-top", "granpiv/piv/grid.py",
      "return self.shape[0] - self.r0 - self.window / 2.0", "return self.r0 + self.window / 2.0"),
    M("piv-grid-margin-not-split", "granpiv/piv/grid.py",
      "off = (size - (n - 1) * step - window) // 2", "off = 0"),
    M("piv-grid-one-window-short", "granpiv/piv/grid.py",
      "n = (size - window) // step + 1", "n = (size - window) // step"),
    M("piv-energy-no-half", "granpiv/piv/energy.py",
      "e = 0.5 * m * (uu * uu + vv * vv)", "e = m * (uu * uu + vv * vv)"),
    M("piv-energy-u-only", "granpiv/piv/energy.py",
      "e = 0.5 * m * (uu * uu + vv * vv)", "e = 0.5 * m * (uu * uu + uu * uu)"),
    M("piv-weight-is-mass-fast-path", "granpiv/piv/_kernels.py",
      "            weight[j, i] = s\n", "            weight[j, i] = m\n"),
    M("piv-weight-not-shared-exact", "granpiv/piv/energy.py",
      "share = np.where(cnt > 0, cells / np.maximum(cnt, 1), 0.0)", "share = cells"),
    M("piv-coverage-off-by-one", "granpiv/piv/energy.py",
      "np.add.at(d, np.minimum(starts + grid.window, size), -1)",
      "np.add.at(d, np.minimum(starts + grid.window - 1, size), -1)"),
    M("piv-v-not-up", "granpiv/piv/passes.py", "    out.v[idx] = -dr\n", "    out.v[idx] = dr\n"),
    M("piv-u-sign", "granpiv/piv/passes.py", "    out.u[idx] = dc\n", "    out.u[idx] = -dc\n"),
    M("piv-empty-windows-valid", "granpiv/piv/passes.py",
      "    valid &= has_mass\n", "    valid |= ~has_mass\n"),
    M("piv-no-second-chance", "granpiv/piv/passes.py",
      "    rescued = bad & ok2 & ratio_ok", "    rescued = bad & ok2 & ~ratio_ok"),
    M("piv-mass-from-frame-b", "granpiv/piv/passes.py",
      "mass, weight = mass_and_weights(pa.binary, grid, pa.integral)",
      "mass, weight = mass_and_weights(pb.binary, grid, None)"),
    M("piv-coarse-not-rescaled", "granpiv/piv/passes.py",
      "    dr = peaks[:, 0].reshape(shape) * factor\n", "    dr = peaks[:, 0].reshape(shape)\n"),
    M("piv-warm-predictor-v-sign", "granpiv/piv/passes.py",
      "fit = _fit(pa, pb, st, win, -pv.ravel()[win.sel], pu.ravel()[win.sel])",
      "fit = _fit(pa, pb, st, win, pv.ravel()[win.sel], pu.ravel()[win.sel])"),
    M("piv-warm-unconverged-trusted", "granpiv/piv/passes.py",
      "valid = _validate(np.where(fit.conv, fit.u, np.nan), fit.v, fit.lam, st)",
      "valid = _validate(fit.u, fit.v, fit.lam, st)"),
    M("piv-singular-fit-valid", "granpiv/piv/passes.py",
      "valid = np.isfinite(u) & (lam >= MIN_GRADIENT_EIGEN)",
      "valid = np.isfinite(u)"),
    M("piv-warm-accept-inverted", "granpiv/piv/passes.py",
      "warm = rejected <= WARM_MAX_REJECTED + max(", "warm = rejected > WARM_MAX_REJECTED + max("),
    M("piv-no-fit-margin", "granpiv/piv/passes.py",
      "margin=int(math.ceil(3 * st.blur)) + 2,", "margin=0,"),
    # image preparation (granpiv/piv/prepare.py)
    M("prep-soft-level-at-one", "granpiv/piv/prepare.py",
      "    span = 2.0 * (float(level) - lo)\n", "    span = float(level) - lo\n"),
    M("prep-lut-level-at-one", "granpiv/piv/prepare.py",
      "    span = 2.0 * (float(level) - float(floor))\n",
      "    span = float(level) - float(floor)\n"),
    M("prep-floor-percentile", "granpiv/piv/prepare.py",
      "np.searchsorted(np.cumsum(hist), 0.01 * sample.size)",
      "np.searchsorted(np.cumsum(hist), 0.2 * sample.size)"),
    M("prep-binary-at-level", "granpiv/piv/prepare.py",
      "binary = _clean(soft > 0.5, opts)", "binary = _clean(soft >= 0.5, opts)"),
    M("prep-active-radius-no-displacement", "granpiv/piv/prepare.py",
      "radius = st.window + 2 * int(math.ceil(st.max_displacement)) + kr + 4",
      "radius = st.window // 2"),
    M("prep-active-not-near-frame-a", "granpiv/piv/prepare.py",
      "near_tiles = tiles | near.tiles", "near_tiles = tiles"),
    M("prep-uint16-white-ge", "granpiv/piv/prepare.py",
      "        white = arr > level\n", "        white = arr >= level\n"),
    M("prep-recycled-not-cleared", "granpiv/piv/prepare.py",
      "    out = [(r0, min(n0, r1), c0, c1), (max(n1, r0), r1, c0, c1)]\n",
      "    out = [(r0, min(n0, r1), c0, c1)]\n"),
    M("prep-min-area-ignored", "granpiv/piv/prepare.py",
      "        if min_area <= 1:\n", "        if min_area <= 1000:\n"),
    M("prep-blur-kernel-small", "granpiv/piv/prepare.py",
      "        k = 2 * int(math.ceil(3 * st.blur)) + 1\n",
      "        k = 2 * int(math.ceil(st.blur)) + 1\n"),
    M("piv-median-threshold", "granpiv/piv/validate.py",
      "MEDIAN_THRESHOLD = 2.0", "MEDIAN_THRESHOLD = 2.5"),
    M("piv-median-kernel-max-norm", "granpiv/piv/_kernels.py",
      "out[i, j] = math.sqrt(ru * ru + rv * rv) <= threshold",
      "out[i, j] = max(ru, rv) <= threshold"),
    M("piv-median-kernel-eps", "granpiv/piv/_kernels.py",
      "r = abs(f - med) / (fl + eps)", "r = abs(f - med) / (fl + 2.0 * eps)"),
    M("piv-median-few-neighbours", "granpiv/piv/_kernels.py",
      "            if n < 2:\n                out[i, j] = True",
      "            if n < 3:\n                out[i, j] = True"),
    M("piv-peak-ratio-inverted", "granpiv/piv/_kernels.py",
      "out[k, 3] = best / sec if sec > 0.0 else np.inf",
      "out[k, 3] = sec / best if sec > 0.0 else np.inf"),
    M("piv-subpixel-row-off", "granpiv/piv/_kernels.py",
      "out[k, 0] = bi - c + fr", "out[k, 0] = bi - c"),
    M("piv-predictor-not-scaled", "granpiv/piv/video.py",
      "predictor = (field.u * ratio, field.v * ratio)", "predictor = (field.u, field.v)"),
    M("piv-video-dt-ratio-inverted", "granpiv/piv/video.py",
      "ratio = (times[i] - times[i - 1]) / (times[i - 1] - times[i - 2])",
      "ratio = (times[i - 1] - times[i - 2]) / (times[i] - times[i - 1])"),
    M("piv-video-time-first-frame", "granpiv/piv/video.py",
      "yield i, 0.5 * (times[i] + times[i + 1]), times[i + 1] - times[i], f",
      "yield i, times[i], times[i + 1] - times[i], f"),
    M("piv-video-skip-one-chunk-more", "granpiv/piv/video.py",
      "bounds = [(a, b) for a, b in bounds if a >= start + skip_pairs]",
      "bounds = [(a, b) for a, b in bounds if a > start + skip_pairs]"),
    M("piv-video-level-of-first-frame", "granpiv/piv/video.py",
      "level = float(np.median([p[0] for p in pairs]))", "level = float(pairs[0][0])"),
    M("piv-video-px-per-frame", "granpiv/piv/video.py",
      'rows["u"].append((f.u / dt).astype(np.float32))',
      'rows["u"].append(f.u.astype(np.float32))'),
    M("piv-video-b-not-near-a", "granpiv/piv/video.py",
      "cur = prepare_frame(read(i), st, opts, level, i < b, spare, floor, near=prev)",
      "cur = prepare_frame(read(i), st, opts, level, i < b, spare, floor, near=None)"),
    # ------------------------------------------------------------------ analysis
    M("ana-plateau-first-pairs", "granpiv/analysis/energy.py",
      "pre = pre[-n_pairs:]", "pre = pre[:n_pairs]"),
    M("ana-plateau-includes-contact", "granpiv/analysis/energy.py",
      "pre = np.flatnonzero((t < 0) & np.isfinite(E))",
      "pre = np.flatnonzero((t <= 0) & np.isfinite(E))"),
    M("ana-plateau-std-ddof0", "granpiv/analysis/energy.py",
      "std = float(sel.std(ddof=1))", "std = float(sel.std(ddof=0))"),
    M("ana-onset-not-sustained", "granpiv/analysis/energy.py",
      "sustained = below[:-1] & below[1:] if", "sustained = below[:-1] if"),
    M("ana-onset-rel-ignored", "granpiv/analysis/energy.py",
      "max(n_sigma * plateau.E0_std, rel * plateau.E0)", "n_sigma * plateau.E0_std"),
    M("ana-jam-lab-frame", "granpiv/analysis/jamming.py",
      "along = (u - u_cm) * d[None, :]", "along = u * d[None, :]"),
    M("ana-jam-strict-fraction", "granpiv/analysis/jamming.py",
      "mj = np.where(along < velocity_fraction * v0, mo, 0.0)",
      "mj = np.where(along < velocity_fraction * v0 * 0.5, mo, 0.0)"),
    M("ana-tjam-no-interpolation", "granpiv/analysis/jamming.py",
      "return float(t[k - 1] + f * (t[k] - t[k - 1]))", "return float(t[k])"),
    M("ana-tjam-before-contact", "granpiv/analysis/jamming.py",
      "idx = np.flatnonzero((t >= 0) & (s >= jammed_fraction))",
      "idx = np.flatnonzero(s >= jammed_fraction)"),
    M("ana-sigma-density-exponent", "granpiv/analysis/jamming.py",
      "factor = (phi_j / (phi_j - phi0)) ** density_exponent",
      "factor = (phi_j / (phi_j - phi0)) ** 1.0"),
    M("ana-geom-phi0-outline", "granpiv/analysis/geometry.py",
      "phi0=float(mask.sum() / outline.sum())", "phi0=float(mask.sum() / outline.size)"),
    M("ana-geom-semi-axis", "granpiv/analysis/geometry.py",
      "a_px = 2.0 * float(np.sqrt(x.var() + 1.0 / 12.0))", "a_px = float(np.sqrt(x.var()))"),
    M("ana-geom-y-from-top", "granpiv/analysis/geometry.py",
      "y_cm=float((h - wr - 0.5).mean()) / px_per_cm", "y_cm=float((wr + 0.5).mean()) / px_per_cm"),
    M("ana-kurtosis-unweighted", "granpiv/analysis/distributions.py",
      "var = np.average((v - mu) ** 2, weights=w)", "var = np.average((v - mu) ** 2)"),
    M("ana-gauss-width", "granpiv/analysis/distributions.py",
      "width = float(np.sqrt(-0.5 / g.slope))", "width = float(np.sqrt(-1.0 / g.slope))"),
    M("ana-fit-ci-level", "granpiv/analysis/fits.py",
      "return float(stdtrit(dof, 0.5 + confidence / 2.0))",
      "return float(stdtrit(dof, confidence))"),
    M("ana-decay-bins", "granpiv/analysis/decay.py",
      "PER_DECADE = 8", "PER_DECADE = 2"),
    # ------------------------------------------------------------------ io/cine.py
    M("cine-framerate-offset", "granpiv/io/cine.py",
      '"FrameRate": (0x300, "<I")', '"FrameRate": (0x304, "<I")'),
    M("cine-dframerate-offset", "granpiv/io/cine.py",
      '"dFrameRate": (0x28A0, "<d")', '"dFrameRate": (0x28A8, "<d")'),
    M("cine-realbpp-offset", "granpiv/io/cine.py",
      '"RealBPP": (0x380, "<I")', '"RealBPP": (0x384, "<I")'),
    M("cine-shutterns-offset", "granpiv/io/cine.py",
      '"ShutterNs": (0x620, "<I")', '"ShutterNs": (0x624, "<I")'),
    M("cine-serial-offset", "granpiv/io/cine.py",
      '"Serial": (0x2E7, "<I")', '"Serial": (0x2E8, "<I")'),
    M("cine-black-level-offset", "granpiv/io/cine.py",
      '"BlackLevel": (0x1664, "<i")', '"BlackLevel": (0x1668, "<i")'),
    M("cine-model-offset", "granpiv/io/cine.py",
      '"CameraModel": (0x2790, "<256s")', '"CameraModel": (0x2794, "<256s")'),
    M("cine-decimation-offset", "granpiv/io/cine.py",
      '"fDecimation": (0x2894, "<f")', '"fDecimation": (0x2898, "<f")'),
    M("cine-description-offset", "granpiv/io/cine.py",
      '"Description": (0x63C, "<4096s")', '"Description": (0x640, "<4096s")'),
    M("cine-setup-length-offset", "granpiv/io/cine.py",
      "SETUP_LENGTH_OFFSET = 0x8E", "SETUP_LENGTH_OFFSET = 0x90"),
    M("cine-header-first-image-vs-count", "granpiv/io/cine.py",
      "            self.first_image_number,\n            self.image_count,\n",
      "            self.image_count,\n            self.first_image_number,\n"),
    M("cine-time64-halves", "granpiv/io/cine.py",
      "stamps = (raw[:, 1] << 32) | raw[:, 0]", "stamps = (raw[:, 0] << 32) | raw[:, 1]"),
    M("cine-times-ignore-first-image", "granpiv/io/cine.py",
      "t0 = hd.first_image_number / fps", "t0 = 0.0"),
    M("cine-no-decimation", "granpiv/io/cine.py", "fps /= self.decimation", "fps /= 1.0"),
    M("cine-shutterns-units", "granpiv/io/cine.py",
      'exposure = s["ShutterNs"] * 1e-9', 'exposure = s["ShutterNs"] * 1e-6'),
    M("cine-pointer-width", "granpiv/io/cine.py",
      "self.pointer_size = 4 if self.version == 0 else 8",
      "self.pointer_size = 8 if self.version == 0 else 4"),
    M("cine-trigger-halves", "granpiv/io/cine.py",
      "            trig_frac,\n            trig_sec,\n",
      "            trig_sec,\n            trig_frac,\n"),
    M("cine-exposure-units", "granpiv/io/cine.py",
      "self.exposures = ex.astype(np.float64) / TIME64_UNIT",
      "self.exposures = ex.astype(np.float64) / 1e9"),
    # ------------------------------------------------------------------ md/_kernels.py
    M("md-viscous-coefficient", "granpiv/md/_kernels.py",
      "fn = sh * (0.5 * h + A * 0.375 * xidot)", "fn = sh * (0.5 * h + A * 0.5 * xidot)"),
    M("md-hertz-coefficient", "granpiv/md/_kernels.py",
      "fn = sh * (0.5 * h + A * 0.375 * xidot)", "fn = sh * (0.55 * h + A * 0.375 * xidot)"),
    M("md-overlap-half", "granpiv/md/_kernels.py",
      "h = 1.0 - 0.5 * r  # ξ/2", "h = 1.0 - 0.45 * r  # ξ/2"),
    M("md-friction-coulomb", "granpiv/md/_kernels.py",
      "min(beta * abs(vt), mu * abs(fn))", "min(beta * abs(vt), 2.0 * mu * abs(fn))"),
    M("md-contact-lever", "granpiv/md/_kernels.py",
      "vt = dvy * nx - dvx * ny - 0.5 * r * (w[i] + w[j])",
      "vt = dvy * nx - dvx * ny - r * (w[i] + w[j])"),
    M("md-torque-lever", "granpiv/md/_kernels.py",
      "return fn * nx - ft * ny, fn * ny + ft * nx, -0.5 * r * ft, touch",
      "return fn * nx - ft * ny, fn * ny + ft * nx, -r * ft, touch"),
    M("md-inertia", "granpiv/md/_kernels.py", "INERTIA = 0.5  #", "INERTIA = 1.0  #"),
    M("md-wall-reflect", "granpiv/md/_kernels.py",
      "            px = 2.0 - px\n", "            px = 1.0 - px\n"),
    M("md-ramp-sign", "granpiv/md/_kernels.py",
      "            if xi < lo:\n                ax += ra",
      "            if xi < lo:\n                ax -= ra"),
    M("md-drift-half-kick", "granpiv/md/_kernels.py",
      "    pvx = vx + c * f[i, 0]\n", "    pvx = vx\n"),
    M("md-clip-ignored", "granpiv/md/_kernels.py",
      "        fn = max(fn, 0.0)\n", "        fn = fn\n"),
    # ------------------------------------------------------------------ pipeline
    M("pipe-pair-time-first-frame", "granpiv/pipeline.py",
      '"time": 0.5 * (t_a + t_b),', '"time": t_a,'),
    M("pipe-energy-raw-mass", "granpiv/pipeline.py",
      'arrays["E_T"] = translational_energy(arrays["weight"], arrays["u"], arrays["v"])',
      'arrays["E_T"] = translational_energy(arrays["mass"], arrays["u"], arrays["v"])'),
    M("pipe-velocity-uniform-dt", "granpiv/pipeline.py",
      "conv = (1.0 / (scale * dt))[:, None, None]",
      "conv = (1.0 / (scale * np.median(np.diff(times))))[None, None, None]"),
    M("pipe-no-resume", "granpiv/pipeline.py",
      "    done = writer.pairs_done\n    chunk", "    done = 0\n    chunk"),
    M("pipe-no-replay", "granpiv/pipeline.py",
      "    _replay_stored(writer, done, chunk, feed)\n", "    pass\n"),
    M("pipe-t0-frame-early", "granpiv/pipeline.py",
      "t0=float(times[contact.frame - first]),", "t0=float(times[contact.frame - first - 1]),"),
    M("pipe-y-in-px", "granpiv/pipeline.py",
      "writer.init_piv(fields[0].x / scale, fields[0].y / scale)",
      "writer.init_piv(fields[0].x / scale, fields[0].y)"),
    M("pipe-fps-frame-times", "granpiv/pipeline.py",
      "times = np.arange(n, dtype=np.float64) / float(fps)",
      "times = np.arange(n, dtype=np.float64) / float(fps) / 2.0"),
    # ------------------------------------------------------------------ analysis stages
    M("stage-context-pair-time-first-frame", "granpiv/analysis/stages/base.py",
      "return 0.5 * (self.times[:-1] + self.times[1:])", "return self.times[:-1]"),
    M("stage-e0-all-pre-contact-pairs", "granpiv/analysis/stages/energy.py",
      "plat = energy_plateau(t, E, n_pairs=ce.plateau_pairs)",
      "plat = energy_plateau(t, E, n_pairs=0)"),
    M("stage-norm-by-first-pair", "granpiv/analysis/stages/energy.py",
      "e_norm = E / plat.E0 if", "e_norm = E / E[0] if"),
    M("stage-v0-first-pairs", "granpiv/analysis/stages/geometry.py",
      "self.pre = np.flatnonzero(context.t < 0)[-context.settings.geometry.v0_pairs :]",
      "self.pre = np.flatnonzero(context.t < 0)[: context.settings.geometry.v0_pairs]"),
    M("stage-v0-signed", "granpiv/analysis/stages/geometry.py",
      "                    (w[sel] * np.abs(u[sel])).sum(),\n",
      "                    (w[sel] * u[sel]).sum(),\n"),
    M("stage-u-cm-unweighted", "granpiv/analysis/stages/geometry.py",
      "u_cm = float(sums[:, 1].sum() / sums[:, 0].sum())", "u_cm = float(mean_u.mean())"),
    M("stage-v0-com-lab", "granpiv/analysis/stages/geometry.py",
      "v0_com=float(np.sum(sums[:, 0] * np.abs(mean_u - u_cm)) / sums[:, 0].sum()),",
      "v0_com=float(np.sum(sums[:, 0] * np.abs(mean_u)) / sums[:, 0].sum()),"),
    M("stage-labels-no-margin", "granpiv/analysis/stages/geometry.py",
      "margin = ctx.settings.piv.window / 2\n", "margin = 0.0\n"),
    M("stage-jam-lab-frame", "granpiv/analysis/stages/jamming.py",
      "                u_cm=speeds.u_cm,\n            )",
      "                u_cm=0.0,\n            )"),
    M("stage-contact-not-moving", "granpiv/analysis/stages/jamming.py",
      "x_contact=self.x_c0 + speeds.u_cm * (time[i] - self.ctx.t0),", "x_contact=self.x_c0,"),
    M("stage-v0-lab", "granpiv/analysis/stages/jamming.py",
      "                v0=speeds.v0_com,\n", "                v0=speeds.v0,\n"),
    M("stage-jam-no-read-back", "granpiv/analysis/stages/jamming.py",
      "self.ctx.read_blocks(self.done, block.start,",
      "self.ctx.read_blocks(block.start, block.start,"),
    M("stage-t-jam-definition-swapped", "granpiv/analysis/stages/jamming.py",
      't_jam = t_jam_fr if cj.t_jam == "front" else t_jam_share',
      't_jam = t_jam_share if cj.t_jam == "front" else t_jam_fr'),
    M("stage-rear-edge-wrong-side", "granpiv/analysis/stages/jamming.py",
      "rear_left=float(geo.x_cm[left] - geo.a_cm[left]),",
      "rear_left=float(geo.x_cm[left] + geo.a_cm[left]),"),
    M("stage-shape-b-for-a", "granpiv/analysis/stages/jamming.py",
      '"a": geo.mass_weighted("a_cm"),', '"a": geo.mass_weighted("b_cm"),'),
    M("stage-hist-unweighted", "granpiv/analysis/stages/distributions.py",
      "hists[name], _ = velocity_histogram(vals, w, edges)",
      "hists[name], _ = velocity_histogram(vals, np.ones_like(w), edges)"),
    M("stage-hist-not-by-v0", "granpiv/analysis/stages/distributions.py",
      "vals = comp.astype(np.float64) / v0", "vals = comp.astype(np.float64)"),
    M("stage-contact-geometry-of-touching-frame", "granpiv/analysis/stages/contact.py",
      "k, gaps, prev.shape[0], prev_masks, step.where or prev_where,",
      "k, gaps, prev.shape[0], tracker.masks, step.where or prev_where,"),
    M("stage-contact-y-from-top", "granpiv/analysis/stages/contact.py",
      "xc, yc = where[1] + 0.5, h - where[0] - 0.5", "xc, yc = where[1] + 0.5, where[0] + 0.5"),
    M("stage-montage-ignores-first-frame", "granpiv/analysis/stages/montage.py",
      "ctx.source.read(ctx.first + k)", "ctx.source.read(k)"),
]
# fmt: on

#: mutant id -> why no test can tell it from the original (not run; out of the score)
EQUIVALENT: dict[str, str] = {}


def _run_tests(files: list[str], timeout: float, env: dict) -> tuple[str, float, str]:
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-m", "not slow"]
    cmd += [f for f in files if (REPO / f).exists()]
    t = time.perf_counter()
    try:
        r = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t, ""
    dt = time.perf_counter() - t
    tail = (r.stdout.strip().splitlines() or [""])[-1]
    if r.returncode == 0:
        return "survived", dt, tail
    if r.returncode == 1:
        return "killed", dt, tail
    return f"error(rc={r.returncode})", dt, tail  # collection error, usage error: still a kill


def tests_for(path: str) -> list[str]:
    best = max((k for k in TESTS if path.startswith(k)), key=len)
    return TESTS[best]


def _git_diff() -> str:
    return subprocess.run(
        ["git", "diff", "--", "granpiv"], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-k", default="", help="mutants whose id contains this (a,b: either)")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--timeout", type=float, default=300.0, help="per-mutant timeout, s")
    ap.add_argument("--json", default="", help="write the results to this file")
    ap.add_argument(
        "--numba-cache",
        default=str(Path(tempfile.gettempdir()) / "granpiv-mutate-numba"),
        help="numba's cache folder for the test runs (outside the worktree)",
    )
    ap.add_argument("--report", nargs="+", metavar="JSON", help="score of earlier --json runs")
    args = ap.parse_args(argv)
    if args.report:
        rows: dict[str, dict] = {}
        for f in args.report:
            for r in json.loads(Path(f).read_text()):
                rows[r["id"]] = r  # a later run of a mutant replaces an earlier one
        report(list(rows.values()))
        return 0
    keys = args.k.split(",")
    todo = [m for m in MUTANTS if any(k in m.id for k in keys)]
    ids = [m.id for m in MUTANTS]
    assert len(ids) == len(set(ids)), "duplicate mutant ids"
    for m in todo:
        text = (REPO / m.path).read_text()
        n = text.count(m.old)
        if n != 1:
            print(f"{m.id}: the snippet occurs {n} times in {m.path} (code changed?)")
            return 2
    if args.list:
        for m in todo:
            print(f"{m.id:36s} {m.path}  -> {', '.join(tests_for(m.path))}")
        return 0
    before = _git_diff()
    # a background job ignores SIGINT: stop on SIGTERM through the same restoring ``finally``
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    cache = Path(args.numba_cache)
    cache.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1", NUMBA_CACHE_DIR=str(cache))
    env.pop("NUMBA_DISABLE_JIT", None)
    results = []
    try:
        for m in todo:
            p = REPO / m.path
            original = p.read_bytes()
            st = p.stat()
            if m.id in EQUIVALENT:
                results.append({"id": m.id, "path": m.path, "status": "equivalent", "seconds": 0})
                print(f"{m.id:36s} equivalent: {EQUIVALENT[m.id]}", flush=True)
                continue
            try:
                p.write_bytes(original.replace(m.old.encode(), m.new.encode(), 1))
                status, dt, tail = _run_tests(tests_for(m.path), args.timeout, env)
            finally:
                p.write_bytes(original)
                os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns))
            results.append({"id": m.id, "path": m.path, "status": status, "seconds": dt})
            print(f"{m.id:36s} {status:10s} {dt:6.1f} s  {tail}", flush=True)
            if args.json:  # after every mutant: an interrupted run keeps what it found
                Path(args.json).write_text(json.dumps(results, indent=1))
    except BaseException:
        if _git_diff() != before:
            print("ERROR: granpiv/ differs from before the run: restore it with git!")
        raise
    if _git_diff() != before:
        print("ERROR: granpiv/ differs from before the run: restore it with git!")
        return 3
    report(results)
    return 0


def _module(path: str) -> str:
    """Short module name of a mutated file, for the score table."""
    p = path.removeprefix("granpiv/")
    if p.startswith("analysis/stages/"):
        return "analysis/stages"
    return p


def report(results: list[dict]) -> float:
    """Print the score per module and overall, and the survivors; returns the score (%)."""
    print()
    by_mod: dict[str, list] = {}
    for r in results:
        by_mod.setdefault(_module(r["path"]), []).append(r)
    total_k = total_n = 0
    for mod, rs in by_mod.items():
        run = [r for r in rs if r["status"] != "equivalent"]
        k = sum(r["status"] != "survived" for r in run)
        total_k += k
        total_n += len(run)
        print(f"{mod:20s} {k:3d} / {len(run):3d} killed  ({100 * k / max(len(run), 1):5.1f} %)")
    score = 100 * total_k / max(total_n, 1)
    print(f"{'all':20s} {total_k:3d} / {total_n:3d} killed  ({score:5.1f} %)")
    for r in results:
        if r["status"] == "survived":
            print(f"SURVIVED: {r['id']} ({r['path']})")
    for r in results:
        if r["status"] == "equivalent":
            print(f"EQUIVALENT: {r['id']}: {EQUIVALENT.get(r['id'], '')}")
    return score


if __name__ == "__main__":
    sys.exit(main())
