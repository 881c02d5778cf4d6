"""``dlpprep simulate`` and ``dlpprep calibrate``: the as-printed commands (docs/as-printed.md)."""

from __future__ import annotations

import json
from pathlib import Path

import click

from dlpprep.console import counted_bar, err_console
from dlpprep.errors import DlpprepError
from dlpprep.export import LAYER_TIME_FORMATS


def _new_path(path: str | None, option: str, inputs: list[Path], kind: str = "file") -> Path | None:
    """An output path that destroys nothing: not an input, not a file dlpprep did not write
    (:func:`dlpprep.safety.claim_output`)."""
    from dlpprep.safety import claim_output

    return None if path is None else claim_output(path, kind, inputs=inputs, field=option)


@click.command()
@click.argument("archive", type=click.Path(path_type=str))
@click.option("--resin", help="resin profile (id or YAML); default: the job's, from dlpprep.json")
@click.option(
    "--printer", help="printer profile (irradiance, blur, irradiance map); default: the job's"
)
@click.option(
    "--z-samples",
    type=click.IntRange(1, 64),
    default=4,
    show_default=True,
    help="samples per layer",
)
@click.option(
    "-o", "--output", type=click.Path(path_type=str), help="write the predicted PNG stack here"
)
@click.option(
    "--report", type=click.Path(dir_okay=False, path_type=str), help="write an HTML report"
)
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
@click.option("--no-features", is_flag=True, help="skip the strut/pore size measurement")
@click.option("-q", "--quiet", is_flag=True, help="no progress bar")
def simulate(archive, resin, printer, z_samples, output, report, as_json, no_features, quiet):
    """Predict what the resin cures from ARCHIVE's masks (print-through, blur, irradiance)."""
    from dlpprep.asprinted.archive import model_for, simulate_archive
    from dlpprep.inspect import open_archive
    from dlpprep.profiles import load_printer, load_resin

    arc = open_archive(archive)
    out = _new_path(output, "-o", [arc.path], "folder")
    rep = _new_path(report, "--report", [arc.path])
    model = model_for(
        arc,
        load_resin(resin) if resin else None,
        load_printer(printer) if printer else None,
        z_samples,
    )
    with counted_bar("[progress.description]{task.description}", "layers", quiet=quiet) as bar:
        tasks: dict[str, int] = {}

        def step(what: str, done: int, total: int) -> None:
            if what not in tasks:
                tasks[what] = bar.add_task(what, total=total)
            bar.update(tasks[what], completed=done)

        sim = simulate_archive(arc, model, features=not no_features, output_dir=out, progress=step)
    if rep is not None:
        from dlpprep.asprinted.report import write_report

        write_report(sim, rep)
    d = sim.to_dict()
    if as_json:
        click.echo(json.dumps(d, indent=2))
        return
    _print_summary(d)


def _fmt(v, unit: str = "", pct: bool = False) -> str:
    if v is None:
        return "—"
    return f"{100 * v:.2f} %" if pct else f"{v:.0f}{unit}"


def _print_summary(d: dict) -> None:
    ap, de = d["as_printed"], d["designed"]
    fd, fp = de["features"] or {}, ap["features"] or {}
    lines = [
        f"cure depth {d['cure_depth_um']:.0f} µm per layer at {d['exposure_s']:g} s; a deep roof "
        f"cures {d['print_through_um']:.0f} µm into the void below it",
        f"solid added {_fmt(d['solid_added_fraction'], pct=True)}, removed "
        f"{_fmt(d['solid_removed_fraction'], pct=True)} of the designed volume",
        f"porosity: designed {_fmt(de['porosity'], pct=True)}, as printed "
        f"{_fmt(ap['porosity'], pct=True)}; closed voids "
        f"{_fmt(ap['closed_void_fraction'], pct=True)} of the void",
        f"pore: designed {_fmt(fd.get('pore_um'), ' µm')}, as printed "
        f"{_fmt(fp.get('pore_um'), ' µm')}; strut: designed {_fmt(fd.get('strut_um'), ' µm')}, "
        f"as printed {_fmt(fp.get('strut_um'), ' µm')} (largest inscribed spheres, as inspect)",
    ]
    if d["print_through_um"] > 0:
        lines.append(
            "to cure roofs at their designed height: exposure: {compensate: print-through} in the "
            "job (or build --compensate print-through)"
        )
    for line in lines:
        err_console.print(line)


@click.group()
def calibrate() -> None:
    """Working-curve calibration: windowpane job, and the fit of Dp and Ec."""


@calibrate.command("working-curve")
@click.option("--printer", required=True, help="printer profile (id or YAML)")
@click.option(
    "--resin", default="ppf-def", show_default=True, help="resin whose nominal Ec centres the doses"
)
@click.option(
    "-o", "--output", required=True, type=click.Path(path_type=str), help="archive to write"
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(LAYER_TIME_FORMATS),
    default="zip",
    show_default=True,
    help="a format with one light time per layer",
)
@click.option("--panes", type=click.IntRange(8, 40), default=10, show_default=True)
@click.option("--pane-mm", type=click.FloatRange(1.0, 30.0), default=6.0, show_default=True)
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
def working_curve(printer, resin, output, fmt, panes, pane_mm, as_json):
    """Write a windowpane job: panes at doses from 0.6·Ec to 10·Ec, one light time each."""
    from dlpprep.asprinted.calibrate import windowpane_job
    from dlpprep.profiles import load_printer, load_resin

    pr, rs = load_printer(printer), load_resin(resin)
    out = _new_path(output, "-o", [], "archive")
    if out.is_dir():
        raise DlpprepError(f"{out} is a folder", field="-o", fix="name an archive file")
    path, result = windowpane_job(pr, rs, out, fmt, panes, pane_mm)
    doc = {
        "archive": str(path),
        "printer": pr.id,
        "resin": rs.id,
        "irradiance_mw_dm2": pr.light.irradiance_mw_dm2,
        "panes": [p.to_dict(pr.pixel_pitch_mm) for p in result],
        "how": "remove the build platform; print; peel each pane from the vat floor; measure its "
        "thickness (µm); then: dlpprep calibrate fit panes.csv --job ARCHIVE",
    }
    if as_json:
        click.echo(json.dumps(doc, indent=2))
        return
    err_console.print(f"wrote {path}: {len(result)} panes, one per layer")
    for p in result:
        err_console.print(f"  pane {p.number:2d}: {p.seconds:g} s = {p.dose_mj_cm2:.2f} mJ/cm²")
    err_console.print(doc["how"])


@calibrate.command("fit")
@click.argument("csv_file", type=click.Path(dir_okay=False, path_type=str))
@click.option(
    "--job",
    "job_archive",
    type=click.Path(path_type=str),
    help="the windowpane archive (for pane,thickness_um)",
)
@click.option(
    "-o", "--output", type=click.Path(dir_okay=False, path_type=str), help="write a resin profile"
)
@click.option("--name", default="fitted resin", show_default=True, help="the resin profile's name")
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
def fit(csv_file, job_archive, output, name, as_json):
    """Fit Dp and Ec (95 % intervals) to measured pane thicknesses; optionally write a resin."""
    from dlpprep.asprinted.calibrate import fit_working_curve, read_thickness_csv

    doses_by_pane = None
    if job_archive:
        from dlpprep.inspect import open_archive

        cal = ((open_archive(job_archive).dlpprep or {}).get("calibration")) or {}
        if not cal.get("panes"):
            raise DlpprepError(f"{job_archive} is not a windowpane job", field="--job")
        doses_by_pane = {int(p["pane"]): float(p["dose_mj_cm2"]) for p in cal["panes"]}
    out = _new_path(output, "-o", [Path(csv_file)] + ([Path(job_archive)] if job_archive else []))
    doses, thick = read_thickness_csv(Path(csv_file), doses_by_pane)
    result = fit_working_curve(doses, thick)
    d = result.to_dict()
    if out is not None:
        _write_resin(out, result, name, csv_file)
        d["resin_profile"] = str(out)
    if as_json:
        click.echo(json.dumps(d, indent=2))
        return
    lo, hi = result.penetration_depth_interval_um
    elo, ehi = result.critical_energy_interval_mj_cm2
    err_console.print(
        f"Dp = {result.penetration_depth_um:.1f} µm (95 %: {lo:.1f}–{hi:.1f}), "
        f"Ec = {result.critical_energy_mj_cm2:.2f} mJ/cm² (95 %: {elo:.2f}–{ehi:.2f}), "
        f"{result.points_used} panes, rms residual {result.rms_residual_um:.1f} µm"
    )


def _write_resin(out: Path, result, name: str, csv_file: str) -> None:
    import yaml

    from dlpprep.export.common import AtomicFile

    doc = {
        "name": name,
        "source": f"windowpane fit of {Path(csv_file).name} ({result.points_used} panes, "
        f"dlpprep calibrate fit); 95 % Dp {result.penetration_depth_interval_um[0]:.1f}–"
        f"{result.penetration_depth_interval_um[1]:.1f} µm, Ec "
        f"{result.critical_energy_interval_mj_cm2[0]:.2f}–"
        f"{result.critical_energy_interval_mj_cm2[1]:.2f} mJ/cm²",
        "penetration_depth_um": round(result.penetration_depth_um, 3),
        "critical_energy_mj_cm2": round(result.critical_energy_mj_cm2, 4),
    }
    f = AtomicFile(out)
    try:
        text = "# dlpprep:generated by dlpprep calibrate fit\n" + yaml.safe_dump(
            doc, sort_keys=False, allow_unicode=True
        )
        f.file.write(text.encode("utf-8"))
        f.commit()
    except BaseException:
        f.abort()
        raise
