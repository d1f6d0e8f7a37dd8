"""The ``granpiv`` command line.

Thin by design: each subcommand lives in its own module of this package, is
imported only when it runs (so ``granpiv --help`` stays fast), parses options,
calls one library function and prints.  Errors a user can cause are
:class:`~granpiv.errors.GranpivError`: one line ``granpiv: error: ...`` on
stderr and exit 1; usage errors exit 2; tracebacks only with ``--verbose``.
"""

from __future__ import annotations

import importlib
import sys

import click

from granpiv._version import __version__
from granpiv.errors import GranpivError

# name -> (module, short help).  The module defines a click command called ``command``.
COMMANDS: dict[str, tuple[str, str]] = {
    "info": ("granpiv.cli.info", "Describe a video: format, size, frames, timing, camera."),
    "analyze": ("granpiv.cli.analyze", "Frames -> PIV -> energy, jamming front, P(v)."),
    "report": ("granpiv.cli.report", "Summary and plots of a finished result file."),
    "preview": ("granpiv.cli.preview", "Raw | binary | overlay of one frame, to choose settings."),
    "simulate": ("granpiv.cli.simulate", "Run the MD engine from a config; optional video."),
    "figures": ("granpiv.cli.figures", "Regenerate the paper's data figures."),
    "batch": ("granpiv.cli.batch", "A campaign of videos: results, summary, index.html."),
    "ensemble": ("granpiv.cli.ensemble", "Average results over repeated experiments."),
}


class LazyGroup(click.Group):
    """A group whose subcommands are imported on first use."""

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


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, turning user errors into one line and exit 1."""
    args = sys.argv[1:] if argv is None else argv
    verbose = any(a in ("-v", "--verbose") for a in args)
    try:
        cli.main(args=args, prog_name="granpiv", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("granpiv: aborted", err=True)
        return 130
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except click.ClickException as exc:  # usage errors: exit 2
        exc.show()
        return exc.exit_code
    except GranpivError as exc:
        if verbose:
            raise
        click.echo(f"granpiv: error: {exc}", err=True)
        return 1
    except KeyboardInterrupt:
        click.echo("granpiv: interrupted", err=True)
        return 130
    except BrokenPipeError:
        return 1
    except Exception as exc:  # a bug: one line unless --verbose
        if verbose:
            raise
        click.echo(
            f"granpiv: error: internal error ({type(exc).__name__}: {exc}); "
            "run again with --verbose for the traceback",
            err=True,
        )
        return 1
    return 0
