"""Window weights that count every white pixel once, and the translational kinetic energy.

With windows of ``window`` px every ``step`` px a pixel lies in ``n(r, c) = n_r(r) n_c(c)``
windows (4 inside the grid for a 32 px window and 16 px step).  The weight of window w is

    m_w = sum over the white pixels p of w of 1 / n(p),

so ``sum_w m_w`` equals the number of white pixels covered by the grid: every white pixel counts
once.  The translational energy of a field is

    E_T = sum_w 1/2 m_w |v_w|^2,

i.e. every white pixel carries the mean of |v|^2 over the windows that contain it.  Without
overlap (``step >= window``) ``m_w`` is the window's mass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from granpiv.errors import InputError
from granpiv.piv.grid import Grid


def coverage_count(grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """Number of windows covering each row, shape (h,), and each column, shape (w,)."""
    h, w = grid.shape

    def count(starts: np.ndarray, size: int) -> np.ndarray:
        d = np.zeros(size + 1, np.int64)
        np.add.at(d, starts, 1)
        np.add.at(d, np.minimum(starts + grid.window, size), -1)
        return np.cumsum(d)[:size]

    return count(grid.r0, h), count(grid.c0, w)


def window_weights(
    binary: np.ndarray, grid: Grid, integral: np.ndarray | None = None
) -> np.ndarray:
    """Mass share of each window, white pixels, shape (ny, nx) (module docstring).

    Exact: the window edges cut the image into cells of constant coverage count; the white
    count of every cell comes from one integral image and is shared among its windows.

    Parameters
    ----------
    binary : ndarray of shape (h, w), bool
        Binary frame a.
    grid : Grid
    integral : ndarray of shape (h + 1, w + 1), optional
        The integral image of ``binary != 0`` (``cv2.integral``), when already computed.
    """
    import cv2

    b = np.asarray(binary)
    if b.shape != tuple(grid.shape):
        raise InputError(f"binary frame {b.shape} does not match the grid {grid.shape}")
    h, w = b.shape
    nr, nc = coverage_count(grid)
    br = np.unique(np.r_[0, grid.r0, grid.r0 + grid.window, h])
    bc = np.unique(np.r_[0, grid.c0, grid.c0 + grid.window, w])
    if integral is not None and integral.shape == (h + 1, w + 1):
        integ = integral
    else:
        integ = cv2.integral(np.ascontiguousarray(b != 0, dtype=np.uint8), sdepth=cv2.CV_32S)
    corner = integ[np.ix_(br, bc)].astype(np.float64)
    cells = corner[1:, 1:] - corner[:-1, 1:] - corner[1:, :-1] + corner[:-1, :-1]
    cnt = nr[br[:-1]][:, None] * nc[bc[:-1]][None, :]
    share = np.where(cnt > 0, cells / np.maximum(cnt, 1), 0.0)
    cs = np.zeros((share.shape[0] + 1, share.shape[1] + 1))
    cs[1:, 1:] = share.cumsum(0).cumsum(1)
    i0 = np.searchsorted(br, grid.r0)[:, None]
    i1 = np.searchsorted(br, grid.r0 + grid.window)[:, None]
    j0 = np.searchsorted(bc, grid.c0)[None, :]
    j1 = np.searchsorted(bc, grid.c0 + grid.window)[None, :]
    return cs[i1, j1] - cs[i0, j1] - cs[i1, j0] + cs[i0, j0]


@dataclass(frozen=True)
class LatticeIntegral:
    """The integral image of a binary frame at the points (r0 + pitch i, c0 + pitch j) only:
    ``values[i, j] = integral[r0 + pitch i, c0 + pitch j]`` (int32), all that
    :func:`mass_and_weights` reads on a grid whose :func:`block_lattice` this is."""

    values: np.ndarray
    r0: int
    c0: int
    pitch: int


def block_lattice(grid: Grid) -> tuple[int, int, int, int, int] | None:
    """The lattice of integral-image points (r0, c0, pitch, rows, columns) that
    :func:`mass_and_weights` reads on ``grid``: the corners of its g x g blocks (g = gcd of
    the window and the step), from the first window's top-left corner to the last window's
    bottom-right; None when g < 4 (no block path: the whole integral image is read)."""
    g = math.gcd(int(grid.window), int(grid.step))
    if g < 4:
        return None
    ny, nx = grid.n
    nb, sb = grid.window // g, grid.step // g
    return int(grid.r0[0]), int(grid.c0[0]), g, (ny - 1) * sb + nb + 1, (nx - 1) * sb + nb + 1


def mass_and_weights(
    binary: np.ndarray, grid: Grid, integral: np.ndarray | LatticeIntegral | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """White pixels of each window and its mass share (:func:`window_weights`), (ny, nx) each.

    From one integral image (``integral``, that of ``binary != 0``, when already made: whole,
    or at the grid's :func:`block_lattice` only).  When the window and the step share a
    divisor g >= 4, the image is cut into g x g blocks aligned with the grid: every pixel of a
    block lies in the same windows, so the blocks' white counts give both, exactly, with
    little work.
    """
    import cv2

    b = np.asarray(binary)
    if b.shape != tuple(grid.shape):
        raise InputError(f"binary frame {b.shape} does not match the grid {grid.shape}")
    lattice = block_lattice(grid)
    if isinstance(integral, LatticeIntegral):
        if lattice is not None and _reads(integral, lattice):
            return _block_mass_weights(integral.values, grid, 0, 0, 1)
        integral = None
    if integral is not None and integral.shape == (b.shape[0] + 1, b.shape[1] + 1):
        integ = integral
    else:
        u8 = np.ascontiguousarray(b).view(np.uint8) if b.dtype == bool else (b != 0).view(np.uint8)
        integ = cv2.integral(u8, sdepth=cv2.CV_32S)
    if lattice is None:
        r = grid.r0[:, None]
        c = grid.c0[None, :]
        w = grid.window
        mass = (integ[r + w, c + w] - integ[r, c + w] - integ[r + w, c] + integ[r, c]).astype(
            np.float64
        )
        return mass, window_weights(b, grid, integ)
    return _block_mass_weights(integ, grid, *lattice[:3])


def _reads(integral: LatticeIntegral, lattice) -> bool:
    """Whether ``integral`` holds the points of ``lattice`` (:func:`block_lattice`)."""
    r0, c0, pitch, m, n = lattice
    v = integral.values
    same = (integral.r0, integral.c0, integral.pitch) == (r0, c0, pitch)
    return same and v.ndim == 2 and v.shape[0] >= m and v.shape[1] >= n


def _block_mass_weights(integ, grid: Grid, r00: int, c00: int, g: int):
    """The block path of :func:`mass_and_weights` on ``integ`` (the integral image's points
    (r00 + g i, c00 + g j) at the grid's block corners: the whole image with the grid's
    origin and g, or its lattice of points with 0, 0, 1: the same numbers either way)."""
    from granpiv.piv import _kernels

    ny, nx = grid.n
    mass = np.empty((ny, nx))
    weight = np.empty((ny, nx))
    pitch = math.gcd(int(grid.window), int(grid.step))
    nb, sb = grid.window // pitch, grid.step // pitch
    integ = np.ascontiguousarray(integ, np.int32)
    _kernels.block_mass_weights(integ, r00, c00, g, nb, sb, mass, weight)
    return mass, weight


def translational_energy(weight, u, v) -> float:
    """``E_T = sum_w 1/2 m_w (u_w^2 + v_w^2)``, skipping windows with NaN velocity.

    Parameters
    ----------
    weight : array_like of shape (..., ny, nx)
        Window weights ``m_w`` (white pixels, or any mass unit: multiply by the mass per pixel).
    u, v : array_like of shape (..., ny, nx)
        Velocity components (px per frame, cm/s, ...).

    Returns
    -------
    float, or ndarray of shape (...) for stacked fields: energy in [weight] x [velocity]^2.
    NaN-velocity windows carry no mass (they are empty) and contribute 0.
    """
    m = np.asarray(weight, dtype=np.float64)
    uu = np.asarray(u, dtype=np.float64)
    vv = np.asarray(v, dtype=np.float64)
    if not (m.shape == uu.shape == vv.shape) or m.ndim < 2:
        raise InputError(
            f"weight, u, v must share a shape (..., ny, nx), got {m.shape}, {uu.shape}, {vv.shape}"
        )
    e = uu * uu  # 1/2 m (u^2 + v^2) in place (the same numbers: x 0.5 is exact)
    e += vv * vv
    e *= m
    e *= 0.5
    e[~np.isfinite(e)] = 0.0
    out = e.sum(axis=(-2, -1))
    return float(out) if out.ndim == 0 else out


def field_energy(field) -> float:
    """E_T of one :class:`~granpiv.piv.field.VelocityField` (its ``weight``, else ``mass``)."""
    w = field.weight if field.weight is not None else field.mass
    return translational_energy(w, field.u, field.v)
