"""Window weights count every white pixel once; E_T = sum 1/2 m_w |v_w|^2."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.errors import InputError
from granpiv.piv import make_grid, piv_pair, translational_energy, window_weights
from granpiv.piv.energy import field_energy, mass_and_weights
from tests.helpers.scenes import translation_pair

REL = 1e-9


def reference_weights(binary, grid):
    """Loops: count the windows over each pixel, then share each white pixel among them."""
    h, w = binary.shape
    count = np.zeros((h, w))
    for r in grid.r0:
        for c in grid.c0:
            count[r : r + grid.window, c : c + grid.window] += 1
    out = np.zeros((len(grid.r0), len(grid.c0)))
    for j, r in enumerate(grid.r0):
        for i, c in enumerate(grid.c0):
            blk = binary[r : r + grid.window, c : c + grid.window]
            cnt = count[r : r + grid.window, c : c + grid.window]
            out[j, i] = np.sum(blk / cnt)
    return out, count


@pytest.mark.parametrize(
    "shape,window,step",
    [((97, 131), 32, 16), ((80, 80), 16, 5), ((64, 70), 16, 16), ((50, 61), 12, 20)],
)
def test_weights_match_reference_and_count_each_white_pixel_once(rng, shape, window, step):
    binary = rng.random(shape) < 0.4
    g = make_grid(shape, window, step)
    got = window_weights(binary, g)
    want, count = reference_weights(binary, g)
    np.testing.assert_allclose(got, want, rtol=REL, atol=1e-9)
    assert got.sum() == pytest.approx(np.count_nonzero(binary & (count > 0)), rel=REL)


@pytest.mark.parametrize(
    "shape,window,step",
    [
        ((97, 131), 32, 16),
        ((150, 163), 16, 8),
        ((88, 90), 24, 8),
        ((61, 70), 16, 32),
        ((75, 99), 24, 12),
        ((99, 120), 16, 24),
    ],
)
def test_block_mass_and_weights_match_the_pixel_reference(rng, shape, window, step):
    """The g x g block path (g = gcd(window, step) >= 4) against the per-pixel reference
    and against the NumPy block path it replaced (bit for bit)."""
    binary = rng.random(shape) < 0.4
    g = make_grid(shape, window, step)
    mass, weight = mass_and_weights(binary, g)
    want, _ = reference_weights(binary, g)
    np.testing.assert_allclose(weight, want, rtol=REL, atol=1e-9)
    ref_mass = np.array(
        [[binary[r : r + window, c : c + window].sum() for c in g.c0] for r in g.r0]
    )
    np.testing.assert_array_equal(mass, ref_mass)
    # the kernel gives the former NumPy block path's numbers bit for bit
    for got, want in zip((mass, weight), numpy_block_mass_and_weights(binary, g), strict=True):
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize(
    "shape,window,step",
    [((97, 131), 32, 16), ((120, 90), 16, 8), ((101, 77), 24, 16), ((70, 95), 12, 20),
     ((64, 64), 16, 16), ((83, 66), 24, 12)],
)  # fmt: skip
def test_lattice_integral_gives_the_numbers_of_the_whole_integral_image(rng, shape, window, step):
    """mass_and_weights from the integral image at the grid's block lattice only (origins
    not 0: the grid's margins) equals it from the whole image, bit for bit; a lattice of
    another grid is not used (the binary frame's own integral image is)."""
    import cv2

    from granpiv.piv.energy import LatticeIntegral, block_lattice

    binary = rng.random(shape) < 0.4
    binary[:, :3] = True  # white at the borders
    binary[-2:, :] = True
    grid = make_grid(shape, window, step)
    integ = cv2.integral(binary.view(np.uint8), sdepth=cv2.CV_32S)
    r0, c0, g, m, n = block_lattice(grid)
    assert g == np.gcd(window, step) and (r0, c0) == (grid.r0[0], grid.c0[0])
    assert r0 + g * (m - 1) == grid.r0[-1] + window and c0 + g * (n - 1) == grid.c0[-1] + window
    values = np.ascontiguousarray(integ[r0 : r0 + g * m : g, c0 : c0 + g * n : g])
    want = mass_and_weights(binary, grid, integ)
    got = mass_and_weights(binary, grid, LatticeIntegral(values, r0, c0, g))
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)
    wrong = LatticeIntegral(np.zeros_like(values), r0 + 1, c0, g)  # not this grid's lattice
    for a, b in zip(mass_and_weights(binary, grid, wrong), want, strict=True):
        np.testing.assert_array_equal(a, b)
    short = LatticeIntegral(np.zeros_like(values[:-1]), r0, c0, g)  # too few rows
    for a, b in zip(mass_and_weights(binary, grid, short), want, strict=True):
        np.testing.assert_array_equal(a, b)


def test_no_block_lattice_below_a_divisor_of_4():
    from granpiv.piv.energy import block_lattice

    assert block_lattice(make_grid((80, 80), 16, 6)) is None  # g = 2: the whole image is read
    assert block_lattice(make_grid((80, 80), 15, 5))[2] == 5


def numpy_block_mass_and_weights(binary, grid):
    """The NumPy block path that mass_and_weights used before its kernel (issue 17)."""
    import math

    import cv2

    integ = cv2.integral(binary.astype(np.uint8), sdepth=cv2.CV_32S)
    g = math.gcd(grid.window, grid.step)
    nb, sb = grid.window // g, grid.step // g
    ny, nx = grid.n
    shape = ((ny - 1) * sb + nb, (nx - 1) * sb + nb)
    rows = grid.r0[0] + g * np.arange(shape[0] + 1)
    cols = grid.c0[0] + g * np.arange(shape[1] + 1)
    corner = integ[np.ix_(rows, cols)].astype(np.float64)
    blocks = corner[1:, 1:] - corner[:-1, 1:] - corner[1:, :-1] + corner[:-1, :-1]
    cover_r = np.zeros(shape[0])
    cover_c = np.zeros(shape[1])
    for k in range(nb):
        cover_r[k + sb * np.arange(ny)] += 1
        cover_c[k + sb * np.arange(nx)] += 1
    cover = cover_r[:, None] * cover_c[None, :]
    share = np.where(cover > 0, blocks / np.maximum(cover, 1.0), 0.0)

    def window_sum(f):
        out = np.zeros((ny, nx))
        for p in range(nb):
            for q in range(nb):
                out += f[p : p + sb * (ny - 1) + 1 : sb, q : q + sb * (nx - 1) + 1 : sb]
        return out

    return window_sum(blocks), window_sum(share)


def test_uniform_translation_energy_is_half_mass_speed_squared():
    rng = np.random.default_rng(2)
    shift = (2.5, -1.5)
    a, b = translation_pair(rng, (192, 192), shift)
    f = piv_pair(a, b, window=32, step=16)
    covered = f.weight.sum()
    e_true = 0.5 * covered * (shift[0] ** 2 + shift[1] ** 2)
    assert field_energy(f) == pytest.approx(e_true, rel=0.01)
    # with overlapping windows, the raw masses would count each pixel ~4 times
    assert translational_energy(f.mass, f.u, f.v) > 3 * e_true


def test_energy_of_stacked_fields_and_nan_windows():
    w = np.ones((3, 2, 2))
    u = np.full((3, 2, 2), 2.0)
    v = np.zeros((3, 2, 2))
    u[1, 0, 0] = np.nan
    e = translational_energy(w, u, v)
    np.testing.assert_allclose(e, [8.0, 6.0, 8.0])
    with pytest.raises(InputError):
        translational_energy(np.ones((2, 2)), np.ones((2, 3)), np.ones((2, 2)))
