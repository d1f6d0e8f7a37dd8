"""E_T of velocity fields (granpiv.piv), the E0 plateau and the energy-drop onset."""

import numpy as np
import pytest

from granpiv.analysis.energy import energy_drop_onset, energy_plateau
from granpiv.errors import InputError
from granpiv.piv import translational_energy


def _reference_energy(u, v, w):
    total = 0.0
    for i in range(u.shape[0]):
        for j in range(u.shape[1]):
            if w[i, j] > 0 and np.isfinite(u[i, j]) and np.isfinite(v[i, j]):
                total += 0.5 * w[i, j] * (u[i, j] ** 2 + v[i, j] ** 2)
    return total


def test_energy_matches_the_obvious_loop_and_ignores_empty_windows(rng):
    u, v = rng.normal(size=(2, 7, 9))
    w = rng.uniform(0, 100, (7, 9))
    w[0, :3] = 0
    u[1, 1] = np.nan
    v[1, 1] = np.nan
    w[1, 1] = 50  # a massive window with no vector counts nothing
    assert translational_energy(w, u, v) == pytest.approx(_reference_energy(u, v, w))


def test_energy_of_a_stack_is_per_pair(rng):
    u, v = rng.normal(size=(2, 3, 4, 5))
    w = rng.uniform(0, 1, (3, 4, 5))
    e = translational_energy(w, u, v)
    assert e.shape == (3,)
    assert e[2] == pytest.approx(_reference_energy(u[2], v[2], w[2]))


def test_plateau_averages_the_last_pre_contact_pairs_and_onset_finds_the_drop():
    t = np.arange(-20, 20) * 0.01
    E = np.where(t < 0, 100.0 + np.tile([1.0, -1.0], 20), 100.0 * np.exp(-t / 0.02))
    p = energy_plateau(t, E, n_pairs=10)
    assert p.E0 == pytest.approx(100.0) and p.n == 10
    assert p.E0_std == pytest.approx(np.std(np.tile([1.0, -1.0], 5), ddof=1))
    assert energy_drop_onset(t, E, p) == pytest.approx(0.01)


def test_no_pre_contact_pair_is_an_error():
    with pytest.raises(InputError, match="before the clusters touch"):
        energy_plateau(np.array([0.0, 0.01]), np.array([1.0, 1.0]))
