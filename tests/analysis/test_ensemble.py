"""granpiv.analysis.ensemble: common grid, point statistics, pooled P(v), ensemble fits."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.analysis import ensemble as ens
from granpiv.errors import InputError

EXACT = 1e-12  # linear interpolation of linear functions and means of equal values: round-off
FIT_TOL = 1e-9  # a power law fitted to exact power-law points (log-space least squares)


def test_identical_members_have_sd_zero_and_their_own_curve():
    t = np.linspace(-0.1, 0.5, 61)
    y = np.exp(-(t**2) / 0.01)
    st = ens.curve_stats([t, t.copy()], [y, y.copy()])
    assert np.array_equal(st.grid, np.clip(st.grid, t[0], t[-1]))
    assert np.allclose(st.grid, t, atol=EXACT)  # the grid is the members' own samples
    assert np.all(st.sd == 0.0)
    assert np.allclose(st.mean, y, atol=EXACT)
    assert np.all(st.n == 2)


def test_mean_sd_min_max_of_two_linear_members_on_their_common_range():
    # member 1 covers [0, 1], member 2 [0.2, 1.5] sampled differently: common range [0.2, 1]
    t1, t2 = np.linspace(0, 1, 11), np.linspace(0.2, 1.5, 27)
    st = ens.curve_stats([t1, t2], [2 * t1 + 1, -t2 + 3], step=0.05)
    assert st.grid[0] == pytest.approx(0.2) and st.grid[-1] == pytest.approx(1.0)
    a, b = 2 * st.grid + 1, -st.grid + 3
    assert np.allclose(st.mean, (a + b) / 2, atol=EXACT)
    assert np.allclose(st.sd, np.abs(a - b) / np.sqrt(2), atol=EXACT)  # sample sd, ddof = 1
    assert np.allclose(st.min, np.minimum(a, b), atol=EXACT)
    assert np.allclose(st.max, np.maximum(a, b), atol=EXACT)


def test_no_common_range_is_refused():
    with pytest.raises(InputError, match="no common range"):
        ens.common_grid([np.array([0.0, 1.0]), np.array([2.0, 3.0])])
    with pytest.raises(InputError, match="at least one member"):
        ens.common_grid([])


def test_on_grid_is_nan_outside_the_member_and_next_to_its_nans():
    x = np.array([0.0, 1.0, 2.0, 3.0])
    y = np.array([0.0, np.nan, 2.0, 3.0])
    g = np.array([-1.0, 0.5, 2.5, 4.0])
    out = ens.on_grid(x, y, g)
    assert np.isnan(out[0]) and np.isnan(out[1]) and np.isnan(out[3])
    assert out[2] == pytest.approx(2.5)


def test_stack_stats_counts_members_per_point():
    s = np.array([[1.0, np.nan, 3.0], [3.0, 5.0, np.nan]])
    st = ens.stack_stats(s)
    assert list(st.n) == [2, 1, 1]
    assert st.mean[0] == 2.0 and st.sd[1] == 0.0 and st.mean[1] == 5.0


@pytest.mark.parametrize("p", [0.7, 1.0, 1.6])
def test_sigma_exponent_of_members_on_one_power_law(p):
    tau = np.linspace(0.05, 1.2, 40)
    members = [c * tau**p for c in (0.8, 1.0, 1.2)]  # different amplitudes, same exponent
    st = ens.curve_stats([tau] * 3, members)
    fit = ens.sigma_exponent(st.grid, st.mean, fit_tau=(0.2, 0.8))
    assert fit.exponent == pytest.approx(p, abs=FIT_TOL)


def test_decay_gamma_of_a_power_law():
    dt, t_jam, gamma = 0.01, 0.06, 1.3
    t_after = np.arange(1, 200) * dt
    e = 0.3 * t_after**-gamma
    d = ens.decay_gamma(t_after, e, t_jam=t_jam, dt=dt)
    assert d.gamma == pytest.approx(gamma, abs=FIT_TOL)
    assert d.gamma_ci[0] - FIT_TOL <= gamma <= d.gamma_ci[1] + FIT_TOL


def test_pooled_distribution_is_normalised_and_averages_members():
    edges = np.linspace(-3, 3, 61)
    c = 0.5 * (edges[1:] + edges[:-1])
    bw = edges[1] - edges[0]
    h1 = np.exp(-(c**2) / 2)
    h2 = np.exp(-np.abs(c))
    h1 /= h1.sum() * bw
    h2 /= h2.sum() * bw
    st = ens.pooled_distribution([h1, h2], edges)
    assert np.sum(st.mean) * bw == pytest.approx(1.0, abs=EXACT)
    assert np.allclose(st.mean, (h1 + h2) / 2, atol=EXACT)
    with pytest.raises(InputError, match="bins"):
        ens.pooled_distribution([h1[:-1]], edges)
