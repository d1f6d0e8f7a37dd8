"""The fit path's fused kernels (issue 17) against the NumPy steps they replaced, bit for bit.

Validation (``passes._validate``), the second chance (``passes._second_chance``), the
predictor's holes (``passes._fill_predictor``) and the body pass's test for windows of large
bodies only (``_body_kernels._large_only``) on random inputs: NaNs, windows without mass,
unconverged and singular fits, good matches, thresholds met exactly.
"""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.piv import _body_kernels as BK
from granpiv.piv import passes
from granpiv.piv.grid import make_grid
from granpiv.piv.validate import normalized_median_test, replace_outliers

SHAPE = (23, 31)


def _fields(rng, share_mass=0.6):
    """A fit's fields: u, v, lambda, q, converged, on windows with mass (the others NaN)."""
    has = rng.random(SHAPE) < share_mass
    u = np.where(has, rng.normal(0.0, 0.3, SHAPE), np.nan)
    v = np.where(has, rng.normal(0.0, 0.3, SHAPE), np.nan)
    wild = has & (rng.random(SHAPE) < 0.1)
    u[wild] += rng.normal(0.0, 3.0, wild.sum())
    lam = np.where(has, rng.choice([1e-6, 1e-5, 0.01, np.inf], SHAPE), np.nan)
    q = np.where(has, rng.choice([0.001, 0.02, 0.03, 0.5], SHAPE), np.nan)
    singular = has & (rng.random(SHAPE) < 0.05)
    u[singular] = v[singular] = lam[singular] = q[singular] = np.nan
    conv = has & (rng.random(SHAPE) < 0.9)
    return has, u, v, lam, q, conv


def _validate_numpy(u, v, lam, st, *, ratio=None, keep=None, where=None, q=None, q_good=None):
    """``passes._validate`` before its kernel (09a7800)."""
    valid = np.isfinite(u) & (lam >= passes.MIN_GRADIENT_EIGEN)
    if ratio is not None:
        valid &= ratio >= st.min_peak_ratio
    if keep is not None:
        valid |= keep
    good = q <= q_good if q is not None and st.body_fit else None
    test = valid if good is None else valid & ~good
    passed = normalized_median_test(
        np.where(valid, u, np.nan),
        np.where(valid, v, np.nan),
        threshold=st.median_threshold,
        eps=st.median_eps,
        where=test if where is None else test & where,
    )
    if good is not None:
        passed |= good
    return valid & passed


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("body_fit", [True, False])
def test_validation_is_the_numpy_steps(seed, body_fit):
    rng = np.random.default_rng(seed)
    st = passes.PIVSettings(body_fit=body_fit, min_peak_ratio=1.2)
    has, u, v, lam, q, conv = _fields(rng)
    sel = np.flatnonzero(has)
    ratio = rng.choice([1.0, 1.2, 2.0, np.nan], SHAPE)
    keep = has & (rng.random(SHAPE) < 0.3)
    where = rng.random(SHAPE) < 0.5
    cases = [
        ({"q": q, "q_good": 0.02, "conv": conv}, {"q": q, "q_good": 0.02}, True),
        ({"ratio": ratio, "q": q, "q_good": 0.02}, {"ratio": ratio, "q": q, "q_good": 0.02}, False),
        ({"keep": keep, "where": where, "q": q, "q_good": 0.03}, None, False),
        ({}, None, False),
    ]
    for kw, ref_kw, with_conv in cases:
        ref_kw = kw if ref_kw is None else ref_kw
        uu = np.where(conv, u, np.nan) if with_conv else u
        want = _validate_numpy(uu, v, lam, st, **ref_kw)
        got = passes._validate(u, v, lam, st, sel, **kw)
        np.testing.assert_array_equal(got, want)
        assert 0 < want.sum() < has.sum()  # both verdicts occur


def _second_chance_numpy(pa, pb, st, win, fit, valid, bad, ratio_ok):
    """``passes._second_chance`` before its kernels (09a7800)."""
    u, v = fit.u, fit.v
    ru, rv = replace_outliers(np.where(valid, u, np.nan), np.where(valid, v, np.nan), bad)
    idx = np.flatnonzero(bad & np.isfinite(ru))
    dr0, dc0 = -rv.ravel()[idx], ru.ravel()[idx]
    same = np.floor(dr0 + 0.5) == np.floor(fit.start[0].ravel()[idx] + 0.5)
    same &= np.floor(dc0 + 0.5) == np.floor(fit.start[1].ravel()[idx] + 0.5)
    if fit.body is not None:
        same &= ~fit.body.ravel()[idx]
    refit = passes._fit(pa, pb, st, win, dr0[~same], dc0[~same], idx[~same])
    k = idx[same]
    for name in ("u", "v", "lam", "q"):
        getattr(refit, name).ravel()[k] = getattr(fit, name).ravel()[k]
    u2 = np.where(valid, u, refit.u)
    v2 = np.where(valid, v, refit.v)
    ok2 = _validate_numpy(u2, v2, refit.lam, st, keep=valid, where=bad, q=refit.q,
                          q_good=fit.q_good)  # fmt: skip
    rescued = bad & ok2 & ratio_ok
    u = np.where(rescued, u2, u)
    v = np.where(rescued, v2, v)
    valid = valid | rescued
    bad = bad & ~rescued
    ru, rv = replace_outliers(np.where(valid, u, np.nan), np.where(valid, v, np.nan), bad)
    return np.where(bad, ru, u), np.where(bad, rv, v), valid


def _fake_fit(rng_seed):
    """A stand-in for the fine fit: each window's result a fixed function of its index and
    its start's rounding (as the real fit's), some singular, some matching well."""

    def fit(pa, pb, st, win, dr0, dc0, idx=None):
        idx = np.asarray(idx, np.int64)
        n = win.r0.size
        out = passes._Fit(*(np.full(n, np.nan) for _ in range(3)), np.zeros(n, bool),
                          np.full(n, np.nan), start=np.full((2, n), np.nan))  # fmt: skip
        key = idx * 7 + np.floor(np.asarray(dr0) + 0.5) * 3 + np.floor(np.asarray(dc0) + 0.5)
        r = np.random.default_rng(rng_seed + np.abs(key).astype(np.int64) % 1000)
        out.u[idx] = np.asarray(dc0) + r.normal(0, 0.2, idx.size)
        out.v[idx] = -np.asarray(dr0) + r.normal(0, 0.2, idx.size)
        out.lam[idx] = r.choice([1e-6, 0.01], idx.size, p=[0.1, 0.9])
        out.q[idx] = r.choice([0.001, 0.5], idx.size)
        out.conv[idx] = True
        for name in ("u", "v", "lam", "conv", "q"):
            setattr(out, name, getattr(out, name).reshape(win.shape))
        out.start = out.start.reshape(2, *win.shape)
        return out

    return fit


def _fake_rows(rng_seed):
    """:func:`_fake_fit`'s results as the fine fit's rows (``passes._refit_rows``: dr, dc,
    lambda, used, converged, q), for the second chance's re-fits."""
    fake = _fake_fit(rng_seed)

    def rows(pa, pb, st, win, dr0, dc0, idx):
        f = fake(pa, pb, st, win, dr0, dc0, idx)
        idx = np.asarray(idx, np.int64)
        cols = (-f.v, f.u, f.lam, np.zeros(win.shape), f.conv, f.q)
        return np.stack([np.asarray(c, float).ravel()[idx] for c in cols], axis=1)

    return rows


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("body", [True, False])
def test_second_chance_is_the_numpy_steps(monkeypatch, seed, body):
    rng = np.random.default_rng(100 + seed)
    st = passes.PIVSettings()
    has, u, v, lam, q, conv = _fields(rng)
    ny, nx = SHAPE
    grid = make_grid((8 * ny + 8, 8 * nx + 8), 16, 8)
    assert grid.n == SHAPE
    zeros = np.zeros(ny * nx, np.int64)
    win = passes._Windows(grid, zeros, zeros, np.flatnonzero(has), 5, has.astype(float))
    start = np.stack([-v, u]) + rng.choice([0.0, 0.4, 1.0], (2, *SHAPE))
    fit = passes._Fit(u, v, lam, conv, q, q_good=0.02, start=start)
    if body:
        fit.body = has & (rng.random(SHAPE) < 0.2)
    valid = has & (rng.random(SHAPE) < 0.7)
    bad = has & ~valid
    ratio_ok = rng.random(SHAPE) < 0.8
    monkeypatch.setattr(passes, "_fit", _fake_fit(seed))
    monkeypatch.setattr(passes, "_refit_rows", _fake_rows(seed))
    want = _second_chance_numpy(None, None, st, win, fit, valid, bad, ratio_ok)
    got = passes._second_chance(None, None, st, win, fit, valid, bad, ratio_ok)
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)
    rescued = got[2] & bad
    assert 0 < rescued.sum() < bad.sum()  # some re-fits taken, some replaced


def _fill_numpy(u, v, need):
    """``passes._fill_predictor`` before its kernel (09a7800)."""
    hole = need & ~(np.isfinite(u) & np.isfinite(v))
    if hole.any():
        u, v = replace_outliers(u, v, hole, max_radius=3)
        hole = need & ~(np.isfinite(u) & np.isfinite(v))
        if hole.any():
            u = np.where(hole, 0.0, u)
            v = np.where(hole, 0.0, v)
    return u, v


@pytest.mark.parametrize("nan_share", [0.0, 0.2, 0.9, 1.0])
def test_predictor_holes_are_the_numpy_steps(nan_share):
    rng = np.random.default_rng(7)
    u, v = rng.normal(size=(2, *SHAPE))
    gone = rng.random(SHAPE) < nan_share
    u[gone] = np.nan
    v[gone & (rng.random(SHAPE) < 0.5)] = np.nan
    need = rng.random(SHAPE) < 0.5
    got = passes._fill_predictor(u, v, np.flatnonzero(need))
    for a, b in zip(got, _fill_numpy(u, v, need), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("seed", range(4))
def test_a_window_of_large_bodies_only_is_told_as_by_counting_its_bodies(seed):
    """``_large_only`` against ``_window_bodies``' units (the windows whose only unit is the
    large part, or none) on random blobs labelled as the body pass labels them."""
    rng = np.random.default_rng(seed)
    h = w = 96
    white = np.zeros((h, w), bool)
    for r, c, s in zip(*rng.integers(0, 90, (2, 40)), rng.integers(1, 30, 40), strict=True):
        white[r : r + s, c : c + rng.integers(1, 8)] = True  # small specks and large slabs
    lab = np.zeros((h, w), np.int32)
    runs = np.empty((3, h * w), np.int32)
    bodies = np.empty((h * w, 10), np.int64)
    done = np.zeros((h // BK.TILE, w // BK.TILE), bool)
    cells = np.zeros((BK.CELL_SLOTS + 1, h // BK.CELL, w // BK.CELL), np.int32)
    wl = np.empty(257, np.int64)
    wm = np.zeros(257)
    n_runs = n_bodies = 0
    seen = {True: 0, False: 0}
    win, cap, rz = 16, 120, 4
    for k, (r0, c0) in enumerate(rng.integers(0, h - win, (300, 2))):
        r0, c0 = int(r0) // 8 * 8, int(c0) // 8 * 8
        r1, c1 = r0 + win, c0 + win
        n_runs, nb = BK._label_rect(white, lab, done, runs, n_runs, bodies, n_bodies, r0, r1,
                                    c0, c1, cap, rz)  # fmt: skip
        for t in range(n_bodies, nb):
            bodies[t, 8] = -1
            BK._register(cells, bodies[t], t)
        n_bodies = nb
        mass = float(white[r0:r1, c0:c1].sum())
        nl = BK._window_bodies(white, lab, runs, bodies, cells, k, r0, r1, c0, c1, mass, wl, wm)
        counted = not (nl > 1 or (nl == 1 and wl[0] != -1))
        assert BK._large_only(white, lab, r0, r1, c0, c1) == counted
        seen[counted] += 1
    assert seen[True] > 10 and seen[False] > 10
