"""Core subcommands: ``design``, ``build``, ``profiles``."""

from __future__ import annotations

import json
import math
import os
import re
import sys
from dataclasses import replace
from pathlib import Path

import click
import yaml
from rich.table import Table

from dlpprep.console import counted_bar, err_console, out_console
from dlpprep.design import design_scaffold
from dlpprep.design.cli_options import lattice_type_option
from dlpprep.errors import DlpprepError
from dlpprep.export import FORMAT_NAMES
from dlpprep.safety import FiniteFloat


def _human_bytes(n: float) -> str:
    for unit in ("B", "KB", "MB", "GB"):
        if n < 1024 or unit == "GB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    return f"{n:.1f} GB"


@click.command()
@click.option("--pore-um", type=FiniteFloat(min=1, max=100_000), help="pore size along [111], µm")
@click.option("--strut-um", type=FiniteFloat(min=1, max=100_000), help="strut size along [111], µm")
@click.option(
    "--porosity", type=FiniteFloat(min=0, min_open=True, max=1), help="void volume fraction, 0..1"
)
@lattice_type_option
@click.option(
    "--method",
    default="exact",
    show_default=True,
    type=click.Choice(["exact", "paper"]),
    help="exact closed form, or the paper's polynomial fits (eq. 7–12)",
)
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
def design(pore_um, strut_um, porosity, type_, method, as_json) -> None:
    """Solve a scaffold design from any two of pore size, strut size and porosity."""
    d = design_scaffold(type_, pore_um, strut_um, porosity, method, field_prefix="design")
    if as_json:
        click.echo(json.dumps(d.to_dict(), indent=2))
        return
    t = Table(title=f"{d.type} design ({d.method} method)", show_header=False)
    t.add_row("level constant C", f"{d.level_constant:.4f}")
    n = d.period_coefficient_per_mm
    t.add_row("period coefficient N", f"{n:.4f} rad/mm = {n / math.pi:.4f}π")
    t.add_row("cell size a = 2π/N", f"{d.cell_size_mm:.4f} mm")
    t.add_row("porosity", f"{d.porosity:.4f}  (solid {1 - d.porosity:.4f})")
    t.add_row("pore size [111]", f"{d.pore_um:.1f} µm")
    t.add_row("strut size [111]", f"{d.strut_um:.1f} µm")
    out_console.print(t)


@click.command()
@click.argument("job_file", type=click.Path(dir_okay=False, path_type=str))
@click.option(
    "-o",
    "--output",
    type=click.Path(path_type=str),
    help="archive path (default: output.path of the job)",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(FORMAT_NAMES),
    help="archive format (default: output.format of the job, else the printer's)",
)
@click.option(
    "-j",
    "--jobs",
    type=click.IntRange(1, 256),
    help="worker processes (default: number of cores, fewer if memory is short)",
)
@click.option(
    "--antialias",
    type=click.Choice(["none", "gradient", "supersample"]),
    help="override slicing.antialias of the job",
)
@click.option(
    "--strict", is_flag=True, help="treat print-readiness issues as errors (implies --check)"
)
@click.option(
    "--check/--no-check",
    "check",
    default=True,
    show_default=True,
    help="print-readiness checks (islands, empty layers, cure depth, feature sizes), "
    "computed by the workers as each layer is rendered",
)
@click.option(
    "--compensate",
    type=click.Choice(["print-through", "irradiance"]),
    multiple=True,
    help="correct the masks with the dose model (exposure.compensate; docs/as-printed.md)",
)
@click.option("-q", "--quiet", is_flag=True, help="no progress bar")
def build(job_file, output, fmt, jobs, antialias, strict, check, compensate, quiet) -> None:
    """Slice JOB_FILE into a print archive (ChiTuBox zip, SL1 or PNG folder)."""
    from dlpprep.build import build as run_build
    from dlpprep.build import resolve
    from dlpprep.job import load_job
    from dlpprep.memory import reuse_freed_memory

    reuse_freed_memory()  # a command-line run: the plate's prepare pass and checks reuse it
    spec, base = load_job(job_file)
    if antialias:
        spec.slicing.antialias = antialias
    if compensate:
        spec.exposure.compensate = list(compensate)
    job = resolve(spec, base, output, fmt)
    claim_build_output(job, job_file, "--output" if output is not None else "output.path")
    pl = job.setup.placement
    size = pl.hi - pl.lo
    what = f"plate of {len(job.setup.parts)} parts" if spec.parts else "part"
    err_console.print(
        f"[bold]{spec.name}[/]: {job.printer.id}, {what} {size[0]:.2f} × {size[1]:.2f} × "
        f"{size[2]:.2f} mm at {_job_orientation_label(spec)}, "
        f"{job.layer_count} layers of {spec.layer_um:g} µm → {job.format}"
    )
    for w in job.warnings:
        err_console.print(f"[yellow]warning:[/] {w}")
    final = job.output
    if strict:  # written beside the target, renamed onto it only when every check passes
        job = replace(job, output=_strict_temp_path(final))
    try:
        with counted_bar("slicing", "layers", quiet=quiet) as bar:
            task = bar.add_task("slice", total=job.layer_count)
            result = run_build(
                job, jobs, lambda done, total: bar.update(task, completed=done), check or strict
            )
        _print_summary(job, result, final)
        if check or strict:
            _after_build_checks(job, result, strict)
        if strict:
            _move_onto(result.path, final)
        if spec.exposure.compensate and (check or strict):  # predicted before/after (as printed)
            from dlpprep.asprinted.summary import compensation_lines

            for line in compensation_lines(job, final):
                err_console.print(line)
    finally:
        if strict:  # refused or interrupted: nothing of this run is left behind
            _remove_own(job.output)


def _print_summary(job, result, final) -> None:
    """The build summary: what was written, volume and time, design, plate."""
    rate = result.layers / result.seconds if result.seconds > 0 else float("inf")
    lines = [
        f"wrote {final} ({_human_bytes(result.bytes)}, {result.layers} layers, "
        f"{result.seconds:.1f} s, {rate:.0f} layers/s)",
        f"solid volume {result.volume_mm3:.1f} mm³ ({result.volume_mm3 / 1000:.3f} ml resin), "
        f"estimated print time {_hms(result.print_time_s)}",
    ]
    if job.design:
        d = job.design
        lines.append(
            f"design: C = {d.level_constant:.4f}, N = {d.period_coefficient_per_mm / math.pi:.4f}π"
            f" rad/mm, cell {d.cell_size_mm:.3f} mm, porosity {d.porosity:.4f}"
        )
    if job.setup.grade is not None:  # graded: the range achieved
        from dlpprep.design.grading import summary_line

        lines.append(summary_line(job.setup.grade, job.design))
    lines += job.setup.summary_lines()  # a build plate: volumes, pruning, islands
    for line in lines:
        err_console.print(line)


def claim_build_output(job, job_file: str | Path, field: str) -> None:
    """Refuse, before slicing, an output that is an input or something dlpprep did not write."""
    from dlpprep.export import output_kind
    from dlpprep.job import job_inputs
    from dlpprep.safety import claim_output

    inputs = job_inputs(job.spec, job.base_dir, job_file)
    job.output = claim_output(job.output, output_kind(job.format), inputs=inputs, field=field)


def _strict_temp_path(target: Path) -> Path:
    """A fresh name beside ``target`` for a ``--strict`` build (same folder: rename is atomic)."""
    return target.with_name(f".{target.name}.{os.getpid()}.strict{target.suffix}")


def _move_onto(made: Path, target: Path) -> None:
    """Put the checked archive (file or PNG folder) at ``target`` (claimed before the build)."""
    from dlpprep.export.folder import move_folder_onto

    if made.is_dir():
        move_folder_onto(made, target)
    else:
        os.replace(made, target)


def _remove_own(made: Path) -> None:
    """Remove the ``--strict`` temporary archive this run wrote, if it is still there."""
    from dlpprep.safety import TEMPORARIES

    if made.exists():  # written by this run under a name no one else uses: register, remove
        TEMPORARIES.add(made, "tree" if made.is_dir() else "file")
        TEMPORARIES.remove(made)


def _after_build_checks(job, result, strict: bool) -> None:
    """Print-readiness checks on the written archive, where the inspect module provides them."""
    try:
        from dlpprep.inspect.checks import post_build_report
    except ModuleNotFoundError as e:
        if e.name and e.name.startswith("dlpprep.inspect"):
            return
        raise
    issues = post_build_report(job, result, err_console)
    for hint in fix_hints(job, issues):
        err_console.print(f"[yellow]fix:[/] {hint}")
    if strict and issues:
        raise DlpprepError(
            f"{len(issues)} print-readiness issue(s) found (see above)",
            field="--strict",
            fix="apply the fixes named above, or build without --strict",
        )


def fix_hints(job, issues: list[str]) -> list[str]:
    """The job keys that remove island and empty-layer warnings, for this job."""
    spec, out = job.spec, []
    tilted = _tilted(spec)
    has_supports = spec.supports is not None and spec.supports.enabled
    if any("island" in i for i in issues):
        if (spec.boundary if isinstance(spec.boundary, str) else spec.boundary.mode) == "keep":
            out.append(
                "islands: 'boundary: prune' removes strut stubs that start in mid-air (the "
                "build summary gives the volume removed)"
            )
        if not has_supports:
            out.append(
                "islands: 'supports: {enabled: true}' with 'base: {thickness_mm: 0.5}' puts "
                "tips under the lowest points, downward faces and stubs (docs/build-plate.md)"
            )
    empty = [i for i in issues if "empty layer" in i]
    if any(re.search(r"empty layer\(s\): 0(\D|$)", i) for i in empty):  # 0-based: leading
        out.append(
            "leading empty layers: "
            + (
                "'supports: {enabled: true}' and 'base: {thickness_mm: 0.5}' give a tilted part "
                "a pad and pillars from the first layer"
                if tilted and not has_supports
                else "'base: {thickness_mm: 0.5}' adds a solid pad from the first layer"
            )
        )
    elif empty:
        out.append(
            "empty layers above solid ones print nothing and cost only print time (a tilted "
            "part's top edge can leave its last layers without lattice)"
        )
    return out


def _tilted(spec) -> bool:
    orients = [p.orientation for p in spec.parts] if spec.parts else [spec.orientation]
    return any(o != "vertical" for o in orients)


def _job_orientation_label(spec) -> str:
    """The job's orientation; a plate's from its parts (``45°``, or ``mixed``)."""
    if not spec.parts:
        return _orientation_label(spec.orientation)
    labels = {_orientation_label(p.orientation) for p in spec.parts}
    return labels.pop() if len(labels) == 1 else "mixed orientations"


def _orientation_label(o) -> str:
    if isinstance(o, str):
        return o if o == "vertical" else f"{o}°"
    return f"rx {o.rx:g}°, ry {o.ry:g}°, rz {o.rz:g}°"


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


@click.group()
def profiles() -> None:
    """List and show printer and resin profiles."""


@profiles.command("list")
def profiles_list() -> None:
    """List the printer and resin profiles that can be named in a job."""
    from dlpprep.profiles import available, load_printer, load_resin

    rows = [("PRINTER", "RESOLUTION", "PIXEL", "BUILD (x × y × z)", "MODEL")]
    for pid in available("printers"):
        try:
            p = load_printer(pid)
        except DlpprepError as e:
            rows.append((pid, "invalid", "", "", str(e)))
            continue
        (rx, ry), (ux, uy) = p.resolution, p.projector.pixel_pitch_um
        (ax, ay), hz = p.build.area_mm, p.build.max_height_mm
        rows.append(
            (
                pid,
                f"{rx}×{ry}",
                f"{ux:g}×{uy:g} µm",
                f"{ax:g}×{ay:g}×{hz:g} mm",
                f"{p.vendor} {p.model}",
            )
        )
    _print_rows(rows)
    click.echo()
    rows = [("RESIN", "DP", "EC", "NAME")]
    for rid in available("resins"):
        r = load_resin(rid)
        rows.append(
            (rid, f"{r.penetration_depth_um:g} µm", f"{r.critical_energy_mj_cm2:g} mJ/cm²", r.name)
        )
    _print_rows(rows)


def _print_rows(rows: list[tuple[str, ...]]) -> None:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    for r in rows:
        click.echo("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=False)) + "  " + r[-1])


@profiles.command("show")
@click.argument("profile_id")
def profiles_show(profile_id: str) -> None:
    """Print one profile (printer or resin) as validated YAML."""
    from dlpprep.profiles import available, load_printer, load_resin

    if profile_id in available("resins") and profile_id not in available("printers"):
        model = load_resin(profile_id)
    else:
        model = load_printer(profile_id)
    sys.stdout.write(
        yaml.safe_dump(model.model_dump(mode="json"), sort_keys=False, allow_unicode=True)
    )
