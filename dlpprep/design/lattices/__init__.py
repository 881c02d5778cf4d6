"""Lattice types: one record per type, registered in one place.

The record and the registry live in :mod:`.registry`; a family (one polynomial) is one file in
this package that imports :func:`~.registry.register_family` from there and calls it. The import
of the family modules below is the one place where families are registered (import order =
listing order). See docs/architecture.md, "Adding things".
"""

from __future__ import annotations

# The families, registered on import (import order = listing order); each imports .registry.
from dlpprep.design.lattices import gyroid, iwp, neovius, schwarz_d, schwarz_p  # noqa: F401
from dlpprep.design.lattices.registry import (
    LATTICES,
    Calibration,
    Lattice,
    SphereTable,
    get_lattice,
    register_family,
)

__all__ = ["LATTICES", "Calibration", "Lattice", "SphereTable", "get_lattice", "register_family"]
