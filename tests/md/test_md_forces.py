"""Forces against the paper's formulas: F = −dV/dr, Verlet lists vs the O(N²) reference."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.md import ContactModel, State, contact_forces, elastic_energy
from tests.helpers.md_reference import naive_forces

GRADIENT_TOL = 1e-7  # relative, central differences with h = 1e-4 ξ
NEIGHBOUR_TOL = 1e-12  # relative to the largest force: same sums, different order


@pytest.mark.parametrize("r", [1.999, 1.99, 1.95, 1.8, 1.5])
def test_elastic_force_is_minus_gradient_of_hertz_potential(r):
    theta = 0.3
    x = np.array([[0.0, 0.0], [r * np.cos(theta), r * np.sin(theta)]])
    state = State(x, np.zeros_like(x))
    f, tq, nc = contact_forces(state, ContactModel())
    assert nc == 1
    h = 1e-4 * (2.0 - r)  # small against the overlap, so truncation error ~1e-9
    grad = np.zeros(2)
    for k in range(2):
        xp, xm = x.copy(), x.copy()
        xp[0, k] += h
        xm[0, k] -= h
        grad[k] = (elastic_energy(xp) - elastic_energy(xm)) / (2 * h)
    np.testing.assert_allclose(f[0], -grad, rtol=GRADIENT_TOL, atol=1e-14)
    np.testing.assert_array_equal(f[1], -f[0])  # Newton's third law, exactly
    assert np.all(tq == 0)  # no velocities, no friction


def _random_config(rng, n, side):
    x = rng.uniform(0, side, size=(n, 2))
    v = rng.normal(0, 1e-2, size=(n, 2))
    w = rng.normal(0, 1e-2, size=n)
    return State(x, v, w)


@pytest.mark.parametrize("clip", [False, True], ids=["literal", "clipped"])
@pytest.mark.parametrize(("n", "side"), [(400, 30.0), (300, 60.0), (500, 200.0), (1200, 31.0)],
                         ids=["dense-overlapping", "liquid", "gas", "many-pairs"])  # fmt: skip
def test_neighbour_lists_give_the_all_pairs_forces(rng, n, side, clip):
    state = _random_config(rng, n, side)
    model = ContactModel(A=10.0, beta=1.0, mu=0.5, clip_attractive=clip)
    f, tq, nc = contact_forces(state, model)
    fr, tqr, ncr = naive_forces(state.positions, state.velocities, state.omega, 10.0, 1.0, 0.5,
                                clip)  # fmt: skip
    assert nc == ncr
    scale = np.abs(fr).max()
    np.testing.assert_allclose(f, fr, rtol=0, atol=NEIGHBOUR_TOL * scale)
    np.testing.assert_allclose(tq, tqr, rtol=0, atol=NEIGHBOUR_TOL * scale)


def test_pair_forces_conserve_momentum_and_angular_momentum(rng):
    state = _random_config(rng, 400, 30.0)
    f, tq, _ = contact_forces(state, ContactModel())
    scale = np.abs(f).sum()
    assert abs(f[:, 0].sum()) < 1e-14 * scale and abs(f[:, 1].sum()) < 1e-14 * scale
    x = state.positions
    torque_total = np.sum(x[:, 0] * f[:, 1] - x[:, 1] * f[:, 0]) + tq.sum()
    assert abs(torque_total) < 1e-12 * scale * 30.0


def test_parallel_and_serial_pair_passes_agree_bit_for_bit(rng):
    import numba

    from granpiv.md import _kernels as K

    state = _random_config(rng, 1200, 31.0)
    lists = K.build_neighbours(state.positions, 2.1)
    assert lists[3].size > K.PAIR_PARALLEL_MIN  # the parallel branch is the one used
    args = (state.positions, state.velocities, state.omega)
    out = []
    for threads in (1, 2):
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        pf = np.empty((lists[3].size, 3))
        pc = np.empty(lists[3].size, np.bool_)
        K._pair_pass_parallel(lists[4], lists[3], *args, pf, pc, 10.0, 1.0, 0.5, False)
        out.append(pf.copy())
    pf = np.empty_like(out[0])
    K._pair_pass_serial(lists[4], lists[3], *args, pf, pc, 10.0, 1.0, 0.5, False)
    assert out[0].tobytes() == out[1].tobytes() == pf.tobytes()
