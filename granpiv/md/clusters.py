"""Initial conditions: hexagonal clusters of disks and the two-cluster head-on collision.

Lengths in σ (disk radius), velocities in c; :func:`state_from_measurements` converts from
the laboratory's cm and cm/s.  Motion is along x; a cluster's *aspect ratio* is its extent
across the motion over its extent along it (b/a), the paper's convention: aspect 5/2 gives
the semi-axis along the motion a = 52.7 for 5000 disks at φ0 = 0.71.
"""

from __future__ import annotations

import math

import numpy as np

from granpiv.errors import InputError
from granpiv.md.model import State, Units

#: Area fraction of the close-packed hexagonal lattice of disks, π/√12.
PHI_HEX = math.pi / math.sqrt(12.0)

SHAPES = ("circle", "semicircle", "ellipse")


def lattice_spacing(phi0: float) -> float:
    """Nearest-neighbour distance (σ) of a hexagonal lattice of unit disks at area fraction φ0."""
    return math.sqrt(2.0 * math.pi / (math.sqrt(3.0) * phi0))


def semi_axes(n: int, phi0: float, shape: str = "circle", aspect: float = 1.0):
    """Semi-axes (a along x, b across) of the region holding ``n`` disks at area fraction φ0.

    For a semicircle both are the radius R with π R²/2 = n π/φ0.
    """
    area = n * math.pi / phi0
    if shape == "semicircle":
        r = math.sqrt(2.0 * area / math.pi)
        return r, r
    q = 1.0 if shape == "circle" else float(aspect)
    a = math.sqrt(area / (math.pi * q))
    return a, q * a


def cluster(
    n: int,
    phi0: float,
    *,
    shape: str = "circle",
    aspect: float = 1.0,
    disorder: float = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Centres of ``n`` disks on a hexagonal lattice cut to a shape, centred on the origin.

    Parameters
    ----------
    n : int
        Number of disks (exactly).
    phi0 : float
        Area fraction inside the cluster, 0 < φ0 < π/√12 ≈ 0.907: sets the lattice spacing.
    shape : {"circle", "semicircle", "ellipse"}
        The semicircle's flat side faces +x (at x = 0) and its arc lies at x < 0.
    aspect : float
        For an ellipse: b/a, the extent across the motion (y) over the extent along it (x).
    disorder : float
        In [0, 1]: each site is displaced uniformly within a disk of radius
        ``disorder · (d − 2)/2`` (d the lattice spacing), which can never create an overlap.
    rng : numpy.random.Generator, optional
        Needed when ``disorder > 0``.

    Returns
    -------
    ndarray of shape (n, 2)
        Centres in σ; the region's centre (for the semicircle: the middle of the flat side) at
        the origin, rows of the lattice along x.
    """
    if not isinstance(n, int | np.integer) or isinstance(n, bool) or n < 1:
        raise InputError(f"n must be a whole number ≥ 1, got {n!r}")
    if not (isinstance(phi0, int | float) and 0 < phi0 < PHI_HEX):
        raise InputError(f"phi0 must be in (0, π/√12 ≈ {PHI_HEX:.3f}), got {phi0!r}")
    if shape not in SHAPES:
        raise InputError(f"shape must be one of {', '.join(SHAPES)}, got {shape!r}")
    if not (isinstance(aspect, int | float) and math.isfinite(aspect) and aspect > 0):
        raise InputError(f"aspect must be a number > 0, got {aspect!r}")
    if not (isinstance(disorder, int | float) and 0 <= disorder <= 1):
        raise InputError(f"disorder must be in [0, 1], got {disorder!r}")
    if disorder > 0 and rng is None:
        raise InputError("disorder > 0 needs a seeded rng (numpy.random.Generator)")
    d = lattice_spacing(phi0)
    a, b = semi_axes(int(n), phi0, shape, aspect)
    # a lattice generously larger than the region, then the n sites nearest in its metric
    ny = int(math.ceil(1.3 * b / (d * math.sqrt(3) / 2))) + 3
    nx = int(math.ceil(1.3 * a / d)) + 3
    j, i = np.mgrid[-ny : ny + 1, -nx : nx + 1]
    y = j * d * math.sqrt(3) / 2
    x = (i + 0.5 * (j % 2)) * d
    pts = np.column_stack([x.ravel(), y.ravel()])
    if shape == "semicircle":
        pts = pts[pts[:, 0] <= 1e-9]
        rho = np.hypot(pts[:, 0], pts[:, 1]) / a
    else:
        rho = np.hypot(pts[:, 0] / a, pts[:, 1] / b)
    order = np.lexsort((pts[:, 1], pts[:, 0], rho))  # deterministic ties
    if order.size < n:
        raise InputError("internal: lattice too small for the cluster")  # pragma: no cover
    pts = pts[order[:n]].copy()
    if disorder > 0:
        rmax = disorder * (d - 2.0) / 2.0
        r = rmax * np.sqrt(rng.random(n))
        th = 2 * math.pi * rng.random(n)
        pts += np.column_stack([r * np.cos(th), r * np.sin(th)])
    if shape == "semicircle":
        pts[:, 0] -= pts[:, 0].max()
    else:
        pts -= 0.5 * (pts.max(axis=0) + pts.min(axis=0))
    return pts


def two_cluster_collision(
    n: int,
    phi0: float,
    v0: float,
    *,
    gap: float = 0.0,
    shape: str = "circle",
    aspect: float = 1.0,
    disorder: float = 0.0,
    rng: np.random.Generator | None = None,
    center: tuple[float, float] = (0.0, 0.0),
) -> State:
    """Two equal clusters moving head-on along x at ±v0.

    The left cluster (indices 0..n-1) moves at +v0, the right one (n..2n-1) at −v0; their
    nearest disks are ``gap`` apart edge to edge (first contact at t = gap / (2 v0)).  A
    semicircle's flat side faces the other cluster.  Each cluster draws its own disorder.

    Parameters
    ----------
    n : int
        Disks per cluster.
    phi0, shape, aspect, disorder, rng
        As in :func:`cluster`.
    v0 : float
        Speed of each cluster, c (paper: 1.6e-4).
    gap : float
        Edge-to-edge gap between the clusters, σ (≥ 0).
    center : (float, float)
        Where the midpoint between the clusters is put, σ.

    Returns
    -------
    State
        2n disks, no overlaps, zero spins.
    """
    if not (isinstance(v0, int | float) and math.isfinite(v0)):
        raise InputError(f"v0 must be a finite number, got {v0!r}")
    if not (isinstance(gap, int | float) and math.isfinite(gap) and gap >= 0):
        raise InputError(f"gap must be a finite number ≥ 0, got {gap!r}")
    left = cluster(n, phi0, shape=shape, aspect=aspect, disorder=disorder, rng=rng)
    right = cluster(n, phi0, shape=shape, aspect=aspect, disorder=disorder, rng=rng)
    if shape == "semicircle":
        # left: flat side (x = max) faces +x already; right: mirror so its flat side faces -x
        right[:, 0] = -right[:, 0]
    left[:, 0] -= left[:, 0].max()
    right[:, 0] -= right[:, 0].min()
    # closest approach between the clusters' facing disks, then the requested gap
    lf = left[left[:, 0] > left[:, 0].max() - 4.0]
    rf = right[right[:, 0] < right[:, 0].min() + 4.0]
    dx = rf[None, :, 0] - lf[:, None, 0]
    dy = rf[None, :, 1] - lf[:, None, 1]
    need = 2.0 + gap
    # smallest shift s ≥ 0 of the right cluster along x so that every facing pair is ≥ need apart
    dy2 = dy**2
    close = dy2 < need**2
    s = np.max(np.where(close, np.sqrt(np.maximum(need**2 - dy2, 0.0)) - dx, -np.inf))
    right[:, 0] += max(s, 0.0) if np.isfinite(s) else 0.0
    x = np.vstack([left, right])
    mid = 0.5 * (left[:, 0].max() + right[:, 0].min())
    x[:, 0] += center[0] - mid
    x[:, 1] += center[1]
    v = np.zeros_like(x)
    v[:n, 0] = v0
    v[n:, 0] = -v0
    return State(x, v)


def state_from_measurements(
    positions_cm, velocities_cm_per_s, units: Units | None = None, omega_rad_per_s=None
) -> State:
    """A :class:`State` in reduced units from measured centres (cm) and velocities (cm/s).

    Parameters
    ----------
    positions_cm : array_like of shape (N, 2)
        Disk centres in cm, x right and y up from the plate's bottom-left corner.
    velocities_cm_per_s : array_like of shape (N, 2)
    units : Units, optional
        Default ``Units()`` (σ = 0.8 cm, c = 3e5 cm/s).
    omega_rad_per_s : array_like of shape (N,), optional
    """
    units = Units() if units is None else units
    x = units.length_from_cm(positions_cm)
    v = units.velocity_from_cm_per_s(velocities_cm_per_s)
    w = None
    if omega_rad_per_s is not None:
        w = np.asarray(omega_rad_per_s, dtype=np.float64) * units.time_s
    return State(x, v, w)


def min_distance(positions: np.ndarray) -> float:
    """Smallest centre distance (σ) among disks closer than 2.5 (inf if none); O(N)."""
    from granpiv.md import _kernels as K

    start, idx = K.build_neighbours(np.ascontiguousarray(positions, dtype=np.float64), 2.5)[:2]
    best = math.inf
    for i in range(len(positions)):
        js = idx[start[i] : start[i + 1]]
        if js.size:
            d = positions[js] - positions[i]
            best = min(best, float(np.min(np.hypot(d[:, 0], d[:, 1]))))
    return best
