"""Factories for small test videos of every kind granpiv reads."""

from __future__ import annotations

import pytest

from granpiv.io.cine_writer import write_cine
from tests.helpers.iohelpers import CINE_VARIANTS, HEIGHT, N_FRAMES, TRIGGER, WIDTH, random_frames


@pytest.fixture
def make_cine(tmp_path, rng):
    """make_cine(variant, **overrides) -> (path, frames written)."""

    def make(variant: str = "8bit", *, n=N_FRAMES, h=HEIGHT, w=WIDTH, fps=1000.0, **over):
        opts, bits = CINE_VARIANTS[variant]
        frames = random_frames(rng, bits, n, h, w)
        path = tmp_path / f"{variant}.cine"
        kw = {"trigger_time": TRIGGER, "first_image_number": -3, **opts, **over}
        write_cine(path, frames, fps=fps, **kw)
        return path, frames

    return make
