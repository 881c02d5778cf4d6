"""``dlpprep preview``: marching-cubes mesh of the designed part; estimate, refusal, formats."""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
import trimesh

from dlpprep.build import resolve
from dlpprep.job import parse_job
from dlpprep.preview import PreviewGrid

from .conftest import EXAMPLES, run_cli


def _job(**kw) -> dict:
    job = {
        "name": "pv",
        "printer": "generic-dlp-1080p",
        "object": {"box": {"size_mm": [3, 3, 3]}},
        "scaffold": {"pore_um": 1400, "strut_um": 400},
    }
    job.update(kw)
    return job


def test_preview_stl_is_closed_matches_the_estimate_and_the_design_volume(tmp_path, write_job):
    out = tmp_path / "part.stl"
    proc = run_cli("preview", write_job(_job()), "-o", out, "--voxel-um", "60", check=True)
    lines = proc.stderr.splitlines()
    assert "expected about" in lines[0]
    expected = int(lines[0].split("expected about ")[1].split(" ")[0].replace(",", ""))
    m = trimesh.load(out)
    assert m.is_watertight
    assert len(m.faces) == pytest.approx(expected, rel=0.05)
    solid = 27.0 * (1 - 0.8826)
    assert m.volume == pytest.approx(solid, rel=0.08)  # a 60 µm grid on 400 µm struts
    lo, hi = m.bounds
    assert np.all(lo > -1e-6) and np.all(hi - lo < 3.0 + 0.06)


@pytest.mark.parametrize("suffix", [".glb", ".3mf"])
def test_preview_other_formats_load_back(tmp_path, write_job, suffix):
    out = tmp_path / f"part{suffix}"
    run_cli("preview", write_job(_job(orientation=45)), "-o", out, "--voxel-um", "100", check=True)
    if suffix == ".3mf":  # read the package as a 3MF consumer does (no lxml here)
        with zipfile.ZipFile(out) as z:
            assert {"[Content_Types].xml", "_rels/.rels", "3D/3dmodel.model"} <= set(z.namelist())
            root = ET.fromstring(z.read("3D/3dmodel.model"))
        ns = {"m": "http://schemas.microsoft.com/3dmanufacturing/core/2015/02"}
        assert root.get("unit") == "millimeter"
        v = [[float(e.get(k)) for k in "xyz"] for e in root.iterfind(".//m:vertex", ns)]
        f = [
            [int(e.get(k)) for k in ("v1", "v2", "v3")] for e in root.iterfind(".//m:triangle", ns)
        ]
        assert root.find(".//m:build/m:item", ns).get("objectid") == "1"
        m = trimesh.Trimesh(v, f)
    else:
        m = trimesh.load(out, force="mesh")
    assert len(m.faces) > 1000 and m.volume > 0 and m.is_watertight


def test_preview_refuses_above_the_limit_unless_forced(tmp_path, write_job):
    out = tmp_path / "big.stl"  # (an existing file dlpprep did not write would be refused)
    job = write_job(_job())
    proc = run_cli("preview", job, "-o", out, "--voxel-um", "100", "--max-triangles", "1000")
    assert proc.returncode == 2
    err = proc.stderr.strip().splitlines()
    assert "expected about" in err[0]
    assert err[-1].startswith("error: --voxel-um:") and "--force" in err[-1]
    assert not out.exists()  # nothing written
    run_cli(
        "preview",
        job,
        "-o",
        out,
        "--voxel-um",
        "100",
        "--max-triangles",
        "1000",
        "--force",
        check=True,
    )
    assert trimesh.load(out).is_watertight
    assert not list(tmp_path.glob("*.partial"))


def test_preview_of_mesh_object_with_skin_is_solid_near_the_surface(tmp_path):
    m = trimesh.load(EXAMPLES / "data" / "vertebra-L2-verse004.stl")
    m.apply_scale(0.1)
    m.export(tmp_path / "v.stl")
    spec, base = parse_job(
        _job(
            object={"mesh": {"path": "v.stl"}},
            scaffold={"pore_um": 1400, "strut_um": 400, "skin_um": 300},
        ),
        tmp_path,
    )
    grid = PreviewGrid(resolve(spec, base).setup.part, 0.1)
    mesh = grid.mesh()
    assert mesh.is_watertight
    # with a skin, the preview encloses most of the object's volume near its surface
    vol_obj = 53.618
    assert 0.3 * vol_obj < mesh.volume < vol_obj * 1.05


def test_bad_output_suffix_is_an_error(tmp_path: Path, write_job):
    proc = run_cli("preview", write_job(_job()), "-o", tmp_path / "part.step")
    assert proc.returncode == 2 and "--output" in proc.stderr
