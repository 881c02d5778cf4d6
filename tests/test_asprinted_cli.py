"""``dlpprep simulate`` and ``build --compensate`` end to end, and the light model's profile
fields (blur, irradiance map) against closed forms derived here."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from PIL import Image

from dlpprep.asprinted.compensate import flatten_irradiance
from dlpprep.asprinted.dose import DoseModel, irradiance_grid
from tests.conftest import run_cli, small_printer

PRINTER = "envisiontec-perfactory-p3-mini-multilens"  # 350 mW/dm², the paper's


def _job(name: str, **extra) -> dict:
    job = {
        "name": name,
        "printer": PRINTER,
        "printer_overrides": small_printer(120, 120),
        "resin": "ppf-def",
        "object": {"box": {"size_mm": [4.2, 4.2, 2.0]}},
        "scaffold": {"pore_um": 1400, "strut_um": 400},
        "layer_um": 50,
        "exposure": {"layer_s": 30, "burn_in": {"layers": 2, "s": 40}},
    }
    job.update(extra)
    return job


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The same small scaffold built plain and with print-through compensation."""
    import yaml

    d = tmp_path_factory.mktemp("asprinted")
    out = {}
    for name, extra in (("plain", {}), ("comp", {"compensate": "print-through"})):
        job = _job(name)
        job["exposure"] = {**job["exposure"], **extra}
        path = d / f"{name}.yaml"
        path.write_text(yaml.safe_dump(job))
        p = run_cli("build", path, "-o", d / f"{name}.zip", "-q", "--check", check=True)
        out[name] = (d / f"{name}.zip", p)
    # one simulate run of each: the plain one also writes its PNG stack and report
    p = run_cli(
        "simulate", out["plain"][0], "--json", "-q", "-o", d / "pred", "--report", d / "r.html"
    )
    assert p.returncode == 0, p.stderr
    out["plain_sim"] = json.loads(p.stdout)
    p = run_cli("simulate", out["comp"][0], "--json", "-q", check=True)
    out["comp_sim"] = json.loads(p.stdout)
    return d, out


def test_simulate_json_matches_closed_forms_and_design(built):
    d, out = built
    doc = out["plain_sim"]
    e = 0.01 * 350 * 30  # mJ/cm²
    a = math.exp(-50 / 60)
    assert doc["cure_depth_um"] == pytest.approx(60 * math.log(e / 20), abs=1e-3)
    assert doc["print_through_um"] == pytest.approx(60 * math.log(e * a / (20 * (1 - a))), abs=1e-3)
    ap, de = doc["as_printed"], doc["designed"]
    assert doc["solid_added_fraction"] > 0.02  # roofs cure into the pores below them
    assert doc["solid_removed_fraction"] == 0  # no blur: every designed voxel gets ≥ its dose
    assert ap["porosity"] < de["porosity"]
    assert ap["closed_void_fraction"] is not None and 0 <= ap["closed_void_fraction"] < 0.01
    assert ap["features"]["strut_um"] > de["features"]["strut_um"]
    # the uncorrected roofs are the design's: the same solid under the same envelope
    assert de["design"]["pore_um"] == pytest.approx(1400)


def test_simulate_writes_png_stack_once_and_refuses_folders_it_did_not_make(built):
    d, out = built
    target = d / "pred"
    doc = out["plain_sim"]
    meta = json.loads((target / "predicted.json").read_text())
    pngs = sorted(target.glob("z*.png"))
    layers = 40
    assert len(pngs) == len(meta["z_mm"]) == layers * 4
    assert meta["z_mm"][0] == pytest.approx(0.05 / 8) and meta["pixel_pitch_um"] == [50.0, 50.0]
    cured = 0
    for f in pngs:
        im = np.asarray(Image.open(f))
        assert im.shape == (120, 120) and set(np.unique(im)) <= {0, 255}
        cured += int(np.count_nonzero(im))
    vox = 0.05 * 0.05 * 0.05 / 4
    assert cured * vox == pytest.approx(doc["as_printed"]["solid_volume_mm3"], rel=1e-4)
    assert not list(d.glob(".pred*")), "no staging folder left behind"
    before = sorted(f.name for f in target.iterdir())
    p = run_cli("simulate", out["plain"][0], "-o", target, "-q", "--no-features")
    assert p.returncode == 2 and "-o" in p.stderr and "Traceback" not in p.stderr
    assert sorted(f.name for f in target.iterdir()) == before
    p = run_cli("simulate", out["plain"][0], "--report", out["plain"][0], "-q")
    assert p.returncode == 2 and "input" in p.stderr


def test_simulate_report(built):
    d, out = built
    page = (d / "r.html").read_text()
    assert "x–z section" in page and "y–z section" in page
    assert page.count("data:image/png;base64") == 2


def test_compensated_build_prints_before_after_and_predicts_the_design(built):
    d, out = built
    log = out["comp"][1].stderr
    assert "compensation (print-through)" in log and "compensated" in log
    plain, comp = out["plain_sim"], out["comp_sim"]
    # the compensated masks differ, and their prediction is nearer the design (the plain
    # archive's masks) in porosity and in solid added
    designed = plain["designed"]["porosity"]
    assert abs(comp["as_printed"]["porosity"] - designed) < 0.3 * abs(
        plain["as_printed"]["porosity"] - designed
    )
    assert comp["as_printed"]["solid_volume_mm3"] < plain["as_printed"]["solid_volume_mm3"]
    f_d, f_c = plain["designed"]["features"], comp["as_printed"]["features"]
    assert abs(f_c["strut_um"] - f_d["strut_um"]) <= 50.0  # one pixel
    assert abs(f_c["pore_um"] - f_d["pore_um"]) <= 50.0


def test_compensation_errors_name_the_key(write_job, tmp_path):
    out = tmp_path / "x.zip"
    job = write_job({**_job("x"), "resin": None})
    p = run_cli("build", job, "-o", out, "--compensate", "print-through")
    assert p.returncode == 2 and "resin" in p.stderr and "Traceback" not in p.stderr
    job = _job("y")
    job["exposure"] = {"compensate": "irradiance"}
    p = run_cli("build", write_job(job, "y"), "-o", out)
    assert p.returncode == 2 and "irradiance_map" in p.stderr
    job["exposure"] = {"compensate": ["print-trough"]}
    p = run_cli("build", write_job(job, "z"), "-o", out)
    assert p.returncode == 2 and "exposure.compensate" in p.stderr
    assert sorted(f.name for f in tmp_path.iterdir()) == ["job.yaml", "y.yaml", "z.yaml"]


def test_blur_of_an_edge_is_the_normal_cdf():
    """A half-plane mask blurred by G_σ: E·Φ(x/σ) at distance x beyond the edge."""
    sigma = 3.0
    m = DoseModel(60, 20, 50, 350, blur_sigma_px=(sigma, sigma))
    mask = np.zeros((64, 128), np.uint8)
    mask[:, 64:] = 255
    light = m.light_field(mask, 30.0)
    x = np.arange(128) + 0.5 - 64  # pixel centres from the edge
    # the Gaussian is sampled at pixel centres (a midpoint sum of Φ): within 2e-3 of Φ
    phi = 0.5 * (1 + np.array([math.erf(v / (sigma * math.sqrt(2))) for v in x]))
    row = light[32] / (0.01 * 350 * 30)
    assert np.allclose(row[40:88], phi[40:88], atol=2e-3)
    sharp = DoseModel(60, 20, 50, 350).light_field(mask, 30.0)[32] / (0.01 * 350 * 30)
    assert set(np.unique(sharp)) == {0.0, 1.0}  # without blur: the mask itself


def test_irradiance_map_interpolates_and_flattening_evens_the_dose(tmp_path):
    csv = tmp_path / "map.csv"
    csv.write_text("1.0,0.8\n0.9,0.7\n")
    g = irradiance_grid(csv, (40, 60))
    # cell centres at a quarter of the frame: the grid values there, the mean at the centre
    assert g[10, 15] == pytest.approx(1.0, abs=0.02) and g[29, 44] == pytest.approx(0.7, abs=0.02)
    assert g[:, :].mean() == pytest.approx(0.85, abs=0.01)
    assert g[0, 0] == pytest.approx(1.0) and g[-1, -1] == pytest.approx(0.7)  # held beyond
    m = DoseModel(60, 20, 50, 350, irradiance_map=g)
    mask = np.full((40, 60), 255, np.uint8)
    light = m.light_field(flatten_irradiance(mask, g), 30.0)
    e = 0.01 * 350 * 30
    assert np.allclose(light, e * 0.7, rtol=0.5 / 255 / 0.7 + 1e-6)
    bad = tmp_path / "bad.csv"
    bad.write_text("1,0\n")
    from dlpprep.errors import ProfileError

    with pytest.raises(ProfileError, match="irradiance_map"):
        irradiance_grid(bad, (4, 4))


def test_irradiance_compensation_through_build(tmp_path, write_job):
    """A measured map beside the job (relative path from printer_overrides): the written masks
    are dimmed to the weakest cell, mask · min(I)/I, so every lit pixel gets the same dose."""
    from dlpprep.inspect.readers import open_archive

    (tmp_path / "map.csv").write_text("1.0,0.8\n0.9,0.7\n")
    job = _job("irr")
    job["printer_overrides"] = {
        **small_printer(120, 120),
        "light": {"irradiance_map": "map.csv"},
    }
    job["object"] = {"box": {"size_mm": [5.8, 5.8, 0.2]}}
    job.pop("scaffold")
    job["exposure"] = {"layer_s": 30, "compensate": ["irradiance"]}
    run_cli("build", write_job(job, "irr"), "-o", tmp_path / "irr.zip", "-q", check=True)
    img = open_archive(tmp_path / "irr.zip").read_layer(3).astype(float)
    grid = irradiance_grid(tmp_path / "map.csv", (120, 120))
    lit = img > 0
    assert lit.sum() > 100 * 100
    # dose ∝ grey · I: equal to 255 · min(I) within half a grey level
    assert np.allclose((img * grid)[lit], 255 * 0.7, atol=0.5 * 1.0 + 1e-6)
    assert img[30, 30] == pytest.approx(round(255 * 0.7 / 1.0), abs=1)  # the brightest cell


def test_simulate_terminated_leaves_nothing(built):
    """SIGTERM while the PNG stack is being written: exit 143, no folder, no staging left."""
    import signal
    import subprocess
    import sys
    import time

    d, out = built
    target = d / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "dlpprep", "simulate", str(out["plain"][0]), "-o", str(target)]
        + ["--z-samples", "64", "-q", "--no-features"],
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while not list(d.glob(".killed.*")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "finished before the signal: make the stack larger"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and "Traceback" not in err
    assert not target.exists() and not list(d.glob(".killed.*"))


def test_every_subpackage_is_installed():
    """pyproject's explicit package list names every folder of dlpprep/ with an __init__.py
    (an unlisted one, like a new dlpprep.asprinted, would be missing from the wheel)."""
    import tomllib
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    listed = set(
        tomllib.loads((repo / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    found = {
        ".".join(p.parent.relative_to(repo).parts) for p in (repo / "dlpprep").rglob("__init__.py")
    }
    assert found <= listed, f"not installed: {sorted(found - listed)}"
