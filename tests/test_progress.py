"""One progress display (granpiv.progress, on tqdm) for every long command; -q silences it."""

from __future__ import annotations

import io
from pathlib import Path

from granpiv.cli import main
from granpiv.progress import Progress, stage

REPO = Path(__file__).resolve().parents[1]


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_log_gets_a_line_every_interval_and_one_at_the_end():
    s = io.StringIO()
    with Progress(stream=s, interval=3600.0) as p:  # no time passes: only start and end
        p.stage("PIV", unit="pairs")
        for k in range(1, 101):
            p(k, 100)
        p.stage("fits")
    lines = s.getvalue().splitlines()
    assert lines[0] == "PIV ..."
    assert lines[1].startswith("PIV: 100%") and "100/100" in lines[1] and "pairs" in lines[1]
    assert lines[2] == "fits ..." and lines[3].startswith("fits done in")
    assert "\r" not in s.getvalue()
    s = io.StringIO()
    with Progress(stream=s, interval=0.0) as p:  # every update is due
        p.stage("MD", unit="s")
        p(0.5, 2.0, info="3 M particle-steps/s")
    assert "25%" in s.getvalue() and "3 M particle-steps/s" in s.getvalue()
    assert "<" in s.getvalue()  # elapsed<remaining: the ETA


def test_a_terminal_gets_a_redrawn_bar_and_quiet_gets_nothing():
    t = _Tty()
    with Progress(stream=t) as p:
        p.stage("PIV", total=10, unit="pairs")
        for k in range(11):
            p(k, 10)
    assert "\r" in t.getvalue() and "10/10" in t.getvalue()
    q = io.StringIO()
    with Progress(stream=q, quiet=True) as p:
        p.stage("PIV", total=10)
        p(10, 10)
    assert q.getvalue() == ""
    stage(lambda done, total: None, "plain callables have no stages")  # no error


def test_a_stage_without_a_count_shows_its_time_and_an_unsized_terminal_gets_lines():
    import fcntl
    import os
    import pty
    import struct
    import termios

    t = _Tty()
    with Progress(stream=t) as p:
        p.stage("contact scan")
    assert "contact scan: 00:00" in t.getvalue() and "0it" not in t.getvalue()
    master, slave = pty.openpty()  # a pseudo-terminal nobody sized: 0 columns
    try:
        with os.fdopen(os.dup(slave), "w") as stream:
            assert not Progress(stream=stream).tty  # tqdm would draw nothing there
            fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
            assert Progress(stream=stream).tty
    finally:
        os.close(master)
        os.close(slave)


def test_analyze_shows_every_stage_and_q_silences_it(tmp_path, capsys):
    args = ["analyze", str(REPO / "sample_frames"), "--frames", "0:30", "--jobs", "1"]
    assert main([*args, "--out", str(tmp_path / "a.h5")]) == 0
    err = capsys.readouterr().err
    for name in (
        "binarization level",
        "contact scan",
        "PIV",
        "energy, jamming, decay, distributions",
    ):
        assert f"{name} ..." in err
    assert "PIV: 100%" in err and "29/29" in err
    assert main([*args, "--out", str(tmp_path / "b.h5"), "-q"]) == 0
    assert capsys.readouterr().err == ""


def test_note_lines_go_above_the_stage_and_quiet_silences_them():
    import io

    from granpiv.progress import Progress

    buf = io.StringIO()
    with Progress(stream=buf, interval=0.0) as p:
        p.stage("videos", total=2, unit="videos")
        p.note("a.cine  ok")
        p(1, 2)
        p(2, 2)
    lines = buf.getvalue().splitlines()
    assert lines[0] == "videos ..." and "a.cine  ok" in lines and "2/2" in lines[-1]
    quiet = io.StringIO()
    with Progress(stream=quiet, quiet=True) as p:
        p.stage("videos", total=1)
        p.note("hidden")
    assert quiet.getvalue() == ""
