"""Binarization: thresholds, clean-up, ROI, background — against known answers."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.errors import ConfigError, InputError
from granpiv.image import (
    Circle,
    Polygon,
    Rectangle,
    binarize,
    estimate_background,
    fill_holes,
    opening,
    remove_small,
    roi_from_config,
    roi_mask,
    threshold_level,
    threshold_otsu,
    threshold_triangle,
    white_mass,
)

MASS_REL = 0.03  # binarized white mass vs the true disk area, paper realism


def _disks(shape, centres, radius, lo=0.0, hi=1.0):
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.full(shape, lo, np.float64)
    for r, c in centres:
        img[(yy - r) ** 2 + (xx - c) ** 2 <= radius**2] = hi
    return img


def test_otsu_splits_a_bimodal_histogram_between_the_modes(rng):
    img = np.where(rng.random((100, 100)) < 0.3, 200.0, 40.0) + rng.normal(0, 5, (100, 100))
    t = threshold_otsu(img)
    assert 90 < t < 150
    b = binarize(img, "otsu", fill_holes=False)
    assert white_mass(b) == np.count_nonzero(img > t)


def test_otsu_matches_brute_force_between_class_variance(rng):
    img = rng.integers(0, 256, (64, 64)).astype(np.uint8)
    img[:20] = rng.integers(180, 256, (20, 64))
    vals = img.ravel().astype(float)
    best = max(
        range(1, 255),
        key=lambda t: (
            (vals <= t).mean()
            * (vals > t).mean()
            * (vals[vals <= t].mean() - vals[vals > t].mean()) ** 2
        ),
    )
    assert abs(threshold_otsu(img) - (best + 0.5)) <= 1.0


def test_triangle_level_sits_at_the_foot_of_the_dark_peak(rng):
    img = rng.normal(20, 3, (200, 200))
    img[rng.random((200, 200)) < 0.05] = 230
    t = threshold_triangle(img)
    assert 25 < t < 120


def test_fixed_and_adaptive_methods():
    img = _disks((60, 80), [(30, 20), (30, 60)], 8, lo=10, hi=100)
    assert np.array_equal(binarize(img, "fixed", threshold=50), img > 50)
    with pytest.raises(InputError, match="needs a threshold"):
        binarize(img, "fixed")
    # a strong illumination gradient defeats one global level but not the local one
    ramp = np.linspace(0, 150, 80)[None, :]
    lit = img + ramp
    truth = img > 50
    glob = binarize(lit, "otsu", fill_holes=False)
    local = binarize(lit, "adaptive", block_size=41, offset=20.0, fill_holes=False)
    assert np.mean(local == truth) > 0.97
    assert np.mean(local == truth) > np.mean(glob == truth)


def test_background_subtraction_restores_a_global_threshold(rng):
    bg = np.linspace(0, 120, 90)[None, :] * np.ones((70, 1))
    frames = []
    for _ in range(9):
        cs = rng.uniform(10, 60, (4, 2)) * [1, 1.3]
        frames.append(bg + _disks((70, 90), cs, 6, 0, 100))
    est = estimate_background(np.stack(frames), "median")
    assert np.max(np.abs(est - bg)) < 1e-3
    b = binarize(frames[0], background=est, fill_holes=False)
    assert np.array_equal(b, frames[0] - bg > 50)
    with pytest.raises(InputError):
        estimate_background(np.zeros((5, 5)))


def test_fill_holes_restores_a_transparent_particle():
    ring = _disks((40, 40), [(20, 20)], 10) - _disks((40, 40), [(20, 20)], 5)
    filled = fill_holes(ring > 0.5)
    assert np.array_equal(filled, _disks((40, 40), [(20, 20)], 10) > 0.5)
    # only holes up to max_area are filled; binarize does not fill by default
    assert np.array_equal(fill_holes(ring > 0.5, max_area=10), ring > 0.5)
    assert np.array_equal(binarize(ring, "fixed", threshold=0.5), ring > 0.5)
    assert np.array_equal(
        binarize(ring, "fixed", threshold=0.5, fill_holes=True, max_hole_area=100), filled
    )
    # a dark region open to the border is not a hole
    edge = np.ones((10, 10), bool)
    edge[0:4, 3:6] = False
    assert np.array_equal(fill_holes(edge), edge)


def test_min_area_and_opening_remove_specks():
    img = _disks((50, 50), [(25, 25)], 8) > 0.5
    img[3, 3] = img[45, 40:42] = True
    assert white_mass(remove_small(img, 10)) == white_mass(img) - 3
    assert white_mass(opening(img, 1)) == pytest.approx(white_mass(img) - 3, abs=12)


def test_roi_shapes_select_pixel_centres_with_y_up():
    h, w = 20, 30
    r = roi_mask(Rectangle(0, 0, 10, 5), (h, w))  # bottom-left 10 x 5 px
    assert r.sum() == 50 and r[-1, 0] and not r[0, 0]
    c = roi_mask(Circle(15, 10, 4), (h, w))
    yy, xx = np.mgrid[0:h, 0:w]
    assert np.array_equal(c, (xx + 0.5 - 15) ** 2 + (h - yy - 0.5 - 10) ** 2 <= 16)
    tri = roi_mask(Polygon(((0, 0), (30, 0), (0, 20))), (h, w))
    assert abs(tri.sum() - 0.5 * h * w) < 0.05 * h * w
    b = binarize(np.ones((h, w)), "fixed", threshold=0.5, roi=Rectangle(0, 0, 10, 5))
    assert white_mass(b) == 50
    with pytest.raises(InputError):
        roi_mask(np.ones((3, 3)), (h, w))


def test_roi_from_config_and_its_errors():
    assert roi_from_config({}) is None
    assert roi_from_config({"circle": [1, 2, 3]}) == Circle(1.0, 2.0, 3.0)
    assert isinstance(roi_from_config({"polygon": [[0, 0], [1, 0], [0, 1]]}), Polygon)
    with pytest.raises(ConfigError, match="rectangle must be"):
        roi_from_config({"rectangle": [1, 2]})
    with pytest.raises(ConfigError, match="only one"):
        roi_from_config({"rectangle": [0, 0, 1, 1], "circle": [0, 0, 1]})


def test_paper_realism_defaults_recover_the_white_mass():
    from granpiv.synth import render_disks
    from tests.helpers.scenes_image import disk_field

    pts = disk_field()
    true = len(pts) * np.pi * 100.0
    for realism in ("ideal", "paper"):
        img = np.round(255 * render_disks(pts, 10.0, (320, 320), realism=realism, seed=3))
        assert white_mass(binarize(img.astype(np.uint8))) == pytest.approx(true, rel=MASS_REL)


def test_bad_frames_are_refused():
    with pytest.raises(InputError, match="2-D"):
        binarize(np.zeros((4, 4, 3)))
    with pytest.raises(InputError, match="NaN"):
        binarize(np.full((4, 4), np.nan))
    with pytest.raises(InputError, match="unknown binarization"):
        threshold_level(np.zeros((4, 4)), "magic")
