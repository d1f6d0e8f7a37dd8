"""The benchmark scripts' measuring code still runs against the package (benchmarks/ import
private stages of granpiv.piv, so a changed signature there breaks them silently)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import bench_piv  # noqa: E402

from tests.helpers import scenes  # noqa: E402


def test_bench_piv_stage_times_time_every_stage_of_a_pair():
    """Each stage of a cold pair is timed on a small paper-like pair: a positive CPU time per
    stage, and the stages add up to less than a few seconds."""
    sc = scenes.paper_scene(np.random.default_rng(3), size=300)
    a = np.round(sc.a * 255).astype(np.uint8)
    b = np.round(sc.b * 255).astype(np.uint8)
    times = bench_piv.stage_times(a, b, repeat=1)
    assert set(times) >= {"prepare a", "coarse predictor", "fine fit + validation", "second chance"}
    assert all(np.isfinite(v) and v >= 0 for v in times.values())
    assert 0 < sum(times.values()) < 5.0
