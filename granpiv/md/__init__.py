"""granpiv.md: the bundled 2-D granular molecular-dynamics engine.

Monodisperse viscoelastic Hertz disks with friction and rotation (the paper's model), in
reduced units (radius σ = 1, mass 1, energy V0 = 1; see :class:`Units` for cm and s).
Imports only numpy and numba (numba lazily, on the first run)::

    from granpiv.md import ContactModel, Box, State, simulate
    traj = simulate(State(positions, velocities), box=Box(400, 200),
                    model=ContactModel(), t_end=1e5, snapshot_times=times)
"""

import os

# Set before numba's OpenMP pool starts.  Every time step ends at a barrier; with the default
# (active) policy the waiting thread spins and steals the core from the thread it waits for
# whenever the machine is shared.  Measured on this project's 2-core box under load: 4.5 ->
# 69 M particle-steps/s on 2 threads.  An explicit user setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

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
