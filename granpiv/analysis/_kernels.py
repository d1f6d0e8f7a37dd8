"""Numba kernels of the analysis (private: called through granpiv.analysis.jamming)."""

from __future__ import annotations

import numpy as np
from numba import njit

import granpiv._numba  # noqa: F401 - numba's target without scipy.linalg: see there


@njit(cache=True, nogil=True)
def column_masses(u, m, keep, xs, xc, d0, d1, u_cm, thr, mt, mj, fl, fr):
    """For :func:`granpiv.analysis.jamming.jamming_states`: per field b and column j, the mass
    ``mt[b, j]`` of the windows with a vector (and in ``keep``, when it is not empty) and its
    jammed part ``mj[b, j]`` (velocity along the column's cluster's direction, ``d0`` left of
    ``xc[b]``, ``d1`` right of it, below ``thr``), each summed over the rows in order (as
    NumPy sums an axis that is not the last); the fronts ``fl[b]``, ``fr[b]``: the outermost
    mostly jammed column walking away from the contact plane (columns without mass passed
    over), NaN if none."""
    n, ny, nx = u.shape
    masked = keep.shape[0] > 0
    for b in range(n):
        nleft = 0
        for j in range(nx):
            nleft += xs[j] < xc[b]
            mt[b, j] = 0.0
            mj[b, j] = 0.0
        for i in range(ny):  # row by row (memory order), each column's sum still in row order
            for j in range(nx):
                d = d0 if xs[j] < xc[b] else d1
                along = (u[b, i, j] - u_cm) * d
                mo = m[b, i, j]
                kept = keep[b, i, j] if masked else True
                if not ((mo > 0) & np.isfinite(along) & kept):  # (no branches: random masks)
                    mo = 0.0
                mt[b, j] += mo
                mj[b, j] += mo if along < thr else 0.0
        fl[b] = np.nan  # walking away from the contact plane: leftwards, then rightwards
        for j in range(nleft - 1, -1, -1):
            if mt[b, j] > 0:
                if mj[b, j] / mt[b, j] < 0.5:
                    break
                fl[b] = xs[j]
        fr[b] = np.nan
        for j in range(nleft, nx):
            if mt[b, j] > 0:
                if mj[b, j] / mt[b, j] < 0.5:
                    break
                fr[b] = xs[j]
