"""The wall ramps push inward at every wall: a disk heading for any of the four walls of a box
turns back before it, at its speed (tests/md/test_md_dynamics.py checks the right wall)."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.md import Box, State, simulate

#: relative speed error after a ramp reflection (O(dt) at the zone edge, as test_md_dynamics)
RAMP_TOL = 1e-3
SPEED = 0.05
RAMP_WIDTH, RAMP_ACCEL = 5.0, 1e-3
#: how far into the ramp a disk at SPEED goes: v^2 / 2a
STOP = SPEED**2 / (2 * RAMP_ACCEL)


@pytest.mark.parametrize("direction", [(-1, 0), (1, 0), (0, -1), (0, 1)], ids=str)
def test_a_disk_heading_for_any_wall_turns_back_before_it(direction):
    box = Box(40.0, 40.0, ramp_width=RAMP_WIDTH, ramp_accel=RAMP_ACCEL)
    d = np.asarray(direction, float)
    st = State([[20.0, 20.0]], [list(SPEED * d)])
    t = np.linspace(0, 1400, 141)
    traj = simulate(st, box=box, t_end=1400.0, dt=0.01, snapshot_times=t)
    along = (traj.positions[:, 0] - 20.0) @ d  # distance travelled towards the wall
    reach = 20.0 - 1.0 - RAMP_WIDTH + STOP  # the ramp starts 1 + RAMP_WIDTH from the wall
    assert along.max() < reach + 0.01  # it never reached the wall
    back = np.flatnonzero(traj.velocities[:, 0] @ d < 0)
    assert back.size  # it turned back
    k = back[0] + 10
    assert abs(np.linalg.norm(traj.velocities[k, 0]) - SPEED) / SPEED < RAMP_TOL
