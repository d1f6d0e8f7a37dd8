"""The conventions every result rests on, pinned through analyze_video and its result file.

Pair time = midpoint of its two frames' times (DESIGN section 2); velocities from each pair's own
time step; E_T in absolute units (white px cm^2/s^2) against a hand count of white pixels; E0
from the *last* ``plateau_pairs`` pre-contact pairs; v0 from the last pre-contact pairs; jamming
measured in the centre-of-mass frame.  The fixtures are the kinematic toy (tests/helpers/toy.py:
exact positions, integer-pixel shifts before contact) on a clock whose first pre-contact
intervals are twice as long, so that the first and the last pre-contact pairs differ, and the
toy seen by a camera moving at a constant speed (a Galilean boost).
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from granpiv.pipeline import analyze_video, load_config
from tests.helpers.toy import ArraySource, make_toy

#: PIV speed accuracy on the toy's pre-contact translation (as tests/analysis/test_pipeline.py)
SPEED_TOL = 0.03
#: E_T is quadratic in the speed: twice the relative speed tolerance
ENERGY_TOL = 2 * SPEED_TOL
#: fixed binarization level between the toy's background (20) and particle (220) grey levels,
#: off the integers so that "> level" and ">= level" agree
LEVEL = 120.5
#: the first SLOW_INTERVALS frame intervals last SLOW_FACTOR times the others
SLOW_INTERVALS = 4
SLOW_FACTOR = 2.0
#: fewer than the toy's 8 pre-contact pairs, and fewer than those at the normal speed
PLATEAU_PAIRS = 3
#: t_jam against the toy's truth: below half a frame, so that pair times shifted by half a
#: frame (a pair stamped with its first frame's time) cannot pass.  Measured error on this toy:
#: -0.20 to -0.21 frames for seeds 1, 2, 3 and 7 (the front is found where a window's mass
#: is half jammed, slightly before the last particle stops).
T_JAM_TOL_FRAMES = 0.45
#: a camera moving left at BOOST_PX px per frame sees everything moving right at that speed
BOOST_PX = 3
#: jammed share of the boosted against the unboosted run: the scene moves against the window
#: grid, so windows straddling a particle's edge change; about one window column of mass
SHARE_TOL = 0.1
#: t_jam of the boosted against the unboosted run: a tenth of a frame
T_JAM_BOOST_TOL_FRAMES = 0.1


@pytest.fixture(scope="module")
def toy():
    return make_toy(cols=8, front_speed=60.0, n_frames=36, vy_all=8.0)


def _config(**over):
    base = {
        "pipeline": {"chunk_pairs": 5},
        "binarize": {"method": "fixed", "threshold": LEVEL},
        "energy": {"plateau_pairs": PLATEAU_PAIRS},
    }
    base.update(over)
    cfg, _ = load_config(overrides=base)
    return cfg


def _slow_clock(times):
    dt = np.diff(times)
    dt[:SLOW_INTERVALS] *= SLOW_FACTOR
    return np.r_[times[0], times[0] + np.cumsum(dt)]


@pytest.fixture(scope="module")
def uneven(toy, tmp_path_factory):
    """The toy on a clock whose first intervals are twice as long: (times, result path, summary)."""
    times = _slow_clock(toy.times)
    out = tmp_path_factory.mktemp("uneven") / "uneven.h5"
    src = ArraySource(toy.frames, times, {"px_per_cm": toy.px_per_cm})
    summary = analyze_video(src, out=out, config=_config())
    return times, out, summary


def _read(path, *names):
    with h5py.File(path) as f:
        return [f[n][()] for n in names]


def test_pair_time_is_the_midpoint_of_its_two_frames_times(toy, uneven):
    times, out, summary = uneven
    t_piv, t_energy = _read(out, "piv/time", "energy/time")
    np.testing.assert_allclose(t_piv, 0.5 * (times[:-1] + times[1:]), rtol=0, atol=1e-12)
    # t0 is the contact frame's time on the video clock, /energy/time is measured from it
    assert summary["t0"] == pytest.approx(times[toy.contact_frame], abs=1e-12)
    np.testing.assert_allclose(t_energy, t_piv - times[toy.contact_frame], rtol=0, atol=1e-12)


def test_t_jam_sees_a_half_frame_shift_of_the_pair_times(toy, tmp_path):
    """On the toy's uniform clock t_jam is within less than half a frame of the truth."""
    src = ArraySource(toy.frames, toy.times, {"px_per_cm": toy.px_per_cm})
    summary = analyze_video(src, out=tmp_path / "plain.h5", config=_config())
    dt = toy.times[1] - toy.times[0]
    truth = toy.t_contact + toy.t_jam - summary["t0"]
    assert abs(summary["t_jam"] - truth) < T_JAM_TOL_FRAMES * dt


def _cluster_speeds(u, v):
    """Median |u| and median v over the windows with a vector, per pair."""
    ok = np.isfinite(u)
    return (
        np.array([np.median(np.abs(u[k][ok[k]])) for k in range(u.shape[0])]),
        np.array([np.median(v[k][ok[k]]) for k in range(u.shape[0])]),
    )


def _pre_contact_pairs(toy):
    """Pairs whose both frames come before the contact frame's previous one (pure translation)."""
    return np.arange(toy.contact_frame - 1)


def test_velocities_use_each_pairs_own_time_step(toy, uneven):
    times, out, _ = uneven
    u, v = _read(out, "piv/u", "piv/v")
    k = _pre_contact_pairs(toy)
    su, sv = _cluster_speeds(u[k], v[k])
    # the toy moves 5 px right (40 cm/s) and 1 px up (8 cm/s) per toy frame interval
    slow = k < SLOW_INTERVALS
    np.testing.assert_allclose(su[slow], 40.0 / SLOW_FACTOR, rtol=SPEED_TOL)
    np.testing.assert_allclose(su[~slow], 40.0, rtol=SPEED_TOL)
    np.testing.assert_allclose(sv[slow], 8.0 / SLOW_FACTOR, rtol=SPEED_TOL)
    np.testing.assert_allclose(sv[~slow], 8.0, rtol=SPEED_TOL)


def test_E_T_is_in_white_pixels_times_cm2_per_s2_by_hand(toy, uneven):
    """Before contact every white pixel moves at the toy's (±40, 8) cm/s (over the pair's dt)."""
    times, out, _ = uneven
    (E,) = _read(out, "energy/E_T")
    for k in _pre_contact_pairs(toy):
        white = int(np.count_nonzero(toy.frames[k] > LEVEL))  # DESIGN §2: mass = count of 1s
        scale = 1.0 / SLOW_FACTOR if k < SLOW_INTERVALS else 1.0
        speed2 = (40.0**2 + 8.0**2) * scale**2  # (cm/s)^2
        assert E[k] == pytest.approx(0.5 * white * speed2, rel=ENERGY_TOL), k


def test_E0_is_the_mean_of_the_last_plateau_pairs_before_contact(toy, uneven):
    _, out, summary = uneven
    t, E, E_norm = _read(out, "energy/time", "energy/E_T", "energy/E_T_norm")
    with h5py.File(out) as f:
        attrs = dict(f["energy"].attrs)
    pre = E[t < 0]
    assert pre.size > PLATEAU_PAIRS + SLOW_INTERVALS  # the fixture can tell first from last
    want = pre[-PLATEAU_PAIRS:].mean()
    assert attrs["E0"] == pytest.approx(want, rel=1e-12) and attrs["E0_pairs"] == PLATEAU_PAIRS
    assert summary["E0"] == pytest.approx(want, rel=1e-12)
    assert abs(pre.mean() - want) > 0.3 * want  # all pre-contact pairs would give another E0
    np.testing.assert_allclose(E_norm, E / want, rtol=1e-12)


def test_v0_comes_from_the_last_pre_contact_pairs(uneven):
    _, _, summary = uneven
    # the last pre-contact pairs move at 40 cm/s, the first (slow clock) ones at 20 cm/s
    assert summary["v0_cm_s"] == pytest.approx(40.0, rel=SPEED_TOL)


def _boosted(frames, px_per_frame):
    """The frames seen by a camera moving left: frame i shifted right by i * px_per_frame."""
    out = np.full_like(frames, frames[0, 0, 0])
    w = frames.shape[2]
    for i, f in enumerate(frames):
        s = i * px_per_frame
        out[i][:, s:] = f[:, : w - s]
    return out


@pytest.mark.parametrize("direction", [1, -1], ids=["right", "left"])
def test_jamming_is_measured_in_the_centre_of_mass_frame(toy, tmp_path, direction):
    """A Galilean boost of BOOST_PX px/frame (24 cm/s, more than half of v0 = 40 cm/s, so a
    lab-frame test would call the moving cluster jammed or the stopped one moving) leaves the
    jammed share and t_jam as they were."""
    cfg = _config()
    src = ArraySource(toy.frames, toy.times, {"px_per_cm": toy.px_per_cm})
    plain = analyze_video(src, out=tmp_path / "plain.h5", config=cfg)
    frames = _boosted(toy.frames[:, :, ::direction], BOOST_PX)[:, :, ::direction]
    bg = frames[0, 0, 0]
    assert np.all(frames[:, :, 0] == bg) and np.all(frames[:, :, -1] == bg)  # all in view
    src = ArraySource(frames, toy.times, {"px_per_cm": toy.px_per_cm})
    boosted = analyze_video(src, out=tmp_path / "boosted.h5", config=cfg)
    (u,) = _read(tmp_path / "boosted.h5", "piv/u")
    (s0,) = _read(tmp_path / "plain.h5", "jamming/jammed_share")
    (s1,) = _read(tmp_path / "boosted.h5", "jamming/jammed_share")
    u_cm = BOOST_PX * 100.0 / toy.px_per_cm * direction  # cm/s (100 frames/s)
    assert np.nanmedian(u[-1]) == pytest.approx(u_cm, rel=SPEED_TOL)  # all stopped: moves at u_cm
    dt = toy.times[1] - toy.times[0]
    assert abs(boosted["t_jam"] - plain["t_jam"]) < T_JAM_BOOST_TOL_FRAMES * dt
    assert np.nanmax(np.abs(s1 - s0)) < SHARE_TOL


#: a frame rate given to analyze_video replaces the frames' own times: twice the toy's 100 /s
FPS_GIVEN = 200.0


def test_a_given_frame_rate_sets_the_frame_times_and_the_speeds(toy, tmp_path):
    """t = index / fps (DESIGN section 2): the toy played at twice its rate moves twice as
    fast, and its pairs sit at the midpoints (i + 1/2) / fps."""
    src = ArraySource(toy.frames, toy.times, {"px_per_cm": toy.px_per_cm})
    out = tmp_path / "fps.h5"
    summary = analyze_video(src, out=out, config=_config(), fps=FPS_GIVEN)
    t_frames, t_piv = _read(out, "frames/time", "piv/time")
    n = len(toy.frames)
    np.testing.assert_allclose(t_frames, np.arange(n) / FPS_GIVEN, rtol=0, atol=1e-12)
    np.testing.assert_allclose(t_piv, (np.arange(n - 1) + 0.5) / FPS_GIVEN, rtol=0, atol=1e-12)
    assert summary["v0_cm_s"] == pytest.approx(40.0 * FPS_GIVEN / 100.0, rel=SPEED_TOL)
