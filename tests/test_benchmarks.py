"""The benchmark scripts' measuring code still runs against the package (benchmarks/ import
private stages of granpiv.piv, so a changed signature there breaks them silently)."""

from __future__ import annotations

import importlib
import os
from pathlib import Path

import numpy as np

from tests.helpers import scenes

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def _bench_piv(monkeypatch):
    """benchmarks/bench_piv.py, imported without keeping the thread variables it sets for
    its own process (later subprocesses of the suite must not inherit them)."""
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    saved = dict(os.environ)
    try:
        return importlib.import_module("bench_piv")
    finally:
        os.environ.clear()
        os.environ.update(saved)


def test_bench_piv_stage_times_time_every_stage_of_a_pair(monkeypatch):
    """Each stage of a cold pair is timed on a small paper-like pair: a positive CPU time per
    stage, and the stages add up to less than a few seconds."""
    sc = scenes.paper_scene(np.random.default_rng(3), size=300)
    a = np.round(sc.a * 255).astype(np.uint8)
    b = np.round(sc.b * 255).astype(np.uint8)
    times = _bench_piv(monkeypatch).stage_times(a, b, repeat=1)
    assert set(times) >= {"prepare a", "coarse predictor", "fine fit + validation", "second chance"}
    assert all(np.isfinite(v) and v >= 0 for v in times.values())
    assert 0 < sum(times.values()) < 5.0
