"""Progress of long commands: one implementation for analyze, piv, simulate and figures.

Built on tqdm (chosen over rich and click's progressbar: it is small, has no other
dependency, computes rates and ETAs, redraws one line on a terminal, and its
``format_meter`` formats the same line for logs; rich would add a rendering engine and click's
bar only wraps an iterable it owns).  On a terminal a bar is redrawn in place; when stderr is
not a terminal (a log file, a batch job) one plain line is written at most every
``interval`` seconds, plus one at the end of each stage.  ``quiet=True`` (``-q``) prints
nothing.

A :class:`Progress` is a ``(done, total)`` callable (what ``analyze_video`` and
``export_fields`` call) with named stages::

    with Progress(quiet=False) as p:
        p.stage("contact scan")          # a stage without a count: its start and end
        p.stage("PIV", unit="pairs")     # then p(done, total) as work is done
"""

from __future__ import annotations

import sys
import time

#: seconds between two lines when the output is not a terminal
LOG_INTERVAL_S = 5.0


class Progress:
    """Progress display on ``stream`` (default stderr); see the module docstring."""

    def __init__(self, *, quiet: bool = False, stream=None, interval: float = LOG_INTERVAL_S):
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)()) and _columns(self.stream)
        self.interval = float(interval)
        self._bar = None
        self._name = None
        self._unit = "it"
        self._t0 = 0.0
        self._last = -1e9
        self._done = 0
        self._total = None
        self._info = ""

    # ---- stages
    def stage(self, name: str, *, total: int | None = None, unit: str = "it") -> None:
        """Start stage ``name`` (ending the previous one)."""
        self._end_stage()
        self._name, self._unit, self._total, self._done = name, unit, total, 0
        self._info = ""
        self._t0 = time.monotonic()
        self._last = self._t0
        if self.quiet:
            return
        if self.tty:
            from tqdm import tqdm

            # a stage without a count shows its elapsed time, not tqdm's "0it"
            fmt = None if total is not None else "{desc}: {elapsed}"
            self._bar = tqdm(
                total=total, desc=name, unit=unit, file=self.stream, leave=True,
                dynamic_ncols=True, mininterval=0.2, bar_format=fmt,
            )  # fmt: skip
        else:
            self._write(f"{name} ...")

    def __call__(self, done: float, total: float | None = None, *, info: str = "") -> None:
        """``done`` of ``total`` units of the current stage are finished; ``info`` is shown
        after the counts (e.g. a rate in other units)."""
        if self._name is None:
            self.stage("work")
        if total is not None:
            self._total = total
        self._done = done
        self._info = info
        if self.quiet:
            return
        if self._bar is not None:
            if total is not None and self._bar.total != total:
                self._bar.total = total
            self._bar.n = done
            if info:
                self._bar.set_postfix_str(info, refresh=False)
            self._bar.refresh()
            return
        now = time.monotonic()
        final = self._total is not None and done >= self._total
        if now - self._last >= self.interval and not final:
            self._last = now
            self._write(self._line(now))

    def _line(self, now: float) -> str:
        from tqdm import tqdm

        return tqdm.format_meter(
            self._done, self._total, now - self._t0, prefix=self._name, unit=self._unit,
            postfix=self._info or None,
        )  # fmt: skip

    def _end_stage(self) -> None:
        if self._name is None:
            return
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        elif not self.quiet:
            now = time.monotonic()
            if self._total is not None:
                self._write(self._line(now))
            else:
                self._write(f"{self._name} done in {now - self._t0:.1f} s")
        self._name = None

    def note(self, line: str) -> None:
        """A line of its own (a finished item's result), above the bar on a terminal."""
        if self.quiet:
            return
        if self._bar is not None:
            self._bar.write(line, file=self.stream)
        else:
            self._write(line)

    def _write(self, line: str) -> None:
        self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the current stage."""
        self._end_stage()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _columns(stream) -> bool:
    """Whether terminal ``stream`` has a width: a terminal of 0 columns (a pseudo-terminal
    nobody sized, as some CI runners and ``script`` give) would show tqdm's bar as nothing,
    so it gets the log lines instead."""
    import os

    try:
        return os.get_terminal_size(stream.fileno()).columns > 0
    except (OSError, ValueError, AttributeError):
        return True  # a terminal-like stream without a descriptor (a test's fake)


def stage(progress, name: str, **kw) -> None:
    """Start stage ``name`` on ``progress`` when it has stages (a plain callable has none)."""
    fn = getattr(progress, "stage", None)
    if callable(fn):
        fn(name, **kw)
