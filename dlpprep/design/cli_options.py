"""Click options shared by the commands that take a lattice type (``design``, ``measure``)."""

from __future__ import annotations

import click

from dlpprep.design.lattices import LATTICES

lattice_type_option = click.option(
    "--type",
    "type_",
    default="gyroid",
    show_default=True,
    type=click.Choice(sorted(LATTICES)),
    help="architecture",
)
"""``--type``: a registered lattice type (:data:`~dlpprep.design.lattices.LATTICES`), passed to
the command as ``type_``."""
