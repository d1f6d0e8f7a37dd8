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
