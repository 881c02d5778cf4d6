"""Exposure plan: per-layer light time (burn-in, optional fade) and print-time estimate."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from dlpprep.profiles import PrinterProfile


@dataclass(frozen=True)
class ExposurePlan:
    """Burn-in layers first, then ``fade_layers`` stepping linearly down to ``layer_s``."""

    layer_s: float
    burn_in_layers: int
    burn_in_s: float
    fade_layers: int = 0

    def time_s(self, k: int) -> float:
        if k < self.burn_in_layers:
            return self.burn_in_s
        j = k - self.burn_in_layers
        if j < self.fade_layers:
            frac = (j + 1) / (self.fade_layers + 1)
            return self.burn_in_s + (self.layer_s - self.burn_in_s) * frac
        return self.layer_s

    def to_dict(self) -> dict:
        return asdict(self)


def plan_for(
    printer: PrinterProfile,
    layer_s: float | None = None,
    burn_in_layers: int | None = None,
    burn_in_s: float | None = None,
) -> ExposurePlan:
    """The printer profile's exposure, with the job's values where it gives them."""
    e = printer.exposure
    return ExposurePlan(
        layer_s=layer_s if layer_s is not None else e.layer_s,
        burn_in_layers=burn_in_layers if burn_in_layers is not None else e.burn_in_layers,
        burn_in_s=burn_in_s if burn_in_s is not None else e.burn_in_s,
        fade_layers=e.fade_layers,
    )


def estimate_print_time_s(printer: PrinterProfile, plan: ExposurePlan, layers: int) -> float:
    """Light time plus lift, retract and wait for every layer."""
    m = printer.motion
    motion = 60.0 * (m.lift_mm / m.lift_speed_mm_min + m.lift_mm / m.retract_speed_mm_min)
    per_layer = motion + m.wait_before_exposure_s
    return sum(plan.time_s(k) for k in range(layers)) + layers * per_layer
