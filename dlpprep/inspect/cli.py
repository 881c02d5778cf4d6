"""``dlpprep inspect ARCHIVE``: read an archive back and say whether it is fit to print."""

from __future__ import annotations

import json
from pathlib import Path

import click
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn
from rich.table import Table

from dlpprep.console import err_console, out_console
from dlpprep.errors import DlpprepError
from dlpprep.safety import FiniteFloat


@click.command()
@click.argument("archive", type=click.Path(path_type=str))
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
@click.option(
    "--preview",
    type=click.Path(dir_okay=False, path_type=str),
    help="write a montage of layers as PNG",
)
@click.option(
    "--report",
    type=click.Path(dir_okay=False, path_type=str),
    help="write a self-contained HTML report",
)
@click.option(
    "--resin",
    help="resin profile (id or YAML) for the cure-depth check "
    "(default: the job's, from dlpprep.json)",
)
@click.option("--printer", help="printer profile whose irradiance the cure-depth check uses")
@click.option(
    "--irradiance",
    type=FiniteFloat(min=0, min_open=True, max=1e7),
    help="irradiance on the build plane, mW/dm²",
)
@click.option(
    "--threshold",
    type=click.IntRange(1, 255),
    default=128,
    show_default=True,
    help="grey level counted as solid for islands and feature sizes",
)
@click.option(
    "--min-support-px",
    type=click.IntRange(1),
    default=1,
    show_default=True,
    help="a component resting on fewer solid pixels of the layer below is an island",
)
@click.option("--no-features", is_flag=True, help="skip the strut/pore size measurement")
@click.option("--strict", is_flag=True, help="exit with an error when issues are found")
@click.option("-q", "--quiet", is_flag=True, help="no progress bar")
def inspect(
    archive,
    as_json,
    preview,
    report,
    resin,
    printer,
    irradiance,
    threshold,
    min_support_px,
    no_features,
    strict,
    quiet,
) -> None:
    """Recompute layer count, exposure, volume, porosity and issues of a slice ARCHIVE
    (ChiTuBox zip, Prusa SL1/SL1S or PNG folder), without trusting its metadata."""
    from dlpprep.inspect import inspect_archive, open_archive
    from dlpprep.memory import reuse_freed_memory
    from dlpprep.profiles import load_printer, load_resin

    reuse_freed_memory()  # a command-line run: its readers inherit it
    rp = load_resin(resin) if resin else None
    irr = irradiance
    if irr is None and printer:
        irr = load_printer(printer).light.irradiance_mw_dm2
    preview, report = _claim_outputs(archive, preview, report, resin, printer)
    arc = open_archive(archive)
    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        console=err_console,
        disable=quiet,
        transient=True,
    ) as bar:
        tasks: dict[str, int] = {}

        def progress(what: str, done: int, total: int) -> None:
            if what not in tasks:
                tasks[what] = bar.add_task(f"reading {what}", total=total)
            bar.update(tasks[what], completed=done)

        res = inspect_archive(
            arc,
            resin=rp,
            irradiance_mw_dm2=irr,
            threshold=threshold,
            min_support_px=min_support_px,
            features=not no_features,
            progress=progress,
        )
    _write_outputs(res, preview, report)
    if as_json:
        click.echo(json.dumps(res.to_dict(), indent=1, ensure_ascii=False))
    else:
        _summary(res)
    if strict and res.issues:
        raise DlpprepError(
            f"{len(res.issues)} print-readiness issue(s) found",
            field="--strict",
            fix="see the warnings above",
        )


def _claim_outputs(archive, preview, report, resin, printer):
    """--preview and --report checked before reading: never the archive, a profile given by
    path, each other, or a file dlpprep did not write."""
    from dlpprep.safety import claim_output

    inputs = [archive] + [p for p in (resin, printer) if p and p.endswith((".yaml", ".yml"))]
    if (
        preview is not None
        and report is not None
        and Path(preview).resolve() == Path(report).resolve()
    ):
        raise DlpprepError(
            f"{report} is also the --preview file", field="--report", fix="give two paths"
        )
    out = []
    for path, field in ((preview, "--preview"), (report, "--report")):
        claimed = None if path is None else claim_output(path, "file", inputs=inputs, field=field)
        out.append(claimed)
        inputs.append(out[-1])
    return out


def _write_outputs(res, preview, report) -> None:
    """The montage PNG and the HTML report, each written atomically and signed as dlpprep's."""
    from dlpprep.safety import sign_png, sign_text, write_atomic

    if preview:
        from dlpprep.inspect.report import montage_png

        write_atomic(preview, sign_png(montage_png(res)))
    if report:
        from dlpprep.inspect.report import report_html

        write_atomic(report, sign_text(report_html(res)).encode("utf-8"))


def _summary(res) -> None:
    a = res.archive
    t = Table(title=f"{a.path.name} ({a.format})", show_header=False)
    t.add_row(
        "layers", f"{a.layer_count} × {a.layer_height_mm * 1000:g} µm = {res.height_mm:.3f} mm"
    )
    t.add_row(
        "image",
        f"{a.resolution_px[0]} × {a.resolution_px[1]} px, pixel "
        f"{a.pixel_pitch_um[0]:.4g} × {a.pixel_pitch_um[1]:.4g} µm",
    )
    t.add_row(
        "exposure",
        f"{a.exposure_s:g} s, first {a.bottom_layer_count} layers "
        f"{a.bottom_exposure_s:g} s" + (f", fade {a.fade_layers}" if a.fade_layers else ""),
    )
    t.add_row(
        "solid volume",
        f"{res.solid_volume_mm3:.2f} mm³ ({res.solid_volume_mm3 / 1000:.4f} ml resin)",
    )
    if res.porosity is not None:
        des = res.designed.get("porosity")
        t.add_row(
            "porosity",
            f"{res.porosity:.4f} in the envelope"
            + (f" (designed {des:.4f})" if des is not None else ""),
        )
    b = res.bbox_mm()
    if b:
        t.add_row("bounding box", " × ".join(f"{v:.2f}" for v in b["size_mm"]) + " mm")
    f = res.features
    if f is not None:
        for what in ("strut", "pore"):
            um = getattr(f, f"{what}_um")
            if um is not None:
                lb = "≥ " if getattr(f, f"{what}_lower_bound") else ""
                des = res.designed.get(f"{what}_um")
                t.add_row(
                    f"realised {what}",
                    f"{lb}{um:.0f} µm ({getattr(f, what + '_px'):.1f}"
                    " px)" + (f", designed {des:.0f} µm" if des else ""),
                )
    if res.exposure is not None:
        for r in res.exposure.rows:
            t.add_row(
                f"cure depth ({r.what})",
                f"{r.cure_depth_um:.0f} µm at {r.seconds:g} s, {r.dose_mj_cm2:.1f} mJ/cm² "
                f"(needs {r.required_um:.0f} µm)",
            )
    else:
        t.add_row("cure depth", "not checked (name --resin and --printer or --irradiance)")
    t.add_row("islands", str(len(res.islands)))
    t.add_row("empty layers", str(len(res.empty_layers)))
    out_console.print(t)
    for issue in res.issues:
        err_console.print(f"[yellow]warning:[/] {issue}")
