"""Exceptions that granpiv raises for bad input.

Every error a user can cause (a foreign or truncated file, a bad option, an
empty folder, NaNs) is a :class:`GranpivError`.  The CLI prints its message as
one line ``granpiv: error: ...`` and exits 1; anything else is a bug and shows
a traceback only with ``--verbose``.
"""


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


def request_interrupt() -> None:
    """Remember that the user pressed Ctrl-C (called by the CLI's SIGINT handler)."""
    _INTERRUPTED.append(True)


def check_interrupted() -> None:
    """Raise KeyboardInterrupt if Ctrl-C was pressed, even if its first KeyboardInterrupt was
    lost (see :data:`_INTERRUPTED`): called between blocks of long work and before a result
    is published."""
    if _INTERRUPTED:
        raise KeyboardInterrupt
