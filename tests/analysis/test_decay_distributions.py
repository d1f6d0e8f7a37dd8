"""Late decay exponent, and mass-weighted velocity distributions."""

import numpy as np
import pytest

from granpiv.analysis.decay import late_decay
from granpiv.analysis.distributions import (
    kurtosis_support,
    nearest_indices,
    one_particle_floor,
    tail_fits,
    velocity_histogram,
    weighted_kurtosis,
)

GAMMA_TOL = 0.05
KURTOSIS_TOL = 0.3
SLOPE_TOL = 0.15


def test_late_decay_recovers_gamma_with_an_interval(rng):
    t_jam, dt = 0.1, 0.01
    t = np.arange(1, 2000) * dt
    after = t - t_jam
    e = np.where(after > 0, 0.2 * np.clip(after, 1e-9, None) ** -1.8, 1.0)
    e *= np.exp(0.03 * rng.standard_normal(t.size))
    fit = late_decay(t, e, t_jam=t_jam, dt=dt)
    assert abs(fit.gamma - 1.8) < GAMMA_TOL
    assert fit.gamma_ci[0] < 1.8 < fit.gamma_ci[1]
    assert fit.automatic and fit.fit_range[0] == pytest.approx(t_jam)
    given = late_decay(t, e, t_jam=t_jam, dt=dt, fit_range=(1.0, 10.0))
    assert given.fit_range == (1.0, 10.0) and abs(given.gamma - 1.8) < GAMMA_TOL


def test_gaussian_samples_integrate_to_one_and_have_kurtosis_three(rng):
    v = rng.normal(0, 0.4, 200_000)
    w = rng.uniform(0.5, 1.5, v.size)  # masses
    edges = np.linspace(-3, 3, 61)
    P, mass_in = velocity_histogram(v, w, edges)
    assert np.sum(P * np.diff(edges)) == pytest.approx(1.0)
    assert mass_in == pytest.approx(w.sum(), rel=1e-6)
    assert abs(weighted_kurtosis(v, w) - 3.0) < KURTOSIS_TOL
    c = 0.5 * (edges[1:] + edges[:-1])
    tf = tail_fits(c, P, tail_min=0.5, floor=1e-3)
    assert tf.gauss_rms < tf.exp_rms  # a Gaussian is better described by the Gaussian form
    assert tf.gauss_width == pytest.approx(0.4, rel=0.05)


def test_exponential_tails_are_found(rng):
    lam = 0.3
    v = rng.laplace(0, lam, 200_000)
    edges = np.linspace(-3, 3, 61)
    P, _ = velocity_histogram(v, np.ones_like(v), edges)
    c = 0.5 * (edges[1:] + edges[:-1])
    tf = tail_fits(c, P, tail_min=0.3, floor=1e-3)
    assert abs(tf.exp_slope + 1 / lam) < SLOPE_TOL / lam
    assert tf.exp_rms < tf.gauss_rms
    assert abs(weighted_kurtosis(v, np.ones_like(v)) - 6.0) < 2 * KURTOSIS_TOL


def test_kurtosis_support_counts_the_windows_carrying_the_fourth_moment(rng):
    # n equal terms: n; one window far off a spike: 1
    assert kurtosis_support(np.array([1.0, -1.0] * 50), np.ones(100)) == pytest.approx(100)
    spike = np.r_[np.zeros(999), 5.0]
    assert kurtosis_support(spike, np.ones(1000)) == pytest.approx(1.0, abs=0.01)
    # known limits: n E[x^4]^2 / E[x^8] = n / 11.67 for a Gaussian, n / 70 for an exponential
    n = 400_000
    assert kurtosis_support(rng.normal(0, 1, n), np.ones(n)) / n == pytest.approx(9 / 105, rel=0.1)
    lap = kurtosis_support(rng.laplace(0, 1, n), np.ones(n)) / n
    assert lap == pytest.approx(1 / 70, rel=0.3)
    # weights count as mass: a window of weight 0 carries nothing
    assert kurtosis_support(np.r_[spike, 50.0], np.r_[np.ones(1000), 0.0]) == pytest.approx(
        1.0, abs=0.01
    )
    assert np.isnan(kurtosis_support(np.zeros(10), np.ones(10)))  # no fourth moment at all


def test_mass_weighting_counts_mass_not_windows():
    v = np.array([1.0, -1.0])
    w = np.array([3.0, 1.0])
    P, _ = velocity_histogram(v, w, np.array([-2.0, 0.0, 2.0]))
    assert P[1] / P[0] == pytest.approx(3.0)


def test_one_particle_floor_is_one_particle_in_one_bin():
    floor = one_particle_floor(314.0, 314.0 * 100, 0.1)
    assert floor == pytest.approx(1 / (100 * 0.1))


def test_nearest_indices_default_times():
    t = np.arange(-5, 50) * 0.01
    assert nearest_indices(t, [-np.inf, 0.2, 9.0]) == [4, 25, 54]
