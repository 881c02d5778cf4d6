"""Calibration of TPMS architectures by measurement: C (or t) and N from pore, strut, porosity.

One generic class, :class:`NumericCalibration`, serves every nodal TPMS in two field forms:

* ``network`` (skeletal): solid where ``g − C < 0``, as the paper's gyroid;
* ``sheet``: solid where ``|g| − t < 0``, a wall of half-thickness t (in g's units) around the
  zero surface, leaving two interwoven void labyrinths ``g > t`` and ``g < −t``.

Feature sizes are chords along a *feature line* stated per type: a lattice line through the
centres of the pore and strut nodes along which g alternates between its extremes (the paper's
[111] space diagonal for the gyroid). Strut = mean run of solid on the line, pore = mean run of
void (for sheets: the mean over both labyrinths). Both scale as 1/N, so their ratio fixes the
level and either one then fixes N. The chords are found by root finding on the analytic g along
the line (to 1e-12 in reduced units): in effect the closed form, as the gyroid's.

Porosity is measured by cell sampling: one periodic cell in reduced coordinates (2π)³, a
cell-centred m × m grid in (x, y) and K samples along z per column with the z-crossings
linearly interpolated (error O(1/K²) per column, spectrally small in x, y). It is tabulated once
per type over the usable level range and read with monotone (PCHIP) interpolation; the inverse
is by bisection on the same interpolant. Measured against the gyroid's semi-analytic porosity
(:func:`dlpprep.design.gyroid.porosity_exact`): |error| < 2e-4 over the range (tested).

Usable level ranges are where both phases still percolate (a labyrinth that pinches off traps
resin and cells): measured by a connected-component scan of a 2-cell-long 192 × 192 × 192
sample, bisected in C. They are gyroid |C| < 1.41, Schwarz P and D |C| < 1.0, I-WP
−2.99 < C < 2.99, Neovius |C| < 0.745; sheets 0 < t < the same bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import TYPE_CHECKING, Literal

import numpy as np

if TYPE_CHECKING:  # scipy costs ~0.6 s to import: loaded only when a table is built
    from scipy.interpolate import PchipInterpolator

from dlpprep.design.tpms import TrigPolynomial

FieldForm = Literal["network", "sheet"]


def _brentq(*args, **kwargs) -> float:
    from scipy.optimize import brentq

    return brentq(*args, **kwargs)


def _pchip(*args, **kwargs) -> PchipInterpolator:
    from scipy.interpolate import PchipInterpolator

    return PchipInterpolator(*args, **kwargs)


def apply_field(g: np.ndarray, level: float | np.ndarray, form: str) -> np.ndarray:
    """The scaffold field from g, negative in the solid: ``g − C`` or ``|g| − t``."""
    if form == "sheet":
        return np.abs(g) - level
    return g - level


@dataclass(frozen=True)
class FeatureLine:
    """A lattice line in reduced coordinates u = N·p: ``u(s) = origin + s·direction``.

    ``direction`` has integer components, so the line has period 2π in s and length
    ``2π·|direction|`` per period; chords in mm are ``Δs·|direction|/N``.
    """

    origin: tuple[float, float, float]
    direction: tuple[int, int, int]
    label: str

    @property
    def norm(self) -> float:
        return math.sqrt(sum(d * d for d in self.direction))

    def points(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = np.asarray(s, dtype=np.float64)
        return tuple(o + d * s for o, d in zip(self.origin, self.direction, strict=True))


DIAG_111 = FeatureLine((0.0, 0.0, 0.0), (1, 1, 1), "[111] through the cell origin")
# porosity a design may have (both phases connected, printable), any type
POROSITY_RANGE = (0.02, 0.98)


@lru_cache(maxsize=8)
def _cell_samples(poly: TrigPolynomial, m: int, k: int) -> np.ndarray:
    """g on the reduced cell: (m, m) cell-centred columns × k samples along z, float64."""
    t = (np.arange(m) + 0.5) * (2.0 * math.pi / m)
    z = np.arange(k) * (2.0 * math.pi / k)
    return poly.evaluate(t[:, None, None], t[None, :, None], z[None, None, :], 1.0)


def solid_fraction_columns(f: np.ndarray) -> float:
    """Mean fraction of each periodic column (last axis) where f < 0, crossings interpolated."""
    a = f
    b = np.roll(f, -1, axis=-1)
    na, nb = a < 0, b < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        part = np.where(na, a / (a - b), b / (b - a))
    frac = np.where(na & nb, 1.0, np.where(na ^ nb, part, 0.0))
    return float(frac.mean())


def solid_fraction_curve(h: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """:func:`solid_fraction_columns` of ``h − c`` for every c in ``levels`` at once.

    Between two samples ``h`` is linear, so the part of the interval where ``h < c`` is the ramp
    ``clip((c − lo)/(hi − lo), 0, 1)``; the sum of all ramps is a piecewise-linear function of c
    read from prefix sums over the sorted interval ends (O(M log M) once, not O(M) per level).
    """
    a = h.reshape(-1, h.shape[-1])
    b = np.roll(a, -1, axis=-1)
    lo = np.minimum(a, b).ravel()
    hi = np.maximum(a, b).ravel()
    total = lo.size
    w = hi - lo
    flat = w <= 1e-6  # near-flat intervals as steps at their midpoint (no 1/w cancellation)
    levels = np.asarray(levels, dtype=np.float64)
    out = np.zeros(levels.shape)
    if np.any(flat):
        steps = np.sort(0.5 * (lo[flat] + hi[flat]))
        out += np.searchsorted(steps, levels, side="left")
    lo, hi, inv = lo[~flat], hi[~flat], 1.0 / w[~flat]

    def ramp_sum(ends: np.ndarray) -> np.ndarray:  # Σ (c − e)_+ / w over the intervals
        order = np.argsort(ends)
        e, iw = ends[order], inv[order]
        cw = np.concatenate(([0.0], np.cumsum(iw)))
        cew = np.concatenate(([0.0], np.cumsum(e * iw)))
        j = np.searchsorted(e, levels, side="left")
        return levels * cw[j] - cew[j]

    out += ramp_sum(lo) - ramp_sum(hi)
    return out / total


class NumericCalibration:
    """Calibration of one TPMS in one field form by measurement (see module docstring)."""

    methods = ("exact",)

    def __init__(
        self,
        name: str,
        poly: TrigPolynomial,
        form: FieldForm,
        line: FeatureLine,
        level_range: tuple[float, float],
        *,
        table_points: int = 241,
        cell_m: int = 128,
        cell_k: int = 128,
    ):
        self.name = name
        self.poly = poly
        self.form = form
        self.line = line
        self.level_range = level_range
        self._table_points = table_points
        self._m, self._k = cell_m, cell_k

    def __repr__(self) -> str:
        return f"NumericCalibration({self.name!r}, {self.form})"

    # ---------------------------------------------------------------- field form

    def field(self, g: np.ndarray, level: float | np.ndarray) -> np.ndarray:
        return apply_field(g, level, self.form)

    # ---------------------------------------------------------------- chords on the line

    @cached_property
    def _line_samples(self) -> tuple[np.ndarray, np.ndarray]:
        # offset so that no sample sits on a symmetric zero of g
        s = (np.arange(4096) + 0.3819660112501051) * (2.0 * math.pi / 4096)
        return s, self.poly.evaluate(*self.line.points(s), 1.0)

    def _line_f(self, s: float, level: float) -> float:
        g = float(self.poly.evaluate(*self.line.points(np.array(s)), 1.0))
        return abs(g) - level if self.form == "sheet" else g - level

    def runs(self, level: float) -> tuple[list[float], list[float]]:
        """Lengths (reduced units along the line, one period) of the solid and void runs."""
        s, g = self._line_samples
        f = self.field(g, level)
        step = s[1] - s[0]
        neg = f < 0
        idx = np.nonzero(neg != np.roll(neg, -1))[0]  # a root in (s_i, s_i + step)
        if len(idx) == 0:
            raise ValueError(f"{self.name}: level {level} leaves the feature line in one phase")
        roots = []
        for i in idx:
            lo = s[i]
            roots.append(_brentq(self._line_f, lo, lo + step, args=(level,), xtol=1e-13))
        roots = np.array(roots)
        lengths = np.diff(np.append(roots, roots[0] + 2.0 * math.pi))
        # the run starting at root j is solid if the sample after it is
        solid_after = neg[(idx + 1) % len(neg)]
        solid = [float(v) for v, sflag in zip(lengths, solid_after, strict=True) if sflag]
        void = [float(v) for v, sflag in zip(lengths, solid_after, strict=True) if not sflag]
        return solid, void

    @lru_cache(maxsize=512)  # noqa: B019 - instances live for the process (registry)
    def chords_reduced(self, level: float) -> tuple[float, float]:
        """(pore, strut) mean chords for N = 1, in reduced length units (mm·rad/mm)."""
        solid, void = self.runs(level)
        k = self.line.norm
        return float(np.mean(void)) * k, float(np.mean(solid)) * k

    def ratio(self, level: float) -> float:
        p, s = self.chords_reduced(level)
        return p / s

    # ---------------------------------------------------------------- porosity table

    @cached_property
    def _table(self) -> tuple[PchipInterpolator, PchipInterpolator, np.ndarray, np.ndarray]:
        lo, hi = self.level_range
        levels = np.linspace(lo, hi, self._table_points)
        g = _cell_samples(self.poly, self._m, self._k)
        h = np.abs(g) if self.form == "sheet" else g  # |g| − t is linear between |g| samples
        por = 1.0 - solid_fraction_curve(h, levels)
        if not np.all(np.diff(por) < 0):
            raise RuntimeError(f"{self.name}: porosity table is not strictly decreasing")
        return (_pchip(levels, por), _pchip(por[::-1], levels[::-1]), levels, por)

    def porosity_range(self) -> tuple[float, float]:
        por = self._table[3]
        return float(por[-1]), float(por[0])

    # ---------------------------------------------------------------- Calibration protocol

    def porosity(self, c: float, method: str = "exact") -> float:
        return float(self._table[0](c))

    def level_from_porosity(self, porosity: float, method: str = "exact") -> float:
        lo_p, hi_p = self.porosity_range()
        if not lo_p <= porosity <= hi_p:
            return math.nan
        c = float(self._table[1](porosity))
        # polish on the forward interpolant (the two PCHIPs are not exact inverses)
        interp = self._table[0]
        lo, hi = self.level_range
        a, b = max(lo, c - 0.05), min(hi, c + 0.05)
        if (interp(a) - porosity) * (interp(b) - porosity) < 0:
            c = _brentq(lambda x: float(interp(x)) - porosity, a, b, xtol=1e-12)
        return c

    def level_from_sizes(self, pore_mm: float, strut_mm: float, method: str = "exact") -> float:
        xi = pore_mm / strut_mm
        lo, hi = self.level_range
        r_lo, r_hi = self.ratio(lo), self.ratio(hi)  # ratio decreases with the level
        if not r_hi <= xi <= r_lo:
            return math.nan
        return _brentq(lambda c: self.ratio(c) - xi, lo, hi, xtol=1e-12)

    def n_from_pore(self, c: float, pore_mm: float, method: str = "exact") -> float:
        return self.chords_reduced(float(c))[0] / pore_mm

    def n_from_strut(self, c: float, strut_mm: float, method: str = "exact") -> float:
        return self.chords_reduced(float(c))[1] / strut_mm

    def sizes(self, c: float, n: float, method: str = "exact") -> tuple[float, float]:
        p, s = self.chords_reduced(float(c))
        return p / n, s / n

    def valid_level(self, c: float) -> bool:
        lo, hi = self.level_range
        return lo < c < hi
