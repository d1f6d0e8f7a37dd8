"""The second chance: rejected windows re-fitted from the median of their valid neighbours.

A fit depends on its start only through the start's integer displacement, so a window whose
neighbours' median rounds as its first start would repeat its first fit; it takes that fit
again (passes._second_chance) instead of re-computing it.  The field is bit for bit the one
where every rejected window is re-fitted.
"""

from __future__ import annotations

import numpy as np

from granpiv.piv import passes
from granpiv.piv.prepare import frame_level, prepare_frame
from granpiv.synth import render_disks
from tests.helpers import scenes as S


def _frames(k0, n):
    """Frames k0 .. k0 + n - 1 of a 400 x 400 paper-like scene whose clusters pass through
    each other (many windows fail validation: their neighbours fail too)."""
    sc = S.paper_scene(np.random.default_rng(3), size=400, speed=5.0)
    return [
        np.round(render_disks(sc.centers + k * sc.disp, S.RADIUS, (400, 400)) * 255).astype(
            np.uint8
        )
        for k in range(k0, k0 + n)
    ]


def test_a_refit_that_would_repeat_the_first_fit_takes_it_again(monkeypatch):
    st = passes.PIVSettings()
    frames = _frames(6, 3)
    level = frame_level(frames[0])
    pa, pb, pc = (prepare_frame(f, st, None, level) for f in frames)
    prev = passes.piv_prepared(pa, pb, st)
    real, real_refit = passes._fit, passes._refit_rows
    refits = []

    def counted(forget_starts):
        def fit(pa, pb, st, win, dr0, dc0, idx=None):
            out = real(pa, pb, st, win, dr0, dc0, idx)
            if forget_starts:  # no window's median rounds as a NaN start
                out.start = np.full_like(out.start, np.nan)
            return out

        def refit(pa, pb, st, win, dr0, dc0, idx):  # the second chance's re-fit
            refits.append(len(idx))
            return real_refit(pa, pb, st, win, dr0, dc0, idx)

        return fit, refit

    fields = []
    for forget in (False, True):
        fit, refit = counted(forget)
        monkeypatch.setattr(passes, "_fit", fit)
        monkeypatch.setattr(passes, "_refit_rows", refit)
        fields.append(passes.piv_prepared(pb, pc, st, (prev.u, prev.v)))
    here, full = fields
    for name in ("u", "v", "valid"):
        np.testing.assert_array_equal(getattr(here, name), getattr(full, name))
    assert np.sum(~full.valid & (full.mass > 0)) > 20  # the case is real: many windows fail
    assert refits[0] < refits[1]  # and some re-fits were taken from the first fit
