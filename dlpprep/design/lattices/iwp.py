"""Schoen I-WP: g = 2(cos x cos y + cos y cos z + cos z cos x) − (cos 2x + cos 2y + cos 2z).

Nodal approximation after Gandy, Bardhan, Mackay & Klinowski (2001), with x, y, z standing for
N·x, N·y, N·z. One file per family: the polynomial, the feature line, the percolation range and
the measured sphere/chord table (``python -m dlpprep.design.spheres iwp`` regenerates it).
"""

from __future__ import annotations

from dlpprep.design.calibration import FeatureLine
from dlpprep.design.lattices.registry import register_family
from dlpprep.design.tpms import TrigPolynomial, term

IWP = TrigPolynomial(
    "iwp",  # 2(cos x cos y + cos y cos z + cos z cos x) − (cos 2x + cos 2y + cos 2z)
    (
        term(2.0, ("cos", 1, 0), ("cos", 1, 1)),
        term(2.0, ("cos", 1, 1), ("cos", 1, 2)),
        term(2.0, ("cos", 1, 2), ("cos", 1, 0)),
        term(-1.0, ("cos", 2, 0)),
        term(-1.0, ("cos", 2, 1)),
        term(-1.0, ("cos", 2, 2)),
    ),
)

LINE = FeatureLine(
    (0.0, 0.0, 0.0), (1, 0, 0), "[100] along the cell edge"
)  # g ≡ 3 along [111]; along [100] g = −2cos²s + 4cos s + 1, 3 → −5
PERCOLATION_RANGE = (-2.99, 2.99)  # both phases percolate (see dlpprep.design.calibration)

# levels, pore sphere diameter / pore chord along the line (network form)
PORE_SPHERE_RATIO = (
    (
        -2.8704,
        -2.665371,
        -2.460343,
        -2.255314,
        -2.050286,
        -1.845257,
        -1.640229,
        -1.4352,
        -1.230171,
        -1.025143,
        -0.820114,
        -0.615086,
        -0.410057,
        -0.205029,
        0.0,
        0.205029,
        0.410057,
        0.615086,
        0.820114,
        1.025143,
        1.230171,
        1.4352,
        1.640229,
        1.845257,
        2.050286,
        2.255314,
        2.460343,
        2.665371,
        2.8704,
    ),
    (
        1.00012,
        1.00009,
        1.00016,
        1.00015,
        1.00015,
        1.00015,
        1.00014,
        1.00013,
        1.00013,
        1.00005,
        1.00004,
        1.00003,
        1.00012,
        1.00011,
        1.00011,
        1.0001,
        1.00007,
        1.00006,
        0.99995,
        0.99994,
        0.99995,
        1.0001,
        1.00008,
        0.99995,
        1.00006,
        0.99977,
        0.99994,
        0.99975,
        0.99924,
    ),
)

register_family(
    "iwp",
    IWP,
    LINE,
    PERCOLATION_RANGE,
    sphere_tables={"network": PORE_SPHERE_RATIO},
)
