"""Issue 6's accuracy criteria on a second synthetic collision (not sample_frames/).

A collision that differs from the sample in every knob: two *elliptical* clusters elongated
along the motion (b/a = 0.6) of 60 disks each (sample: 55, circles), area fraction 0.70 (0.75),
lattice disorder 0.5 (0.3), meeting at +-25 cm/s (+-50), MD seed 12 (7), rendered with the
``ideal`` preset (sample: ``paper`` without noise) at the paper's scale and frame rate
(12.5 px/cm, 100 fps) into an HDF5 frame stack of 60 frames of 640 x 200 px, analysed by
:func:`granpiv.pipeline.analyze_video` with the default configuration.  The slower, longer
clusters make t_jam ~ 21 frames, so the Sigma(tau) fit over [0.2, 0.8] has 13 points (the
sample has 6).

Issue 6: E_T/E0 within 0.05 (absolute) of the truth at every frame pair, t_jam within 2 frames
of the truth's, the Sigma exponent within 0.15 of the truth's.  Truth conventions as in
tests/analysis/test_synthetic_collision.py (see granpiv.synth.truth).

t0 and the Sigma exponent: at t_jam ~ 20 frames a one-frame shift of t0 moves the exponent over
tau in [0.2, 0.8] by 0.15-0.2 (docs/architecture.md, "accuracy on synthetic collisions").  t0
is a frame: the truth's is the first frame with an edge gap <= 0.5 px, the pipeline's the first
with at most ``[contact] touch_px`` = 0.5 px of black between white pixels (none).
The main collision is built so that the contact frame is unambiguous (the gap is >= 2 px in the
frame before it and ~0 in it).  ``test_sigma_exponent_when_the_gap_before_contact_is_sub_2px``
runs the same collision 0.3 sigma closer, where the frame before contact has a 1.6 px gap: with
the old default ``touch_px = 1`` the pipeline called contact one frame early there and the
exponent was off by 0.18.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from granpiv.analysis.fits import power_law_fit
from granpiv.synth.truth import pair_truth
from granpiv.synth.truth import read_collision_truth as read_truth

ENERGY_TOL = 0.05  # |E_T/E0 - truth| at every pair
T_JAM_TOL_FRAMES = 2
SIGMA_EXPONENT_TOL = 0.15
MIN_FIT_POINTS = 10  # the Sigma fit must be resolved for the comparison to mean anything
CLEAR_GAP_PX = 2.0  # edge gap in the frame before contact: the contact frame is unambiguous

SPEC = {
    "n_per_cluster": 60,
    "phi0": 0.70,
    "aspect": 0.6,  # b/a of the ellipses
    "disorder": 0.5,
    "v0_cm_s": 25.0,
    "gap_sigma": 5.3,  # edge gap at t = 0 (first contact at frame ~10)
    "box_sigma": (64.0, 20.0),
    "n_frames": 60,
    "md_seed": 12,
    "render_seed": 5,
}
MARGINAL = {**SPEC, "gap_sigma": 5.0}  # 1.6 px gap in the frame before contact


def _build(spec: dict, folder: Path) -> tuple[Path, Path]:
    from granpiv.md import Box, ContactModel, Units, simulate
    from granpiv.md.clusters import two_cluster_collision
    from granpiv.synth import Camera, make_video

    units = Units()  # sigma = 0.8 cm (the disk radius), c = 3e5 cm/s
    w, h = spec["box_sigma"]
    state = two_cluster_collision(
        spec["n_per_cluster"],
        spec["phi0"],
        float(units.velocity_from_cm_per_s(spec["v0_cm_s"])),
        gap=spec["gap_sigma"],
        shape="ellipse",
        aspect=spec["aspect"],
        disorder=spec["disorder"],
        rng=np.random.default_rng(spec["md_seed"]),
        center=(w / 2, h / 2),
    )
    px_per_sigma = units.sigma_cm * 12.5
    camera = Camera.centered_on(
        w, h, width=round(w * px_per_sigma), height=round(h * px_per_sigma), px_per_cm=12.5
    )
    times = camera.md_snapshot_times(spec["n_frames"], units)
    traj = simulate(
        state, box=Box(w, h), model=ContactModel(), t_end=float(times[-1]),
        snapshot_times=times, threads=1,
    )  # fmt: skip
    video, truth = folder / "video.h5", folder / "truth.h5"
    make_video(
        traj, camera, video, realism="ideal", truth_path=truth, units=units,
        seed=spec["render_seed"],
    )  # fmt: skip
    return video, truth


def _analyse(spec: dict, folder: Path) -> tuple[dict, dict]:
    import h5py

    from granpiv.pipeline import analyze_video

    video, truth_path = _build(spec, folder)
    out = folder / "result.h5"
    analyze_video(video, out=out)
    with h5py.File(out, "r") as r:
        jam = r["jamming"].attrs
        res = {
            "e_norm": r["energy/E_T_norm"][:],
            "t0": float(r["energy"].attrs["t0"]),
            "t_jam": float(jam["t_jam"]),
            "exponent": float(jam["exponent"]),
            "exponent_ci": tuple(jam["exponent_ci"]),
            "exponent_n": int(jam["exponent_n"]),
            "fit_tau": tuple(jam["fit_tau"]),
        }
    return read_truth(truth_path), res


@pytest.fixture(scope="module")
def second(tmp_path_factory):
    truth, res = _analyse(SPEC, tmp_path_factory.mktemp("second"))
    return truth, pair_truth(truth), res


def _truth_exponent(pt, fit_tau):
    sigma = 1.0 - pt.e_norm
    return power_law_fit((pt.t_mid - pt.t0) / pt.t_jam, sigma, x_range=fit_tau)


def _edge_gaps(truth) -> np.ndarray:
    pos = truth["positions_px"]
    n = pos.shape[1] // 2
    d = [np.min(np.linalg.norm(p[:n, None] - p[None, n:], axis=2)) for p in pos]
    return np.asarray(d) - 2 * float(truth["radius_px"])


def test_contact_frame_is_unambiguous_and_found(second):
    truth, pt, res = second
    gaps = _edge_gaps(truth)
    k0 = pt.contact_frame
    assert gaps[k0 - 1] >= CLEAR_GAP_PX and gaps[k0] <= 0.1
    assert k0 >= 10  # a pre-contact plateau of 10 pairs for E0
    assert res["t0"] == pytest.approx(pt.t0, abs=1e-6)


def test_energy_ratio_follows_the_truth_at_every_pair(second):
    _, pt, res = second
    err = np.abs(res["e_norm"] - pt.e_norm)
    assert err.max() < ENERGY_TOL, f"worst |E_T/E0 - truth| {err.max():.3f} at pair {err.argmax()}"


def test_jamming_time_is_within_two_frames(second):
    _, pt, res = second
    assert pt.t_jam > 15 * pt.dt  # the front takes many frames to sweep these clusters
    assert abs(res["t_jam"] - pt.t_jam) <= T_JAM_TOL_FRAMES * pt.dt


def test_sigma_exponent_matches_the_truth(second):
    _, pt, res = second
    fit = _truth_exponent(pt, res["fit_tau"])
    assert fit.n >= MIN_FIT_POINTS and res["exponent_n"] >= MIN_FIT_POINTS
    assert abs(res["exponent"] - fit.exponent) < SIGMA_EXPONENT_TOL, (
        f"Sigma exponent {res['exponent']:.3f} vs truth {fit.exponent:.3f}"
    )


def test_sigma_exponent_when_the_gap_before_contact_is_sub_2px(tmp_path_factory):
    truth, res = _analyse(MARGINAL, tmp_path_factory.mktemp("marginal"))
    pt = pair_truth(truth)
    assert 0.5 < _edge_gaps(truth)[pt.contact_frame - 1] < CLEAR_GAP_PX  # the premise
    # the cause first (t0 a frame early, whatever PIV does), then the criterion
    assert res["t0"] == pytest.approx(pt.t0, abs=1e-6)
    fit = _truth_exponent(pt, res["fit_tau"])
    assert abs(res["exponent"] - fit.exponent) < SIGMA_EXPONENT_TOL
