"""``dlpprep measure``: virtual measurements of a unit cell over a sweep of C (Figs. 8–9)."""

from __future__ import annotations

import json
import math

import click
from rich.table import Table

from dlpprep.console import counted_bar, err_console, out_console
from dlpprep.design.cli_options import lattice_type_option
from dlpprep.design.lattices import LATTICES
from dlpprep.errors import DlpprepError
from dlpprep.safety import FiniteFloat, claim_output


@click.command()
@lattice_type_option
@click.option(
    "--grid",
    default=201,
    show_default=True,
    type=click.IntRange(9, 2001),
    help="samples per axis of the 1 mm cell (the paper: 749)",
)
@click.option("--c-min", type=FiniteFloat(), help="first level (default: −1.4 for the gyroid)")
@click.option("--c-max", type=FiniteFloat(), help="last level (default: 1.4 for the gyroid)")
@click.option(
    "--steps",
    default=15,
    show_default=True,
    type=click.IntRange(1, 1000),
    help="levels in the sweep",
)
@click.option(
    "--slab",
    default=24,
    show_default=True,
    type=click.IntRange(1, 2000),
    help="z layers per marching-cubes slab (memory ~ slab × grid² floats)",
)
@click.option("--no-spheres", is_flag=True, help="skip the inscribed spheres (faster)")
@click.option(
    "--plot",
    "plot_path",
    type=click.Path(dir_okay=False),
    help="write a figure like the paper's Figs. 8–9 (PNG, SVG, PDF)",
)
@click.option("--json", "as_json", is_flag=True, help='print {"rows": [...], "residuals": {...}}')
@click.option("-q", "--quiet", is_flag=True, help="no progress bar")
def measure(type_, grid, c_min, c_max, steps, slab, no_spheres, plot_path, as_json, quiet) -> None:
    """Measure porosity, [111] pore and strut, inscribed spheres and surface area over C."""
    from dlpprep.design.measure import default_levels, measure_level, residuals

    if plot_path is not None:  # checked before the sweep: never onto a file dlpprep did not write
        plot_path = claim_output(plot_path, "file", field="--plot")
    levels = default_levels(type_, c_min, c_max, steps)
    lo, hi = LATTICES[type_].level_range
    for c in (levels[0], levels[-1]):
        if not lo < c < hi:
            raise DlpprepError(
                f"level {c:g} is outside {type_}'s usable range {lo:g} < C < {hi:g}",
                field="--c-min/--c-max",
                fix="narrow the sweep",
            )
    rows = []
    with counted_bar("measuring {task.fields[what]}", "z slices", quiet=quiet) as bar:
        task = bar.add_task("m", total=len(levels) * (grid - 1), what="")
        for c in levels:
            bar.update(task, what=f"{type_} C = {c:+.3f} on {grid}³")
            rows.append(
                measure_level(
                    type_,
                    float(c),
                    grid,
                    slab=slab,
                    spheres=not no_spheres,
                    progress=lambda k: bar.advance(task, k),
                )
            )
    res = residuals(rows)
    if plot_path:
        _write_plot(rows, type_, grid, plot_path)
    if as_json:
        click.echo(
            json.dumps(
                {
                    "type": type_,
                    "grid": grid,
                    "cell_mm": 1.0,
                    "rows": [_clean(r.to_dict()) for r in rows],
                    "residuals": _clean(res),
                },
                indent=2,
            )
        )
        return
    _print_table(rows, res, type_, grid)
    if plot_path:
        err_console.print(f"wrote {plot_path}")


def _print_table(rows: list, res: dict, type_: str, grid: int) -> None:
    """The sweep as a table, then the residuals, on stdout."""
    t = Table(title=f"{type_}, 1 mm cell (N = 2π), grid {grid}³")
    for col in (
        "C",
        "n mesh",
        "n voxel",
        "n calib",
        "pore [111]",
        "strut [111]",
        "pore closed",
        "strut closed",
        "pore sphere",
        "strut sphere",
        "S/V 1/mm",
    ):
        t.add_column(col, justify="right")
    for r in rows:
        t.add_row(
            f"{r.level_constant:+.3f}",
            f"{r.porosity_mesh:.4f}",
            f"{r.porosity_voxel:.4f}",
            f"{r.porosity_calibration:.4f}",
            f"{r.pore_um_111:.1f}",
            f"{r.strut_um_111:.1f}",
            f"{r.pore_um_closed:.1f}",
            f"{r.strut_um_closed:.1f}",
            f"{r.pore_um_sphere:.1f}",
            f"{r.strut_um_sphere:.1f}",
            f"{r.surface_area_per_volume_per_mm:.3f}",
        )
    out_console.print(t)
    for k, v in res.items():
        out_console.print(f"max |{k}|: {v:.4g}" if "over" not in k else f"{k}: {v:.4f}")


def _write_plot(rows, type_: str, grid: int, path) -> None:
    """The figure drawn into a registered temporary (same extension), signed, renamed."""
    import os

    from dlpprep.design.measure_plot import plot_rows
    from dlpprep.safety import TEMPORARIES, make_parents, make_temp_file, sign_output, write_atomic

    make_parents(path)
    fd, tmp = make_temp_file(path, keep_suffix=True)
    os.close(fd)
    try:
        plot_rows(rows, type_, grid, str(tmp))
        write_atomic(path, sign_output(tmp.read_bytes(), path.suffix))
    finally:
        TEMPORARIES.remove(tmp)


def _clean(d: dict) -> dict:
    """JSON without NaN (null instead)."""
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in d.items()}
