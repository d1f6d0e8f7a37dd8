"""Initial conditions: cluster shapes, area fraction, no overlaps, the head-on setup, units."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granpiv.errors import InputError
from granpiv.md import Units
from granpiv.md.clusters import (
    cluster,
    lattice_spacing,
    min_distance,
    semi_axes,
    state_from_measurements,
    two_cluster_collision,
)

SEMI_AXIS_TOL = 0.03  # relative: a lattice cut to a shape has a ragged edge
PAPER_SEMI_AXES = {2.5: 52.7, 1.0: 83.7, 0.4: 131.8}  # DESIGN §5, 5000 disks at φ0 = 0.71


@pytest.mark.parametrize("aspect", [2.5, 1.0, 0.4])
def test_paper_cluster_semi_axes(aspect):
    a, b = semi_axes(5000, 0.71, "ellipse", aspect)
    assert abs(a - PAPER_SEMI_AXES[aspect]) / PAPER_SEMI_AXES[aspect] < 0.01
    assert b / a == pytest.approx(aspect)


@pytest.mark.parametrize(("shape", "aspect"), [("circle", 1.0), ("ellipse", 2.5),
                                               ("ellipse", 0.4), ("semicircle", 1.0)])  # fmt: skip
def test_cluster_has_n_disks_no_overlaps_and_the_requested_shape(shape, aspect, rng):
    n, phi0 = 1500, 0.71
    x = cluster(n, phi0, shape=shape, aspect=aspect, disorder=1.0, rng=rng)
    assert x.shape == (n, 2)
    assert min_distance(x) >= 2.0
    a, b = semi_axes(n, phi0, shape, aspect)
    span_x = x[:, 0].max() - x[:, 0].min()
    span_y = x[:, 1].max() - x[:, 1].min()
    want_x = a if shape == "semicircle" else 2 * a
    assert abs(span_x + 2 - want_x) / want_x < SEMI_AXIS_TOL + 2 / want_x
    assert abs(span_y + 2 - 2 * b) / (2 * b) < SEMI_AXIS_TOL + 2 / b


def test_lattice_area_fraction_is_phi0():
    d = lattice_spacing(0.71)
    # one disk per hexagonal cell of area (√3/2) d²
    assert math.pi / (math.sqrt(3) / 2 * d * d) == pytest.approx(0.71)
    x = cluster(3000, 0.71)
    r = np.hypot(x[:, 0], x[:, 1])
    inner = (r < 20).sum() * math.pi / (math.pi * 20**2)
    assert inner == pytest.approx(0.71, rel=0.03)


def test_two_cluster_setup_gap_and_velocities(rng):
    gap = 0.75
    st = two_cluster_collision(200, 0.71, 1.6e-4, gap=gap, disorder=0.5, rng=rng)
    left, right = st.positions[:200], st.positions[200:]
    d = np.hypot(*(left[:, None, :] - right[None, :, :]).transpose(2, 0, 1))
    assert d.min() == pytest.approx(2.0 + gap, abs=1e-9)
    assert min_distance(st.positions) >= 2.0
    np.testing.assert_array_equal(st.velocities[:200, 0], 1.6e-4)
    np.testing.assert_array_equal(st.velocities[200:, 0], -1.6e-4)
    assert np.all(st.velocities[:, 1] == 0) and np.all(st.omega == 0)


def test_units_round_trip_and_paper_values():
    u = Units(sigma_cm=0.8, c_cm_per_s=3e5)
    assert u.velocity_from_cm_per_s(50.0) == pytest.approx(50 / 3e5)
    assert u.time_to_s(1.0) == pytest.approx(0.8 / 3e5)
    assert u.length_from_cm(61.0) == pytest.approx(76.25)
    x = np.array([1.0, 2.5])
    np.testing.assert_allclose(u.length_from_cm(u.length_to_cm(x)), x)
    np.testing.assert_allclose(u.time_from_s(u.time_to_s(x)), x)
    np.testing.assert_allclose(u.velocity_from_cm_per_s(u.velocity_to_cm_per_s(x)), x)
    st = state_from_measurements([[8.0, 16.0]], [[50.0, -25.0]], u, omega_rad_per_s=[1.0])
    np.testing.assert_allclose(st.positions, [[10.0, 20.0]])
    np.testing.assert_allclose(st.velocities, [[50 / 3e5, -25 / 3e5]])
    assert st.omega[0] == pytest.approx(u.time_s)


@pytest.mark.parametrize(
    "kwargs",
    [dict(n=0, phi0=0.7), dict(n=10, phi0=0.95), dict(n=10, phi0=0.7, shape="square"),
     dict(n=10, phi0=0.7, disorder=0.5), dict(n=10, phi0=0.7, aspect=-1.0)],
)  # fmt: skip
def test_bad_cluster_arguments_raise_input_error(kwargs):
    with pytest.raises(InputError):
        cluster(**kwargs)
