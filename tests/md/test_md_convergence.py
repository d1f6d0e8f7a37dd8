"""The integrator converges faster than first order in dt on a viscoelastic collision: the
velocity used for the damping force is predicted to the end of the step (a lagged, half-step
velocity would make the dissipation, and so the restitution, first-order accurate)."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.md import ContactModel, State, contact_time, simulate
from tests.helpers.md_reference import exact_restitution

#: time steps, in contact times: the second is four times finer
COARSE, FINE = 50, 200
#: a first-order scheme cuts its error by FINE / COARSE = 4 with the step; ours must do better
FIRST_ORDER_RATIO = FINE / COARSE


def _restitution_error(g, div):
    tc = contact_time(g)
    st = State(np.array([[0.0, 0.0], [2.0, 0.0]]), np.array([[g / 2, 0.0], [-g / 2, 0.0]]))
    t_end = 10 * tc
    traj = simulate(st, model=ContactModel(clip_attractive=True), t_end=t_end, dt=tc / div,
                    snapshot_times=[0.0, t_end])  # fmt: skip
    v = traj.velocities[-1]
    return abs((v[1, 0] - v[0, 0]) / g - exact_restitution(g, clip=True))


@pytest.mark.parametrize("g", [1e-3, 1e-2])
def test_restitution_error_falls_faster_than_the_time_step(g):
    coarse, fine = _restitution_error(g, COARSE), _restitution_error(g, FINE)
    assert coarse / fine > FIRST_ORDER_RATIO
