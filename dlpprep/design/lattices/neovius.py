"""Neovius: g = 3(cos x + cos y + cos z) + 4 cos x cos y cos z.

Nodal approximation after Gandy, Bardhan, Mackay & Klinowski (2001), with x, y, z standing for
N·x, N·y, N·z. One file per family: the polynomial, the feature line, the percolation range and
the measured sphere/chord table (``python -m dlpprep.design.spheres neovius`` regenerates it).
"""

from __future__ import annotations

from dlpprep.design.calibration import DIAG_111
from dlpprep.design.lattices.registry import register_family
from dlpprep.design.tpms import TrigPolynomial, term

NEOVIUS = TrigPolynomial(
    "neovius",  # 3(cos x + cos y + cos z) + 4 cos x cos y cos z
    (
        term(3.0, ("cos", 1, 0)),
        term(3.0, ("cos", 1, 1)),
        term(3.0, ("cos", 1, 2)),
        term(4.0, ("cos", 1, 0), ("cos", 1, 1), ("cos", 1, 2)),
    ),
)

LINE = DIAG_111  # g = 9 cos s + 4 cos³ s
PERCOLATION_RANGE = (-0.745, 0.745)  # both phases percolate (see dlpprep.design.calibration)

# levels, pore sphere diameter / pore chord along the line (network form)
PORE_SPHERE_RATIO = (
    (
        -0.7152,
        -0.664114,
        -0.613029,
        -0.561943,
        -0.510857,
        -0.459771,
        -0.408686,
        -0.3576,
        -0.306514,
        -0.255429,
        -0.204343,
        -0.153257,
        -0.102171,
        -0.051086,
        0.0,
        0.051086,
        0.102171,
        0.153257,
        0.204343,
        0.255429,
        0.306514,
        0.3576,
        0.408686,
        0.459771,
        0.510857,
        0.561943,
        0.613029,
        0.664114,
        0.7152,
    ),
    (
        0.99933,
        0.99405,
        0.98933,
        0.9852,
        0.9813,
        0.97793,
        0.97455,
        0.97172,
        0.96901,
        0.96635,
        0.96403,
        0.96184,
        0.95971,
        0.95779,
        0.95603,
        0.95426,
        0.95266,
        0.9512,
        0.94979,
        0.9484,
        0.94713,
        0.94601,
        0.94488,
        0.94379,
        0.94279,
        0.94191,
        0.94103,
        0.94015,
        0.93938,
    ),
)

register_family(
    "neovius",
    NEOVIUS,
    LINE,
    PERCOLATION_RANGE,
    sphere_tables={"network": PORE_SPHERE_RATIO},
)
