"""jamming_states (many fields at once, as the jamming stage calls it) gives each field the
numbers of a batch of that field alone (jamming_state): no sum runs across the fields."""

from __future__ import annotations

import numpy as np

from granpiv.analysis.jamming import jamming_state, jamming_states


def test_batch_equals_one_field_at_a_time():
    rng = np.random.default_rng(4)
    m, ny, nx = 9, 30, 40
    x = np.linspace(-20.0, 20.0, nx)
    u = rng.normal(0.0, 40.0, (m, ny, nx))
    u[rng.random(u.shape) < 0.2] = np.nan
    mass = rng.random((m, ny, nx)) * (rng.random((m, ny, nx)) < 0.7)
    mass[3] = 0.0  # a field without mass: NaN share
    xc = rng.uniform(-5.0, 5.0, m)
    kw = dict(directions=(1.0, -1.0), v0=50.0, velocity_fraction=0.5, u_cm=1.5)
    share, fl, fr = jamming_states(u, mass, x, x_contact=xc, **kw)
    assert np.isnan(share[3]) and np.isfinite(share[0])
    for i in range(m):
        st = jamming_state(u[i], mass[i], x, x_contact=float(xc[i]), **kw)
        np.testing.assert_array_equal([share[i], fl[i], fr[i]],
                                      [st.share, st.front_left, st.front_right])  # fmt: skip
