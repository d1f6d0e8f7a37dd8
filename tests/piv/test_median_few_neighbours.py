"""The normalized median test with few neighbours (Westerweel & Scarano 2005, DESIGN section 4):
a vector is tested as soon as it has two finite neighbours (their median and the median of
their deviations are defined); with fewer it cannot be tested and passes."""

from __future__ import annotations

import numpy as np

from granpiv.piv.validate import (
    MEDIAN_EPS,
    MEDIAN_THRESHOLD,
    normalized_median_test,
    normalized_median_test_reference,
)

#: how far past the threshold the planted vectors lie (px)
DELTA = 1e-3


def _verdicts(u, v):
    where = np.zeros(u.shape, bool)
    where[1, 1] = True
    return (
        bool(normalized_median_test(u, v, where=where)[1, 1]),
        bool(normalized_median_test_reference(u, v, where=where)[1, 1]),
    )


def test_a_vector_with_two_neighbours_is_tested_with_one_it_passes():
    # two finite neighbours 1 and 3: median 2, median |deviation| 1, so the residual is
    # |f - 2| / (1 + eps): the threshold is crossed at f = 2 + threshold (1 + eps)
    u = np.full((3, 3), np.nan)
    v = np.full((3, 3), np.nan)
    u[0, 0], u[2, 2] = 1.0, 3.0
    v[0, 0] = v[2, 2] = v[1, 1] = 0.0
    edge = 2.0 + MEDIAN_THRESHOLD * (1.0 + MEDIAN_EPS)
    for f, passes in ((edge - DELTA, True), (edge + DELTA, False)):
        u[1, 1] = f
        assert _verdicts(u, v) == (passes, passes), f
    u[2, 2] = v[2, 2] = np.nan  # one neighbour: nothing to compare with
    u[1, 1] = 100.0
    assert _verdicts(u, v) == (True, True)
