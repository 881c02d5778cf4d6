"""Gyroid (Schoen G) network: level constant C and period N from pore, strut and porosity.

Convention (Walker et al. 2017, eq. 1 and 3): ``g(p) = sin(Nx)cos(Ny) + sin(Ny)cos(Nz) +
sin(Nz)cos(Nx)``, solid where ``g − C < 0``; N in rad/mm, cell size ``a = 2π/N`` mm.

Two methods:

* ``exact`` (default). Along the space diagonal x = y = z = t, ``g = 1.5·sin(2Nt)``, and the
  paper measures pore and strut along [111], so with ``s = asin(2C/3)``:
  ``d_s = (√3π/N)(1/2 + s/π)``, ``d_p = (√3π/N)(1/2 − s/π)``. Inverse:
  ``C = 1.5·sin(π(d_s − d_p)/(2(d_s + d_p)))``, ``N = √3π/(d_p + d_s)``. Porosity has no closed
  form; :func:`porosity_exact` integrates it semi-analytically (below), |error| < 5e-5.
* ``paper``: the paper's polynomial fits, eq. 7–12, verbatim.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

SQRT3_PI = math.sqrt(3.0) * math.pi
C_MAX = 1.5  # |g| ≤ 1.5 on the diagonal; the network exists only for |C| < 1.5

# ---------------------------------------------------------------------------- exact method


def feature_sizes_exact(c: float, n: float) -> tuple[float, float]:
    """(pore, strut) in mm along [111] for level constant ``c`` and period ``n`` (rad/mm)."""
    if not -C_MAX < c < C_MAX:
        raise ValueError(f"level constant must satisfy |C| < {C_MAX}, got {c}")
    s = math.asin(2.0 * c / 3.0)
    span = SQRT3_PI / n
    return span * (0.5 - s / math.pi), span * (0.5 + s / math.pi)


def level_from_ratio_exact(xi: float) -> float:
    """C from the pore/strut ratio ξ = d_p/d_s (independent of N)."""
    return 1.5 * math.sin(math.pi * (1.0 - xi) / (2.0 * (1.0 + xi)))


def n_from_pore_exact(c: float, pore_mm: float) -> float:
    s = math.asin(2.0 * c / 3.0)
    return SQRT3_PI * (0.5 - s / math.pi) / pore_mm


def n_from_strut_exact(c: float, strut_mm: float) -> float:
    s = math.asin(2.0 * c / 3.0)
    return SQRT3_PI * (0.5 + s / math.pi) / strut_mm


@lru_cache(maxsize=4)
def _diagonal_grid(m: int) -> tuple[np.ndarray, np.ndarray]:
    t = (np.arange(m) + 0.5) * (2.0 * math.pi / m)
    s, c = np.sin(t), np.cos(t)
    a = s[:, None] * c[None, :]  # sin x · cos y      (x along rows, y along columns)
    r = np.hypot(s[None, :], c[:, None])  # amplitude of sin y·cos z + cos x·sin z
    return a, r


def solid_fraction_exact(c: float, m: int = 256) -> float:
    """Volume fraction of ``g < c`` over one periodic cell.

    Semi-analytic: for fixed (x, y), ``g = A + R·sin(z + φ)`` with ``A = sin x cos y`` and
    ``R = √(sin²y + cos²x)``, so the fraction of z with ``g < c`` is
    ``(π + 2·asin(clip((c − A)/R, −1, 1)))/(2π)`` exactly. The remaining 2-D integral of that
    continuous function is taken by the cell-centred midpoint rule on an m × m grid.
    Measured against m = 2048: |error| < 5e-5 at m = 256 over C ∈ [−1.45, 1.45] (tested).
    """
    a, r = _diagonal_grid(m)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(r > 0, (c - a) / r, np.sign(c - a) * 2.0)
    frac = (math.pi + 2.0 * np.arcsin(np.clip(u, -1.0, 1.0))) / (2.0 * math.pi)
    return float(frac.mean())


def porosity_exact(c: float, m: int = 256) -> float:
    """Porosity n(C) = 1 − solid fraction (see :func:`solid_fraction_exact`)."""
    return 1.0 - solid_fraction_exact(c, m)


def level_from_porosity_exact(porosity: float, tol: float = 1e-7) -> float:
    """Inverse of :func:`porosity_exact` by bisection (n is strictly decreasing in C)."""
    lo, hi = -C_MAX, C_MAX
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if porosity_exact(mid) > porosity:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# ---------------------------------------------------------------------------- paper method
# Walker et al. 2017: N0 = 2π (1 mm cell); sizes in µm.


def paper_c_from_porosity(n: float) -> float:
    """Eq. 7: C = 0.7864n³ − 1.1798n² − 2.5259n + 1.4597."""
    return 0.7864 * n**3 - 1.1798 * n**2 - 2.5259 * n + 1.4597


def paper_c_from_ratio(xi: float) -> float:
    """Eq. 8: C from ξ = d_p/d_s."""
    return -0.0006 * xi**5 + 0.0162 * xi**4 - 0.1722 * xi**3 + 0.9142 * xi**2 - 2.5329 * xi + 1.7889


def paper_pore_um_2pi(c: float) -> float:
    """Eq. 9: pore size (µm) at N0 = 2π."""
    return -11.7311 * c**5 - 0.1307 * c**4 - 1.7987 * c**3 + 0.2070 * c**2 - 186.9928 * c + 433.0114


def paper_strut_um_2pi(c: float) -> float:
    """Eq. 10: strut size (µm) at N0 = 2π."""
    return 11.7311 * c**5 - 0.0466 * c**4 + 1.7987 * c**3 + 0.0175 * c**2 + 186.9928 * c + 433.0937


def paper_porosity_from_c(c: float) -> float:
    """Eq. 7 inverted: the root n ∈ [0, 1] of the cubic (C(n) is decreasing there)."""
    lo, hi = 0.0, 1.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if paper_c_from_porosity(mid) > c:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def paper_n_from_pore(c: float, pore_um: float) -> float:
    """Eq. 11–12 with eq. 9: γ = d_p^{2π}/d_p, N = 2πγ."""
    return 2.0 * math.pi * paper_pore_um_2pi(c) / pore_um


def paper_n_from_strut(c: float, strut_um: float) -> float:
    """Eq. 11–12 with eq. 10: γ = d_s^{2π}/d_s, N = 2πγ."""
    return 2.0 * math.pi * paper_strut_um_2pi(c) / strut_um
