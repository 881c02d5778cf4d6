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

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except DlpprepError as e:
            click.echo(f"error: {e}", err=True)
            sys.exit(e.exit_code)
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            sys.exit(130)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="dlpprep")
def cli() -> None:
    """Porous scaffold designs sliced directly into DLP print jobs."""


def main() -> None:
    """Console-script entry point."""
    cli()
