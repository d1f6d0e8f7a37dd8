"""End to end on the project's synthetic collision (sample_frames/: MD run, paper realism).

Truth is compared at what a frame pair can see: each particle's displacement between the two
frames over their interval, so E_T(truth) of a pair is 1/2 m |dx/dt|^2 summed over particles
(mass = disk area in px, as in PIV), t0 is the first frame where two disks of different
clusters overlap or touch, and t_jam the first time the jammed share of particles reaches
0.95, both measured exactly as the pipeline measures them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from granpiv.analysis.fits import power_law_fit
from granpiv.analysis.jamming import jammed_share, jamming_time

REPO = Path(__file__).resolve().parents[2]

SAMPLE = REPO / "sample_frames"
ENERGY_TOL = 0.05  # |E_T/E0 - truth| at every pair
T_JAM_TOL_FRAMES = 2
SIGMA_EXPONENT_TOL = 0.15
TOUCH_PX = 0.5  # disks of different clusters within this edge gap touch (truth side)


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    if not (SAMPLE / "truth.h5").exists():
        pytest.skip("sample_frames/ is absent")
    import h5py

    from granpiv.pipeline import analyze_video

    out = tmp_path_factory.mktemp("sample") / "result.h5"
    analyze_video(SAMPLE, out=out)
    with h5py.File(SAMPLE / "truth.h5", "r") as tr, h5py.File(out, "r") as r:
        truth = {k: tr[k][()] for k in ("positions_px", "time")}
        truth.update({k: tr.attrs[k] for k in ("radius_px", "px_per_cm", "mass_px")})
        res = {
            "t_pair": r["piv/time"][:],
            "e_norm": r["energy/E_T_norm"][:],
            "t0": float(r["energy"].attrs["t0"]),
            "t_jam": float(r["jamming"].attrs["t_jam"]),
            "exponent": float(r["jamming"].attrs["exponent"]),
            "fit_tau": tuple(r["jamming"].attrs["fit_tau"]),
            "u_left": r["piv/u"][0],
            "x": r["piv/x"][:],
            "v0": float(r["jamming"].attrs["v0"]),
        }
    return truth, res


def _truth_pairs(truth):
    pos, t = truth["positions_px"], truth["time"]
    n = pos.shape[1] // 2  # particles 0..n-1: left cluster (moving +x)
    vel = np.diff(pos, axis=0) / np.diff(t)[:, None, None] / truth["px_per_cm"]
    e = 0.5 * truth["mass_px"] * np.sum(vel**2, axis=(1, 2))
    gap = (
        np.array([np.min(np.linalg.norm(p[:n, None] - p[None, n:], axis=2)) for p in pos])
        - 2 * truth["radius_px"]
    )
    k0 = int(np.flatnonzero(gap <= TOUCH_PX)[0])
    dirs = np.r_[np.ones(n), -np.ones(pos.shape[1] - n)]
    v0 = np.mean(np.abs(vel[0, :, 0]))
    share = np.array([jammed_share(v[:, 0] * dirs, np.ones(dirs.size), v0, 0.5) for v in vel])
    return e, t[k0], share, 0.5 * (t[1:] + t[:-1])


def test_collision_instant_is_the_first_touching_frame(analysed):
    truth, res = analysed
    _, t0, _, _ = _truth_pairs(truth)
    assert res["t0"] == pytest.approx(t0, abs=1e-6)


def test_energy_ratio_follows_the_truth_at_every_pair(analysed):
    truth, res = analysed
    e, t0, _, _ = _truth_pairs(truth)
    pre = res["t_pair"] < t0
    e_truth = e / e[pre][-10:].mean()
    assert np.max(np.abs(res["e_norm"] - e_truth)) < ENERGY_TOL


def test_jamming_time_is_within_two_frames(analysed):
    truth, res = analysed
    _, t0, share, tm = _truth_pairs(truth)
    t_jam_truth = jamming_time(tm - t0, share, 0.95)
    dt = float(np.median(np.diff(truth["time"])))
    assert abs(res["t_jam"] - t_jam_truth) <= T_JAM_TOL_FRAMES * dt


def test_sigma_exponent_matches_the_truth(analysed):
    truth, res = analysed
    e, t0, share, tm = _truth_pairs(truth)
    t_jam = jamming_time(tm - t0, share, 0.95)
    pre = tm < t0
    sigma = 1 - e / e[pre][-10:].mean()
    fit = power_law_fit((tm - t0) / t_jam, sigma, x_range=res["fit_tau"])
    assert abs(res["exponent"] - fit.exponent) < SIGMA_EXPONENT_TOL


def test_units_and_signs_round_trip(analysed):
    """The left cluster moves right at ~v0 = 50 cm/s (truth), in cm/s with x to the right."""
    truth, res = analysed
    u, x = res["u_left"], res["x"]
    left = np.isfinite(u) & (x[None, :] < x.mean() - 3.0)
    assert np.nanmedian(u[left]) == pytest.approx(50.0, rel=0.03)
    assert res["v0"] == pytest.approx(50.0, rel=0.05)
