"""A scaffold architecture: level constant and period from any two of pore, strut, porosity.

Each type is one record in :mod:`dlpprep.design.lattices` (its level-set polynomial, field form
and the relations between C, N and the feature sizes); :func:`design_scaffold` solves the user's
"any two of three" for it and checks a third value when one is given.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from dlpprep.design.calibration import POROSITY_RANGE
from dlpprep.design.lattices import LATTICES, Lattice, get_lattice
from dlpprep.design.tpms import TrigPolynomial
from dlpprep.errors import DesignError

# porosity consistency allowed when pore, strut and porosity are all given
POROSITY_TOLERANCE = 0.005


@dataclass(frozen=True)
class Design:
    """A solved scaffold design. Solid where ``g(p) < level_constant`` (network types) or
    ``|g(p)| < level_constant`` (sheet types, the level is the half-thickness t)."""

    type: str
    method: str
    level_constant: float
    period_coefficient_per_mm: float
    porosity: float
    pore_um: float
    strut_um: float
    pore_sphere_um: float | None = None  # largest inscribed sphere, when asked in that sense

    @property
    def cell_size_mm(self) -> float:
        return 2.0 * math.pi / self.period_coefficient_per_mm

    @property
    def lattice(self) -> Lattice:
        """The registered type's record (polynomial, form, calibration)."""
        return LATTICES[self.type]

    @property
    def poly(self) -> TrigPolynomial:
        return self.lattice.poly

    @property
    def field_form(self) -> str:
        """How the slicer turns g into the field: ``network`` g − C, ``sheet`` |g| − t."""
        return self.lattice.form

    def field_at(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """The lattice field at part coordinates (mm), negative in the solid (ungraded level)."""
        return self.lattice.field_at(x, y, z, self.period_coefficient_per_mm, self.level_constant)

    def to_dict(self) -> dict[str, float | str]:
        d: dict[str, float | str] = asdict(self)
        d["cell_size_mm"] = self.cell_size_mm
        d["period_coefficient_over_pi"] = self.period_coefficient_per_mm / math.pi
        d["solid_fraction"] = 1.0 - self.porosity
        return d


def design_scaffold(
    type: str = "gyroid",
    pore_um: float | None = None,
    strut_um: float | None = None,
    porosity: float | None = None,
    method: str = "exact",
    field_prefix: str = "scaffold",
    pore_definition: str = "diagonal",
) -> Design:
    """Solve a design from any two of pore size, strut size (µm) and porosity (fraction).

    With all three, the porosity implied by pore and strut must agree within
    ``POROSITY_TOLERANCE``. Raises :class:`DesignError` with the field and the fix.
    ``pore_definition="inscribed_sphere"`` reads ``pore_um`` as the diameter of the largest
    sphere that fits the pore and converts it to the [111] chord the calibrations use, through
    the measured ratio sphere/chord as a function of the level (:mod:`dlpprep.design.spheres`);
    the design is solved by fixed-point iteration on that ratio.
    """
    if pore_definition == "inscribed_sphere" and pore_um is not None:
        return _design_sphere_pore(type, pore_um, strut_um, porosity, method, field_prefix)
    if pore_definition not in ("diagonal", "inscribed_sphere"):
        raise DesignError(
            f"unknown pore definition '{pore_definition}'",
            field=f"{field_prefix}.pore_definition",
            fix="use diagonal or inscribed_sphere",
        )
    lattice = get_lattice(type, f"{field_prefix}.type")
    _check_inputs(lattice, method, pore_um, strut_um, porosity, field_prefix)
    cal = lattice.calibration
    if pore_um is not None and strut_um is not None:
        c = cal.level_from_sizes(pore_um / 1000.0, strut_um / 1000.0, method)
        _check_level(c, field_prefix, pore_um / strut_um, lattice)
        n = cal.n_from_pore(c, pore_um / 1000.0, method)
        implied = cal.porosity(c, method)
        if porosity is not None and abs(implied - porosity) > POROSITY_TOLERANCE:
            raise DesignError(
                f"pore {pore_um:g} µm and strut {strut_um:g} µm give porosity {implied:.4f}, "
                f"not {porosity:g}",
                field=f"{field_prefix}.porosity",
                fix="give only two of pore_um, strut_um and porosity",
            )
        porosity = implied
    else:
        assert porosity is not None
        c = cal.level_from_porosity(porosity, method)
        _check_level(c, field_prefix, None, lattice)
        if pore_um is not None:
            n = cal.n_from_pore(c, pore_um / 1000.0, method)
        else:
            assert strut_um is not None
            n = cal.n_from_strut(c, strut_um / 1000.0, method)
        if method == "exact":
            porosity = cal.porosity(c, method)
    pore_mm, strut_mm = cal.sizes(c, n, method)
    if not POROSITY_RANGE[0] <= porosity <= POROSITY_RANGE[1]:
        raise DesignError(
            f"this design has porosity {porosity:.4f}, outside the printable range",
            field=field_prefix,
            fix="bring the pore/strut ratio between about 0.15 and 6",
        )
    return Design(
        type=type,
        method=method,
        level_constant=c,
        period_coefficient_per_mm=n,
        porosity=float(porosity),
        pore_um=pore_mm * 1000.0,
        strut_um=strut_mm * 1000.0,
    )


def _check_inputs(
    lattice: Lattice,
    method: str,
    pore_um: float | None,
    strut_um: float | None,
    porosity: float | None,
    field_prefix: str,
) -> None:
    """Method available, at least two of the three sizes, each positive and in range."""
    if method not in lattice.methods:
        raise DesignError(
            f"method '{method}' is not available for {lattice.name}",
            field=f"{field_prefix}.method",
            fix="choose one of " + ", ".join(lattice.methods),
        )
    given = {
        k: v
        for k, v in (("pore_um", pore_um), ("strut_um", strut_um), ("porosity", porosity))
        if v is not None
    }
    if len(given) < 2:
        raise DesignError(
            "give any two of pore_um, strut_um and porosity"
            + (f" (only {', '.join(given)} given)" if given else ""),
            field=field_prefix,
        )
    for key in ("pore_um", "strut_um"):
        if key in given and not given[key] > 0:
            raise DesignError(f"must be positive, got {given[key]}", field=f"{field_prefix}.{key}")
    if porosity is not None and not POROSITY_RANGE[0] <= porosity <= POROSITY_RANGE[1]:
        raise DesignError(
            f"porosity {porosity} is outside the achievable range",
            field=f"{field_prefix}.porosity",
            fix=f"use a fraction between {POROSITY_RANGE[0]} and {POROSITY_RANGE[1]}",
        )


def _check_level(c: float, field_prefix: str, ratio: float | None, lattice: Lattice) -> None:
    if math.isnan(c) or not lattice.valid_level(c):
        what = f"pore/strut ratio {ratio:.3g}" if ratio is not None else "this porosity"
        lo, hi = lattice.level_range
        p_lo, p_hi = lattice.calibration.porosity_range()
        if math.isnan(c):
            msg = f"{what} is not achievable with this architecture"
        else:
            msg = f"{what} needs level constant {c:.3f}, outside {lo:.3g} < C < {hi:.3g}"
        raise DesignError(
            msg,
            field=field_prefix,
            fix=f"choose sizes or a porosity within the achievable range (porosity "
            f"{p_lo:.2f}–{p_hi:.2f})",
        )


def _design_sphere_pore(type, pore_sphere_um, strut_um, porosity, method, field_prefix) -> Design:
    """Solve with the pore as an inscribed-sphere diameter: iterate chord = sphere / ratio(C)."""
    from dlpprep.design.spheres import pore_sphere_ratio

    try:
        ratio_at = pore_sphere_ratio(type)
    except KeyError:
        raise DesignError(
            f"pore_definition inscribed_sphere is not tabulated for {type}",
            field=f"{field_prefix}.pore_definition",
            fix="use pore_definition: diagonal",
        ) from None
    ratio = 1.0
    d = None
    for _ in range(60):
        d = design_scaffold(type, pore_sphere_um / ratio, strut_um, porosity, method, field_prefix)
        new = float(ratio_at(d.level_constant))
        if abs(new - ratio) < 1e-12:
            break
        ratio = new
    assert d is not None
    return replace(d, pore_sphere_um=d.pore_um * float(ratio_at(d.level_constant)))
