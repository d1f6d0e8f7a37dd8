"""scripts/analyze_batch.sh: clear failures, never a silent success."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "analyze_batch.sh"


def _run(*args, cwd):
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    return subprocess.run(["bash", str(SCRIPT), *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)  # fmt: skip


@pytest.fixture(autouse=True)
def _needs_bash_and_granpiv():
    if (
        shutil.which("bash") is None
        or shutil.which("granpiv", path=str(Path(sys.executable).parent)) is None
    ):
        pytest.skip("bash or the granpiv entry point is not available")


def test_empty_folder_is_an_error(tmp_path):
    (tmp_path / "in").mkdir()
    out = _run(tmp_path / "in", tmp_path / "out", cwd=tmp_path)
    assert out.returncode == 1
    assert "no videos" in out.stderr


def test_a_broken_video_is_reported_and_fails_the_batch(tmp_path):
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "broken.cine").write_bytes(b"CI" + b"\0" * 40)
    out = _run(tmp_path / "in", tmp_path / "out", cwd=tmp_path)
    assert out.returncode != 0
    assert "granpiv: error:" in out.stderr and "broken failed" in out.stderr
    assert not (tmp_path / "out" / "broken.h5").exists()


def test_usage_without_arguments_exits_2(tmp_path):
    assert _run(cwd=tmp_path).returncode == 2
