"""The ``dlpprep`` command line: a thin layer over the library, one subcommand per task.

Each subcommand lives with the module that does the work; this file only assembles them and
turns user errors (:class:`dlpprep.errors.DlpprepError`) into a one-line message and exit code.
"""

from __future__ import annotations

import importlib
import sys

import click

from dlpprep import __version__
from dlpprep.errors import DlpprepError
from dlpprep.safety import TEMPORARIES, Interrupted, ignore_signals, install_signal_handlers

# command name → (module, attribute); a module is imported only when its command runs (or for
# --help), so `dlpprep build` does not pay for scipy.ndimage, matplotlib or pyserial
_COMMANDS: dict[str, tuple[str, str]] = {
    "design": ("dlpprep.commands", "design"),
    "build": ("dlpprep.commands", "build"),
    "profiles": ("dlpprep.commands", "profiles"),
    "inspect": ("dlpprep.inspect.cli", "inspect"),
    "preview": ("dlpprep.preview", "preview"),
    "measure": ("dlpprep.design.measure_cli", "measure"),
    "upload": ("dlpprep.printer.cli", "upload"),
    "print": ("dlpprep.printer.cli", "print_job"),
    "mock-printer": ("dlpprep.sim.cli", "mock_printer"),
    "simulate": ("dlpprep.asprinted.cli", "simulate"),
    "calibrate": ("dlpprep.asprinted.cli", "calibrate"),
}


class _Group(click.Group):
    """Subcommands imported lazily; DlpprepError printed as one line with its exit code."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(_COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in _COMMANDS:
            return None
        module, attr = _COMMANDS[name]
        return getattr(importlib.import_module(module), attr)

    def main(self, *args, **kwargs):
        """Usage errors (a bad flag value) also as one line: ``error: <message>``, exit 2."""
        try:
            rv = super().main(*args, standalone_mode=False, **kwargs)
        except click.exceptions.Exit as e:
            sys.exit(e.exit_code)
        except click.exceptions.Abort:
            click.echo("interrupted", err=True)
            sys.exit(130)
        except click.ClickException as e:
            click.echo(f"error: {e.format_message()} (see '{_help_for(e)}')", err=True)
            sys.exit(e.exit_code)
        sys.exit(rv if isinstance(rv, int) else 0)  # --help and --version return their code

    def invoke(self, ctx: click.Context):
        install_signal_handlers()  # SIGINT/SIGTERM/SIGHUP unwind like Ctrl-C
        try:
            return super().invoke(ctx)
        except DlpprepError as e:
            _end(e.exit_code, f"error: {e}")
        except KeyboardInterrupt as e:
            name = e.name if isinstance(e, Interrupted) else "SIGINT"
            code = e.exit_code if isinstance(e, Interrupted) else 130
            _end(code, f"interrupted by {name}; temporary files removed")
        except RecursionError:
            _end(2, "error: input nested too deeply (simplify the file)")


def _end(code: int, line: str) -> None:
    """Remove this run's temporaries (no signal may interrupt that), print one line, exit."""
    ignore_signals()
    TEMPORARIES.cleanup()
    click.echo(line, err=True)
    sys.exit(code)


def _help_for(e: click.ClickException) -> str:
    """``dlpprep SUBCOMMAND --help`` for the command a usage error came from."""
    names, ctx = [], getattr(e, "ctx", None)
    while ctx is not None and ctx.parent is not None:
        names.append(ctx.info_name)
        ctx = ctx.parent
    return " ".join(["dlpprep", *reversed(names), "--help"])


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="dlpprep")
def cli() -> None:
    """Porous scaffold designs sliced directly into DLP print jobs."""


def main() -> None:
    """Console-script entry point."""
    cli()
