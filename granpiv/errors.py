"""Exceptions that granpiv raises for bad input.

Every error a user can cause (a foreign or truncated file, a bad option, an
empty folder, NaNs) is a :class:`GranpivError`.  The CLI prints its message as
one line ``granpiv: error: ...`` and exits 1; anything else is a bug and shows
a traceback only with ``--verbose``.
"""

import contextlib
import threading


class GranpivError(Exception):
    """Base class of all user-facing errors."""


class FormatError(GranpivError):
    """A file is not of the format it claims, or is corrupt or truncated."""


class UnsupportedFormatError(FormatError):
    """No reader can open the path; the message names the readers tried and why."""


class ConfigError(GranpivError):
    """A configuration key or value is wrong (the message names the key)."""


class InputError(GranpivError):
    """An argument or array given to a function is unusable (shape, NaNs, range)."""


class OutputError(GranpivError):
    """An output cannot be written: a full disk, a file-size limit, a read-only or vanished
    folder, or another run writing the same output."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C, with a note on what was kept (e.g. a resumable ``.partial``)."""


#: set by the CLI's Ctrl-C handler (:func:`granpiv.cli.main`): a KeyboardInterrupt that Python
#: raises inside a weakref callback or a ``__del__`` is printed as "Exception ignored" and
#: lost, so long work also checks this at its safe points (:func:`check_interrupted`)
_INTERRUPTED: list[bool] = []


#: how deep the main thread is in sections a KeyboardInterrupt must not cut in half (an HDF5
#: attribute or dataset half written: :func:`deferred_interrupts`)
_DEFERRING = [0]


def request_interrupt() -> bool:
    """Remember that the user pressed Ctrl-C (called by the CLI's SIGINT handler); returns
    whether the KeyboardInterrupt may be raised now (False inside :func:`deferred_interrupts`:
    it is raised when the section ends)."""
    _INTERRUPTED.append(True)
    return _DEFERRING[0] == 0


@contextlib.contextmanager
def deferred_interrupts():
    """A section of the main thread that Ctrl-C does not cut: the CLI's handler only
    remembers it there, and it is raised when the section ends (other threads: no effect)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _DEFERRING[0] += 1
    try:
        yield
    finally:
        _DEFERRING[0] -= 1
    if _DEFERRING[0] == 0:
        check_interrupted()


def check_interrupted() -> None:
    """Raise KeyboardInterrupt if Ctrl-C was pressed, even if its first KeyboardInterrupt was
    lost (see :data:`_INTERRUPTED`): called between blocks of long work and before a result
    is published."""
    if _INTERRUPTED:
        clear_interrupt()
        raise KeyboardInterrupt


def clear_interrupt() -> None:
    """Forget a Ctrl-C once its KeyboardInterrupt is being handled (so the clean-up's own
    writes do not raise it again)."""
    _INTERRUPTED.clear()
