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

# (module, attribute) of each subcommand, imported only when the group is built
_COMMANDS: list[tuple[str, str]] = [
    ("dlpprep.commands", "design"),
    ("dlpprep.commands", "build"),
    ("dlpprep.commands", "profiles"),
]
# registered only if their module is present (parts of the tool built separately)
_OPTIONAL_COMMANDS: list[tuple[str, str]] = [
    ("dlpprep.inspect.cli", "inspect"),
    ("dlpprep.printer.cli", "upload"),
    ("dlpprep.printer.cli", "print_job"),
    ("dlpprep.printer.cli", "mock_printer"),
    ("dlpprep.design.measure_cli", "measure"),
    ("dlpprep.preview", "preview"),
]


class _Group(click.Group):
    """A group that prints DlpprepError as one line and exits with its code, no traceback."""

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


def _register() -> None:
    for module, attr in _COMMANDS:
        cli.add_command(getattr(importlib.import_module(module), attr))
    for module, attr in _OPTIONAL_COMMANDS:
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as e:
            if e.name and module.startswith(e.name):
                continue
            raise
        cli.add_command(getattr(mod, attr))


_register()


def main() -> None:
    """Console-script entry point."""
    cli()
