"""Measuring a video's look: rendered frames with known realism are measured back (issue 15)."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.md.clusters import cluster
from granpiv.synth.look import measure_look, realism_from_look
from granpiv.synth.realism import PAPER, get_realism
from granpiv.synth.render import Renderer

# the acceptance bounds for the measurement itself
RADIUS_REL = 0.03
BACKGROUND_COUNTS = 2  # grey levels of an 8-bit camera
NOISE_REL = 0.25
BRIGHTNESS_REL = 0.05
SPREAD_REL = 0.30
BLUR_PX = 0.5
SPREAD_ABS = 0.02  # where the truth's spread is 0 (ideal frames), a relative bound means nothing

SETTINGS = {
    "ideal": get_realism("ideal"),
    "paper": PAPER,
    "noisy_dim": PAPER.replace(
        brightness=0.45,
        brightness_spread=0.2,
        noise=0.04,
        blur=1.2,
        background=0.15,
        background_variation=0.2,
        transparent_fraction=0.0,
    ),  # fmt: skip
}


def _scene(radius_px: float, seed: int, shape=(420, 640)):
    """Two dense touching-disk clusters (phi 0.85) and a sparse gas, centres in px (y up)."""
    rng = np.random.default_rng(seed)
    h, w = shape
    a = cluster(45, 0.85, disorder=0.02, rng=rng) * radius_px + [w * 0.3, h * 0.5]
    b = cluster(45, 0.85, disorder=0.02, rng=rng) * radius_px + [w * 0.7, h * 0.5]
    gas = np.column_stack([rng.uniform(20, w - 20, 12), rng.uniform(20, 60, 12)])
    return np.concatenate([a, b, gas])


def _truth(ren: Renderer, centers: np.ndarray):
    """The apparent per-particle brightness and the background the renderer drew."""
    bg_img = ren.background if ren.background is not None else np.zeros(ren.shape)
    h = ren.shape[0]
    rows = np.clip((h - centers[:, 1]).astype(int), 0, h - 1)
    cols = np.clip(centers[:, 0].astype(int), 0, ren.shape[1] - 1)
    local_bg = bg_img[rows, cols]
    apparent = ren.opacity * ren.brightness + (1 - ren.opacity) * local_bg
    return apparent, float(np.median(bg_img))


@pytest.mark.parametrize("name", sorted(SETTINGS))
@pytest.mark.parametrize(("radius_px", "seed"), [(10.0, 1), (7.0, 2)])
def test_the_look_of_a_rendered_frame_is_measured_back(name, radius_px, seed):
    rz = SETTINGS[name]
    centers = _scene(radius_px, seed)
    ren = Renderer((420, 640), radius_px, len(centers), realism=rz, seed=100 + seed)
    frame = np.round(ren.render(centers, frame_index=3) * 255).astype(np.uint8)
    look = measure_look(frame, centers_px=centers, radius_px=radius_px * 1.1)
    apparent, bg = _truth(ren, centers)

    assert look.radius_px == pytest.approx(radius_px, rel=RADIUS_REL)
    assert abs(look.background - bg) * 255 <= BACKGROUND_COUNTS
    noise_true = np.sqrt(rz.noise**2 + rz.shot_noise**2 * bg)
    if noise_true == 0:
        assert look.noise_sd * 255 < 0.5  # below half a grey level
    else:
        assert look.noise_sd == pytest.approx(noise_true, rel=NOISE_REL)
    assert look.brightness_mean == pytest.approx(apparent.mean(), rel=BRIGHTNESS_REL)
    spread_true = apparent.std() / apparent.mean()
    assert look.brightness_sd == pytest.approx(spread_true, rel=SPREAD_REL, abs=SPREAD_ABS)
    assert abs(look.blur_px - rz.blur) <= BLUR_PX


def test_rendering_with_the_measured_realism_measures_the_same():
    """The round trip closes: measure -> Realism -> render -> measure gives the same look."""
    centers = _scene(10.0, 5)
    ren = Renderer((420, 640), 10.0, len(centers), realism=SETTINGS["noisy_dim"], seed=7)
    frame = np.round(ren.render(centers) * 255).astype(np.uint8)
    first = measure_look(frame, centers_px=centers, radius_px=10.0)
    again_ren = Renderer((420, 640), first.radius_px, len(centers),
                         realism=realism_from_look(first), seed=8)  # fmt: skip
    again = measure_look(np.round(again_ren.render(centers) * 255).astype(np.uint8),
                         centers_px=centers, radius_px=first.radius_px)  # fmt: skip
    assert again.radius_px == pytest.approx(first.radius_px, rel=RADIUS_REL)
    assert again.noise_sd == pytest.approx(first.noise_sd, rel=NOISE_REL)
    assert again.brightness_mean == pytest.approx(first.brightness_mean, rel=BRIGHTNESS_REL)
    assert abs(again.blur_px - first.blur_px) <= BLUR_PX
    assert abs(again.background - first.background) * 255 <= BACKGROUND_COUNTS


# inputs the measurement was not tuned on: other radii, seeds, sizes and looks, the disks found
# by granpiv.image.detect_disks (estimate_realism's default path) instead of known centres
UNTUNED = {
    "r8_dim_blurred": (8.0, 21, (440, 560), PAPER.replace(noise=0.035, blur=1.0,
                                                          brightness=0.65, background=0.1)),
    "r12_sharp": (12.0, 33, (640, 480), PAPER.replace(noise=0.02, blur=0.4, brightness=0.9,
                                                      brightness_spread=0.08)),
    # held out while the detector's local-contrast level was chosen (2026-12-23)
    "r7_dim": (7.0, 41, (400, 520), PAPER.replace(noise=0.03, blur=0.8, brightness=0.7,
                                                  background=0.1)),
    "r10_blurred": (10.0, 43, (480, 640), PAPER.replace(noise=0.035, blur=1.4, brightness=0.65,
                                                        background=0.1)),
    # the two clusters alone (no isolated disk shows a whole clear edge), as before a collision
    "clusters_only_r8": (8.0, 55, (440, 560), PAPER.replace(noise=0.035, blur=1.2,
                                                            brightness=0.65, background=0.1)),
}  # fmt: skip

# dense (phi 0.85), blurred clusters of small disks: at Otsu's level each cluster is one blob
# (before the local-contrast level, 17 and 26 of 102 disks were found within 3 px)
DENSE_BLURRED = {
    "r8_blur1.5": (8.0, 45, (440, 560), PAPER.replace(noise=0.03, blur=1.5, brightness=0.75,
                                                      background=0.1)),
    "r7_blur1.2": (7.0, 47, (400, 520), PAPER.replace(noise=0.035, blur=1.2, brightness=0.65,
                                                      background=0.1)),
}  # fmt: skip
#: recall and precision (within 3 px), and the median centre error there (blurred edges)
DENSE_FOUND_MIN = 0.97
DENSE_CENTRE_MEDIAN_PX = 0.35


@pytest.mark.parametrize("name", sorted(DENSE_BLURRED))
def test_detection_separates_the_disks_of_dense_blurred_clusters(name):
    from granpiv.image import detect_disks, match_disks

    radius_px, seed, shape, rz = DENSE_BLURRED[name]
    centers = _scene(radius_px, seed, shape=shape)
    ren = Renderer(shape, radius_px, len(centers), realism=rz, seed=200 + seed)
    frame = np.round(ren.render(centers, frame_index=1) * 255).astype(np.uint8)
    found = detect_disks(frame)
    ia, ib = match_disks(found.xy_px, centers, 3.0)
    assert ia.size >= DENSE_FOUND_MIN * len(centers)
    assert ia.size >= DENSE_FOUND_MIN * len(found)
    assert np.median(np.hypot(*(found.xy_px[ia] - centers[ib]).T)) <= DENSE_CENTRE_MEDIAN_PX


@pytest.mark.parametrize("name", sorted(UNTUNED))
def test_the_look_is_measured_back_through_detection_on_untuned_inputs(name):
    from granpiv.synth.look import estimate_realism

    radius_px, seed, shape, rz = UNTUNED[name]
    centers = _scene(radius_px, seed, shape=shape)
    if name.startswith("clusters_only"):
        centers = centers[:90]
    ren = Renderer(shape, radius_px, len(centers), realism=rz, seed=200 + seed)
    frame = np.round(ren.render(centers, frame_index=1) * 255).astype(np.uint8)
    realism, look = estimate_realism(frame)
    apparent, bg = _truth(ren, centers)
    assert look.radius_px == pytest.approx(radius_px, rel=RADIUS_REL)
    assert abs(look.background - bg) * 255 <= BACKGROUND_COUNTS
    noise_true = np.sqrt(rz.noise**2 + rz.shot_noise**2 * bg)
    assert look.noise_sd == pytest.approx(noise_true, rel=NOISE_REL)
    assert look.brightness_mean == pytest.approx(apparent.mean(), rel=BRIGHTNESS_REL)
    spread_true = apparent.std() / apparent.mean()
    assert look.brightness_sd == pytest.approx(spread_true, rel=SPREAD_REL)
    assert abs(look.blur_px - rz.blur) <= BLUR_PX
    assert realism.noise == pytest.approx(look.noise_sd) and realism.blur == look.blur_px


@pytest.mark.parametrize(("r", "s"), [(7.0, 1.6), (8.0, 0.3), (12.0, 1.0), (10.0, 2.5)])
def test_the_edge_model_is_the_blurred_disk_profile(r, s):
    """disk_edge against the exact profile of a disk blurred by a 2-D Gaussian: the chance that
    a point at rho from the centre, moved by N(0, s^2) on each axis, lands inside radius r
    (a noncentral chi-square with 2 degrees of freedom)."""
    from scipy.special import chndtr, ndtr

    from granpiv.synth.look import disk_edge

    rho = np.linspace(0.6 * r, r + 3.5, 400)
    exact = chndtr(r * r / s**2, 2, rho**2 / s**2)
    assert np.max(np.abs(disk_edge(rho, r, s) - exact)) < 1e-3
    # the straight edge's profile is off by up to ~0.05 here: the curvature term matters
    if s / r > 0.1:
        assert np.max(np.abs(ndtr((r - rho) / s) - exact)) > 0.02
