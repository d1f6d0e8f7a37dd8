"""Fixtures for granpiv.synth tests."""

from __future__ import annotations

import pytest

from granpiv.synth import Camera
from tests.helpers.synth import straight_line_trajectory


@pytest.fixture
def small_camera() -> Camera:
    """The paper's scale (12.5 px/cm, σ = 10 px) on a 400 × 400 px image centred on a 40 σ box."""
    return Camera.centered_on(40.0, 40.0, width=400, height=400)


@pytest.fixture
def line_traj(small_camera):
    return straight_line_trajectory(small_camera)
