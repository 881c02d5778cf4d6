"""dlpprep inspect: islands, porosity, features, exposure, readers, report (small rasters)."""

from __future__ import annotations

import base64
import io
import json
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from dlpprep.export import WRITERS, ArchiveMeta, ArchiveTotals, LayerRecord
from dlpprep.export.png import encode_gray, encode_rgb
from dlpprep.exposure import ExposurePlan
from dlpprep.inspect import inspect_archive, open_archive
from dlpprep.inspect.curing import check_exposure, cure_depth_um, min_exposure_s
from dlpprep.inspect.geometry import hull, hull3d_sections
from dlpprep.islands import floating
from dlpprep.profiles import load_printer
from tests.conftest import run_cli, small_printer

W = H = 80  # px, 50 µm: a 4 × 4 mm projector


def _write(
    path: Path,
    fmt: str,
    layers: list[np.ndarray],
    layer_mm: float = 0.05,
    max_z: float | None = None,
) -> Path:
    """An archive written by dlpprep's own writers from given layer images."""
    over = small_printer(W, H)
    if max_z is not None:
        over["build"]["max_height_mm"] = max_z
    pr = load_printer("generic-dlp-1080p", over)
    plan = ExposurePlan(layer_s=8.0, burn_in_layers=2, burn_in_s=40.0)
    meta = ArchiveMeta("synthetic", pr, layer_mm, len(layers), plan)
    w = WRITERS[fmt](path, meta)
    recs = []
    for k, img in enumerate(layers):
        w.add_layer(k, encode_gray(img))
        recs.append(LayerRecord(k, (k + 0.5) * layer_mm, plan.time_s(k), 0.0, ""))
    preview = encode_rgb(np.zeros((8, 8, 3), np.uint8))
    return w.finish(ArchiveTotals(0.0, 0.0, preview, recs))


def _box_and_floating_blob(n: int = 14, blob_from: int = 6) -> list[np.ndarray]:
    yy, xx = np.mgrid[0:H, 0:W]
    layers = []
    for k in range(n):
        img = np.zeros((H, W), np.uint8)
        img[10:40, 10:40] = 255  # a box standing on the platform
        r = 6 - abs(k - (blob_from + 3))  # a blob (sphere-like) starting in mid-air
        if k >= blob_from and r > 0:
            img[(yy - 60) ** 2 + (xx - 55) ** 2 <= r * r] = 255
        layers.append(img)
    return layers


@pytest.mark.parametrize("fmt,suffix", [("zip", ".zip"), ("sl1", ".sl1"), ("png", "")])
def test_floating_part_is_an_island_on_its_first_layer(tmp_path, fmt, suffix):
    path = _write(tmp_path / f"float{suffix}", fmt, _box_and_floating_blob())
    res = inspect_archive(path, features=False)
    assert [i.layer for i in res.islands] == [6]
    isl = res.islands[0]
    assert isl.centroid_px == pytest.approx((55.5, 60.5), abs=0.01)
    assert isl.pixels == np.count_nonzero(_box_and_floating_blob()[6][45:, 45:])
    assert res.empty_layers == [] and res.border_layers == []
    assert any("island" in s and "layer 7" in s for s in res.issues)  # index 6 is 7.png


def test_inspect_cli_json_keys_and_island(tmp_path):
    path = _write(tmp_path / "float.zip", "zip", _box_and_floating_blob())
    proc = run_cli("inspect", path, "--json", "-q", check=True)
    d = json.loads(proc.stdout)
    for key in (
        "format",
        "layer_count",
        "layer_height_mm",
        "resolution_px",
        "pixel_pitch_um",
        "exposure_s",
        "bottom_layer_count",
        "bottom_exposure_s",
        "solid_volume_mm3",
        "islands",
        "empty_layers",
        "layer_porosity",
        "porosity",
        "bbox",
    ):
        assert key in d, key
    assert d["format"] == "zip" and d["layer_count"] == 14 and d["layer_height_mm"] == 0.05
    assert d["resolution_px"] == [W, H] and d["pixel_pitch_um"] == [50.0, 50.0]
    assert (d["exposure_s"], d["bottom_layer_count"], d["bottom_exposure_s"]) == (8, 2, 40)
    assert d["islands"][0]["layer"] == 6 and len(d["layer_porosity"]) == 14
    box_mm3 = 30 * 30 * 14 * 0.05**3
    blob_px = sum(np.count_nonzero(img[45:, 45:]) for img in _box_and_floating_blob())
    assert d["solid_volume_mm3"] == pytest.approx(box_mm3 + blob_px * 0.05**3, rel=1e-6)
    strict = run_cli("inspect", path, "--strict", "-q")
    assert strict.returncode == 2 and "island" in strict.stderr


def test_empty_border_and_height(tmp_path):
    layers = [np.zeros((H, W), np.uint8) for _ in range(6)]
    for k in (0, 1, 3, 4, 5):
        layers[k][0:20, 30:50] = 255  # touches row 0
    path = _write(tmp_path / "e.zip", "zip", layers, max_z=0.2)
    res = inspect_archive(path, features=False)
    assert res.empty_layers == [2]
    assert res.border_layers == [0, 1, 3, 4, 5]
    assert [i.layer for i in res.islands] == [3]  # after the empty layer, nothing below
    text = " ".join(res.issues)
    assert "empty layer" in text and "border" in text and "over the machine" in text


def test_porous_cube_porosity_and_features(tmp_path, write_job):
    job = write_job(
        {
            "name": "cube",
            "printer": "generic-dlp-1080p",
            "resin": "ppf-def",
            "printer_overrides": small_printer(240, 240),
            "object": {"box": {"size_mm": [10, 10, 10]}},
            "scaffold": {"type": "gyroid", "pore_um": 1400, "strut_um": 400},
            "layer_um": 50,
            "exposure": {"layer_s": 30, "burn_in": {"layers": 3, "s": 60}},
        }
    )
    out = tmp_path / "cube.zip"
    run_cli("build", job, "-o", out, "-q", check=True)
    res = inspect_archive(out)
    assert res.designed["porosity"] == pytest.approx(0.8825, abs=1e-3)
    assert abs(res.porosity - res.designed["porosity"]) < 0.01
    assert res.bbox_mm()["size_mm"] == pytest.approx([10, 10, 10], abs=0.051)
    f = res.features
    # largest inscribed spheres: 0-6 % over the [111] chords, up to a pixel low (docstring)
    assert 0.9 * 400 <= f.strut_um <= 1.15 * 400
    assert 0.9 * 1400 <= f.pore_um <= 1.15 * 1400
    assert res.exposure is not None and res.exposure.issues == []


def test_html_report_has_montage_and_plots(tmp_path):
    path = _write(tmp_path / "float.zip", "zip", _box_and_floating_blob())
    report, preview = tmp_path / "r.html", tmp_path / "p.png"
    run_cli(
        "inspect",
        path,
        "--report",
        report,
        "--preview",
        preview,
        "-q",
        "--resin",
        "ppf-def",
        "--irradiance",
        "350",
        check=True,
    )
    text = report.read_text(encoding="utf-8")
    imgs = re.findall(r'<img alt="([^"]+)" src="data:image/png;base64,([^"]+)"', text)
    assert [a for a, _ in imgs] == ["layer montage", "solid area per layer", "exposure plan"]
    for _, b64 in imgs:
        im = Image.open(io.BytesIO(base64.b64decode(b64)))
        assert im.width > 300 and im.height > 150
    assert "http" not in text.replace("http-equiv", "")  # self-contained
    assert "island" in text and "cure depth" in text
    assert Image.open(preview).format == "PNG"


def test_plain_chitubox_zip_from_another_tool(tmp_path):
    """ChiTuBox's own style: no dlpprep.json, tighter M6054 spacing, light via M106."""
    img = np.zeros((H, W), np.uint8)
    img[20:60, 20:60] = 255
    head = (
        ";fileName:x\n;machineType:Other\n;resolutionX:80\n;resolutionY:80\n"
        ";machineX:4\n;machineY:4\n;machineZ:100\n;layerHeight:0.1\n"
        ";normalExposureTime:7\n;bottomLayExposureTime:35\n;bottomLayCount:1\n"
        ";totalLayer:3\n"
    )
    body = "".join(
        f';LAYER_START:{k}\n;currPos:{(k + 1) * 0.1:.2f}\nM6054"{k + 1}.png";show Image\n'
        f"G0 Z{(k + 1) * 0.1 + 5:.2f} F65;\nG0 Z{(k + 1) * 0.1:.2f} F150;\nG4 P0;\n"
        f"M106 S255;light on\nG4 P{35000 if k == 0 else 7000};\nM106 S0;light off\n"
        ";LAYER_END\n"
        for k in range(3)
    )
    path = tmp_path / "other.zip"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("run.gcode", head + "\n" + body)
        for k in range(3):
            z.writestr(f"{k + 1}.png", encode_gray(img))
    a = open_archive(path)
    assert a.layer_count == 3 and a.layer_exposure_s == [35, 7, 7]
    assert a.pixel_pitch_um == (50.0, 50.0) and a.layer_height_mm == 0.1 and a.dlpprep is None
    res = inspect_archive(a)
    assert res.solid_volume_mm3 == pytest.approx(2 * 2 * 0.3)
    assert res.porosity == pytest.approx(0.0) and res.islands == []


def test_jacobs_cure_depth_and_warnings():
    # the paper: 350 mW/dm² × 30 s = 105 mJ/cm²; Dp 60 µm, Ec 20 mJ/cm² → 60·ln 5.25
    assert cure_depth_um(105.0, 60, 20) == pytest.approx(60 * np.log(5.25))
    ok = check_exposure([60, 30, 30], 1, 0.05, 350, 60, 20, 0.25, 5)
    assert ok.issues == [] and ok.rows[1].dose_mj_cm2 == pytest.approx(105.0)
    short = check_exposure([60, 6, 6], 1, 0.05, 350, 60, 20, 0.25, 5)
    assert any(s.startswith("under-cure") for s in short.issues)
    t = min_exposure_s(62.5, 350, 60, 20)
    assert cure_depth_um(0.01 * 350 * t, 60, 20) == pytest.approx(62.5)
    long = check_exposure([60, 400, 400], 1, 0.05, 350, 60, 20, 0.25, 4)
    assert any(s.startswith("print-through") for s in long.issues)


def test_geometry_hull_and_islands():
    a = np.zeros((10, 10), bool)
    a[2:5, 3:8] = True
    area, _ = hull(a)
    assert area == 15.0
    secs = hull3d_sections([hull(a)[1]] * 3)
    assert [s[0] for s in secs] == pytest.approx([15.0] * 3)
    b = np.zeros_like(a)
    b[7:9, 7:9] = True
    assert floating(a | b, a) == [(4, (8.0, 8.0))]
    assert floating(a | b, a, min_support_px=16) == [(15, (5.5, 3.5)), (4, (8.0, 8.0))]


def test_build_strict_fails_on_under_cure(tmp_path, write_job):
    job = write_job(
        {
            "name": "thin",
            "printer": "generic-dlp-1080p",
            "resin": "ppf-def",
            "printer_overrides": small_printer(60, 60),
            "object": {"box": {"size_mm": [1, 1, 0.3]}},
            "layer_um": 50,
            "exposure": {"layer_s": 1, "burn_in": {"layers": 1, "s": 60}},
        }
    )
    proc = run_cli("build", job, "-o", tmp_path / "t.zip", "-q", "--strict")
    assert proc.returncode == 2
    assert "under-cure" in proc.stderr and "--strict" in proc.stderr


def _corner_hull(solid: np.ndarray) -> tuple[float, set]:
    """Reference: the convex hull of all four corners of every solid pixel, by Andrew's
    monotone chain in exact integer arithmetic (no row-extreme reasoning)."""
    r, c = np.nonzero(solid)
    pts = sorted(
        {(x, y) for x0, y0 in zip(c, r, strict=True) for x in (x0, x0 + 1) for y in (y0, y0 + 1)}
    )

    def cross(o, a, b) -> int:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    chain: list = []
    for seq in (pts, pts[::-1]):
        part: list = []
        for p in seq:
            while len(part) >= 2 and cross(part[-2], part[-1], p) <= 0:
                part.pop()
            part.append(p)
        chain += part[:-1]
    area2 = sum(
        x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(chain, chain[1:] + chain[:1], strict=True)
    )
    return abs(area2) / 2.0, set(chain)


@settings(max_examples=150, deadline=None)
@given(
    st.integers(1, 40),
    st.integers(1, 200),  # wider than the 64 end columns searched first
    st.floats(0.002, 0.95),
    st.integers(0, 2**32 - 1),
)
def test_hull_is_the_hull_of_every_pixel_corner(h, w, p, seed):
    """geometry.hull keeps only rows whose ends reach out (and scans the row ends first): its
    area and vertices are those of the hull of all pixel corners."""
    rng = np.random.default_rng(seed)
    solid = rng.random((h, w)) < p
    if not solid.any():
        solid[rng.integers(h), rng.integers(w)] = True
    area, verts = hull(solid)
    want_area, want_verts = _corner_hull(solid)
    assert area == pytest.approx(want_area, abs=1e-9)
    assert {(int(x), int(y)) for x, y in verts} == want_verts
