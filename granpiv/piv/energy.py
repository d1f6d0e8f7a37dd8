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


def window_weights(binary: np.ndarray, grid: Grid) -> np.ndarray:
    """Mass share of each window, white pixels, shape (ny, nx) (module docstring).

    Parameters
    ----------
    binary : ndarray of shape (h, w), bool
        Binary frame a.
    grid : Grid
    """
    b = np.asarray(binary)
    if b.shape != tuple(grid.shape):
        raise InputError(f"binary frame {b.shape} does not match the grid {grid.shape}")
    nr, nc = coverage_count(grid)
    with np.errstate(divide="ignore"):
        inv_r = np.where(nr > 0, 1.0 / np.maximum(nr, 1), 0.0)
        inv_c = np.where(nc > 0, 1.0 / np.maximum(nc, 1), 0.0)
    share = (b != 0) * inv_r[:, None] * inv_c[None, :]
    cs = np.zeros((b.shape[0] + 1, b.shape[1] + 1), np.float64)
    np.cumsum(np.cumsum(share, axis=0), axis=1, out=cs[1:, 1:])
    r = grid.r0[:, None]
    c = grid.c0[None, :]
    wdw = grid.window
    return cs[r + wdw, c + wdw] - cs[r, c + wdw] - cs[r + wdw, c] + cs[r, c]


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
    e = 0.5 * m * (uu * uu + vv * vv)
    e = np.where(np.isfinite(e), e, 0.0)
    out = e.sum(axis=(-2, -1))
    return float(out) if out.ndim == 0 else out


def field_energy(field) -> float:
    """E_T of one :class:`~granpiv.piv.field.VelocityField` (its ``weight``, else ``mass``)."""
    w = field.weight if field.weight is not None else field.mass
    return translational_energy(w, field.u, field.v)
