"""Synthetic video from real granpiv.md output, and the bundled sample_frames/."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

from granpiv.image import binarize, white_mass
from granpiv.io import open_frames
from granpiv.io.truth import read_truth
from granpiv.synth import Camera, make_video
from tests.helpers.synth import UNITS

ENERGY_RTOL = 1e-12  # the truth's energies are the engine's times m_px c²: rounding only
MASS_REL_TOL = 0.03  # issue 4
SAMPLE_MAX_BYTES = 5_000_000  # issue 4: sample_frames/ under 5 MB in all
REPO_SAMPLE = __import__("pathlib").Path(__file__).resolve().parents[2] / "sample_frames"


def test_truth_energy_equals_the_md_engines(tmp_path):
    import granpiv.md as md

    units = md.Units()
    v0 = float(units.velocity_from_cm_per_s(50.0))
    # two disks meeting off-centre: they bounce and spin (friction), so E_R is not zero
    state = md.State([[8.0, 10.0], [12.5, 10.6]], [[v0, 0.0], [-v0, 0.0]])
    cam = Camera.centered_on(20.0, 20.0, width=200, height=200)
    times = cam.md_snapshot_times(6, units)
    traj = md.simulate(
        state, box=md.Box(20.0, 20.0), t_end=float(times[-1]), snapshot_times=times, threads=1
    )
    assert traj.E_R[-1] > 0
    make_video(traj, cam, tmp_path / "v.h5", truth_path=tmp_path / "t.h5", units=units)
    tr = read_truth(tmp_path / "t.h5")
    m_px = math.pi * cam.radius_px**2
    scale = m_px * units.c_cm_per_s**2
    np.testing.assert_allclose(tr["E_T"], traj.E_T * scale, rtol=ENERGY_RTOL)
    np.testing.assert_allclose(tr["E_R"], traj.E_R * scale, rtol=ENERGY_RTOL)
    np.testing.assert_allclose(tr["time"], np.arange(6) / cam.fps, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(tr["positions_px"], cam.to_px(traj.positions), rtol=1e-12)


def _sample():
    if not (REPO_SAMPLE / "truth.h5").is_file():
        pytest.skip("sample_frames/ is absent (scripts/make_sample_frames.sh makes it)")
    return REPO_SAMPLE


def test_sample_frames_are_complete_small_and_match_their_checksums():
    s = _sample()
    total = sum(p.stat().st_size for p in s.iterdir() if p.is_file())
    assert total < SAMPLE_MAX_BYTES
    sums = dict(reversed(line.split()) for line in (s / "SHA256SUMS").read_text().splitlines())
    assert len(sums) == len(list(s.glob("frame_*.png"))) + 1
    for name, digest in sums.items():
        assert hashlib.sha256((s / name).read_bytes()).hexdigest() == digest, name


def test_sample_frames_agree_with_their_truth():
    s = _sample()
    tr = read_truth(s / "truth.h5")
    a = tr["attrs"]
    with open_frames(s) as src:
        assert len(src) == len(tr["time"]) >= 60
        assert src.meta["px_per_cm"] == a["px_per_cm"] == 12.5
        np.testing.assert_allclose(src.times, tr["time"], atol=1e-12)
        frames = [src.read(k) for k in (0, len(src) // 2, len(src) - 1)]
    # the truth's energies are the engine's, in px-area mass units
    np.testing.assert_allclose(
        tr["E_T"], a["E_T_md"] * a["mass_px"] * a["c_cm_per_s"] ** 2, rtol=ENERGY_RTOL
    )
    n = a["n_particles"]
    assert 100 <= n <= 120  # two clusters of 50-60
    # the binarized white mass is the particles' area, before, during and after the collision
    for f in frames:
        mask = binarize(f, "otsu", fill_holes=False)
        assert abs(white_mass(mask) / (n * a["mass_px"]) - 1) < MASS_REL_TOL
    # it is a collision: the clusters approach at ±v0, then lose most of their energy
    v = tr["velocities"]
    assert np.mean(v[0, : n // 2, 0]) == pytest.approx(a["v0_cm_per_s"], rel=1e-6)
    assert tr["E_T"][-1] < 0.1 * tr["E_T"][0]


@pytest.mark.slow
def test_make_sample_frames_reproduces_the_bundled_frames_exactly():
    import subprocess
    import sys

    s = _sample()
    out = subprocess.run(
        [sys.executable, str(s.parent / "scripts" / "make_sample_frames.py"), "--check", "-q"],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_simulate_video_streams_the_same_video_as_make_video(tmp_path):
    import granpiv.md as md
    from granpiv.io.truth import FrameStackSource
    from granpiv.synth import simulate_video

    units = md.Units()
    v0 = float(units.velocity_from_cm_per_s(50.0))
    state = md.State([[8.0, 10.0], [12.5, 10.6], [10.0, 14.0]], [[v0, 0], [-v0, 0], [0, -v0]])
    cam = Camera.centered_on(20.0, 20.0, width=200, height=200)
    box = md.Box(20.0, 20.0)
    times = cam.md_snapshot_times(7, units)
    traj = md.simulate(state, box=box, t_end=float(times[-1]), snapshot_times=times, threads=1)
    make_video(traj, cam, tmp_path / "a.h5", realism="paper", truth_path=tmp_path / "a.t.h5",
               units=units, seed=3)  # fmt: skip
    res, streamed = simulate_video(state, cam, tmp_path / "b.h5", 7, box=box, units=units,
                                   realism="paper", truth_path=tmp_path / "b.t.h5", seed=3,
                                   chunk=3, threads=1)  # fmt: skip
    assert res.n_frames == 7 and streamed.positions.shape[0] == 0  # nothing kept in memory
    with FrameStackSource(tmp_path / "a.h5") as a, FrameStackSource(tmp_path / "b.h5") as b:
        assert np.array_equal(a.read_range(0, 7), b.read_range(0, 7))
    ta, tb = read_truth(tmp_path / "a.t.h5"), read_truth(tmp_path / "b.t.h5")
    for name in ("positions_px", "velocities", "omega", "angle", "E_T", "E_R"):
        np.testing.assert_array_equal(ta[name], tb[name])


def test_camera_from_config_checks_keys_and_centres_the_box():
    from granpiv.errors import ConfigError
    from granpiv.synth import camera_from_config

    cam = camera_from_config({"width": 400, "height": 300}, box_size=(40.0, 30.0))
    assert cam.origin_px == pytest.approx((0.0, 0.0)) and cam.radius_px == pytest.approx(10.0)
    cam = camera_from_config({"origin_px": [5, 7]}, units=UNITS)
    assert cam.origin_px == (5.0, 7.0)
    with pytest.raises(ConfigError, match="px_per_cm"):
        camera_from_config({"px_per_cn": 10})
    with pytest.raises(ConfigError):
        camera_from_config({"bit_depth": 4})
