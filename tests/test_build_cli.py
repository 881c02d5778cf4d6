"""End to end through the CLI: the paper's porous cube, determinism, and bad input."""

from __future__ import annotations

import io
import json
import math
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from dlpprep.export.chitubox import HEADER_KEYS, parse_header

from .conftest import EXAMPLES, run_cli, small_printer


@pytest.fixture(scope="module")
def cube_zip(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cube") / "cube.zip"
    run_cli("build", EXAMPLES / "walker2017-porous-cube.yaml", "-o", out, "-q", check=True)
    return out


def test_porous_cube_archive(cube_zip: Path):
    with zipfile.ZipFile(cube_zip) as zf:
        names = zf.namelist()
        layers = [n for n in names if n.endswith(".png") and not n.startswith("preview")]
        assert sorted(layers, key=lambda n: int(n[:-4])) == [f"{k}.png" for k in range(1, 201)]
        header = parse_header(zf.read("run.gcode").decode())
        assert list(header) == list(HEADER_KEYS)
        assert header["totalLayer"] == "200" and header["layerHeight"] == "0.05"
        assert header["normalExposureTime"] == "30" and header["bottomLayerExposureTime"] == "60"
        assert header["bottomLayerCount"] == "3"
        assert (header["resolutionX"], header["resolutionY"]) == ("1400", "1050")
        info = json.loads(zf.read("dlpprep.json"))
        solid = inside = 0
        for name in layers:
            img = Image.open(io.BytesIO(zf.read(name)))
            assert img.mode == "L" and img.size == (1400, 1050)
            a = np.asarray(img)
            solid += np.count_nonzero(a)
            assert set(np.unique(a)) <= {0, 255}
        # the 10 mm cube covers exactly 200 × 200 pixel centres of 50 µm
        inside = 200 * 200 * 200
        assert solid / inside == pytest.approx(0.1174, abs=0.01)
        assert info["design"]["level_constant"] == pytest.approx(-1.1491, abs=5e-4)
        assert len(info["layers"]) == 200 and len(info["layers"][0]["sha256"]) == 64
    gcode = zipfile.ZipFile(cube_zip).read("run.gcode").decode()
    assert gcode.count(";LAYER_START:") == 200 and gcode.count("M106 S255") == 200
    assert 'M6054 "1.png"' in gcode and "G4 P60000" in gcode and "G4 P30000" in gcode


def test_45_degree_cube_is_sqrt2_taller(tmp_path: Path, cube_zip: Path):
    out = tmp_path / "c45.zip"
    run_cli("build", EXAMPLES / "walker2017-porous-cube-45.yaml", "-o", out, "-q", check=True)
    header = parse_header(zipfile.ZipFile(out).read("run.gcode").decode())
    # on supports (1 mm clearance) over a 0.5 mm pad (examples/walker2017-porous-cube-45.yaml)
    assert int(header["totalLayer"]) == math.ceil((0.5 + 1.0 + 10 * math.sqrt(2)) / 0.05)


def test_same_job_gives_identical_bytes(tmp_path: Path, write_job):
    job = {
        "name": "det",
        "printer": "generic-dlp-1080p",
        "printer_overrides": small_printer(120, 100),
        "object": {"cylinder": {"diameter_mm": 4, "height_mm": 1}},
        "scaffold": {"pore_um": 700, "strut_um": 300},
    }
    path = write_job(job)
    a, b = tmp_path / "a.zip", tmp_path / "b.zip"
    run_cli("build", path, "-o", a, "-q", "--jobs", "2", check=True)
    run_cli("build", path, "-o", b, "-q", "--jobs", "1", check=True)
    assert a.read_bytes() == b.read_bytes()
    with zipfile.ZipFile(a) as zf:
        assert all(i.date_time == (1980, 1, 1, 0, 0, 0) for i in zf.infolist())


def test_png_folder_format(tmp_path: Path, write_job):
    job = {
        "name": "f",
        "printer": "generic-dlp-1080p",
        "printer_overrides": small_printer(),
        "object": {"sphere": {"diameter_mm": 3}},
        "layer_um": 100,
    }
    out = tmp_path / "folder"
    run_cli("build", write_job(job), "-o", out, "--format", "png", "-q", check=True)
    assert (out / "run.gcode").is_file() and (out / "1.png").is_file()
    assert len(list(out.glob("*.png"))) == 30 + 1  # layers + preview


def _expect_error(proc, *fragments: str) -> None:
    assert proc.returncode == 2, proc.stderr
    msg = proc.stderr.strip()
    assert "\n" not in msg and msg.startswith("error: "), msg
    assert "Traceback" not in proc.stderr
    for f in fragments:
        assert f in msg, msg


BASE = {
    "name": "bad",
    "printer": "generic-dlp-1080p",
    "object": {"box": {"size_mm": [5, 5, 5]}},
    "scaffold": {"pore_um": 700, "strut_um": 200},
}


@pytest.mark.parametrize(
    "change, fragments",
    [
        ({"scafold": {"pore_um": 700}}, ("scafold", "did you mean 'scaffold'")),
        (
            {"scaffold": {"pore_um": 700, "strut_um": 200, "porosty": 0.8}},
            ("scaffold.porosty", "did you mean 'porosity'"),
        ),
        ({"scaffold": {"pore_um": 700, "strut_um": 200, "porosity": 0.5}}, ("porosity",)),
        ({"scaffold": {"pore_um": 700}}, ("any two",)),
        ({"object": {"box": {"size_mm": [500, 5, 5]}}}, ("does not fit", "build area")),
        ({"object": {"box": {"size_mm": [5, 5, 500]}}}, ("tall",)),
        ({"object": {"mesh": {"path": "missing.stl"}}}, ("missing.stl",)),
        ({"printer": "no-such-printer"}, ("no printer profile 'no-such-printer'",)),
        ({"printer": "generic-dlp-1080"}, ("did you mean 'generic-dlp-1080p'",)),
        ({"object": {}}, ("exactly one",)),
        ({"orientation": 30}, ("orientation",)),
        (
            {"printer_overrides": {"projector": {"pixel_pitch": [1, 1]}}},
            ("printer_overrides.projector.pixel_pitch", "pixel_pitch_um"),
        ),
    ],
)
def test_bad_job_exits_2_with_one_line_and_no_output(tmp_path: Path, write_job, change, fragments):
    out = tmp_path / "out" / "x.zip"
    proc = run_cli("build", write_job({**BASE, **change}), "-o", out)
    _expect_error(proc, *fragments)
    assert not out.exists()
    leftovers = list(out.parent.glob("*")) if out.parent.exists() else []
    assert leftovers == []


def test_missing_job_file_and_bad_yaml(tmp_path: Path):
    _expect_error(run_cli("build", tmp_path / "nope.yaml"), "not found")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    _expect_error(run_cli("build", bad), "not valid YAML")


def test_relative_output_path_resolves_against_job_folder(tmp_path: Path):
    folder = tmp_path / "jobs"
    folder.mkdir()
    job = dict(BASE, printer_overrides=small_printer(), output={"path": "out/r.zip"}, layer_um=250)
    import yaml

    (folder / "j.yaml").write_text(yaml.safe_dump(job))
    run_cli("build", "jobs/j.yaml", "-q", cwd=tmp_path, check=True)
    assert (folder / "out" / "r.zip").is_file()
    shutil.rmtree(folder / "out")
