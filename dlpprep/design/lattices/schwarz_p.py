"""Schwarz P (primitive): g = cos x + cos y + cos z.

Nodal approximation after Gandy, Bardhan, Mackay & Klinowski (2001), with x, y, z standing for
N·x, N·y, N·z. One file per family: the polynomial, the feature line, the percolation range and
the measured sphere/chord table (``python -m dlpprep.design.spheres schwarz-p`` regenerates it).
"""

from __future__ import annotations

from dlpprep.design.calibration import DIAG_111
from dlpprep.design.lattices.registry import register_family
from dlpprep.design.tpms import TrigPolynomial, term

SCHWARZ_P = TrigPolynomial(
    "schwarz-p",  # cos x + cos y + cos z
    (term(1.0, ("cos", 1, 0)), term(1.0, ("cos", 1, 1)), term(1.0, ("cos", 1, 2))),
)

LINE = DIAG_111  # g = 3·cos s: pore node at 0, strut node at (π, π, π)
PERCOLATION_RANGE = (-0.999, 0.999)  # both phases percolate (see dlpprep.design.calibration)

# levels, pore sphere diameter / pore chord along the line (network form)
PORE_SPHERE_RATIO = (
    (
        -0.95904,
        -0.890537,
        -0.822034,
        -0.753531,
        -0.685029,
        -0.616526,
        -0.548023,
        -0.47952,
        -0.411017,
        -0.342514,
        -0.274011,
        -0.205509,
        -0.137006,
        -0.068503,
        0.0,
        0.068503,
        0.137006,
        0.205509,
        0.274011,
        0.342514,
        0.411017,
        0.47952,
        0.548023,
        0.616526,
        0.685029,
        0.753531,
        0.822034,
        0.890537,
        0.95904,
    ),
    (
        1.00006,
        1.00006,
        1.00006,
        1.00005,
        1.00004,
        1.00005,
        1.00006,
        1.00007,
        1.00008,
        1.00003,
        1.00002,
        1.00009,
        1.00007,
        1.00005,
        1.00002,
        1.00001,
        1.00005,
        1.00004,
        1.00001,
        1.00001,
        1.00002,
        1.00002,
        1.00001,
        1.00002,
        1.00004,
        1.00001,
        1.00003,
        1.00002,
        1.00002,
    ),
)

register_family(
    "schwarz-p",
    SCHWARZ_P,
    LINE,
    PERCOLATION_RANGE,
    sphere_tables={"network": PORE_SPHERE_RATIO},
)
