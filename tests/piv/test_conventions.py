"""The PIV grid's conventions, pinned to the pixel (DESIGN section 2) through piv_pair's field.

A pixel at (row r, column c) of an H-row image covers x in [c, c + 1), y in [H - r - 1, H - r):
its centre is at (c + 1/2, H - r - 1/2).  A window centred at (x, y) holds the pixels whose
centres lie in [x - W/2, x + W/2) x [y - W/2, y + W/2).  Everything here is counted by hand from
those two sentences, independently of granpiv's grid code: a window centre half a pixel off
changes the white-pixel count of windows on a random frame.
"""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.piv import piv_pair, translational_energy

SHAPES = [(64, 80), (61, 77), (50, 50)]
WINDOWS = [(16, 8), (16, 16), (12, 5)]


def _hand_membership(shape, x, y, window):
    """in_x[j, c]: pixel column c is in window column j; in_y[i, r] likewise for rows."""
    h, w = shape
    cx = np.arange(w) + 0.5
    cy = h - np.arange(h) - 0.5
    half = window / 2
    in_x = (cx[None, :] >= x[:, None] - half) & (cx[None, :] < x[:, None] + half)
    in_y = (cy[None, :] >= y[:, None] - half) & (cy[None, :] < y[:, None] + half)
    return in_x, in_y


@pytest.fixture
def random_pair(rng):
    def make(shape):
        a = rng.random(shape) < 0.3
        return a, np.roll(a, 1, axis=1)

    return make


@pytest.mark.parametrize("shape", SHAPES, ids=str)
@pytest.mark.parametrize("window,step", WINDOWS, ids=str)
def test_window_centres_and_masses_follow_the_pixel_convention(random_pair, shape, window, step):
    a, b = random_pair(shape)
    f = piv_pair(a, b, window=window, step=step, max_displacement=3)
    h, w = shape
    # every window lies inside the image, and the grid steps by `step`
    assert np.all(np.diff(f.x) == step) and np.all(np.diff(f.y) == -step)
    assert f.x[0] - window / 2 >= 0 and f.x[-1] + window / 2 <= w
    assert f.y[-1] - window / 2 >= 0 and f.y[0] + window / 2 <= h
    # as many windows as fit, the unused margin split evenly (within a pixel)
    assert len(f.x) == (w - window) // step + 1 and len(f.y) == (h - window) // step + 1
    left, right = f.x[0] - window / 2, w - (f.x[-1] + window / 2)
    top, bottom = h - (f.y[0] + window / 2), f.y[-1] - window / 2
    assert abs(left - right) <= 1 and abs(top - bottom) <= 1
    # window corners on whole pixels
    assert np.all((f.x - window / 2) % 1 == 0) and np.all((f.y - window / 2) % 1 == 0)
    in_x, in_y = _hand_membership(shape, f.x, f.y, window)
    mass = in_y.astype(float) @ a.astype(float) @ in_x.T.astype(float)
    np.testing.assert_array_equal(f.mass, mass)


@pytest.mark.parametrize("shape", SHAPES[:2], ids=str)
@pytest.mark.parametrize("window,step", WINDOWS, ids=str)
def test_weights_count_every_white_pixel_once(random_pair, shape, window, step):
    """m_w = sum over the white pixels p of window w of 1 / (number of windows holding p)."""
    a, b = random_pair(shape)
    f = piv_pair(a, b, window=window, step=step, max_displacement=3)
    in_x, in_y = _hand_membership(shape, f.x, f.y, window)
    n = in_y.sum(0)[:, None] * in_x.sum(0)[None, :]  # windows holding each pixel, (h, w)
    share = np.where(n > 0, a / np.maximum(n, 1), 0.0)
    weight = in_y.astype(float) @ share @ in_x.T.astype(float)
    np.testing.assert_allclose(f.weight, weight, rtol=1e-12, atol=1e-12)
    assert f.weight.sum() == pytest.approx(np.count_nonzero(a & (n > 0)), rel=1e-12)


#: PIV accuracy of a whole-pixel translation of hard-edged disks (test_piv_pair: bias 0.02 px)
SHIFT_TOL = 0.05  # px
#: E_T is quadratic in the displacement: twice its relative tolerance (0.05 px of 2.2 px)
ENERGY_TOL = 2 * SHIFT_TOL / np.hypot(2.0, 1.0)


def test_E_T_of_a_uniform_translation_is_half_the_white_pixels_times_v_squared(rng):
    """Every white pixel moves by (+2, -1) px (2 right, 1 down): E_T = 1/2 N (2^2 + 1^2)."""
    from tests.helpers.scenes import random_disks, render

    centres = random_disks(rng, 60, (160, 160), radius=6.0, margin=20)
    a = render(centres, 6.0, (160, 160)) > 0.5
    b = render(centres + np.array([2.0, -1.0]), 6.0, (160, 160)) > 0.5  # x right, y up
    f = piv_pair(a, b, window=16, step=8)
    n_white = np.count_nonzero(a)  # the disks lie well inside the grid
    ok = f.valid
    assert np.median(f.u[ok]) == pytest.approx(2.0, abs=SHIFT_TOL)
    assert np.median(f.v[ok]) == pytest.approx(-1.0, abs=SHIFT_TOL)  # down is negative
    e = translational_energy(f.weight, f.u, f.v)
    assert e == pytest.approx(0.5 * n_white * 5.0, rel=ENERGY_TOL)
