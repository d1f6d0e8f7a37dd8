"""The PIV passes' method (granpiv/piv/passes.py), tested for what each step is for.

* The coarse pass hands the fine fit a predictor in full-resolution pixels, so a displacement
  near ``max_displacement`` (far beyond the fine fit's reach of about a disk radius) is found.
* The second chance: a window rejected after its first fit is re-fitted from the median of
  its valid neighbours and kept (valid) when that re-fit validates; only windows whose re-fit
  fails are replaced by the median.
"""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.piv import piv_pair
from granpiv.piv.passes import PIVSettings, piv_prepared
from granpiv.piv.prepare import frame_level, prepare_frame
from tests.helpers.scenes import translation_pair

#: sub-pixel accuracy of the fine fit on noise-free translations (tests/piv/test_piv_pair.py
#: holds the rms to 0.1 px; a median over windows is better)
MEDIAN_TOL_PX = 0.1
#: a displacement near max_displacement: a fine fit started a quarter of the way there (a
#: coarse predictor left in coarse pixels, 4x downsampled) would start 10 px (a disk radius)
#: or more off, beyond the reach of a fit on the disks' edges
MAX_DISPLACEMENT = 16.0
LARGE_SHIFT = (13.6, -14.2)
#: the planted predictor error: more than a disk's diameter (20 px), the fit cannot recover
PLANTED_ERROR_PX = 25.0
#: a window's per-body fit against its single fit on a rigid translation: the same motion
#: measured on other pixels (each body's whole zone instead of the window)
BODY_FIT_TOL_PX = 0.01


def test_a_displacement_near_max_displacement_is_found():
    rng = np.random.default_rng(8)
    a, b = translation_pair(rng, (192, 224), LARGE_SHIFT)
    f = piv_pair(a, b, window=32, step=16, max_displacement=MAX_DISPLACEMENT)
    ok = f.valid
    assert ok.mean() > 0.9
    assert np.median(f.u[ok]) == pytest.approx(LARGE_SHIFT[0], abs=MEDIAN_TOL_PX)
    assert np.median(f.v[ok]) == pytest.approx(LARGE_SHIFT[1], abs=MEDIAN_TOL_PX)


@pytest.mark.parametrize("body_fit", [False, True])
def test_a_window_rejected_once_is_refitted_from_its_neighbours_and_kept(body_fit):
    """Without the per-body fit, the window is rescued by the second chance and gets the
    same fit as from a good start; with it, its far-off fit matches badly, so it is
    re-fitted body by body from its neighbours' starts first: each body alone, so the same
    displacement within the fit's accuracy."""
    rng = np.random.default_rng(9)
    shift = (2.3, -1.4)
    a, b = translation_pair(rng, (192, 224), shift)
    a8, b8 = (np.round(20 + 200 * f).astype(np.uint8) for f in (a, b))
    st = PIVSettings(window=32, step=16, body_fit=body_fit)
    level = frame_level(a8)
    pa, pb = prepare_frame(a8, st, None, level), prepare_frame(b8, st, None, level)
    ref = piv_prepared(pa, pb, st)
    ny, nx = ref.u.shape
    j, i = ny // 2, nx // 2
    assert ref.valid[j, i]
    pu, pv = np.full((ny, nx), shift[0]), np.full((ny, nx), shift[1])
    pu[j, i] += PLANTED_ERROR_PX  # one window's predictor is far off
    stats: dict = {}
    f = piv_prepared(pa, pb, st, (pu, pv), stats=stats)
    assert stats["warm"]  # one bad window of many: the predictor is accepted
    assert f.valid[j, i]  # rescued by its re-fit, not replaced
    tol = BODY_FIT_TOL_PX if body_fit else 1e-3
    assert f.u[j, i] == pytest.approx(ref.u[j, i], abs=tol)
    assert f.v[j, i] == pytest.approx(ref.v[j, i], abs=tol)
    assert abs(f.u[j, i] - shift[0]) < MEDIAN_TOL_PX
