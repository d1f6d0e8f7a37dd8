"""Binary collisions against theory: restitution, energy, friction impulses, spins."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.md import ContactModel, State, contact_time, simulate
from tests.helpers.md_reference import exact_restitution

RESTITUTION_TOL = 0.005  # issue 3: within 0.005 of the exact two-body solution at dt = t_c/50
ELASTIC_DRIFT_TOL = 1e-6  # A = 0, μ = 0, dt = t_c/300
CONTACT_TIMES_TO_RUN = 10  # the literal model's attractive tail makes contacts ≈ 4 t_c long


def _pair(g, b=0.0):
    """Two disks approaching along x at relative speed g, impact parameter b, just touching."""
    d = np.sqrt(4.0 - b * b)
    x = np.array([[0.0, 0.0], [d, b]])
    v = np.array([[g / 2, 0.0], [-g / 2, 0.0]])
    return State(x, v)


@pytest.mark.parametrize("clip", [False, True], ids=["literal", "clipped"])
@pytest.mark.parametrize("g", [1e-4, 1.6e-4, 1e-3, 1e-2])
def test_head_on_restitution_matches_viscoelastic_theory(g, clip):
    tc = contact_time(g)
    t_end = CONTACT_TIMES_TO_RUN * tc
    traj = simulate(_pair(g), model=ContactModel(clip_attractive=clip), t_end=t_end,
                    dt=tc / 50, snapshot_times=[0.0, t_end])  # fmt: skip
    assert traj.contacts[-1] == 0, "the disks must have separated"
    v = traj.velocities[-1]
    eps = (v[1, 0] - v[0, 0]) / g
    assert abs(eps - exact_restitution(g, clip=clip)) <= RESTITUTION_TOL


@pytest.mark.parametrize("b", [0.0, 0.7], ids=["head-on", "oblique"])
def test_elastic_binary_collision_conserves_energy(b):
    g = 1e-3
    tc = contact_time(g)
    times = np.linspace(0.0, 3 * tc, 301)
    traj = simulate(_pair(g, b=b), model=ContactModel(A=0.0, mu=0.0), t_end=times[-1],
                    dt=tc / 300, snapshot_times=times)  # fmt: skip
    assert traj.contacts.max() == 1 and traj.contacts[-1] == 0
    # total energy = kinetic + Hertz potential (2/5)(ξ/2)^{5/2}
    d = traj.positions[:, 1] - traj.positions[:, 0]
    xi = np.clip(2.0 - np.hypot(d[:, 0], d[:, 1]), 0.0, None)
    E = traj.E_T + traj.E_R + 0.4 * (xi / 2) ** 2.5
    assert abs(E[-1] - E[0]) / E[0] <= ELASTIC_DRIFT_TOL  # before vs after the contact
