"""jamming_states (many fields at once, its numba kernel; as the jamming stage calls it)
against a NumPy reference of one field at a time, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.analysis.jamming import jamming_state, jamming_states


def _reference(u, mass, x, x_contact, directions, v0, velocity_fraction, u_cm, in_cluster=None):
    """One field's jammed share and fronts with NumPy (the implementation before the kernel)."""
    left = x < x_contact
    d = np.where(left, directions[0], directions[1])
    along = (u - u_cm) * d[None, :]
    ok = (mass > 0) & np.isfinite(along)
    if in_cluster is not None:
        ok &= in_cluster
    mo = np.where(ok, mass, 0.0)
    mt = mo.sum(axis=0)
    mj = np.where(along < velocity_fraction * v0, mo, 0.0).sum(axis=0)
    total = mt.sum()
    share = float(mj.sum() / total) if total > 0 else float("nan")

    def front(order):
        out = float("nan")
        for k in order:
            if mt[k] <= 0:
                continue
            if mj[k] / mt[k] >= 0.5:
                out = float(x[k])
            else:
                break
        return out

    sl, sr = np.flatnonzero(left), np.flatnonzero(~left)
    return share, front(sl[::-1]), front(sr)


@pytest.mark.parametrize("masked", [False, True])
def test_batch_equals_the_numpy_reference_field_by_field(masked):
    rng = np.random.default_rng(4 + masked)
    m, ny, nx = 12, 30, 40
    x = np.linspace(-20.0, 20.0, nx)
    u = rng.normal(0.0, 40.0, (m, ny, nx))
    u[:, :, :8] = rng.normal(2.0, 3.0, (m, ny, 8))  # slow (jammed) outer columns: fronts there
    u[rng.random(u.shape) < 0.2] = np.nan
    mass = rng.random((m, ny, nx)) * (rng.random((m, ny, nx)) < 0.7)
    mass[3] = 0.0  # a field without mass: NaN share
    keep = rng.random((ny, nx)) < 0.8 if masked else None
    xc = rng.uniform(-5.0, 5.0, m)
    kw = dict(directions=(1.0, -1.0), v0=50.0, velocity_fraction=0.5, u_cm=1.5)
    share, fl, fr = jamming_states(u, mass, x, x_contact=xc, in_cluster=keep, **kw)
    assert np.isnan(share[3]) and np.isfinite(share[0]) and np.isfinite(fl).any()
    for i in range(m):
        want = _reference(u[i], mass[i], x, xc[i], kw["directions"], 50.0, 0.5, 1.5, keep)
        np.testing.assert_array_equal([share[i], fl[i], fr[i]], want)
        st = jamming_state(u[i], mass[i], x, x_contact=float(xc[i]), in_cluster=keep, **kw)
        np.testing.assert_array_equal([st.share, st.front_left, st.front_right], want)
