"""Shared fixtures.  Real camera files are read from ../shared/cine when present."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
#: GRANPIV_SHARED_CINE overrides it (a worktree or a clone elsewhere than beside ../shared)
SHARED_CINE = Path(os.environ.get("GRANPIV_SHARED_CINE", REPO.parent / "shared" / "cine"))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def shared_cine() -> Path:
    """Folder of the four real Phantom files; the test skips when it is absent."""
    if not SHARED_CINE.is_dir():
        pytest.skip("../shared/cine is absent")
    return SHARED_CINE
