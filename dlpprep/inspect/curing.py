"""Exposure check with the Jacobs working curve: cure depth against layer thickness.

``Cd = Dp · ln(E / Ec)`` (Jacobs 1992), ``E = irradiance × time``; with irradiance in mW/dm²,
``E [mJ/cm²] = 0.01 · I [mW/dm²] · t [s]``. A layer bonds to the one below when Cd exceeds the
layer thickness by the resin's overcure margin; far beyond it light cures through into
features below (print-through), stated as ``print_through_factor × layer``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass


def dose_mj_cm2(irradiance_mw_dm2: float, seconds: float) -> float:
    return 0.01 * irradiance_mw_dm2 * seconds


def cure_depth_um(dose: float, dp_um: float, ec_mj_cm2: float) -> float:
    """Jacobs cure depth (µm); 0 when the dose is below the critical energy."""
    return dp_um * math.log(dose / ec_mj_cm2) if dose > ec_mj_cm2 else 0.0


@dataclass
class ExposureRow:
    what: str  # "bottom", "fade" or "normal"
    seconds: float
    layers: int
    dose_mj_cm2: float
    cure_depth_um: float
    required_um: float  # layer × (1 + overcure margin)
    print_through_um: float  # layer × print_through_factor


@dataclass
class ExposureCheck:
    irradiance_mw_dm2: float
    resin: str
    dp_um: float
    ec_mj_cm2: float
    layer_um: float
    overcure_margin: float
    rows: list[ExposureRow]
    issues: list[str]

    def to_dict(self) -> dict:
        d = asdict(self)
        for r, row in zip(d["rows"], self.rows, strict=True):
            r["overcure_um"] = round(row.cure_depth_um - self.layer_um, 3)
        return d

    def cure_depth_per_layer(self, exposures: list[float]) -> list[float]:
        return [
            cure_depth_um(dose_mj_cm2(self.irradiance_mw_dm2, t), self.dp_um, self.ec_mj_cm2)
            for t in exposures
        ]


def check_exposure(
    layer_exposure_s: list[float],
    bottom_layers: int,
    layer_mm: float,
    irradiance_mw_dm2: float,
    dp_um: float,
    ec_mj_cm2: float,
    overcure_margin: float = 0.25,
    print_through_factor: float = 4.0,
    resin: str = "",
) -> ExposureCheck:
    """Cure depth of each distinct exposure of the plan and the warnings a user must read."""
    layer_um = layer_mm * 1000.0
    required = layer_um * (1.0 + overcure_margin)
    through = layer_um * print_through_factor
    groups: dict[tuple[str, float], int] = {}
    for k, t in enumerate(layer_exposure_s):
        what = "bottom" if k < bottom_layers else "normal"
        groups[(what, round(t, 6))] = groups.get((what, round(t, 6)), 0) + 1
    normal_t = layer_exposure_s[-1] if layer_exposure_s else 0.0
    rows: list[ExposureRow] = []
    for (what, t), n in groups.items():
        if what == "normal" and abs(t - normal_t) > 1e-9:
            what = "fade"
        e = dose_mj_cm2(irradiance_mw_dm2, t)
        rows.append(
            ExposureRow(what, t, n, e, cure_depth_um(e, dp_um, ec_mj_cm2), required, through)
        )
    issues: list[str] = []
    for row in rows:
        if row.what == "fade":
            continue
        label = "burn-in layers" if row.what == "bottom" else "layers"
        if row.cure_depth_um < required:
            issues.append(
                f"under-cure: {label} at {row.seconds:g} s get {row.dose_mj_cm2:.1f} mJ/cm² "
                f"and cure {row.cure_depth_um:.0f} µm, under the {layer_um:g} µm layer + "
                f"{overcure_margin:.0%} overcure = {required:.0f} µm (expose at least "
                f"{min_exposure_s(required, irradiance_mw_dm2, dp_um, ec_mj_cm2):.1f} s)"
            )
        elif row.what == "normal" and row.cure_depth_um > through:
            issues.append(
                f"print-through likely: layers at {row.seconds:g} s cure "
                f"{row.cure_depth_um:.0f} µm, over {print_through_factor:g} × the "
                f"{layer_um:g} µm layer (pores and overhangs fill in below)"
            )
    return ExposureCheck(
        irradiance_mw_dm2, resin, dp_um, ec_mj_cm2, layer_um, overcure_margin, rows, issues
    )


def min_exposure_s(
    depth_um: float, irradiance_mw_dm2: float, dp_um: float, ec_mj_cm2: float
) -> float:
    """Exposure giving cure depth ``depth_um``: ``t = Ec·exp(Cd/Dp) / (0.01·I)``."""
    return ec_mj_cm2 * math.exp(depth_um / dp_um) / (0.01 * irradiance_mw_dm2)
