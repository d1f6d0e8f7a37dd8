"""Cluster segmentation, contact detection and geometry; jammed share, t_jam and Sigma."""

import numpy as np
import pytest

from granpiv.analysis.geometry import ContactTracker, cluster_geometry, white_gap
from granpiv.analysis.jamming import (
    PHI_J,
    analyze_sigma,
    jamming_state,
    jamming_time,
    sigma_prediction,
)
from granpiv.errors import InputError

PHI_TOL = 0.06  # the outline's edge is resolved to about a pixel of a 6-px disk
AXIS_TOL_CM = 0.25  # 2.5 px: the lattice cut is an ellipse only to within a row of disks
ELLIPSE_TOL = 0.01  # relative, for a solid digitized ellipse


def _disks(centres, r, shape):
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    x, y = xx + 0.5, h - yy - 0.5
    img = np.zeros(shape, dtype=bool)
    for cx, cy in centres:
        img |= (x - cx) ** 2 + (y - cy) ** 2 <= r * r
    return img


def _lattice(cx, cy, a, b, d):
    pts = []
    for i, y in enumerate(np.arange(-b, b + 1e-9, d * np.sqrt(3) / 2)):
        for x in np.arange(-a, a + 1e-9, d) + (i % 2) * d / 2:
            if (x / a) ** 2 + (y / b) ** 2 <= 1:
                pts.append((cx + x, cy + y))
    return np.array(pts)


def test_white_gap_counts_black_pixels_between_masks():
    a = np.zeros((10, 20), dtype=bool)
    b = np.zeros_like(a)
    a[3:6, 2:8] = True
    b[3:6, 11:15] = True  # columns 8, 9, 10 black between
    gap, _ = white_gap(a, b, max_px=6)
    assert gap == pytest.approx(3.0)


def test_tracker_finds_the_frame_where_two_approaching_clusters_touch():
    r, shape = 6.0, (120, 260)
    left = _lattice(70, 60, 40, 30, 2.4 * r)
    right = _lattice(190, 60, 40, 30, 2.4 * r)
    step = 3.0  # px per frame for each cluster

    def true_gap(k):  # edge-to-edge distance of the closest disks at frame k, px
        sh = np.array([step * k, 0.0])
        d = np.linalg.norm((left + sh)[:, None] - (right - sh)[None], axis=2)
        return d.min() - 2 * r

    truth = next(k for k in range(40) if true_gap(k) <= 0)
    tracker = ContactTracker(_disks(np.r_[left, right], r, shape))
    assert not tracker.first_step.touching
    for k in range(1, 40):
        shift = np.array([step * k, 0.0])
        frame = _disks(np.r_[left + shift, right - shift], r, shape)
        if tracker.step(frame).touching:
            break
    # digitized disks whose edges are within about a pixel already touch in the binary frame
    assert k == truth or (k == truth - 1 and true_gap(k) < 2.0)


def test_one_cluster_only_is_a_clear_error():
    img = _disks(_lattice(60, 60, 30, 30, 14.0), 6.0, (120, 120))
    with pytest.raises(InputError, match="cluster"):
        ContactTracker(img)


def test_cluster_geometry_of_an_elliptical_lattice():
    r, d, a, b = 6.0, 14.0, 60.0, 35.0
    pts = _lattice(100, 60, a, b, d)
    img = _disks(pts, r, (120, 200))
    px_per_cm = 10.0
    g, outline = cluster_geometry(img, side="left", px_per_cm=px_per_cm, fill_radius_px=r)
    # a lattice of spacing d fills pi r^2 / (d^2 sqrt(3)/2) of the plane
    phi_lattice = np.pi * r * r / (d * d * np.sqrt(3) / 2)
    assert abs(g.phi0 - phi_lattice) < PHI_TOL
    # the outline hugs the outer disks: semi-axes are the centres' extent plus one radius
    assert abs(g.a_cm - (pts[:, 0].max() - pts[:, 0].min() + 2 * r) / 2 / px_per_cm) < AXIS_TOL_CM
    assert abs(g.b_cm - (pts[:, 1].max() - pts[:, 1].min() + 2 * r) / 2 / px_per_cm) < AXIS_TOL_CM
    cx, cy = pts.mean(axis=0) / px_per_cm
    assert g.x_cm == pytest.approx(cx, abs=0.05) and g.y_cm == pytest.approx(cy, abs=0.05)


def test_solid_ellipse_has_unit_area_fraction_and_exact_semi_axes():
    h, w = 120, 200
    yy, xx = np.mgrid[0:h, 0:w]
    img = ((xx + 0.5 - 100) / 70.0) ** 2 + ((h - yy - 0.5 - 60) / 40.0) ** 2 <= 1
    g, _ = cluster_geometry(img, side="right", px_per_cm=1.0, fill_radius_px=3)
    assert g.phi0 == pytest.approx(1.0)
    assert g.a_cm == pytest.approx(70.0, rel=ELLIPSE_TOL)
    assert g.b_cm == pytest.approx(40.0, rel=ELLIPSE_TOL)


def _front_field(t, *, v0=50.0, cf=80.0, depth=10.0, nx=41, ny=9):
    """Two clusters of windows on [-depth, depth] cm meeting at x = 0 (t = 0).

    A front leaves x = 0 at speed cf; windows behind it are at rest, the others move
    at +-v0 toward the plane.  Returns (u, mass, x, analytic jammed share).
    """
    x = np.linspace(-depth, depth, nx)
    u = np.where(x < 0, v0, -v0) * np.ones((ny, 1))
    jammed = np.abs(x) < cf * max(t, 0.0)
    u[:, jammed] = 0.0
    mass = np.ones((ny, nx))
    return u, mass, x, jammed.mean()


def test_jammed_share_and_fronts_follow_an_imposed_front():
    for t in (0.0, 0.02, 0.05, 0.1):
        u, mass, x, share = _front_field(t)
        st = jamming_state(
            u, mass, x, x_contact=0.0, directions=(1.0, -1.0), v0=50.0, velocity_fraction=0.5
        )
        assert st.share == pytest.approx(share)
        if share > 0:
            inside = x[np.abs(x) < 80.0 * t]
            assert st.front_left == pytest.approx(inside.min())
            assert st.front_right == pytest.approx(inside.max())
        else:
            assert np.isnan(st.front_left) and np.isnan(st.front_right)


#: a centre-of-mass speed above velocity_fraction * v0 = 25 cm/s: in the lab frame the
#: stopped left windows (u = u_cm) would look moving and the moving right ones (u = u_cm - 50
#: = -20 cm/s) stopped, so a test that forgets to subtract u_cm gets another share
U_CM = 30.0


@pytest.mark.parametrize("t", [0.02, 0.05, 0.1])
def test_lab_frame_velocities_are_taken_relative_to_the_centre_of_mass(t):
    u, mass, x, share = _front_field(t)
    kw = {"x_contact": 0.0, "directions": (1.0, -1.0), "v0": 50.0, "velocity_fraction": 0.5}
    st = jamming_state(u + U_CM, mass, x, u_cm=U_CM, **kw)
    assert st.share == pytest.approx(share)
    inside = x[np.abs(x) < 80.0 * t]
    assert st.front_left == pytest.approx(inside.min())
    assert st.front_right == pytest.approx(inside.max())
    # the fixture tells the frames apart: the lab-frame reading is wrong here
    assert jamming_state(u + U_CM, mass, x, u_cm=0.0, **kw).share != pytest.approx(share)


def test_t_jam_interpolates_the_crossing_after_contact():
    t = np.arange(-3, 20) * 0.01
    share = np.clip(t / 0.1, 0, 1)
    assert jamming_time(t, share, 0.95) == pytest.approx(0.095)
    assert np.isnan(jamming_time(t, share * 0.5, 0.95))


def test_sigma_fit_recovers_three_halves_and_prefers_the_generating_prediction():
    v0, a, phi0 = 50.0, 5.0, 0.71
    t_jam = 0.1
    t = np.arange(-5, 30) * 0.005
    sigma = sigma_prediction(t, v0=v0, a=a, phi0=phi0, density_exponent=1.5)
    res = analyze_sigma(t, sigma, t_jam=t_jam, fit_tau=(0.2, 0.8), v0=v0, a=a, phi0=phi0)
    assert res.fit.exponent == pytest.approx(1.5, abs=1e-9)
    assert res.preferred == 1.5 and res.rms_log[1.5] < 1e-12
    other = analyze_sigma(
        t,
        sigma_prediction(t, v0=v0, a=a, phi0=phi0, density_exponent=1.0),
        t_jam=t_jam,
        fit_tau=(0.2, 0.8),
        v0=v0,
        a=a,
        phi0=phi0,
    )
    assert other.preferred == 1.0


def test_prediction_formula_at_one_point():
    s = sigma_prediction(np.array([0.1]), v0=50.0, a=10.0, phi0=0.5, density_exponent=1.0)
    expect = 4 * np.sqrt(2) / (3 * np.pi) * PHI_J / (PHI_J - 0.5) * (50 * 0.1 / 10) ** 1.5
    assert s[0] == pytest.approx(expect)


def test_sigma_fit_survives_an_area_fraction_beyond_jamming():
    t = np.arange(1, 30) * 0.005
    sigma = 0.5 * (t / 0.1) ** 1.5
    res = analyze_sigma(t, sigma, t_jam=0.1, fit_tau=(0.2, 0.8), v0=50.0, a=5.0, phi0=0.95)
    assert res.fit.exponent == pytest.approx(1.5) and np.isnan(res.preferred)
