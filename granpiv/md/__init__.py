"""granpiv.md: the bundled 2-D granular molecular-dynamics engine.

Monodisperse viscoelastic Hertz disks with friction and rotation (the paper's model), in
reduced units (radius σ = 1, mass 1, energy V0 = 1; see :class:`Units` for cm and s).
Imports only numpy and numba (numba lazily, on the first run)::

    from granpiv.md import ContactModel, Box, State, simulate
    traj = simulate(State(positions, velocities), box=Box(400, 200),
                    model=ContactModel(), t_end=1e5, snapshot_times=times)
"""

import os

# Set before numba's OpenMP pool starts.  Every time step ends at a barrier.  A bounded spin
# there (GOMP_SPINCOUNT, then sleep) gives the idle-machine speed of spinning -- 2 threads on
# the paper's 10 000-disk collision: 105 M particle-steps/s, against 45 M with
# OMP_WAIT_POLICY=PASSIVE, which pays a futex wake-up per barrier -- while a waiting thread on
# a shared machine gives its core back after a few microseconds.  On a busy machine one thread
# is fastest anyway (threads=1).  An explicit user setting of either variable wins.
if "OMP_WAIT_POLICY" not in os.environ:
    os.environ.setdefault("GOMP_SPINCOUNT", "10000")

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
