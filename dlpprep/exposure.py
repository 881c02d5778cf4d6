"""Exposure plan: per-layer light time (burn-in, fade) by firmware generation, and the
print-time estimate.

How the first layers step from the burn-in to the normal exposure is the printer firmware's
rule (``PrinterProfile.firmware``), read from the firmwares' source:

- ``generic``: ``burn_in_layers`` at ``burn_in_s``, then ``fade_layers`` stepping linearly to
  ``layer_s`` (what dlpprep writes into a ChiTuBox ``run.gcode`` layer by layer);
- ``prusa-sl1-2022`` (SL1 firmware before PrusaSlicer 2.6): layers 1–3 at ``expTimeFirst``,
  then ``numFade`` layers losing ``(first − normal) // (numFade + 1)`` ms each;
- ``prusa-sl1`` (current SL1/SL1S firmware, sla-fw ``slafw/project/project.py``): layer 1 at
  ``expTimeFirst``, layers 2 … numFade−1 on the straight line to ``expTime`` (truncated to
  whole ms), ``expTime`` from layer numFade on; numFade ≥ 2.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from dlpprep.profiles import PrinterProfile

# layers at the first-layer exposure before the fade, where the firmware fixes it
FIRMWARE_SLOW_LAYERS = {"prusa-sl1-2022": 3, "prusa-sl1": 1}


@dataclass(frozen=True)
class ExposurePlan:
    """Burn-in layers first, then ``fade_layers`` stepping down to ``layer_s``, by the rule of
    ``schedule`` (a firmware generation, see the module docstring). Times in seconds."""

    layer_s: float
    burn_in_layers: int
    burn_in_s: float
    fade_layers: int = 0
    schedule: str = "generic"

    @property
    def firmware_slow_layers(self) -> int | None:
        """Layers the firmware exposes at ``burn_in_s`` whatever the job asks (None: the job's
        ``burn_in_layers``)."""
        return FIRMWARE_SLOW_LAYERS.get(self.schedule)

    def time_s(self, k: int) -> float:
        """Exposure of layer k (0-based), s."""
        if self.schedule == "prusa-sl1-2022":
            return _sl1_2022_ms(k, self.burn_in_s, self.layer_s, self.fade_layers) / 1000.0
        if self.schedule == "prusa-sl1":
            return _sl1_ms(k, self.burn_in_s, self.layer_s, self.fade_layers) / 1000.0
        if k < self.burn_in_layers:
            return self.burn_in_s
        j = k - self.burn_in_layers
        if j < self.fade_layers:
            frac = (j + 1) / (self.fade_layers + 1)
            return self.burn_in_s + (self.layer_s - self.burn_in_s) * frac
        return self.layer_s

    def to_dict(self) -> dict:
        return asdict(self)


def _sl1_2022_ms(k: int, first_s: float, normal_s: float, fade: int) -> int:
    first, normal = int(first_s * 1e3), int(normal_s * 1e3)
    loss = (first - normal) // (fade + 1)
    if k <= 2:
        return first
    if k <= fade + 2:
        return first - (k - 2) * loss
    return normal


def _sl1_ms(k: int, first_s: float, normal_s: float, fade: int) -> int:
    first, normal = int(first_s * 1e3), int(normal_s * 1e3)
    fade = max(2, fade)
    if k == 0:
        return first
    if k < fade - 1:
        return int(first - k * (first - normal) / (fade - 1))
    return normal


def sl1_exposures(n: int, first_s: float, normal_s: float, fade: int, schedule: str) -> list[float]:
    """Per-layer exposure (s) of an n-layer SL1 project under a firmware ``schedule``."""
    plan = ExposurePlan(normal_s, FIRMWARE_SLOW_LAYERS.get(schedule, 0), first_s, fade, schedule)
    return [plan.time_s(k) for k in range(n)]


def plan_for(
    printer: PrinterProfile,
    layer_s: float | None = None,
    burn_in_layers: int | None = None,
    burn_in_s: float | None = None,
) -> ExposurePlan:
    """The printer profile's exposure, with the job's values where it gives them, stepped by
    the profile's firmware rule."""
    e = printer.exposure
    return ExposurePlan(
        layer_s=layer_s if layer_s is not None else e.layer_s,
        burn_in_layers=burn_in_layers if burn_in_layers is not None else e.burn_in_layers,
        burn_in_s=burn_in_s if burn_in_s is not None else e.burn_in_s,
        fade_layers=e.fade_layers,
        schedule=printer.firmware,
    )


def estimate_print_time_s(printer: PrinterProfile, plan: ExposurePlan, layers: int) -> float:
    """Light time (by the firmware's fade rule) plus lift, retract and wait for every layer."""
    m = printer.motion
    motion = 60.0 * (m.lift_mm / m.lift_speed_mm_min + m.lift_mm / m.retract_speed_mm_min)
    per_layer = motion + m.wait_before_exposure_s
    return sum(plan.time_s(k) for k in range(layers)) + layers * per_layer
