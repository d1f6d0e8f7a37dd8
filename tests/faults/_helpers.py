"""Helpers of the fault-injection suite.

Fault injection: granpiv run as a user runs it (a subprocess), with bad inputs, kills, a
second run, a file-size limit, pipes and devices.  Every test checks the exit status, that
stderr is exactly one ``granpiv:`` line without a traceback, and that every file that existed
before is byte-identical afterwards (:func:`snapshot` / :func:`assert_unchanged`)."""

from __future__ import annotations

import hashlib
import os
import re
import resource
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "sample_frames"
#: wall-clock bound of one granpiv run here (2 shared cores); a hang fails the test
RUN_TIMEOUT_S = 300
#: a small, fast analysis: 4-pair blocks (so a run stores several), one PIV thread
FAST_CONFIG = "[pipeline]\nchunk_pairs = 4\njobs = 1\n"
#: frames of sample_frames analysed (the clusters touch near frame 30)
FRAMES = "0:40"


#: analyze's progress line (every 5 s on a pipe): status, not a message
#: granpiv.progress lines (stage start, stage end, tqdm's meter in logs): not error output
PROGRESS = re.compile(r"^[A-Za-z][\w ,/()-]*( \.\.\.| done in [\d.]+ s|: .*\[\d+:\d\d.*\])$")


@dataclass
class Result:
    returncode: int
    stdout: str
    stderr: str


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("PYTHONWARNINGS", None)
    return env


def _limits(fsize: int | None):
    if fsize is None:
        return None

    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    return apply


def start(args: list[str], *, cwd: Path, fsize: int | None = None) -> subprocess.Popen:
    """Start ``granpiv ARGS`` in ``cwd`` (optionally under a file-size limit, bytes)."""
    return subprocess.Popen(
        [sys.executable, "-m", "granpiv", *map(str, args)],
        cwd=cwd,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_limits(fsize),
    )


def run(args: list[str], *, cwd: Path, fsize: int | None = None) -> Result:
    """Run ``granpiv ARGS`` to the end (at most :data:`RUN_TIMEOUT_S`)."""
    p = start(args, cwd=cwd, fsize=fsize)
    try:
        out, err = p.communicate(timeout=RUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
        pytest.fail(f"granpiv {' '.join(map(str, args))} hung ({RUN_TIMEOUT_S} s): {err[-500:]}")
    return Result(p.returncode, out, err)


def stop(p: subprocess.Popen, sig: int = signal.SIGKILL) -> Result:
    """Send ``sig`` to a started run and collect it."""
    p.send_signal(sig)
    out, err = p.communicate(timeout=RUN_TIMEOUT_S)
    return Result(p.returncode, out, err)


def wait_for(test, *, timeout: float = RUN_TIMEOUT_S, proc: subprocess.Popen | None = None):
    """Poll ``test()`` until true (0.02 s steps); fails when ``proc`` ends first."""
    t0 = time.monotonic()
    while not test():
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"the run ended (exit {proc.returncode}) before the awaited moment")
        if time.monotonic() - t0 > timeout:
            pytest.fail("timed out waiting")
        time.sleep(0.02)


def one_line(res: Result, code: int = 1, match: str | None = None) -> str:
    """Assert exit ``code``, exactly one non-empty stderr line starting ``granpiv:`` and no
    traceback; return the line."""
    lines = [ln for ln in res.stderr.splitlines() if ln.strip() and not PROGRESS.match(ln)]
    assert res.returncode == code, f"exit {res.returncode}, stderr: {res.stderr[-2000:]}"
    assert "Traceback" not in res.stderr, res.stderr[-2000:]
    assert len(lines) == 1, f"{len(lines)} stderr lines: {res.stderr[-2000:]}"
    assert lines[0].startswith("granpiv: "), lines[0]
    assert "internal error" not in lines[0], lines[0]
    if match is not None:
        assert match in lines[0], lines[0]
    return lines[0]


def _digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def snapshot(*roots: Path) -> dict[Path, str]:
    """SHA-256 of every regular file under ``roots`` (files or folders), lock files aside."""
    out = {}
    for root in roots:
        paths = [root] if root.is_file() else [q for q in root.rglob("*") if q.is_file()]
        for q in paths:
            # a lock file (.NAME.lock) holds only the pid of the run that writes NAME
            if not q.is_symlink() and not (q.name.startswith(".") and q.suffix == ".lock"):
                out[q] = _digest(q)
    return out


def assert_unchanged(before: dict[Path, str]) -> None:
    """Every file of a :func:`snapshot` still exists with the same bytes."""
    changed = [str(p) for p, h in before.items() if not p.is_file() or _digest(p) != h]
    assert not changed, f"files changed or lost: {changed}"


def piv_arrays(path: Path) -> dict:
    import h5py

    with h5py.File(path, "r") as f:
        return {k: f["piv"][k][()] for k in f["piv"]}
