"""The public collision truth (granpiv.synth.truth): contact instant, jammed share, fronts."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.synth import truth as T


def test_ballistic_contact_of_two_disks_is_the_closed_form_time():
    # head-on at closing speed g, impact parameter b: contact when the distance is 2
    d, g, b = 5.0, 0.3, 1.2
    x = np.array([[0.0, 0.0], [d, b]])
    v = np.array([[g / 2, 0.0], [-g / 2, 0.0]])
    s = T.ballistic_contact_delay(x, v, 1, 2.0)
    assert s == pytest.approx((d - np.sqrt(4.0 - b * b)) / g, rel=1e-12)
    assert T.ballistic_contact_delay(x, -v, 1, 2.0) == np.inf  # moving apart
    k, t_c = T.first_contact(np.array([0.0, 1.0, 20.0]), np.stack([x, x + v, x + 20 * v]),
                             np.stack([v, v, v]), 1, 2.0)  # fmt: skip
    # a contact between samples 1 and 20 is found from sample 1, at the exact instant
    assert k == 1 and t_c == pytest.approx(s, rel=1e-12)


def test_jammed_share_counts_disks_below_the_fraction_of_v0_along_their_motion():
    dirs = T.cluster_directions(2, 4)
    u = np.array([[1.0, 0.2, -1.0, 0.6]])  # disk 1 slowed; disk 3 moves backwards (+x)
    assert T.jammed_share_particles(u, dirs, 1.0, 0.5)[0] == pytest.approx(0.5)


def test_particle_fronts_are_the_outermost_mostly_jammed_columns():
    # left cluster: disks at x = -0.5, -1.5, -2.5 (one per unit column); the two nearest the
    # contact plane (x = 0) are stopped, the outer one still moves at v0
    x = np.array([[-0.5, -1.5, -2.5, 0.5, 1.5]])
    u = np.array([[0.0, 0.0, 1.0, 0.0, -1.0]])
    dirs = np.array([1.0, 1.0, 1.0, -1.0, -1.0])
    fl, fr = T.particle_fronts(x, u, dirs, x_contact=0.0, v0=1.0, column_width=1.0)
    assert fl[0] == pytest.approx(-1.5) and fr[0] == pytest.approx(0.5)
