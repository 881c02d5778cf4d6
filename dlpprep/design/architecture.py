"""A scaffold architecture: level constant and period from any two of pore, strut, porosity.

Each architecture type registers a :class:`Calibration` (its level-set polynomial and the
relations between C, N and the feature sizes); :func:`design_scaffold` solves the user's "any two
of three" for it and checks a third value when one is given.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Literal, Protocol

from dlpprep.design import gyroid as gy
from dlpprep.design.calibration import numeric_calibrations
from dlpprep.design.tpms import GYROID, TrigPolynomial
from dlpprep.errors import DesignError

Method = Literal["exact", "paper"]

# porosity consistency allowed when pore, strut and porosity are all given
POROSITY_TOLERANCE = 0.005
POROSITY_RANGE = (0.02, 0.98)


class Calibration(Protocol):
    """What an architecture type must provide (mm, rad/mm, fractions)."""

    poly: TrigPolynomial
    methods: tuple[str, ...]

    def level_from_sizes(self, pore_mm: float, strut_mm: float, method: str) -> float: ...
    def level_from_porosity(self, porosity: float, method: str) -> float: ...
    def porosity(self, c: float, method: str) -> float: ...
    def n_from_pore(self, c: float, pore_mm: float, method: str) -> float: ...
    def n_from_strut(self, c: float, strut_mm: float, method: str) -> float: ...
    def sizes(self, c: float, n: float, method: str) -> tuple[float, float]: ...


class GyroidCalibration:
    """Gyroid network: exact [111] relations, or the paper's fits (eq. 7–12)."""

    poly = GYROID
    methods = ("exact", "paper")
    form = "network"
    level_range = (-gy.C_MAX, gy.C_MAX)

    def valid_level(self, c: float) -> bool:
        return -gy.C_MAX < c < gy.C_MAX

    def porosity_range(self) -> tuple[float, float]:
        return POROSITY_RANGE

    def level_from_sizes(self, pore_mm: float, strut_mm: float, method: str) -> float:
        if method == "paper":
            return gy.paper_c_from_ratio(pore_mm / strut_mm)
        return gy.level_from_ratio_exact(pore_mm / strut_mm)

    def level_from_porosity(self, porosity: float, method: str) -> float:
        if method == "paper":
            return gy.paper_c_from_porosity(porosity)
        return gy.level_from_porosity_exact(porosity)

    def porosity(self, c: float, method: str) -> float:
        return gy.paper_porosity_from_c(c) if method == "paper" else gy.porosity_exact(c)

    def n_from_pore(self, c: float, pore_mm: float, method: str) -> float:
        if method == "paper":
            return gy.paper_n_from_pore(c, pore_mm * 1000.0)
        return gy.n_from_pore_exact(c, pore_mm)

    def n_from_strut(self, c: float, strut_mm: float, method: str) -> float:
        if method == "paper":
            return gy.paper_n_from_strut(c, strut_mm * 1000.0)
        return gy.n_from_strut_exact(c, strut_mm)

    def sizes(self, c: float, n: float, method: str) -> tuple[float, float]:
        if method == "paper":
            scale = 2.0 * math.pi / n / 1000.0
            return gy.paper_pore_um_2pi(c) * scale, gy.paper_strut_um_2pi(c) * scale
        return gy.feature_sizes_exact(c, n)


ARCHITECTURES: dict[str, Calibration] = {"gyroid": GyroidCalibration()}
# Schwarz P, D, I-WP, Neovius networks and every sheet variant, calibrated by measurement
ARCHITECTURES.update(numeric_calibrations())


def field_form(type: str) -> str:
    """``network`` (solid where g − C < 0) or ``sheet`` (solid where |g| − t < 0)."""
    return getattr(ARCHITECTURES[type], "form", "network")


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
    def poly(self) -> TrigPolynomial:
        return ARCHITECTURES[self.type].poly

    @property
    def field_form(self) -> str:
        """How the slicer turns g into the field: ``network`` g − C, ``sheet`` |g| − t."""
        return field_form(self.type)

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
    if type not in ARCHITECTURES:
        raise DesignError(
            f"unknown scaffold type '{type}'",
            field=f"{field_prefix}.type",
            fix="choose one of " + ", ".join(sorted(ARCHITECTURES)),
        )
    cal = ARCHITECTURES[type]
    if method not in cal.methods:
        raise DesignError(
            f"method '{method}' is not available for {type}",
            field=f"{field_prefix}.method",
            fix="choose one of " + ", ".join(cal.methods),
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

    if pore_um is not None and strut_um is not None:
        c = cal.level_from_sizes(pore_um / 1000.0, strut_um / 1000.0, method)
        _check_level(c, field_prefix, pore_um / strut_um, cal)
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
        _check_level(c, field_prefix, None, cal)
        if pore_um is not None:
            n = cal.n_from_pore(c, pore_um / 1000.0, method)
        else:
            assert strut_um is not None
            n = cal.n_from_strut(c, strut_um / 1000.0, method)
        if method == "exact":
            porosity = cal.porosity(c, method)
    pore_mm, strut_mm = cal.sizes(c, n, method)
    if porosity is not None and not POROSITY_RANGE[0] <= porosity <= POROSITY_RANGE[1]:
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


def _check_level(
    c: float, field_prefix: str, ratio: float | None = None, cal: Calibration | None = None
) -> None:
    valid = getattr(cal, "valid_level", None)
    ok = valid(c) if valid is not None else -gy.C_MAX < c < gy.C_MAX
    if not ok or math.isnan(c):
        what = f"pore/strut ratio {ratio:.3g}" if ratio is not None else "this porosity"
        lo, hi = getattr(cal, "level_range", (-gy.C_MAX, gy.C_MAX))
        p_lo, p_hi = cal.porosity_range() if hasattr(cal, "porosity_range") else POROSITY_RANGE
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
