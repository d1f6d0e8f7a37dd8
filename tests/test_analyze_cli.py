"""``granpiv analyze`` and ``granpiv report`` from the command line."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from granpiv.cli import main

REPO = Path(__file__).resolve().parents[1]

SAMPLE = REPO / "sample_frames"
PLOTS = {
    "energy_linear.png",
    "energy_log.png",
    "sigma_tau.png",
    "late_decay.png",
    "P_vx.png",
    "P_vy.png",
    "montage.png",
}
JSON_KEYS = {
    "t0",
    "E0",
    "t_jam",
    "sigma_exponent",
    "sigma_exponent_ci",
    "gamma",
    "gamma_ci",
    "phi0",
    "a_cm",
    "v0_cm_s",
    "n_pairs",
}


@pytest.fixture(scope="module")
def toy_cine(tmp_path_factory):
    from granpiv.io.cine_writer import write_cine
    from tests.helpers.toy import make_toy

    toy = make_toy(cols=6, front_speed=60.0, n_frames=30)
    path = tmp_path_factory.mktemp("cine") / "toy.cine"
    write_cine(path, toy.frames, fps=100.0)
    return path


@pytest.fixture(scope="module")
def long_toy_cine(tmp_path_factory):
    """A longer toy (120 frames): long enough for a run to be interrupted half-way."""
    from granpiv.io.cine_writer import write_cine
    from tests.helpers.toy import make_toy

    toy = make_toy(cols=6, front_speed=60.0, n_frames=120)
    path = tmp_path_factory.mktemp("cine") / "long.cine"
    write_cine(path, toy.frames, fps=100.0)
    return path


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("granpiv: error: ")
    return err[0]


def test_readme_command_on_the_sample_prints_summary_and_writes_plots(tmp_path, capsys):
    if not SAMPLE.is_dir():
        pytest.skip("sample_frames/ is absent")
    out = tmp_path / "sample_result.h5"
    rc = main(["analyze", str(SAMPLE), "--out", str(out), "--plots", str(tmp_path / "plots")])
    cap = capsys.readouterr()
    text = cap.out
    assert rc == 0, cap.err
    for word in ("t0", "E0", "t_jam", "Sigma exponent", "gamma", "phi0", "a, b", "v0", "tails"):
        assert word in text
    written = {p.name for p in (tmp_path / "plots").iterdir() if p.stat().st_size > 1000}
    assert written == PLOTS
    rc = main(["report", str(out), "--json"])
    data = json.loads(capsys.readouterr().out)
    assert rc == 0 and JSON_KEYS <= set(data)
    with h5py.File(out) as f:
        assert data["n_pairs"] == f["piv/u"].shape[0] == 79
        assert data["t_jam"] == pytest.approx(f["jamming"].attrs["t_jam"])
    rc = main(["report", str(out), "--plots", str(tmp_path / "again")])
    assert rc == 0 and {p.name for p in (tmp_path / "again").iterdir()} == PLOTS


@pytest.mark.parametrize(
    ("toml", "expect"),
    [
        ("[jamming]\nvelocity_fractoin = 0.5\n", "did you mean 'jamming.velocity_fraction'"),
        ("[jamming]\nvelocity_fraction = nan\n", "jamming.velocity_fraction' must be finite"),
        ("[jaming]\n", "did you mean 'jamming'"),
        ("[jamming]\nfit_tau = [0.8, 0.2]\n", "jamming.fit_tau"),
    ],
)
def test_bad_config_is_one_line_and_leaves_the_result_alone(
    toy_cine, tmp_path, capsys, toml, expect
):
    cfg = tmp_path / "c.toml"
    cfg.write_text(toml)
    out = tmp_path / "r.h5"
    out.write_bytes(b"previous result")
    rc = main(["analyze", str(toy_cine), "-c", str(cfg), "--out", str(out), "--px-per-cm", "12.5"])
    assert rc == 1
    assert expect in _one_error_line(capsys)
    assert out.read_bytes() == b"previous result"


def test_truncated_video_and_empty_folder_are_one_line_errors(toy_cine, tmp_path, capsys):
    cut = tmp_path / "cut.cine"
    data = toy_cine.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    out = tmp_path / "r.h5"
    out.write_bytes(b"previous result")
    assert main(["analyze", str(cut), "--out", str(out), "--px-per-cm", "12.5"]) == 1
    _one_error_line(capsys)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["analyze", str(empty), "--out", str(out)]) == 1
    _one_error_line(capsys)
    assert out.read_bytes() == b"previous result"
    assert main(["report", str(tmp_path / "nothing.h5")]) == 1
    _one_error_line(capsys)


def _run(args, **kw):
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1")
    return subprocess.Popen(
        [sys.executable, "-m", "granpiv", *args],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        **kw,
    )


def _pairs_done(partial: Path) -> int:
    """``pairs_done`` of a ``.partial`` another process is writing (0 while unreadable)."""
    try:
        with h5py.File(partial, "r", locking=False) as f:
            return int(f.attrs.get("pairs_done", 0))
    except (OSError, KeyError, ValueError, RuntimeError):
        return 0


#: a value PIV never stores as a peak ratio: planted in the .partial before resuming, it shows
#: in the final result only if the stored pairs were read back rather than recomputed
SENTINEL = -12345.0


def test_killed_and_resumed_run_equals_an_uninterrupted_one(long_toy_cine, tmp_path):
    """Interrupt (SIGINT, as Ctrl-C) a run once some pairs are stored, then --resume: the
    stored pairs are read back (a sentinel planted in one of them survives), the run carries
    on from there, and the result equals an uninterrupted run's number for number."""
    cfg = tmp_path / "c.toml"
    cfg.write_text("[pipeline]\nchunk_pairs = 2\n")
    common = [str(long_toy_cine), "-c", str(cfg), "--px-per-cm", "12.5"]
    ref = tmp_path / "ref.h5"
    assert _run(["analyze", *common, "--out", str(ref)]).wait(timeout=300) == 0
    with h5py.File(ref) as f:
        total = f["piv/time"].shape[0]
    out = tmp_path / "r.h5"
    partial = tmp_path / "r.h5.partial"
    p = _run(["analyze", *common, "--out", str(out)])
    deadline = time.monotonic() + 240
    while p.poll() is None and time.monotonic() < deadline and _pairs_done(partial) < 2:
        time.sleep(0.01)
    if p.poll() is not None:  # pragma: no cover - the machine was too fast to interrupt it
        pytest.skip("the first run finished before it could be interrupted")
    p.send_signal(signal.SIGINT)
    assert p.wait(timeout=120) == 130  # "granpiv: interrupted"
    assert not out.exists()
    with h5py.File(partial, "r") as f:
        done = int(f.attrs["pairs_done"])
        assert 2 <= done < total and f["piv/time"].shape[0] == done
    # resume a copy with a sentinel in a stored pair, then the untouched partial
    planted = tmp_path / "planted.h5"
    planted_partial = tmp_path / "planted.h5.partial"
    planted_partial.write_bytes(partial.read_bytes())
    with h5py.File(planted_partial, "r+") as f:
        f["piv/peak_ratio"][0, 0, 0] = SENTINEL
    assert _run(["analyze", *common, "--out", str(planted), "--resume"]).wait(timeout=300) == 0
    with h5py.File(planted) as f:
        assert f["piv/peak_ratio"][0, 0, 0] == SENTINEL  # read back, not recomputed
        assert f["piv/time"].shape[0] == total
    assert _run(["analyze", *common, "--out", str(out), "--resume"]).wait(timeout=300) == 0
    assert not partial.exists()
    with h5py.File(ref) as a, h5py.File(out) as b:
        names: list[str] = []
        a.visit(names.append)
        for name in names:
            if isinstance(a[name], h5py.Dataset):
                x, y = a[name][()], b[name][()]
                nan_ok = np.issubdtype(np.asarray(x).dtype, np.floating)
                assert np.array_equal(x, y, equal_nan=nan_ok), name
        for grp in ("energy", "jamming"):
            for k, v in a[grp].attrs.items():
                x, y = np.asarray(v), np.asarray(b[grp].attrs[k])
                nan_ok = np.issubdtype(x.dtype, np.floating)
                assert np.array_equal(x, y, equal_nan=nan_ok), (grp, k)


def test_a_ctrl_c_that_python_lost_still_stops_the_run(toy_cine, tmp_path, monkeypatch):
    """Python drops a KeyboardInterrupt raised inside a weakref callback or ``__del__``
    ("Exception ignored"; seen on CI in the kill-and-resume test, which then exited 0). The
    CLI's handler remembers Ctrl-C, and the run checks it: it stops with its .partial kept and
    publishes nothing, as for a Ctrl-C that arrived."""
    from granpiv import errors

    monkeypatch.setattr(errors, "_INTERRUPTED", [])
    cfg = tmp_path / "c.toml"
    cfg.write_text("[pipeline]\nchunk_pairs = 2\n")
    out = tmp_path / "r.h5"
    errors.request_interrupt()  # Ctrl-C pressed, its KeyboardInterrupt lost
    args = ["analyze", str(toy_cine), "-c", str(cfg), "--out", str(out), "--px-per-cm", "12.5"]
    assert main(args) == 130
    assert not out.exists() and (tmp_path / "r.h5.partial").exists()
    monkeypatch.setattr(errors, "_INTERRUPTED", [])
    assert main([*args, "--resume"]) == 0 and out.exists()


def test_the_cli_handler_raises_and_remembers_ctrl_c(monkeypatch):
    from granpiv import cli, errors

    monkeypatch.setattr(errors, "_INTERRUPTED", [])
    old, old_hook = signal.getsignal(signal.SIGINT), sys.unraisablehook
    try:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        cli._remember_interrupts()
        handler = signal.getsignal(signal.SIGINT)
        assert handler is not signal.default_int_handler
        with pytest.raises(KeyboardInterrupt):
            handler(signal.SIGINT, None)
        with pytest.raises(KeyboardInterrupt):  # and later, at the run's next check
            errors.check_interrupted()
        # the dropped KeyboardInterrupt prints no traceback; other unraisables still do
        assert sys.unraisablehook is cli._unraisable
        seen = []
        monkeypatch.setattr(sys, "__unraisablehook__", seen.append)
        for exc in (KeyboardInterrupt(), ValueError("x")):
            info = type("U", (), {"exc_type": type(exc), "exc_value": exc})()
            cli._unraisable(info)
        assert [u.exc_type for u in seen] == [ValueError]
    finally:
        signal.signal(signal.SIGINT, old)
        sys.unraisablehook = old_hook


def test_ctrl_c_inside_a_write_waits_for_its_end(monkeypatch):
    """The handler only remembers a Ctrl-C inside a deferred section (an HDF5 write: a
    KeyboardInterrupt there left an attribute half written, and the clean-up then failed on
    it); the section's end raises it once."""
    from granpiv import errors

    monkeypatch.setattr(errors, "_INTERRUPTED", [])
    with pytest.raises(KeyboardInterrupt):
        with errors.deferred_interrupts():
            with errors.deferred_interrupts():
                assert errors.request_interrupt() is False  # not raised here
            reached = True  # the inner end does not raise: still inside the outer section
    assert reached
    errors.check_interrupted()  # raised once: forgotten
    assert errors.request_interrupt() is True  # outside a section: raise at once
    errors.clear_interrupt()


def test_analyze_reads_its_input_once_for_the_hash(toy_cine, tmp_path, monkeypatch):
    from granpiv.io import provenance

    monkeypatch.setattr(provenance, "_AHEAD", {})
    started = []
    start = provenance.start_sha256
    monkeypatch.setattr(provenance, "start_sha256", lambda p: (started.append(p), start(p)))
    out = tmp_path / "r.h5"
    assert main(["analyze", str(toy_cine), "--out", str(out), "--px-per-cm", "12.5", "-q"]) == 0
    assert started == [str(toy_cine)] and provenance._AHEAD == {}  # started, then taken
    with h5py.File(out) as r:
        assert r.attrs["input_sha256"] == hashlib.sha256(toy_cine.read_bytes()).hexdigest()
