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
    # 20 pre-contact pairs whose energy rises (so the first, the last and all pairs have
    # different means), +-1 alternation for a spread; at and after t = 0 the energy drops
    t = np.arange(-20, 20) * 0.01
    pre = 100.0 + 2.0 * np.arange(20) + np.tile([1.0, -1.0], 10)
    E = np.concatenate([pre, 50.0 * np.exp(-t[20:] / 0.02)])
    p = energy_plateau(t, E, n_pairs=10)
    last = pre[-10:]  # 121, 121, 125, 125, ..., 137, 137: mean 129
    assert p.E0 == pytest.approx(129.0) and p.n == 10
    assert p.E0 == pytest.approx(last.mean())
    assert p.E0_std == pytest.approx(np.sqrt(np.sum((last - 129.0) ** 2) / 9))  # ddof = 1
    assert energy_plateau(t, E, n_pairs=0).E0 == pytest.approx(pre.mean())  # 0: all of them
    # on a level plateau the onset is the first post-contact pair (t = 0 is post-contact)
    level = np.where(t < 0, 100.0 + np.tile([1.0, -1.0], 20), E)
    assert energy_drop_onset(t, level, energy_plateau(t, level)) == pytest.approx(0.0)


def test_onset_needs_a_sustained_drop_beyond_the_relative_floor():
    t = np.arange(-10, 10) * 0.01
    E = np.full(20, 100.0)  # a flat plateau: no spread, so the 2 % floor decides
    p = energy_plateau(t, E, n_pairs=5)
    assert p.E0_std == 0.0
    dip = E.copy()
    dip[12] = 50.0  # one pair low, then back: not an onset
    dip[15:] = 97.0  # 3 % below, sustained: the onset
    assert energy_drop_onset(t, dip, p) == pytest.approx(t[15])
    shallow = E.copy()
    shallow[12:] = 99.0  # 1 % below, within the 2 % floor: no onset
    assert np.isnan(energy_drop_onset(t, shallow, p))


def test_no_pre_contact_pair_is_an_error():
    with pytest.raises(InputError, match="before the clusters touch"):
        energy_plateau(np.array([0.0, 0.01]), np.array([1.0, 1.0]))
