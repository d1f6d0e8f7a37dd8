"""The CLI's contract: fast help, version, one-line errors, exit codes."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest
from click.testing import CliRunner

from granpiv import __version__
from granpiv.cli import COMMANDS, cli, main

HELP_STARTUP_LIMIT_S = 1.0  # DESIGN: `granpiv --help` starts in well under a second


def test_version_flag_prints_version():
    result = CliRunner().invoke(cli, ["--version"])
    assert result.exit_code == 0
    assert __version__ in result.output


def test_help_lists_every_command():
    result = CliRunner().invoke(cli, ["--help"])
    assert result.exit_code == 0
    for name in COMMANDS:
        assert name in result.output


def test_every_registered_command_imports_and_has_help():
    runner = CliRunner()
    for name in COMMANDS:
        result = runner.invoke(cli, [name, "--help"])
        assert result.exit_code == 0, (name, result.output)
        assert "Usage" in result.output


def test_unknown_command_is_usage_error_exit_2(capsys):
    assert main(["no-such-command"]) == 2


def test_help_starts_fast_without_heavy_imports():
    code = (
        "import sys, time; t=time.perf_counter(); from granpiv.cli import main;"
        "import contextlib, io\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    main(['--help'])\n"
        "heavy=[m for m in ('numba','cv2','matplotlib','h5py','scipy') if m in sys.modules];"
        "print(time.perf_counter()-t, ','.join(heavy))"
    )
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    elapsed, heavy = out.stdout.split()[0], out.stdout.split()[1:]
    assert heavy == [], f"--help imported heavy modules: {heavy}"
    assert float(elapsed) < HELP_STARTUP_LIMIT_S
    assert wall < 3 * HELP_STARTUP_LIMIT_S


def test_memory_checks_work_without_psutil(monkeypatch, tmp_path):
    """psutil is not a dependency: `pip install .` lacks it, and simulate once died of
    ModuleNotFoundError before any run (found by .ci/run on a clean clone)."""
    import sys

    monkeypatch.setitem(sys.modules, "psutil", None)  # `import psutil` raises ImportError
    from granpiv.cli.simulate import check_run_size
    from granpiv.pipeline import _available_memory

    assert _available_memory() > 0
    check_run_size(n=10, steps=10, snapshots=1, frames=0, frame_bytes=0, folder=tmp_path)


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="counts threads in Linux's /proc")
def test_the_cli_starts_no_blas_threads_and_keeps_a_users_setting():
    """Under the CLI numpy's OpenBLAS runs in the calling thread (its idle threads spin and
    take CPU from the PIV threads); a user's OPENBLAS_NUM_THREADS is kept."""
    code = (
        "import os, granpiv.cli, numpy as np; "
        "np.linalg.svd(np.ones((300, 300))); "  # large enough for OpenBLAS to use its threads
        "print(os.environ['OPENBLAS_NUM_THREADS'], len(os.listdir('/proc/self/task')))"
    )
    env = {
        k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
    }
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    )
    assert out.stdout.split() == ["1", "1"]  # one thread: the interpreter's own
    env["OPENBLAS_NUM_THREADS"] = "2"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    )
    assert out.stdout.split()[0] == "2"
