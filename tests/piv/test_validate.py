"""Normalized median test and replacement: numba kernels against the NumPy reference."""

from __future__ import annotations

import numpy as np

from granpiv.piv.validate import (
    normalized_median_test,
    normalized_median_test_reference,
    replace_outliers,
    replace_outliers_reference,
)


def _field(rng, shape=(17, 23)):
    u = 2.0 + 0.05 * rng.standard_normal(shape)
    v = -1.0 + 0.05 * rng.standard_normal(shape)
    u[rng.random(shape) < 0.1] = np.nan
    v[np.isnan(u)] = np.nan
    return u, v


def test_median_test_matches_reference(rng):
    for _ in range(5):
        u, v = _field(rng)
        spikes = rng.random(u.shape) < 0.05
        u[spikes] += rng.uniform(-5, 5, spikes.sum())
        np.testing.assert_array_equal(
            normalized_median_test(u, v), normalized_median_test_reference(u, v)
        )


def test_median_test_where_tests_only_the_chosen_vectors(rng):
    u, v = _field(rng)
    spikes = rng.random(u.shape) < 0.1
    u[spikes] += rng.uniform(-5, 5, spikes.sum())
    where = rng.random(u.shape) < 0.3
    full = normalized_median_test(u, v)
    part = normalized_median_test(u, v, where=where)
    np.testing.assert_array_equal(part[where], full[where])
    assert part[~where].all() and not full[where].all()
    np.testing.assert_array_equal(part, normalized_median_test_reference(u, v, where=where))


def test_planted_outliers_are_found_and_good_vectors_kept(rng):
    u, v = _field(rng)
    u[~np.isfinite(u)] = 2.0
    v[~np.isfinite(v)] = -1.0
    bad = np.zeros(u.shape, bool)
    bad[[3, 8, 12], [4, 10, 20]] = True
    u[bad] += 3.0
    ok = normalized_median_test(u, v)
    assert not ok[bad].any()
    assert ok[~bad].mean() > 0.97


def test_replacement_matches_reference_and_fills_with_neighbour_median(rng):
    u, v = _field(rng)
    bad = rng.random(u.shape) < 0.15
    got = replace_outliers(u, v, bad)
    want = replace_outliers_reference(u, v, bad)
    np.testing.assert_allclose(got[0], want[0], equal_nan=True)
    np.testing.assert_allclose(got[1], want[1], equal_nan=True)
    filled = bad & np.isfinite(got[0])
    assert np.all(np.abs(got[0][filled] - 2.0) < 0.3)


#: Westerweel & Scarano (2005): a vector is an outlier when its normalized residual exceeds 2,
#: with a noise level of 0.1 px; the tests below place a vector just either side of that
PUBLISHED_THRESHOLD = 2.0
PUBLISHED_EPS = 0.1  # px
DELTA = 0.01  # px either side of the threshold


def _centre_verdict(u, v):
    where = np.zeros(u.shape, bool)
    where[1, 1] = True
    return bool(normalized_median_test(u, v, where=where)[1, 1]), bool(
        normalized_median_test_reference(u, v, where=where)[1, 1]
    )


def test_median_test_threshold_with_an_outlier_just_above_and_just_below():
    # 8 finite neighbours 1,1,1,1,2,2,2,2: median 1.5, median |deviation| 0.5, so the residual
    # is |f - 1.5| / (0.5 + eps): the threshold is crossed at f = 1.5 + 2 (0.5 + 0.1) = 2.7
    u = np.array([[1.0, 1.0, 1.0], [1.0, 0.0, 2.0], [2.0, 2.0, 2.0]])
    v = np.zeros((3, 3))
    edge = 1.5 + PUBLISHED_THRESHOLD * (0.5 + PUBLISHED_EPS)
    for f, passes in ((edge - DELTA, True), (edge + DELTA, False)):
        u[1, 1] = f
        assert _centre_verdict(u, v) == (passes, passes), f
    # the residuals of u and v add in quadrature: with r_u = 1.6 the threshold is crossed at
    # r_v = sqrt(2^2 - 1.6^2) = 1.2, i.e. v = 1.2 eps (v's neighbours are all 0: no spread)
    u[1, 1] = 1.5 + 1.6 * (0.5 + PUBLISHED_EPS)
    r_v = np.sqrt(PUBLISHED_THRESHOLD**2 - 1.6**2)
    for dv, passes in ((-DELTA, True), (DELTA, False)):
        v[1, 1] = r_v * PUBLISHED_EPS + dv
        assert _centre_verdict(u, v) == (passes, passes), dv


def test_median_test_threshold_with_a_missing_neighbour():
    # 7 finite neighbours 1,1,1,2,2,2,2 (one NaN): median 2, median |deviation| 0: the residual
    # is |f - 2| / eps and the threshold is crossed at f = 2 + 2 * 0.1 = 2.2
    u = np.array([[1.0, 1.0, 1.0], [np.nan, 0.0, 2.0], [2.0, 2.0, 2.0]])
    v = np.zeros((3, 3))
    v[1, 0] = np.nan
    edge = 2.0 + PUBLISHED_THRESHOLD * PUBLISHED_EPS
    for f, passes in ((edge - DELTA, True), (edge + DELTA, False)):
        u[1, 1] = f
        assert _centre_verdict(u, v) == (passes, passes), f
