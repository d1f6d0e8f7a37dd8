"""granpiv.md: the bundled 2-D granular molecular-dynamics engine.

Monodisperse viscoelastic Hertz disks with friction and rotation (the paper's model), in
reduced units (radius σ = 1, mass 1, energy V0 = 1; see :class:`Units` for cm and s).
Imports only numpy and numba (numba lazily, on the first run)::

    from granpiv.md import ContactModel, Box, State, simulate
    traj = simulate(State(positions, velocities), box=Box(400, 200),
                    model=ContactModel(), t_end=1e5, snapshot_times=times)
"""

from granpiv.md.engine import Snapshot, Trajectory, contact_forces, elastic_energy, simulate
from granpiv.md.model import Box, ContactModel, State, Units, auto_dt, contact_time

__all__ = [
    "Box",
    "ContactModel",
    "Snapshot",
    "State",
    "Trajectory",
    "Units",
    "auto_dt",
    "contact_forces",
    "contact_time",
    "elastic_energy",
    "simulate",
]
