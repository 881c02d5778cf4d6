"""Graded scaffolds: the level constant varies in space, the period N stays fixed.

A grade asks for porosity (or pore size) going linearly from ``v0`` to ``v1`` either along an
axis of the part (from its low to its high extent on that axis) or from the object's surface
inward (``v0`` at the surface, ``v1`` at depth ≥ ``from_surface_mm``, e.g. cortical → cancellous
bone). The base design is solved at the grade's midpoint value with the other quantity the user
gave (pore or strut), which fixes N; at each point C is then the level at which this
architecture reaches the local value at that N, read from a monotone table (linear interpolation
on 1024 levels, |ΔC| < 1e-4). Along z of an upright part C is one number per layer; otherwise
it is an array over the layer (np.interp per pixel).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dlpprep.design.architecture import Design
from dlpprep.errors import DesignError

AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class Grade:
    """A resolved grade: where along it a point is (t ∈ [0, 1]) and the level there."""

    quantity: str  # "porosity" | "pore_um"
    values: tuple[float, float]
    axis: int | None  # part axis for a linear grade
    span_mm: tuple[float, float] | None  # part extent along that axis
    depth_mm: float | None  # radial grade: full value v1 at this depth under the surface
    _q: np.ndarray = field(repr=False, compare=False)  # quantity, ascending
    _c: np.ndarray = field(repr=False, compare=False)  # level at each quantity

    def level_at_fraction(self, t: np.ndarray | float) -> np.ndarray:
        v0, v1 = self.values
        return np.interp(v0 + np.asarray(t, dtype=np.float64) * (v1 - v0), self._q, self._c)

    def fraction_along(self, p: np.ndarray) -> np.ndarray:
        lo, hi = self.span_mm  # type: ignore[misc]
        return np.clip((np.asarray(p) - lo) / max(hi - lo, 1e-12), 0.0, 1.0)

    def fraction_depth(self, sdf: np.ndarray) -> np.ndarray:
        return np.clip(-np.asarray(sdf) / self.depth_mm, 0.0, 1.0)

    def to_dict(self, design: Design) -> dict:
        """The levels and sizes at both ends of the grade (for the summary and dlpprep.json)."""
        cal = design.lattice.calibration
        ends = []
        for t in (0.0, 1.0):
            c = float(self.level_at_fraction(t))
            pore, strut = cal.sizes(c, design.period_coefficient_per_mm, design.method)
            end = {
                "level_constant": c,
                "porosity": float(cal.porosity(c, design.method)),
                "pore_um": pore * 1000.0,
                "strut_um": strut * 1000.0,
            }
            if design.pore_sphere_um is not None:
                from dlpprep.design.spheres import pore_sphere_ratio

                end["pore_sphere_um"] = pore * 1000.0 * float(pore_sphere_ratio(design.type)(c))
            ends.append(end)
        out = {"quantity": self.quantity, "values": list(self.values), "ends": ends}
        if self.axis is not None:
            out["along"] = "xyz"[self.axis]
            out["span_mm"] = list(self.span_mm)  # type: ignore[arg-type]
        else:
            out["from_surface_mm"] = self.depth_mm
        return out


def level_table(design: Design, quantity: str, points: int = 1024) -> tuple[np.ndarray, np.ndarray]:
    """(quantity ascending, level) over the architecture's usable level range at the design's N.

    A pore grade is read in the design's pore definition: inscribed-sphere diameters when the
    design was solved that way (``design.pore_sphere_um`` set), [111] chords otherwise.
    """
    cal = design.lattice.calibration
    lo, hi = design.lattice.level_range
    eps = 1e-6 * (hi - lo)
    levels = np.linspace(lo + eps, hi - eps, points)
    if quantity == "porosity":
        q = np.array([cal.porosity(c, design.method) for c in levels])
    else:
        n = design.period_coefficient_per_mm
        q = np.array([cal.sizes(c, n, design.method)[0] * 1000.0 for c in levels])
        if design.pore_sphere_um is not None:  # the grade's pore is an inscribed sphere
            from dlpprep.design.spheres import pore_sphere_ratio

            q = q * pore_sphere_ratio(design.type)(levels)
    order = np.argsort(q)
    q, levels = q[order], levels[order]
    if not np.all(np.diff(q) > 0):
        raise DesignError(
            f"{quantity} is not monotone in the level for {design.type}", field="scaffold.grade"
        )
    return q, levels


def make_grade(
    design: Design,
    quantity: str,
    values: tuple[float, float],
    along: str | None,
    from_surface_mm: float | None,
    part_lo: np.ndarray,
    part_hi: np.ndarray,
) -> Grade:
    """Resolve a grade for a solved design; raises DesignError when an end is unreachable."""
    q, c = level_table(design, quantity)
    lo_q, hi_q = q[0], q[-1]
    if quantity == "porosity":
        p_lo, p_hi = (
            design.lattice.calibration.porosity_range()
        )  # the printable range (both phases connected)
        lo_q, hi_q = max(lo_q, p_lo), min(hi_q, p_hi)
    for v in values:
        if not lo_q <= v <= hi_q:
            unit = "" if quantity == "porosity" else " µm"
            raise DesignError(
                f"{quantity} {v:g}{unit} is not reachable at this cell size "
                f"({lo_q:.3g}–{hi_q:.3g}{unit})",
                field=f"scaffold.grade.{quantity}",
                fix="narrow the grade or change the pore/strut that fixes the cell size",
            )
    if along is not None:
        k = AXES[along]
        return Grade(quantity, tuple(values), k, (float(part_lo[k]), float(part_hi[k])), None, q, c)
    return Grade(quantity, tuple(values), None, None, float(from_surface_mm), q, c)


def solve_scaffold(sc, field_prefix: str = "scaffold") -> Design:
    """The design of a job's scaffold section (a ``ScaffoldSpec``), graded or not.

    For a grade, the design is solved at the grade's midpoint value with the pore or strut the
    user gave (which fixes N); giving porosity as well is an error (the grade sets it).
    """
    from dlpprep.design.architecture import design_scaffold

    pore_def = sc.pore_definition
    if sc.grade is None:
        return design_scaffold(
            sc.type,
            sc.pore_um,
            sc.strut_um,
            sc.porosity,
            sc.method,
            field_prefix,
            pore_definition=pore_def,
        )
    g = sc.grade
    mid = 0.5 * (g.values[0] + g.values[1])
    if g.quantity == "porosity":
        if sc.porosity is not None or (sc.pore_um is None) == (sc.strut_um is None):
            raise DesignError(
                "a porosity grade needs exactly one of pore_um or strut_um (it fixes the cell)",
                field=f"{field_prefix}.grade",
                fix="remove porosity and give pore_um or strut_um",
            )
        return design_scaffold(
            sc.type, sc.pore_um, sc.strut_um, mid, sc.method, field_prefix, pore_definition=pore_def
        )
    if sc.pore_um is not None or (sc.porosity is None) == (sc.strut_um is None):
        raise DesignError(
            "a pore grade needs exactly one of strut_um or porosity (with the midpoint pore it "
            "fixes the cell)",
            field=f"{field_prefix}.grade",
            fix="remove pore_um",
        )
    return design_scaffold(
        sc.type, mid, sc.strut_um, sc.porosity, sc.method, field_prefix, pore_definition=pore_def
    )


def summary_line(grade: Grade, design: Design) -> str:
    """One line for the build summary: the range achieved at both ends of the grade."""
    d = grade.to_dict(design)
    a, b = d["ends"]
    where = (
        f"along {d['along']}"
        if "along" in d
        else f"over {d['from_surface_mm']:g} mm from the surface"
    )
    pore = f"pore {a['pore_um']:.0f} → {b['pore_um']:.0f} µm"
    if "pore_sphere_um" in a:  # the job's pore is the inscribed sphere; the chord alongside
        pore = (
            f"pore (inscribed sphere) {a['pore_sphere_um']:.0f} → {b['pore_sphere_um']:.0f} µm "
            f"([111] chord {a['pore_um']:.0f} → {b['pore_um']:.0f} µm)"
        )
    return (
        f"grade: porosity {a['porosity']:.3f} → {b['porosity']:.3f} {where}; {pore}, strut "
        f"{a['strut_um']:.0f} → {b['strut_um']:.0f} µm, C {a['level_constant']:.4f} → "
        f"{b['level_constant']:.4f}"
    )
