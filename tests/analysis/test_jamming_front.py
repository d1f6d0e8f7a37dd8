"""t_jam by the front (the paper's definition) and the front-speed prediction, on fronts whose
crossing is known in closed form."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.analysis.jamming import PHI_J, front_speed_prediction, t_jam_front
from granpiv.errors import InputError

X_C = 10.0  # contact plane, cm
L_LEFT, L_RIGHT = 6.0, 4.0  # cluster lengths along x, cm
V = 50.0  # cluster speed, cm/s
W_FRONT = 150.0  # front speed away from the contact plane, cm/s


def _fronts(t):
    return X_C - W_FRONT * t, X_C + W_FRONT * t


def test_linear_fronts_reach_the_moving_rear_edges_at_the_closed_form_time():
    t = np.linspace(-0.02, 0.1, 13)  # 10 ms samples: the crossing falls between two
    fl, fr = _fronts(t)
    fl[t < 0] = np.nan
    fr[t < 0] = np.nan
    r = t_jam_front(t, fl, fr, rear_left=X_C - L_LEFT, rear_right=X_C + L_RIGHT,
                    u_left=V, u_right=-V)  # fmt: skip
    # front at X_C - w t meets the rear at X_C - L + v t when t = L / (w + v): linear, so the
    # interpolation between samples is exact
    assert r.t_left == pytest.approx(L_LEFT / (W_FRONT + V), rel=1e-12)
    assert r.t_right == pytest.approx(L_RIGHT / (W_FRONT + V), rel=1e-12)
    assert r.t_jam == r.t_left  # the later side decides


def test_tolerance_moves_the_crossing_by_tolerance_over_the_closing_speed():
    t = np.linspace(0.0, 0.1, 101)
    fl, fr = _fronts(t)
    tol = 0.5
    r = t_jam_front(t, fl, fr, rear_left=X_C - L_LEFT, rear_right=X_C + L_RIGHT,
                    u_left=V, u_right=-V, tolerance=tol)  # fmt: skip
    assert r.t_left == pytest.approx((L_LEFT - tol) / (W_FRONT + V), rel=1e-9)


def test_a_front_that_stalls_never_reaches_the_rear():
    t = np.linspace(0.0, 0.1, 11)
    fl, fr = _fronts(t)
    fl = np.maximum(fl, X_C - 1.0)  # the left front stops 1 cm in
    r = t_jam_front(t, fl, fr, rear_left=X_C - L_LEFT, rear_right=X_C + L_RIGHT,
                    u_left=0.0, u_right=-V)  # fmt: skip
    assert np.isnan(r.t_left) and np.isfinite(r.t_right) and np.isnan(r.t_jam)


def test_bad_geometry_is_refused():
    t = np.linspace(0.0, 0.1, 11)
    fl, fr = _fronts(t)
    with pytest.raises(InputError):
        t_jam_front(t, fl, fr, rear_left=12.0, rear_right=8.0, u_left=V, u_right=-V)
    with pytest.raises(InputError):
        t_jam_front(t[:-1], fl, fr, rear_left=4.0, rear_right=14.0, u_left=V, u_right=-V)


def test_front_speed_prediction_from_mass_conservation():
    # material at phi0 arriving at v0 stops at phi_J: the front moves at v0 phi0/(phi_J - phi0)
    assert front_speed_prediction(50.0, 0.72) == pytest.approx(50.0 * 0.72 / (PHI_J - 0.72))
    assert front_speed_prediction(50.0, 0.72) > 50.0  # "the front travels faster than v0"
    assert np.isnan(front_speed_prediction(50.0, 0.95))
