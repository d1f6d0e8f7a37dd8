"""The body pass's run scan (64 pixels a word, `_body_kernels._scan_runs`) against NumPy."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.piv import _body_kernels


def _numpy_runs(white, lab, r0, r1, c0, c1, label, include):
    """(row, first, end) of every run of the rectangle's (clipped) pixels that are white and
    labelled ``label`` (or not, ``include`` False), row by row, left to right."""
    h, w = white.shape
    out = []
    xs, xe = max(c0, 0), min(c1, w)
    for y in range(max(r0, 0), min(r1, h)):
        m = white[y, xs:xe] & ((lab[y, xs:xe] == label) == include)
        edges = np.flatnonzero(np.diff(np.r_[0, m.astype(np.int8), 0]))
        out += [(y, xs + a, xs + b) for a, b in zip(edges[::2], edges[1::2], strict=True)]
    return out


def _kernel_runs(white, lab, r0, r1, c0, c1, label, include):
    out = np.full((3, white.size + 1), -7, np.int32)
    n = _body_kernels._scan_runs(white, lab, r0, r1, c0, c1, label, include, out)
    assert np.all(out[:, n:] == -7)  # nothing written past the count
    return [tuple(int(v) for v in out[:, k]) for k in range(n)]


@pytest.mark.parametrize("label, include", [(-1, True), (-1, False), (3, False), (3, True)])
def test_runs_match_numpy(label, include):
    """Random frames and rectangles (partly outside, empty, up to 3 words a row), and rows
    built to put runs across the words' edges: full rows, runs ending at pixel 63, 64, 65 of
    the rectangle, single pixels."""
    rng = np.random.default_rng(abs(label) + include)
    for trial in range(150):
        h, w = int(rng.integers(3, 40)), int(rng.integers(3, 200))
        white = rng.random((h, w)) < rng.uniform(0.05, 0.95)
        lab = rng.choice(np.array([-1, 0, 3, 5], np.int32), (h, w), p=[0.4, 0.2, 0.3, 0.1])
        if trial % 3 == 0:  # long runs: whole rows, and edges at the word boundaries
            white[0] = True
            lab[0] = label if include else 0
            if h > 2 and w > 70:
                white[1], lab[1] = True, (label if include else 0)
                lab[1, rng.choice([63, 64, 65])] = 99 if include else label
                white[2] = False
                white[2, 64::2] = True
                lab[2] = label if include else 0
        r0, c0 = int(rng.integers(-5, h)), int(rng.integers(-5, w))
        r1, c1 = r0 + int(rng.integers(0, 50)), c0 + int(rng.integers(0, 210))
        if trial % 3 == 0:
            r0, c0, c1 = 0, 0, w
        args = (white, lab, r0, r1, c0, c1, label, include)
        assert _kernel_runs(*args) == _numpy_runs(*args), (trial, r0, r1, c0, c1)
