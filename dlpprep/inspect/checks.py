"""Print-readiness checks ``dlpprep build`` runs on the archive it has just written.

The render workers compute each layer's statistics from the mask they have just encoded
(:func:`dlpprep.inspect.analysis.layer_stats`, the function ``dlpprep inspect`` runs on decoded
layers, so the findings are the same): islands, empty layers, border contact, areas and hulls.
Here they are stitched; the feature sizes are measured on a mid-height band read back from the
archive; the exposure plan is checked against the job's resin. Without worker statistics the
whole archive is read back. Each finding is printed as a warning; the returned list makes
``--strict`` fail.
"""

from __future__ import annotations

from typing import Any

from rich.console import Console

from dlpprep.inspect import inspect_archive


def post_build_report(job: Any, result: Any, console: Console) -> list[str]:
    """Check the written archive; print a short summary and the warnings; return the issues."""
    res = inspect_archive(
        result.path,
        resin=job.resin,
        irradiance_mw_dm2=job.printer.light.irradiance_mw_dm2,
        feature_band=True,
        stats=result.stats,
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
    pp = res.parts.porosity if res.parts is not None else None
    if pp is not None and job.design is not None:  # a plate: the parts without pad, pillars
        parts.append(
            f"porosity {pp:.4f} of the parts in their envelopes (designed "
            f"{job.design.porosity:.4f}; {res.porosity:.4f} with pad and supports)"
        )
    elif res.porosity is not None and job.design is not None:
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
    classified = [i for st in (result.stats or []) for i in st.classified]
    if classified:  # a single part: the islands' classes from the object's envelope
        from dlpprep.islands import summary_lines

        for line in summary_lines(classified):
            console.print(line)
    for issue in issues:
        console.print(f"[yellow]warning:[/] {issue}")
    return issues
