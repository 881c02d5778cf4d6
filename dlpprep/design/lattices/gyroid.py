"""Gyroid (Schoen G), Walker et al. 2017: g = sin x cos y + sin y cos z + sin z cos x.

The network form has closed-form relations (:mod:`dlpprep.design.gyroid`) and the paper's fits;
the sheet form is calibrated by measurement like every other type. One file per family: the
polynomial, the feature line, the percolation range and the measured sphere/chord table
(``python -m dlpprep.design.spheres gyroid`` regenerates it).
"""

from __future__ import annotations

import math

from dlpprep.design import gyroid as gy
from dlpprep.design.calibration import DIAG_111, POROSITY_RANGE
from dlpprep.design.lattices.registry import register_family
from dlpprep.design.tpms import TrigPolynomial

GYROID = TrigPolynomial(
    "gyroid",
    (
        (1.0, (("sin", 1, 0), ("cos", 1, 1))),
        (1.0, (("sin", 1, 1), ("cos", 1, 2))),
        (1.0, (("sin", 1, 2), ("cos", 1, 0))),
    ),
)

LINE = DIAG_111  # g = 1.5·sin 2s along [111] (the paper's)
PERCOLATION_RANGE = (-1.41, 1.41)  # both phases percolate (see dlpprep.design.calibration)

# levels, pore sphere diameter / pore chord along the line (network form)
PORE_SPHERE_RATIO = (
    (
        -1.3632,
        -1.265829,
        -1.168457,
        -1.071086,
        -0.973714,
        -0.876343,
        -0.778971,
        -0.6816,
        -0.584229,
        -0.486857,
        -0.389486,
        -0.292114,
        -0.194743,
        -0.097371,
        0.0,
        0.097371,
        0.194743,
        0.292114,
        0.389486,
        0.486857,
        0.584229,
        0.6816,
        0.778971,
        0.876343,
        0.973714,
        1.071086,
        1.168457,
        1.265829,
        1.3632,
    ),
    (
        1.07277,
        1.07185,
        1.07132,
        1.07081,
        1.07041,
        1.06999,
        1.06957,
        1.06899,
        1.06835,
        1.06757,
        1.06666,
        1.06565,
        1.06438,
        1.06266,
        1.06085,
        1.05856,
        1.0557,
        1.05235,
        1.04804,
        1.04266,
        1.0361,
        1.02832,
        1.01894,
        1.0005,
        1.00015,
        1.00074,
        0.99999,
        1.00113,
        1.0035,
    ),
)


class GyroidCalibration:
    """Gyroid network: exact [111] relations, or the paper's fits (eq. 7–12)."""

    methods = ("exact", "paper")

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


register_family(
    "gyroid",
    GYROID,
    LINE,
    PERCOLATION_RANGE,
    network=GyroidCalibration,
    network_range=(-gy.C_MAX, gy.C_MAX),  # the closed form holds for |C| < 1.5
    sphere_tables={"network": PORE_SPHERE_RATIO},
)
