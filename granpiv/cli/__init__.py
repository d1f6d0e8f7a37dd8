"""The ``granpiv`` command line.

Thin by design: each subcommand lives in its own module of this package, is
imported only when it runs (so ``granpiv --help`` stays fast), parses options,
calls one library function and prints.  Errors a user can cause are
:class:`~granpiv.errors.GranpivError`: one line ``granpiv: error: ...`` on
stderr and exit 1; usage errors exit 2; Ctrl-C exits 130 with one line;
tracebacks only with ``--verbose``.

What C libraries print straight to the process's stderr (libpng's "IDAT: CRC error",
FFmpeg's decoder complaints) is set aside while a command runs, so that the one
granpiv line is all the user sees; ``--verbose`` lets it through.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import sys
import tempfile

import click

from granpiv._version import __version__
from granpiv.errors import GranpivError, OutputError

# one BLAS thread (before numpy is imported): granpiv's own threads are the parallelism, and
# an idle OpenBLAS thread spins, taking ~0.15-0.3 s of CPU from the PIV on 2 cores (issue 17);
# a value the user set is kept
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# name -> (module, short help).  The module defines a click command called ``command``.
COMMANDS: dict[str, tuple[str, str]] = {
    "info": ("granpiv.cli.info", "Describe a video: format, size, frames, timing, camera."),
    "analyze": ("granpiv.cli.analyze", "Frames -> PIV -> energy, jamming front, P(v)."),
    "report": ("granpiv.cli.report", "Summary and plots of a finished result file."),
    "preview": ("granpiv.cli.preview", "Raw | binary | overlay of one frame, to choose settings."),
    "simulate": ("granpiv.cli.simulate", "Run the MD engine from a config; optional video."),
    "figures": ("granpiv.cli.figures", "Regenerate the paper's data figures."),
    "piv": ("granpiv.cli.piv", "Velocity fields of any video to .h5, .nc or .mat."),
    "detect": ("granpiv.cli.detect", "Every disk of one frame: centre, radius, score (CSV/HDF5)."),
    "twin": ("granpiv.cli.twin", "MD twin of an analysed experiment from its measured start."),
    "validate": ("granpiv.cli.validate", "How accurate are this video's numbers? (synthetic twin)"),
    "batch": ("granpiv.cli.batch", "A campaign of videos: results, summary, index.html."),
    "ensemble": ("granpiv.cli.ensemble", "Average results over repeated experiments."),
}


class _Interrupt(Exception):  # noqa: N818 - carries a KeyboardInterrupt past click
    """Ctrl-C in a command, carried past click (which would print a blank line for it)."""


class LazyGroup(click.Group):
    """A group whose subcommands are imported on first use."""

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt as exc:
            raise _Interrupt(str(exc)) from None

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS:
            return None
        module = importlib.import_module(COMMANDS[name][0])
        return module.command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, COMMANDS[name][1]) for name in self.list_commands(ctx)]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="granpiv")
@click.option("-v", "--verbose", is_flag=True, help="Show tracebacks and debug detail.")
@click.pass_context
def cli(ctx: click.Context, verbose: bool) -> None:
    """granpiv: mass-weighted PIV of colliding granular clusters.

    Units: lengths in cm, times in s, velocities in cm/s, with x to the right
    and y up from the bottom-left of the image.  Pixel quantities are
    converted with px_per_cm (the paper: 12.5) and the frames' own times.
    """
    ctx.ensure_object(dict)
    ctx.obj["verbose"] = verbose


@contextlib.contextmanager
def _c_stderr_aside(enabled: bool):
    """Point file descriptor 2 (where C libraries write) at a scratch file while Python's own
    ``sys.stderr`` keeps writing to the real stderr."""
    if not enabled:
        yield
        return
    try:
        if sys.stderr.fileno() != 2:  # stderr redirected in Python (a test's capture)
            raise ValueError
        sys.stderr.flush()
        saved = os.dup(2)
        scratch = tempfile.TemporaryFile()
        os.dup2(scratch.fileno(), 2)
    except (OSError, ValueError, AttributeError):  # no real stderr (embedded, some test runners)
        yield
        return
    old = sys.stderr
    sys.stderr = open(  # noqa: SIM115 - closed below
        saved, "w", buffering=1, encoding=getattr(old, "encoding", None) or "utf-8",
        errors="backslashreplace", closefd=False,
    )  # fmt: skip
    try:
        yield
    finally:
        with contextlib.suppress(OSError, ValueError):
            sys.stderr.flush()
        os.dup2(saved, 2)
        sys.stderr = old
        os.close(saved)
        scratch.close()


def _say(line: str) -> None:
    from granpiv.io.safe import real_stderr

    click.echo(" ".join(line.split()), file=real_stderr())  # one line, whatever the message


def _error(msg: str) -> None:
    _say(f"granpiv: error: {msg}")


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, turning user errors into one line and exit 1."""
    args = sys.argv[1:] if argv is None else argv
    verbose = any(a in ("-v", "--verbose") for a in args)
    if argv is None:  # the process's own command line: Ctrl-C is remembered too
        _remember_interrupts()
    with _c_stderr_aside(not verbose):
        code = _main(args, verbose)
    from granpiv.io.safe import ABANDONED

    if ABANDONED:  # HDF5 files whose writes failed: closing them again can crash the library
        from granpiv.io.safe import real_stderr

        with contextlib.suppress(OSError, ValueError):
            sys.stdout.flush()
            real_stderr().flush()
        os._exit(code)
    if argv is None:  # the process's own command line: it exits next
        import gc

        # the interpreter's last collections at exit walk every object numba, h5py and the
        # run left (0.3-0.4 s of CPU after an analyze of 1000 pairs); the process is ending,
        # so they are left to it (objects still die by reference counting, files are closed)
        gc.freeze()
    return code


def _remember_interrupts() -> None:
    """SIGINT raises KeyboardInterrupt as Python's default handler does, and is remembered
    (:func:`granpiv.errors.request_interrupt`): Python drops a KeyboardInterrupt raised while
    a weakref callback or ``__del__`` runs ("Exception ignored"), and a run must not then
    finish as if no one had pressed Ctrl-C."""
    import signal

    from granpiv.errors import request_interrupt

    def handler(signum, frame):
        if request_interrupt():
            raise KeyboardInterrupt

    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, handler)
        sys.unraisablehook = _unraisable


def _unraisable(info) -> None:
    """``sys.unraisablehook`` of the CLI: a KeyboardInterrupt Python dropped (remembered by the
    SIGINT handler, so the run still stops with one line) prints no traceback; anything else
    as Python prints it."""
    if info.exc_type is not None and issubclass(info.exc_type, KeyboardInterrupt):
        return
    sys.__unraisablehook__(info)


def _main(args: list[str], verbose: bool) -> int:
    from granpiv.io.safe import write_failure

    try:
        cli.main(args=args, prog_name="granpiv", standalone_mode=False)
    except click.exceptions.Abort:
        _say("granpiv: interrupted")
        return 130
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except click.ClickException as exc:  # usage errors: exit 2
        exc.show()
        return exc.exit_code
    except GranpivError as exc:
        if verbose:
            raise
        _error(str(exc))
        return 1
    except (KeyboardInterrupt, _Interrupt) as exc:
        note = f" ({exc})" if str(exc) else ""
        _say(f"granpiv: interrupted{note}")
        return 130
    except BrokenPipeError:
        return 1
    except SystemError as exc:  # a Ctrl-C inside a compiled call is wrapped in one
        if _from_interrupt(exc):
            _say("granpiv: interrupted")
            return 130
        if verbose:
            raise
        return _internal(exc)
    except (OSError, RuntimeError) as exc:  # a full disk, a read-only or vanished folder
        if verbose:
            raise
        err = write_failure(exc, getattr(exc, "filename", None) or "an output")
        if err is None and isinstance(exc, OSError):
            err = OutputError(f"{exc.filename + ': ' if exc.filename else ''}{exc.strerror or exc}")
        if err is None:
            return _internal(exc)
        _error(str(err))
        return 1
    except Exception as exc:  # a bug: one line unless --verbose
        if verbose:
            raise
        return _internal(exc)
    return 0


def _from_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` was raised because of a KeyboardInterrupt (numba's dispatcher turns a
    Ctrl-C during its call into "SystemError: ... returned a result with an exception set")."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _internal(exc: BaseException) -> int:
    _error(
        f"internal error ({type(exc).__name__}: {exc}); run again with --verbose for the traceback"
    )
    return 1
