"""piv_pair against ground truth on synthetic disk images (issue 5 accuracy targets)."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.errors import InputError
from granpiv.piv import piv_pair
from tests.helpers.scenes import paper_scene, random_disks, render, translation_pair, window_truth

BIAS_MAX = 0.02  # px, mean error of a uniform translation
RMS_MAX = 0.10  # px, inlier RMS of a uniform translation
OUTLIER_PX = 1.0  # an error above this is an outlier
PAPER_RMS_MAX = 0.15  # px
PAPER_OUTLIERS_MAX = 0.01
FLATNESS = 0.20  # fractional-part histogram within +-20 % of uniform

SHIFTS = [
    (0.0, 0.0),
    (0.25, 0.0),
    (0.0, -0.5),
    (1.0, 0.75),
    (1.5, -0.7),
    (2.75, 2.2),
    (-3.3, 0.4),
    (4.5, -4.25),
    (5.25, 0.5),
    (-6.5, -1.0),
    (7.75, 0.1),
    (8.0, -8.0),
]


def _errors(f, shift):
    m = f.mass > 0
    return f.u[m] - shift[0], f.v[m] - shift[1]


@pytest.mark.parametrize("shift", SHIFTS)
def test_uniform_translation_bias_and_rms(shift):
    rng = np.random.default_rng(int(1000 * abs(shift[0]) + 10 * abs(shift[1])))
    a, b = translation_pair(rng, (224, 224), shift)
    f = piv_pair(a, b, window=32, step=16)
    eu, ev = _errors(f, shift)
    e = np.hypot(eu, ev)
    inl = e <= OUTLIER_PX
    assert inl.mean() > 0.97
    assert abs(eu[inl].mean()) <= BIAS_MAX and abs(ev[inl].mean()) <= BIAS_MAX
    assert np.sqrt(np.mean(e[inl] ** 2)) <= RMS_MAX


def test_no_peak_locking_on_a_displacement_ramp():
    rng = np.random.default_rng(5)
    h = w = 352
    pts = random_disks(rng, int(0.35 * (h + 40) * (w + 40) / (np.pi * 100)), (h + 40, w + 40))
    pts -= 20.0
    # oblique ramps: the fractional parts of the true displacements are spread evenly
    disp = np.c_[
        0.2 + 3.0 * pts[:, 0] / w + 1.1 * pts[:, 1] / h,
        -0.3 + 0.9 * pts[:, 0] / w + 2.1 * pts[:, 1] / h,
    ]
    sc_a, ux, uy = render(pts, 10.0, (h, w), disp)
    f = piv_pair(sc_a, render(pts + disp, 10.0, (h, w)), window=32, step=8)  # as designed
    ok = f.valid

    def flatness(vals):
        hist, _ = np.histogram(vals - np.floor(vals), bins=10, range=(0, 1))
        return np.max(np.abs(hist / hist.mean() - 1.0)), hist

    measured, hist = flatness(np.r_[f.u[ok], f.v[ok]])
    assert measured <= FLATNESS, hist
    # and the peer-style estimate (3-point Gaussian fit of a binary correlation) does lock:
    # the test can tell
    from granpiv.piv.correlate import correlation_planes, fit_peaks
    from granpiv.piv.grid import make_grid

    g = make_grid((h, w), 32, 8)
    r0 = np.repeat(g.r0, len(g.c0))
    c0 = np.tile(g.c0, len(g.r0))
    pred = np.nan_to_num(np.c_[np.round(-f.v.ravel()), np.round(f.u.ravel())]).astype(int)
    pk = fit_peaks(
        correlation_planes(
            sc_a > 0.5,
            render(pts + disp, 10.0, (h, w)) > 0.5,
            r0,
            c0,
            32,
            2,
            np.zeros_like(pred),
            pred,
            engine="direct",
        )
    )
    binary_u = (pred[:, 1] + pk[:, 1]).reshape(f.u.shape)
    locked, _ = flatness(binary_u[ok])
    assert locked > FLATNESS


def test_paper_like_scene_rms_and_outliers():
    sc = paper_scene(np.random.default_rng(11), size=640)
    f = piv_pair(sc.a, sc.b, window=32, step=16)
    tu, tv = window_truth(sc, f.x, f.y, 32)
    m = f.mass > 0
    e = np.hypot(f.u - tu, f.v - tv)[m]
    out = e > OUTLIER_PX
    assert out.mean() <= PAPER_OUTLIERS_MAX
    assert np.sqrt(np.mean(e[~out] ** 2)) <= PAPER_RMS_MAX


def test_signs_right_and_up_are_positive_and_y_counts_from_the_bottom():
    h, w = 96, 128
    c = np.array([[44.0, 70.0]])  # x right, y up: near the top-left
    a = render(c, 10.0, (h, w))
    b = render(c + [2.0, 1.5], 10.0, (h, w))
    f = piv_pair(a, b, window=32, step=16)
    j, i = np.unravel_index(np.nanargmax(f.mass), f.mass.shape)
    assert f.u[j, i] == pytest.approx(2.0, abs=0.15)
    assert f.v[j, i] == pytest.approx(1.5, abs=0.15)
    # DESIGN section 2 by hand: 7 x 5 windows fill 128 x 96 px exactly (c0 = 0, 16, ..., r0 =
    # 0, 16, ...), centres x = c0 + 16 = 16 .. 112 and y = 96 - r0 - 16 = 80 .. 16.  The only
    # window holding the whole disk (x 34..54, y 60..80) is centred at (48, 64).
    np.testing.assert_array_equal(f.x, 16.0 + 16.0 * np.arange(7))
    np.testing.assert_array_equal(f.y, 80.0 - 16.0 * np.arange(5))
    assert (f.x[i], f.y[j]) == (48.0, 64.0)


def test_empty_windows_have_no_vector_and_mass_is_the_white_count():
    h, w = 96, 96
    c = np.array([[24.0, 72.0]])
    a = render(c, 10.0, (h, w))
    b = render(c + [1.0, 0.0], 10.0, (h, w))
    f = piv_pair(a, b, window=32, step=32)
    assert f.mass.sum() == np.count_nonzero(a > 0.5)
    empty = f.mass == 0
    assert empty.any()
    assert np.all(np.isnan(f.u[empty])) and not f.valid[empty].any()
    np.testing.assert_allclose(f.weight, f.mass)  # no overlap: the weight is the mass


def test_odd_image_sizes_and_boolean_frames():
    rng = np.random.default_rng(3)
    a, b = translation_pair(rng, (201, 157), (2.3, -1.1))
    f = piv_pair(a, b, window=32, step=16)
    assert f.u.shape == (len(f.y), len(f.x)) == ((201 - 32) // 16 + 1, (157 - 32) // 16 + 1)
    eu, ev = _errors(f, (2.3, -1.1))
    assert np.median(np.hypot(eu, ev)) < 0.05
    # boolean frames are used as they are (no grey edges: sub-pixel detail is coarser)
    fb = piv_pair(a > 0.5, b > 0.5, window=32, step=16)
    eu, ev = _errors(fb, (2.3, -1.1))
    assert np.median(np.hypot(eu, ev)) < 0.15


#: float32 round-off of a 32 x 32 window's normalized correlation (sums of ~1000 products)
PLANE_TOL = 1e-5


@pytest.mark.parametrize("engine", ["direct", "fft"])
def test_each_engine_is_accurate(engine):
    rng = np.random.default_rng(8)
    a, b = translation_pair(rng, (160, 160), (3.4, 1.2))
    f = piv_pair(a, b, engine=engine)
    eu, ev = _errors(f, (3.4, 1.2))
    assert np.sqrt(np.mean(eu**2 + ev**2)) < RMS_MAX


@pytest.mark.parametrize("seed", [8, 9])
def test_engines_agree(seed):
    """The direct and FFT correlation planes agree to round-off, and so do the fields (the
    coarse pass hands the fine fit an integer start: round-off cannot move it)."""
    from granpiv.piv.correlate import correlation_planes

    rng = np.random.default_rng(seed)
    a, b = translation_pair(rng, (160, 160), (3.4, 1.2))
    r0, c0 = np.array([10, 40, 70, 100]), np.array([20, 50, 90, 110])
    pd = correlation_planes(a, b, r0, c0, 32, 6, engine="direct")
    pf = correlation_planes(a, b, r0, c0, 32, 6, engine="fft")
    assert pd.max() > 0.5  # the planes hold a real peak
    np.testing.assert_allclose(pf, pd, rtol=0, atol=PLANE_TOL)
    fd = piv_pair(a, b, engine="direct")
    ff = piv_pair(a, b, engine="fft")
    np.testing.assert_array_equal(ff.valid, fd.valid)
    np.testing.assert_allclose(ff.u, fd.u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ff.v, fd.v, rtol=0, atol=1e-9)


def test_grey_8_bit_frames_are_binarized():
    rng = np.random.default_rng(4)
    a, b = translation_pair(rng, (160, 160), (1.7, 2.6))
    a8 = (40 + 180 * a).astype(np.uint8)  # background at 40 grey levels
    b8 = (40 + 180 * b).astype(np.uint8)
    f = piv_pair(a8, b8)
    eu, ev = _errors(f, (1.7, 2.6))
    assert np.sqrt(np.mean(eu**2 + ev**2)) < RMS_MAX
    assert f.mass.sum() == pytest.approx(piv_pair(a > 0.5, b > 0.5).mass.sum(), rel=0.01)


def test_bad_input_gives_one_clear_error():
    a = np.zeros((64, 64))
    with pytest.raises(InputError, match="differ in shape"):
        piv_pair(a, np.zeros((64, 65)))
    with pytest.raises(InputError, match="smaller than one"):
        piv_pair(np.zeros((20, 20)), np.zeros((20, 20)), window=32)
    with pytest.raises(InputError, match="window"):
        piv_pair(a, a, window=2.5)
    with pytest.raises(InputError, match="engine"):
        piv_pair(a, a, engine="gpu")
    with pytest.raises(InputError, match="2-D"):
        piv_pair(np.zeros((64, 64, 3)), np.zeros((64, 64, 3)))


@pytest.mark.parametrize("shift", [(1.3, -0.4), (6.25, 0.3)])
def test_paper_realism_translation(shift):
    """Uneven, partly transparent, textured particles, noise, specks, uneven plate (synth)."""
    from granpiv.synth import Renderer

    rng = np.random.default_rng(3)
    h = w = 224
    pts = random_disks(rng, 160, (h + 40, w + 40)) - 20.0
    ren = Renderer((h, w), 10.0, len(pts), realism="paper", seed=4)
    a = np.round(255 * ren.render(pts, frame_index=0)).astype(np.uint8)
    b = np.round(255 * ren.render(pts + np.asarray(shift), frame_index=1)).astype(np.uint8)
    f = piv_pair(a, b)
    eu, ev = _errors(f, shift)
    e = np.hypot(eu, ev)
    inl = e <= OUTLIER_PX
    assert inl.mean() > 0.97
    assert abs(eu[inl].mean()) <= BIAS_MAX and abs(ev[inl].mean()) <= BIAS_MAX
    assert np.sqrt(np.mean(e[inl] ** 2)) <= RMS_MAX


def test_recycled_buffers_do_not_change_a_pair():
    """piv_pair reuses its thread's last prepared frames (issue 17): a pair computed after
    others of other sizes, dtypes and blur gives what it gives in a fresh thread."""
    import threading

    rng = np.random.default_rng(5)
    a, b = (
        np.round(20 + 200 * f).astype(np.uint8)
        for f in translation_pair(rng, (160, 192), (1.5, -0.7))
    )
    fresh: dict = {}

    def first():
        fresh["f"] = piv_pair(a, b)

    t = threading.Thread(target=first)  # a thread of its own: no buffers to recycle
    t.start()
    t.join()
    piv_pair(a[:128, :96], b[:128, :96], blur=0.0)
    piv_pair(a > 128, b > 128)
    again = piv_pair(a, b)
    for name in ("u", "v", "mass", "weight", "valid", "peak_ratio"):
        np.testing.assert_array_equal(getattr(again, name), getattr(fresh["f"], name))
