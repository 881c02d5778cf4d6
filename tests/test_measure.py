"""Virtual measurements (dlpprep measure): the paper's curves reproduced on a 201³ grid."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import trimesh
from skimage.measure import marching_cubes, mesh_surface_area

from dlpprep.design import gyroid as gy
from dlpprep.design.lattices.gyroid import GYROID
from dlpprep.design.measure import (
    N_CELL,
    cell_plane,
    feature_line_samples,
    inscribed_sphere_diameter,
    line_chords,
    measure_level,
    mesh_measures,
)
from tests.conftest import run_cli

PAPER_LEVELS = (-1.4, -0.7, 0.0, 0.7, 1.4)


@pytest.mark.parametrize("c", PAPER_LEVELS)
def test_grid_201_reproduces_paper_fits(c):
    """Done-when: eq. 7 within 0.005 in porosity, eq. 9–10 within 3 µm per 1 mm cell."""
    r = measure_level("gyroid", c, 201, spheres=False)
    assert abs(r.porosity_mesh - gy.paper_porosity_from_c(c)) < 0.005
    assert abs(r.porosity_voxel - gy.paper_porosity_from_c(c)) < 0.005
    assert abs(r.pore_um_111 - gy.paper_pore_um_2pi(c)) < 3.0
    assert abs(r.strut_um_111 - gy.paper_strut_um_2pi(c)) < 3.0
    # and the grid agrees with the closed form and the semi-analytic porosity much closer
    assert abs(r.porosity_mesh - gy.porosity_exact(c)) < 3e-4
    pore, strut = gy.feature_sizes_exact(c, N_CELL)
    assert abs(r.pore_um_111 - pore * 1000) < 0.05
    assert abs(r.strut_um_111 - strut * 1000) < 0.05


def test_cli_sweep_json_rows_and_fits():
    """The default sweep: ≥ 15 rows over C ∈ [−1.4, 1.4], with all keys (coarse grid: fast)."""
    p = run_cli("measure", "--grid", "65", "--no-spheres", "--json", "-q", check=True)
    d = json.loads(p.stdout)
    rows = d["rows"]
    assert len(rows) >= 15
    cs = [r["level_constant"] for r in rows]
    assert cs[0] == pytest.approx(-1.4) and cs[-1] == pytest.approx(1.4)
    for key in (
        "level_constant",
        "porosity_mesh",
        "porosity_voxel",
        "strut_um_111",
        "pore_um_111",
        "strut_um_sphere",
        "pore_um_sphere",
        "surface_area_per_volume_per_mm",
    ):
        assert key in rows[0]
    for r in rows:
        assert abs(r["porosity_mesh"] - gy.paper_porosity_from_c(r["level_constant"])) < 0.005
        assert abs(r["pore_um_111"] - gy.paper_pore_um_2pi(r["level_constant"])) < 3.0
    assert d["residuals"]["porosity_mesh_vs_eq7"] < 0.005
    assert d["residuals"]["strut_um_111_vs_eq10"] < 3.0


def test_cli_plot_and_spheres(tmp_path):
    out = tmp_path / "fig.png"
    p = run_cli(
        "measure", "--grid", "33", "--steps", "2", "--plot", str(out), "--json", "-q", check=True
    )
    rows = json.loads(p.stdout)["rows"]
    assert all(r["pore_um_sphere"] > 0 and r["strut_um_sphere"] > 0 for r in rows)
    assert out.stat().st_size > 10_000 and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_rejects_level_outside_range():
    p = run_cli("measure", "--c-min", "-1.6", "--steps", "2")
    assert p.returncode == 2 and p.stderr.startswith("error:") and "--c-min" in p.stderr


def _reference_cell(c: float, grid: int) -> np.ndarray:
    xs = np.arange(grid) / (grid - 1)
    return np.stack([cell_plane(GYROID, "network", c, xs, float(z)) for z in xs])


@pytest.mark.parametrize("c", (-0.9, 0.0, 0.6))
def test_surface_area_matches_marching_cubes_reference(c):
    """Chunked, capped area == skimage's marching cubes + mesh_surface_area on the whole cell."""
    grid = 81
    vol = _reference_cell(c, grid)
    v, f, _, _ = marching_cubes(vol, 0.0, spacing=(1 / (grid - 1),) * 3)
    ref = mesh_surface_area(v, f)
    _, area, _ = mesh_measures(GYROID, "network", c, grid, slab=7)
    assert area == pytest.approx(ref, rel=1e-6)  # skimage's vertices are float32


def test_surface_area_converges_to_nodal_gyroid_value():
    """C = 0: S/V of the nodal gyroid is 3.09 per cell edge (measured: 3.0918 at 201³, 3.0917
    at 749³); marching cubes converges from above as O(h²)."""
    _, a101, _ = mesh_measures(GYROID, "network", 0.0, 101)
    _, a201, _ = mesh_measures(GYROID, "network", 0.0, 201, slab=64)
    assert a201 == pytest.approx(3.0918, abs=5e-4)
    assert a101 > a201 and abs(a101 - a201) < 2e-3


def test_mesh_volume_is_closed_and_chunk_invariant():
    """The capped mesh is a closed volume: trimesh's volume of the whole-cell mesh equals the
    slab-wise divergence sum, for any slab size."""
    c, grid = -0.5, 41
    vol = np.pad(_reference_cell(c, grid), 1, constant_values=np.float32(1e6))
    h = 1 / (grid - 1)
    v, f, _, _ = marching_cubes(vol, 0.0, spacing=(h, h, h))
    mesh = trimesh.Trimesh(v.astype(np.float64) - h, f, process=True)
    open_edges = trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1)
    assert len(open_edges) == 0  # closed: every edge has a neighbour face
    for slab in (1, 5, 64):
        solid, _, _ = mesh_measures(GYROID, "network", c, grid, slab=slab)
        assert solid == pytest.approx(mesh.volume, rel=1e-6)
    assert 1 - mesh.volume == pytest.approx(gy.porosity_exact(c), abs=2e-3)


def test_line_chords_of_a_sine():
    n = 400
    y = np.sin(np.arange(n) * 2 * math.pi / n * 3) - 0.3  # 3 periods, solid where < 0
    pore, strut = line_chords(y, 1.0 / n)
    s = math.asin(0.3)
    assert pore == pytest.approx((math.pi - 2 * s) / (2 * math.pi) / 3, abs=1e-7)
    assert strut == pytest.approx((math.pi + 2 * s) / (2 * math.pi) / 3, abs=1e-7)


def test_diagonal_samples_are_grid_samples():
    """On an odd node grid the [111] line samples are the grid's (i, i, i) samples."""
    grid = 21
    vals, step = feature_line_samples(
        GYROID,
        "network",
        0.3,
        type("L", (), {"norm": math.sqrt(3), "points": lambda self, s: (s, s, s)})(),
        grid,
    )
    cube = _reference_cell(0.3, grid)
    diag = np.array([cube[i, i, i] for i in range(grid - 1)])
    assert np.allclose(vals, diag, atol=1e-5)
    assert step == pytest.approx(math.sqrt(3) / (grid - 1))


def test_inscribed_spheres():
    # C = 0: pore and strut are congruent
    p0 = inscribed_sphere_diameter(GYROID, "network", 0.0, "pore")
    s0 = inscribed_sphere_diameter(GYROID, "network", 0.0, "strut")
    assert p0 == pytest.approx(s0, abs=1e-3)
    # the [111] chord reads below the sphere (here 5.7 %) ...
    chord = gy.feature_sizes_exact(0.0, N_CELL)[0]
    assert 0.04 < 1 - chord / p0 < 0.07
    # ... and the refined sphere sits within a voxel of a 2.5× finer EDT's (which is biased by
    # up to one voxel, never more)
    fine = inscribed_sphere_diameter(GYROID, "network", -0.8, "pore", m=56)
    coarse = inscribed_sphere_diameter(GYROID, "network", -0.8, "pore", m=40)
    assert fine == pytest.approx(coarse, abs=1e-3)


def test_new_types_measure_like_their_calibration():
    for t, c in (("schwarz-p", -0.3), ("gyroid-sheet", 0.4), ("iwp", 0.5)):
        r = measure_level(t, c, 65, spheres=False)
        assert abs(r.porosity_mesh - r.porosity_calibration) < 3e-3, t
        assert abs(r.pore_um_111 - r.pore_um_closed) < 2.0, t
        assert abs(r.strut_um_111 - r.strut_um_closed) < 2.0, t
