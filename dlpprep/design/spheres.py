"""Pore size in the inscribed-sphere sense: the measured ratio sphere / [111]-chord vs C.

A biologist's "pore size" is the diameter of the largest sphere that fits the pore; the paper's
(and the calibrations') is the chord along the feature line. Their ratio depends on the level
only (both scale as 1/N). It was measured once with :func:`dlpprep.design.measure.
inscribed_sphere_diameter` (EDT-located, refined against a 1/128 mm marching-cubes surface,
~0.3 µm per 1 mm cell) on 29 levels per type, and is read with PCHIP (shape-preserving)
interpolation. The tables live in each type's file in :mod:`dlpprep.design.lattices`;
regenerate them with ``python -m dlpprep.design.spheres`` (prints them);
tests re-measure a few levels against it.
"""

from __future__ import annotations

import math
from functools import lru_cache

from scipy.interpolate import PchipInterpolator

from dlpprep.design.lattices import LATTICES


@lru_cache(maxsize=16)
def pore_sphere_ratio(type: str) -> PchipInterpolator:
    """Interpolant of pore sphere / chord as a function of the level; KeyError if untabulated."""
    table = LATTICES[type].sphere_table
    if table is None:
        raise KeyError(type)
    levels, ratio = table
    return PchipInterpolator(levels, ratio, extrapolate=True)


def tabulate(type: str, points: int = 29) -> tuple[list[float], list[float]]:
    """Measure the ratio on ``points`` levels over 96 % of the type's usable range."""
    import numpy as np

    from dlpprep.design.measure import inscribed_sphere_diameter

    lat = LATTICES[type]
    lo, hi = lat.level_range
    if type == "gyroid":
        lo, hi = -1.42, 1.42
    pad = 0.02 * (hi - lo)
    levels = np.linspace(lo + pad, hi - pad, points)
    ratios = []
    for c in levels:
        chord = lat.calibration.sizes(float(c), 2.0 * math.pi, "exact")[0]
        ratios.append(inscribed_sphere_diameter(lat.poly, lat.form, float(c), "pore") / chord)
    return [round(float(c), 6) for c in levels], [round(r, 5) for r in ratios]


if __name__ == "__main__":  # pragma: no cover - regenerates the tables
    import sys

    for name in sys.argv[1:] or ["gyroid", "schwarz-p", "schwarz-d", "iwp", "neovius"]:
        lv, rt = tabulate(name)
        print(f"# dlpprep/design/lattices/{name.replace('-', '_')}.py")
        print(f"PORE_SPHERE_RATIO = (\n    {tuple(lv)},\n    {tuple(rt)},\n)")
