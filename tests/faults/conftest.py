"""Fixtures of the fault-injection suite (helpers in ``_helpers``)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from ._helpers import FAST_CONFIG, FRAMES, SAMPLE, run


@pytest.fixture
def frames(tmp_path) -> Path:
    """A private copy of sample_frames (80 PNG frames, granpiv.toml: 100 fps, 12.5 px/cm)."""
    dst = tmp_path / "frames"
    shutil.copytree(SAMPLE, dst, ignore=shutil.ignore_patterns("SHA256SUMS"))
    return dst


@pytest.fixture
def fast(tmp_path) -> Path:
    p = tmp_path / "fast.toml"
    p.write_text(FAST_CONFIG)
    return p


@pytest.fixture(scope="session")
def good_result(tmp_path_factory) -> Path:
    """One complete result of FRAMES of sample_frames with FAST_CONFIG (made once)."""
    d = tmp_path_factory.mktemp("good")
    (d / "fast.toml").write_text(FAST_CONFIG)
    res = run(["analyze", SAMPLE, "-c", "fast.toml", "--frames", FRAMES, "--out", "r.h5"], cwd=d)
    assert res.returncode == 0, res.stderr
    return d / "r.h5"
