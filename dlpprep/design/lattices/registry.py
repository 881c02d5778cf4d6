"""The lattice registry: the :class:`Lattice` record, :func:`register_family` and the table
of registered types (:data:`LATTICES`, :func:`get_lattice`).

A :class:`Lattice` holds everything dlpprep knows about one scaffold type: its level-set
polynomial ``g`` (reduced coordinates, :mod:`dlpprep.design.tpms`), its field form (``network``:
solid where ``g − C < 0``; ``sheet``: solid where ``|g| − t < 0``), the usable level range, the
feature line along which pore and strut are measured, the calibration that relates the level and
the period N to pore size, strut size and porosity, and the measured inscribed-sphere/chord
table. Every evaluation of a lattice (slicer, supports, measure, preview) goes through
:meth:`Lattice.field`.

Family modules import this module (never the package), so the package's ``__init__`` imports
the registry and then the families without an import cycle.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from dlpprep.design.calibration import FeatureLine, FieldForm, NumericCalibration, apply_field
from dlpprep.design.tpms import TrigPolynomial
from dlpprep.errors import DesignError

# (levels, pore sphere diameter / pore chord along the feature line), see dlpprep.design.spheres
SphereTable = tuple[tuple[float, ...], tuple[float, ...]]


class Calibration(Protocol):
    """Relations between level C, period N (rad/mm) and the feature sizes (mm) of one type."""

    methods: tuple[str, ...]

    def level_from_sizes(self, pore_mm: float, strut_mm: float, method: str) -> float: ...
    def level_from_porosity(self, porosity: float, method: str) -> float: ...
    def porosity(self, c: float, method: str) -> float: ...
    def porosity_range(self) -> tuple[float, float]: ...
    def n_from_pore(self, c: float, pore_mm: float, method: str) -> float: ...
    def n_from_strut(self, c: float, strut_mm: float, method: str) -> float: ...
    def sizes(self, c: float, n: float, method: str) -> tuple[float, float]: ...


@dataclass(frozen=True, eq=False)
class Lattice:
    """One scaffold type in one field form (see the module docstring)."""

    name: str
    family: str
    poly: TrigPolynomial
    form: FieldForm
    line: FeatureLine
    level_range: tuple[float, float]
    calibration: Calibration
    sphere_table: SphereTable | None = None

    @property
    def methods(self) -> tuple[str, ...]:
        return self.calibration.methods

    def valid_level(self, c: float) -> bool:
        lo, hi = self.level_range
        return lo < c < hi

    def field(self, g: np.ndarray, level: float | np.ndarray) -> np.ndarray:
        """The scaffold field from ``g``, negative in the solid: ``g − C`` or ``|g| − t``."""
        return apply_field(g, level, self.form)

    def field_at(
        self, x: np.ndarray, y: np.ndarray, z: np.ndarray, n: float, level: float | np.ndarray
    ) -> np.ndarray:
        """The field at part coordinates (mm) for period ``n`` (rad/mm), negative in the solid."""
        return self.field(self.poly.evaluate(x, y, z, n), level)


LATTICES: dict[str, Lattice] = {}


def register_family(
    family: str,
    poly: TrigPolynomial,
    line: FeatureLine,
    percolation_range: tuple[float, float],
    *,
    network: Callable[[], Calibration] | None = None,
    network_range: tuple[float, float] | None = None,
    sphere_tables: dict[str, SphereTable] | None = None,
) -> None:
    """Register ``family`` (network form) and ``family-sheet``.

    ``percolation_range``: the levels where both phases still percolate (network form); the
    sheet's half-thickness t runs over (2 %, 100 %) of ``min(−lo, hi)``. ``network`` builds a
    closed-form calibration for the network form (default: :class:`NumericCalibration`, by
    measurement); ``network_range`` overrides its level range. ``sphere_tables`` maps a form
    (``network``/``sheet``) to its measured sphere/chord table.
    """
    tables = sphere_tables or {}
    lo, hi = network_range or percolation_range
    cal = (
        network()
        if network is not None
        else NumericCalibration(family, poly, "network", line, (lo, hi))
    )
    _add(Lattice(family, family, poly, "network", line, (lo, hi), cal, tables.get("network")))
    p_lo, p_hi = percolation_range
    t_max = min(-p_lo, p_hi)
    t_range = (0.02 * t_max, t_max)
    sheet = f"{family}-sheet"
    cal_s = NumericCalibration(sheet, poly, "sheet", line, t_range)
    _add(Lattice(sheet, family, poly, "sheet", line, t_range, cal_s, tables.get("sheet")))


def _add(lattice: Lattice) -> None:
    if lattice.name in LATTICES:
        raise ValueError(f"lattice type {lattice.name!r} is registered twice")
    LATTICES[lattice.name] = lattice


def get_lattice(name: str, field: str = "scaffold.type") -> Lattice:
    """The registered lattice ``name``; a :class:`DesignError` naming ``field`` otherwise."""
    try:
        return LATTICES[name]
    except KeyError:
        raise DesignError(
            f"unknown scaffold type '{name}'",
            field=field,
            fix="choose one of " + ", ".join(sorted(LATTICES)),
        ) from None
