"""scripts/analyze_batch.sh (a thin wrapper of ``granpiv batch``): clear failures, never a
silent success, image folders included, result files never taken for videos."""

from __future__ import annotations

import json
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
    assert out.returncode == 1
    assert "granpiv: error:" in out.stderr and "broken: FAILED" in out.stderr
    assert not (tmp_path / "out" / "broken.result.h5").exists()
    rows = json.loads((tmp_path / "out" / "summary.json").read_text())["videos"]
    assert rows[0]["status"] == "failed" and "truncated" in rows[0]["error"]


def test_image_folders_are_videos_and_results_are_not(tmp_path):
    from tests.helpers.campaign import write_toy_pngs

    src = tmp_path / "in"
    write_toy_pngs(src / "run1", seed=7)
    out = _run(src, tmp_path / "out", "--no-plots", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "out" / "run1.result.h5").is_file()
    # a result file dropped among the videos is not analysed as one
    shutil.copy(tmp_path / "out" / "run1.result.h5", src / "run1.result.h5")
    again = _run(src, tmp_path / "out", "--no-plots", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    rows = json.loads((tmp_path / "out" / "summary.json").read_text())["videos"]
    assert [(r["label"], r["action"]) for r in rows] == [("run1", "skipped")]


def test_usage_without_arguments_exits_2(tmp_path):
    assert _run(cwd=tmp_path).returncode == 2
