"""E_T from video PIV against the truth on a rendered MD collision (issue 5's accuracy point).

The MD trajectory behind sample_frames/ (sample_frames/truth.h5: positions and angles per frame)
is rendered in memory with the ``ideal`` preset and with the full ``paper`` realism
*including* its sensor noise (sample_frames/ itself omits the noise), and run through
:func:`granpiv.piv.piv_video` with the default PIV_SCHEMA settings (16 px windows, 8 px grid).
E_T(PIV) of each pair is compared with the truth's ``1/2 m |dx/dt|^2`` over the particles.

Issue 5: within 5 % before contact, within 15 % after it (``ideal``), 25 % (``paper``).

What "before" and "after contact" mean here (docs/architecture.md, "accuracy on synthetic
collisions"):

* the contact frame k0 is the first frame in which two disks of different clusters touch
  (edge gap <= 0.5 px, as in tests/analysis/test_synthetic_collision.py);
* *before contact*: every pair whose two frames both precede k0 (pairs 0 .. k0 - 2);
* *after contact*: every pair from the one that ends on k0 (the contact happens inside it) while
  the collision is in progress, i.e. up to the pair before E_T(truth) first falls below
  ``END_FRACTION`` = 2 % of E0.  For sample_frames/ that is pairs 6-35 (30 pairs), t - t0 up
  to 0.285 s, ~2.7 t_jam (truth t_jam = 0.106 s).  Below a few per cent of E0 the clusters
  are jammed and the remaining energy is a few rattling particles (one particle at v0 carries
  E0 / 110 = 0.9 % of E0 here), so a relative error measures single particles, not the
  method.  (The bounds do hold to the video's last pair too, at E_T = 0.009 E0: see the docs.)

The paper preset is run with the sample's render seed and with another one (other particle
brightnesses, transparencies and outlines, other plate and noise).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from granpiv.io import ArrayFrames
from granpiv.synth.truth import pair_truth
from granpiv.synth.truth import read_collision_truth as read_truth

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "sample_frames"
RENDER_SEED = 2026  # scripts/make_sample_frames.py: the sample's particles and plate
OTHER_SEED = 3  # other particles (brightness, transparency, outlines) and plate: the worst of 1-3
BEFORE_TOL = 0.05  # |E_T(PIV) / E_T(truth) - 1| before contact (both presets)
AFTER_TOL = {"ideal": 0.15, "paper": 0.25}  # ... after contact
END_FRACTION = 0.02  # "after contact" ends when E_T(truth) first falls below this x E0
SAMPLE_MATCH_COUNTS = 1  # max |rendered - sample_frames PNG| in 8-bit counts


@pytest.fixture(scope="module")
def truth():
    if not (SAMPLE / "truth.h5").exists():
        pytest.skip("sample_frames/truth.h5 is absent")
    return read_truth(SAMPLE / "truth.h5")


@pytest.fixture(scope="module")
def pairs(truth):
    return pair_truth(truth)


def _render(truth, realism, frames=None, seed=RENDER_SEED):
    from granpiv.synth import Camera, Renderer

    camera = Camera(**truth["camera"])
    pos, ang = truth["positions_px"], truth["angle"]
    ks = range(len(pos)) if frames is None else frames
    rd = Renderer(camera.shape, truth["radius_px"], pos.shape[1], realism, seed=seed)
    return np.stack([camera.to_counts(rd.render(pos[k], ang[k], frame_index=k)) for k in ks])


@pytest.fixture(
    scope="module",
    params=[("ideal", RENDER_SEED), ("paper", RENDER_SEED), ("paper", OTHER_SEED)],
    ids=["ideal", "paper", f"paper-seed{OTHER_SEED}"],
)
def ratio(request, truth, pairs):
    """(preset, E_T(PIV) / E_T(truth) per pair), PIV with the PIV_SCHEMA defaults."""
    from granpiv.piv import piv_video
    from granpiv.piv.energy import translational_energy

    preset, seed = request.param
    frames = _render(truth, preset, seed=seed)
    run = piv_video(ArrayFrames(frames, times=truth["time"]), {"pipeline": {"jobs": 1}})
    ppc = truth["px_per_cm"]
    e_piv = translational_energy(run.weight, run.u / ppc, run.v / ppc)
    return preset, e_piv / pairs.energy


def _windows(pairs):
    n = pairs.energy.size
    k0 = pairs.contact_frame
    before = np.arange(n) < k0 - 1
    below = np.flatnonzero((np.arange(n) >= k0 - 1) & (pairs.e_norm < END_FRACTION))
    end = below[0] if below.size else n
    after = (np.arange(n) >= k0 - 1) & (np.arange(n) < end)
    return before, after


def test_in_memory_rendering_is_the_sample_without_its_noise(truth):
    """The rendered video is sample_frames/ (same trajectory, particles and plate)."""
    from granpiv.io import open_frames
    from granpiv.synth.realism import PAPER

    ks = [0, 30, 79]
    mine = _render(truth, PAPER.replace(noise=0.0, shot_noise=0.0), ks).astype(np.int16)
    with open_frames(SAMPLE) as src:
        theirs = np.stack([src.read(k) for k in ks]).astype(np.int16)
    assert np.max(np.abs(mine - theirs)) <= SAMPLE_MATCH_COUNTS


def test_the_windows_cover_a_plateau_and_the_collision(pairs):
    """Before contact E_T(truth) is the plateau E0; after it, it falls through Sigma = 0.5."""
    before, after = _windows(pairs)
    assert before.sum() >= 5 and after.sum() >= 20
    e_pre = pairs.energy[before]
    assert np.ptp(e_pre) < 1e-3 * e_pre.mean()  # rigid translation: a flat plateau
    assert pairs.e_norm[after].min() < 0.1 < 0.5 < pairs.e_norm[after].max()
    # the window ends well after the jamming front has swept the clusters
    t_end = pairs.t_mid[after][-1] - pairs.t0
    assert t_end > 2 * pairs.t_jam


def test_energy_before_contact_within_5_percent(ratio, pairs):
    preset, r = ratio
    before, _ = _windows(pairs)
    err = np.abs(r[before] - 1)
    assert err.max() < BEFORE_TOL, f"{preset}: E_T(PIV)/E_T(truth) = {np.round(r[before], 3)}"


def test_energy_after_contact_within_the_presets_bound(ratio, pairs):
    preset, r = ratio
    _, after = _windows(pairs)
    err = np.abs(r[after] - 1)
    assert err.max() < AFTER_TOL[preset], (
        f"{preset}: worst E_T(PIV)/E_T(truth) = {r[after][np.argmax(err)]:.3f} at pair "
        f"{np.flatnonzero(after)[np.argmax(err)]}"
    )
