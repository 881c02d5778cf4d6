"""Graded scaffolds (scaffold.grade) and the inscribed-sphere pore definition."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dlpprep.design import LATTICES, design_scaffold
from dlpprep.design.measure import inscribed_sphere_diameter
from dlpprep.design.spheres import pore_sphere_ratio
from dlpprep.errors import DesignError
from tests.conftest import run_cli, small_printer


def _job(tmp_path, grade, obj=None, **scaffold):
    return {
        "name": "graded",
        "printer": "envisiontec-perfactory-p3-mini-multilens",
        "printer_overrides": small_printer(200, 200, 25.0),
        "object": obj or {"box": {"size_mm": [4, 4, 8]}},
        "scaffold": {"type": "gyroid", "pore_um": 500, "grade": grade, **scaffold},
        "layer_um": 50,
        "output": {"path": str(tmp_path / "g.zip")},
    }


def test_linear_porosity_grade_along_z_seen_by_inspect(write_job, tmp_path):
    """Done-when: porosity 0.6 → 0.9 along z is visible in inspect's per-layer porosity."""
    job = write_job(_job(tmp_path, {"porosity": [0.6, 0.9], "along": "z"}))
    b = run_cli("build", job, "-q", "-j", "2", check=True)
    assert "grade: porosity 0.600 → 0.900 along z" in b.stderr
    p = run_cli("inspect", tmp_path / "g.zip", "--json", "--no-features", "-q", check=True)
    por = np.array([v for v in json.loads(p.stdout)["layer_porosity"] if v is not None])
    assert len(por) == 160
    z = (np.arange(len(por)) + 0.5) / len(por)
    slope, icpt = np.polyfit(z, por, 1)
    assert icpt == pytest.approx(0.6, abs=0.03)
    assert icpt + slope == pytest.approx(0.9, abs=0.03)
    # every cell-thick band follows the line (the section porosity ripples within a cell)
    band = len(por) // 8
    means = por[: band * 8].reshape(8, band).mean(axis=1)
    assert np.all(np.diff(means) > 0)
    line = 0.6 + 0.3 * (np.arange(8) + 0.5) / 8
    assert np.max(np.abs(means - line)) < 0.03


def test_radial_grade_from_surface(write_job, tmp_path):
    """Dense at the surface (porosity 0.5), open inside (0.85) beyond 1 mm depth; sampled at
    mid-height, more than 1 mm from the caps (which are surface too)."""
    job = write_job(
        _job(
            tmp_path,
            {"porosity": [0.5, 0.85], "from_surface_mm": 1.0},
            {"cylinder": {"diameter_mm": 4.8, "height_mm": 6}},
        )
    )
    run_cli("build", job, "-q", "-j", "1", check=True)
    import zipfile

    from PIL import Image

    with zipfile.ZipFile(tmp_path / "g.zip") as z:
        imgs = [np.asarray(Image.open(z.open(f"{k}.png"))) > 127 for k in range(50, 70)]
    solid = np.mean(imgs, axis=0)
    yy, xx = np.mgrid[0:200, 0:200]
    r = np.hypot((xx + 0.5) * 0.025 - 2.5, (yy + 0.5) * 0.025 - 2.5)
    core = 1 - solid[r < 1.1].mean()
    rim = 1 - solid[(r > 1.95) & (r < 2.35)].mean()
    assert core == pytest.approx(0.85, abs=0.05)
    assert rim < 0.65 and rim > 0.4


def test_grade_errors_are_one_line(write_job, tmp_path):
    bad = _job(tmp_path, {"porosity": [0.6, 0.9], "along": "z", "from_surface_mm": 1})
    p = run_cli("build", write_job(bad), "-q")
    assert p.returncode == 2 and "exactly one of along" in p.stderr
    bad = _job(tmp_path, {"porosity": [0.6, 0.99], "along": "z"})
    p = run_cli("build", write_job(bad), "-q")
    assert p.returncode == 2 and "scaffold.grade.porosity" in p.stderr
    assert not (tmp_path / "g.zip").exists()
    bad = _job(tmp_path, {"porosity": [0.6, 0.9], "along": "z"}, porosity=0.7)
    p = run_cli("build", write_job(bad), "-q")
    assert p.returncode == 2 and "exactly one of pore_um or strut_um" in p.stderr


def test_pore_grade_keeps_the_cell(write_job, tmp_path):
    from dlpprep.build import resolve
    from dlpprep.job import parse_job

    data = _job(tmp_path, {"pore_um": [400, 700], "along": "x"})
    del data["scaffold"]["pore_um"]
    data["scaffold"]["strut_um"] = 300
    job = resolve(*parse_job(data))
    ends = job.info()["grade"]["ends"]
    assert ends[0]["pore_um"] == pytest.approx(400, abs=0.5)
    assert ends[1]["pore_um"] == pytest.approx(700, abs=0.5)
    # N fixed: pore + strut along [111] is √3π/N at both ends
    span = math.sqrt(3) * math.pi / job.design.period_coefficient_per_mm * 1000
    for e in ends:
        assert e["pore_um"] + e["strut_um"] == pytest.approx(span, rel=1e-6)


def test_inscribed_sphere_pore_definition():
    d = design_scaffold("gyroid", pore_um=700, strut_um=200, pore_definition="inscribed_sphere")
    assert d.pore_sphere_um == pytest.approx(700, rel=1e-9)
    assert d.pore_um < 700 * 0.97  # the [111] chord reads ~6 % below the sphere here
    # re-measure the sphere of the solved design (1 mm cell scaled by N): 700 µm within 0.3 %
    sphere_1mm = inscribed_sphere_diameter(d.poly, "network", d.level_constant, "pore")
    assert sphere_1mm * 2 * math.pi / d.period_coefficient_per_mm * 1000 == pytest.approx(
        700, rel=3e-3
    )
    # the table agrees with a fresh measurement at an untabulated level
    c = -0.33
    chord = LATTICES["gyroid"].calibration.sizes(c, 2 * math.pi, "exact")[0]
    fresh = inscribed_sphere_diameter(d.poly, "network", c, "pore") / chord
    assert float(pore_sphere_ratio("gyroid")(c)) == pytest.approx(fresh, abs=1e-3)
    with pytest.raises(DesignError, match="not tabulated"):
        design_scaffold(
            "gyroid-sheet", pore_um=500, porosity=0.7, pore_definition="inscribed_sphere"
        )


def test_pore_grade_keeps_the_inscribed_sphere_definition():
    """A pore grade read as inscribed spheres reaches the asked sphere diameters at both ends
    (it used to be solved as [111] chords, dropping the job's pore_definition)."""
    from types import SimpleNamespace

    from dlpprep.design.grading import make_grade, solve_scaffold

    grade = SimpleNamespace(quantity="pore_um", values=(600.0, 900.0))
    sc = SimpleNamespace(
        type="gyroid",
        pore_um=None,
        strut_um=300.0,
        porosity=None,
        method="exact",
        pore_definition="inscribed_sphere",
        grade=grade,
    )
    d = solve_scaffold(sc)
    assert d.pore_sphere_um == pytest.approx(750.0, rel=1e-6)
    g = make_grade(d, "pore_um", (600.0, 900.0), "z", None, np.zeros(3), np.ones(3) * 5)
    a, b = g.to_dict(d)["ends"]
    assert a["pore_sphere_um"] == pytest.approx(600.0, rel=2e-3)
    assert b["pore_sphere_um"] == pytest.approx(900.0, rel=2e-3)
    assert a["pore_um"] != pytest.approx(600.0, rel=2e-2)  # the chord differs from the sphere
    from dlpprep.design.grading import summary_line

    assert "pore (inscribed sphere) 600 → 900 µm ([111] chord" in summary_line(g, d)


def test_graded_scaffold_on_supports_and_a_pad_keeps_its_grade(write_job, tmp_path):
    """A graded part on a pad and supports (the plate road) is graded as on its own: porosity
    0.6 → 0.9 along z over the part's layers, measured in its footprint from the archive, the
    grade's ends recorded in dlpprep.json's plate record, and the summary printed."""
    job = _job(tmp_path, {"porosity": [0.6, 0.9], "along": "z"})
    job["printer_overrides"] = small_printer(320, 320, 25.0)
    job["base"] = {"thickness_mm": 0.3, "margin_mm": 1.0}
    job["supports"] = {"enabled": True, "height_mm": 1.0}
    b = run_cli("build", write_job(job), "-q", "-j", "2", "--no-check", check=True)
    assert "grade: porosity 0.600 → 0.900 along z" in b.stderr
    from dlpprep.inspect.readers import open_archive

    arc = open_archive(tmp_path / "g.zip")
    part = arc.dlpprep["plate"]["parts"][0]
    assert part["grade"]["ends"] == arc.dlpprep["grade"]["ends"]
    n, first = 160, 6 + 20  # the part's 8 mm: above the pad (6 layers) and 1 mm clearance
    assert part["placement"]["bbox_min_mm"][2] == pytest.approx(first * 0.05)
    layers = [arc.read_layer(k) >= 128 for k in range(first, first + n)]
    assert part["placement"]["bbox_min_mm"][:2] == pytest.approx([2.0, 2.0])  # centred
    box = np.s_[82:238, 82:238]  # inside the footprint, pixels 80..240 (mirrored alike)
    por = np.array([1.0 - m[box].mean() for m in layers])
    z = (np.arange(n) + 0.5) / n
    slope, icpt = np.polyfit(z, por, 1)
    assert icpt == pytest.approx(0.6, abs=0.04)
    assert icpt + slope == pytest.approx(0.9, abs=0.04)
