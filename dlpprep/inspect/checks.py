"""Print-readiness checks ``dlpprep build`` runs on the archive it has just written.

The archive is read back (not the renderer's memory), so what is checked is what the printer
gets. One streaming pass finds islands, empty layers, border contact and height; the feature
sizes are measured on a mid-height band of the stack; the exposure plan is checked against the
job's resin. Each finding is printed as a warning; the returned list makes ``--strict`` fail.
"""

from __future__ import annotations

from typing import Any

from rich.console import Console

from dlpprep.inspect import inspect_archive

# the 3-D distance transform of the feature check costs ~0.1 s and ~10 bytes per pixel of a
# layer's footprint; above this many pixels it is left to `dlpprep inspect`
FEATURE_BUDGET_PX = 600 * 600


def _footprint_px(job: Any) -> float:
    """Pixels under the part's (or plate's) bounding box."""
    pl = getattr(job.setup, "placement", None)
    if pl is None:
        rx, ry = job.printer.resolution
        return float(rx * ry)
    px, py = job.printer.pixel_pitch_mm
    return float((pl.hi[0] - pl.lo[0]) / px * (pl.hi[1] - pl.lo[1]) / py)


def post_build_report(job: Any, result: Any, console: Console) -> list[str]:
    """Check the written archive; print a short summary and the warnings; return the issues."""
    res = inspect_archive(
        result.path,
        resin=job.resin,
        irradiance_mw_dm2=job.printer.light.irradiance_mw_dm2,
        features=_footprint_px(job) <= FEATURE_BUDGET_PX,
        feature_band=True,
    )
    issues = list(res.issues)
    slow = job.plan.firmware_slow_layers
    if job.format == "sl1" and slow is not None and job.plan.burn_in_layers != slow:
        issues.append(
            f"the {job.printer.firmware} firmware exposes the first {slow} layer(s) with "
            f"expTimeFirst; this job asks for {job.plan.burn_in_layers} burn-in layers "
            f"(set exposure.burn_in.layers: {slow})"
        )
    parts = [f"checked {res.archive.layer_count} layers"]
    if res.porosity is not None and job.design is not None:
        parts.append(
            f"porosity {res.porosity:.4f} in the envelope (designed {job.design.porosity:.4f})"
        )
    f = res.features
    if f is not None and job.design is not None:
        if f.strut_um:
            parts.append(f"strut {f.strut_um:.0f} µm ({f.strut_px:.1f} px)")
        if f.pore_um:
            parts.append(f"pore {f.pore_um:.0f} µm ({f.pore_px:.1f} px)")
    console.print(", ".join(parts))
    ex = res.exposure
    if ex is not None:
        normal = [r for r in ex.rows if r.what == "normal"]
        if normal:
            r = normal[0]
            console.print(
                f"cure depth {r.cure_depth_um:.0f} µm at {r.seconds:g} s "
                f"({r.dose_mj_cm2:.1f} mJ/cm²) for {ex.layer_um:g} µm layers: overcure "
                f"{r.cure_depth_um - ex.layer_um:+.0f} µm (needs ≥ "
                f"{ex.layer_um * ex.overcure_margin:.0f} µm)"
            )
    for issue in issues:
        console.print(f"[yellow]warning:[/] {issue}")
    return issues
