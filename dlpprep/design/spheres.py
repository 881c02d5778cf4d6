"""Pore size in the inscribed-sphere sense: the measured ratio sphere / [111]-chord vs C.

A biologist's "pore size" is the diameter of the largest sphere that fits the pore; the paper's
(and the calibrations') is the chord along the feature line. Their ratio depends on the level
only (both scale as 1/N). It was measured once with :func:`dlpprep.design.measure.
inscribed_sphere_diameter` (EDT-located, refined against a 1/128 mm marching-cubes surface,
~0.3 µm per 1 mm cell) on 29 levels per type, and is read with PCHIP (shape-preserving)
interpolation. Regenerate with ``python -m dlpprep.design.spheres`` (prints this table);
tests re-measure a few levels against it.
"""

from __future__ import annotations

import math
from functools import lru_cache

from scipy.interpolate import PchipInterpolator

# type: (levels, pore sphere diameter / pore chord along the feature line)
PORE_SPHERE_RATIO: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "gyroid": (
        (
        -1.3632, -1.265829, -1.168457, -1.071086, -0.973714, -0.876343, -0.778971,
        -0.6816, -0.584229, -0.486857, -0.389486, -0.292114, -0.194743, -0.097371, 0.0,
        0.097371, 0.194743, 0.292114, 0.389486, 0.486857, 0.584229, 0.6816, 0.778971,
        0.876343, 0.973714, 1.071086, 1.168457, 1.265829, 1.3632,
        ),
        (
        1.07277, 1.07185, 1.07132, 1.07081, 1.07041, 1.06999, 1.06957, 1.06899, 1.06835,
        1.06757, 1.06666, 1.06565, 1.06438, 1.06266, 1.06085, 1.05856, 1.0557, 1.05235,
        1.04804, 1.04266, 1.0361, 1.02832, 1.01894, 1.0005, 1.00015, 1.00074, 0.99999,
        1.00113, 1.0035,
        ),
    ),
    "schwarz-p": (
        (
        -0.95904, -0.890537, -0.822034, -0.753531, -0.685029, -0.616526, -0.548023,
        -0.47952, -0.411017, -0.342514, -0.274011, -0.205509, -0.137006, -0.068503, 0.0,
        0.068503, 0.137006, 0.205509, 0.274011, 0.342514, 0.411017, 0.47952, 0.548023,
        0.616526, 0.685029, 0.753531, 0.822034, 0.890537, 0.95904,
        ),
        (
        1.00006, 1.00006, 1.00006, 1.00005, 1.00004, 1.00005, 1.00006, 1.00007, 1.00008,
        1.00003, 1.00002, 1.00009, 1.00007, 1.00005, 1.00002, 1.00001, 1.00005, 1.00004,
        1.00001, 1.00001, 1.00002, 1.00002, 1.00001, 1.00002, 1.00004, 1.00001, 1.00003,
        1.00002, 1.00002,
        ),
    ),
    "schwarz-d": (
        (
        -0.95712, -0.888754, -0.820389, -0.752023, -0.683657, -0.615291, -0.546926,
        -0.47856, -0.410194, -0.341829, -0.273463, -0.205097, -0.136731, -0.068366, 0.0,
        0.068366, 0.136731, 0.205097, 0.273463, 0.341829, 0.410194, 0.47856, 0.546926,
        0.615291, 0.683657, 0.752023, 0.820389, 0.888754, 0.95712,
        ),
        (
        0.8531, 0.85356, 0.85383, 0.85451, 0.85507, 0.85584, 0.85665, 0.85757, 0.85862,
        0.85959, 0.86074, 0.86205, 0.86333, 0.86472, 0.86603, 0.86761, 0.86949, 0.87132,
        0.87297, 0.87502, 0.87727, 0.87991, 0.88203, 0.8847, 0.88759, 0.89087, 0.89456,
        0.89848, 0.90298,
        ),
    ),
    "iwp": (
        (
        -2.8704, -2.665371, -2.460343, -2.255314, -2.050286, -1.845257, -1.640229,
        -1.4352, -1.230171, -1.025143, -0.820114, -0.615086, -0.410057, -0.205029, 0.0,
        0.205029, 0.410057, 0.615086, 0.820114, 1.025143, 1.230171, 1.4352, 1.640229,
        1.845257, 2.050286, 2.255314, 2.460343, 2.665371, 2.8704,
        ),
        (
        1.00012, 1.00009, 1.00016, 1.00015, 1.00015, 1.00015, 1.00014, 1.00013, 1.00013,
        1.00005, 1.00004, 1.00003, 1.00012, 1.00011, 1.00011, 1.0001, 1.00007, 1.00006,
        0.99995, 0.99994, 0.99995, 1.0001, 1.00008, 0.99995, 1.00006, 0.99977, 0.99994,
        0.99975, 0.99924,
        ),
    ),
    "neovius": (
        (
        -0.7152, -0.664114, -0.613029, -0.561943, -0.510857, -0.459771, -0.408686,
        -0.3576, -0.306514, -0.255429, -0.204343, -0.153257, -0.102171, -0.051086, 0.0,
        0.051086, 0.102171, 0.153257, 0.204343, 0.255429, 0.306514, 0.3576, 0.408686,
        0.459771, 0.510857, 0.561943, 0.613029, 0.664114, 0.7152,
        ),
        (
        0.99933, 0.99405, 0.98933, 0.9852, 0.9813, 0.97793, 0.97455, 0.97172, 0.96901,
        0.96635, 0.96403, 0.96184, 0.95971, 0.95779, 0.95603, 0.95426, 0.95266, 0.9512,
        0.94979, 0.9484, 0.94713, 0.94601, 0.94488, 0.94379, 0.94279, 0.94191, 0.94103,
        0.94015, 0.93938,
        ),
    ),
}


@lru_cache(maxsize=16)
def pore_sphere_ratio(type: str) -> PchipInterpolator:
    """Interpolant of pore sphere / chord as a function of the level; KeyError if untabulated."""
    levels, ratio = PORE_SPHERE_RATIO[type]
    return PchipInterpolator(levels, ratio, extrapolate=True)


def tabulate(type: str, points: int = 29) -> tuple[list[float], list[float]]:
    """Measure the ratio on ``points`` levels over 96 % of the type's usable range."""
    import numpy as np

    from dlpprep.design.architecture import ARCHITECTURES
    from dlpprep.design.measure import inscribed_sphere_diameter

    cal = ARCHITECTURES[type]
    lo, hi = cal.level_range
    if type == "gyroid":
        lo, hi = -1.42, 1.42
    pad = 0.02 * (hi - lo)
    levels = np.linspace(lo + pad, hi - pad, points)
    form = getattr(cal, "form", "network")
    ratios = []
    for c in levels:
        chord = cal.sizes(float(c), 2.0 * math.pi, "exact")[0]
        ratios.append(inscribed_sphere_diameter(cal.poly, form, float(c), "pore") / chord)
    return [round(float(c), 6) for c in levels], [round(r, 5) for r in ratios]


if __name__ == "__main__":  # pragma: no cover - regenerates the table above
    import sys

    for name in sys.argv[1:] or ["gyroid", "schwarz-p", "schwarz-d", "iwp", "neovius"]:
        lv, rt = tabulate(name)
        print(f'PORE_SPHERE_RATIO["{name}"] = (\n    {tuple(lv)},\n    {tuple(rt)},\n)')
