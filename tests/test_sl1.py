"""SL1/SL1S archives: dlpprep's against PrusaSlicer 2.5's for the same 10 × 20 mm box."""

from __future__ import annotations

import io
import re
import shutil
import struct
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from dlpprep.export.sl1 import CONFIG_KEYS, parse_ini
from dlpprep.exposure import sl1_exposures
from dlpprep.inspect import open_archive
from tests.conftest import run_cli

PRUSA_INI = Path("/usr/share/PrusaSlicer/profiles/PrusaResearch.ini")
needs_prusa = pytest.mark.skipif(
    shutil.which("prusa-slicer") is None or not PRUSA_INI.exists(),
    reason="prusa-slicer (Debian package prusa-slicer) is not installed",
)


def _sections(path: Path) -> dict[str, dict[str, str]]:
    secs: dict[str, dict[str, str]] = {}
    cur = None
    for line in path.read_text(encoding="utf-8").splitlines():
        m = re.match(r"^\[(.+)\]$", line)
        if m:
            cur = secs.setdefault(m.group(1), {})
        elif cur is not None and "=" in line and not line.lstrip().startswith("#"):
            k, _, v = line.partition("=")
            cur[k.strip()] = v.strip()
    return secs


def _resolve(secs, kind: str, name: str) -> dict[str, str]:
    own = secs[f"{kind}:{name}"]
    out: dict[str, str] = {}
    for parent in filter(None, (p.strip().strip('"') for p in own.get("inherits", "").split(";"))):
        out.update(_resolve(secs, kind, parent))
    out.update({k: v for k, v in own.items() if k != "inherits"})
    return out


def _sl1s_config(path: Path) -> None:
    """PrusaResearch.ini's SL1S SPEED printer, 0.05 Normal print, Orange Tough material,
    flattened; no supports, pad or elephant-foot compensation (a bare box)."""
    secs = _sections(PRUSA_INI)
    cfg = {
        **_resolve(secs, "printer", "Original Prusa SL1S SPEED"),
        **_resolve(secs, "sla_print", "0.05 Normal @SL1S"),
        **_resolve(secs, "sla_material", "Prusa Orange Tough @0.05 SL1S"),
    }
    for k in (
        "compatible_printers_condition",
        "compatible_prints_condition",
        "printer_notes",
        "renamed_from",
        "compatible_printers",
    ):
        cfg.pop(k, None)
    cfg.update(supports_enable="0", pad_enable="0", elefant_foot_compensation="0")
    path.write_text("".join(f"{k} = {v}\n" for k, v in cfg.items()), encoding="utf-8")


def _box_stl(path: Path, sx: float, sy: float, sz: float) -> None:
    v = np.array([[x, y, z] for z in (0, sz) for y in (0, sy) for x in (0, sx)], float)
    faces = [
        (0, 2, 1),
        (1, 2, 3),
        (4, 5, 6),
        (5, 7, 6),
        (0, 1, 4),
        (1, 5, 4),
        (2, 6, 3),
        (3, 6, 7),
        (0, 4, 2),
        (2, 4, 6),
        (1, 3, 5),
        (3, 7, 5),
    ]
    out = bytearray(b"\0" * 80 + struct.pack("<I", len(faces)))
    for a, b, c in faces:
        n = np.cross(v[b] - v[a], v[c] - v[a])
        out += struct.pack("<12fH", *(n / np.linalg.norm(n)), *v[a], *v[b], *v[c], 0)
    path.write_bytes(bytes(out))


def _footprint(png: bytes) -> tuple[str, tuple[int, int], tuple[int, int, int, int]]:
    im = Image.open(io.BytesIO(png))
    a = np.asarray(im.convert("L")) > 127
    rows, cols = np.flatnonzero(a.any(axis=1)), np.flatnonzero(a.any(axis=0))
    return im.mode, im.size, (rows[0], rows[-1], cols[0], cols[-1])


def _layers(z: zipfile.ZipFile) -> list[str]:
    job = parse_ini(z.read("config.ini").decode())["jobDir"]
    return sorted(n for n in z.namelist() if re.fullmatch(re.escape(job) + r"\d{5}\.png", n))


def _dlpprep_box(tmp_path: Path, write_job, center=None) -> Path:
    # PrusaSlicer bed (X, Y) is dlpprep's build (Y, 128 - X): the same box turned by 90°
    job = {
        "name": "box",
        "printer": "prusa-sl1s",
        "object": {"box": {"size_mm": [10, 20, 1]}},
        "orientation": {"rz": 90},
        "layer_um": 50,
    }
    if center is not None:
        job["position_mm"] = [center[1], 128 - center[0]]
    out = tmp_path / "dlpprep.sl1"
    run_cli("build", write_job(job), "--format", "sl1", "-o", out, "-q", check=True)
    return out


@needs_prusa
@pytest.mark.parametrize("center", [None, (40.0, 30.0)], ids=["centred", "off-centre"])
def test_sl1s_box_matches_prusaslicer(tmp_path, write_job, center):
    ini, stl, ref = tmp_path / "sl1s.ini", tmp_path / "box.stl", tmp_path / "ref.sl1"
    _sl1s_config(ini)
    _box_stl(stl, 10, 20, 1)
    cmd = ["prusa-slicer", "--export-sla", "--load", str(ini), "--output", str(ref), str(stl)]
    if center is not None:
        cmd[2:2] = ["--center", f"{center[0]},{center[1]}"]
    subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    ours = _dlpprep_box(tmp_path, write_job, center)
    with zipfile.ZipFile(ref) as zr, zipfile.ZipFile(ours) as zo:
        cr = parse_ini(zr.read("config.ini").decode())
        co = parse_ini(zo.read("config.ini").decode())
        assert set(co) == set(cr) == set(CONFIG_KEYS)
        assert co["numFast"] == cr["numFast"] == "20" and co["numSlow"] == "0"
        lr, lo = _layers(zr), _layers(zo)
        assert len(lr) == len(lo) == 20
        pr = parse_ini(zr.read("prusaslicer.ini").decode())
        po = parse_ini(zo.read("prusaslicer.ini").decode())
        assert set(po) <= set(pr)
        for k in (
            "display_width",
            "display_height",
            "display_pixels_x",
            "display_pixels_y",
            "display_orientation",
            "display_mirror_x",
            "display_mirror_y",
            "printer_technology",
            "printer_model",
        ):
            assert (
                float(po[k]) == float(pr[k])
                if k.startswith("display_w") or k.startswith("display_h")
                else po[k] == pr[k]
            ), k
        for k in (0, 10, 19):
            mode_r, size_r, box_r = _footprint(zr.read(lr[k]))
            mode_o, size_o, box_o = _footprint(zo.read(lo[k]))
            assert mode_o == mode_r == "L"
            assert size_o == size_r == (1620, 2560)
            assert max(abs(a - b) for a, b in zip(box_o, box_r, strict=True)) <= 1, (box_o, box_r)


def test_sl1_layout_and_reader(tmp_path, write_job, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    out = _dlpprep_box(tmp_path, write_job)
    with zipfile.ZipFile(out) as z:
        names = z.namelist()
        cfg = parse_ini(z.read("config.ini").decode())
        assert not z.read("config.ini").startswith(b"[")
        assert list(cfg) == sorted(cfg)
        assert cfg["fileCreationTimestamp"] == "2023-11-14 at 22:13:20 UTC"
        assert cfg["jobDir"] == "box" and "box00000.png" in names and "box00019.png" in names
        for t in ("thumbnail/thumbnail400x400.png", "thumbnail/thumbnail800x480.png"):
            im = Image.open(io.BytesIO(z.read(t)))
            assert im.size == tuple(int(v) for v in t[19:-4].split("x"))
    again = tmp_path / "again.sl1"
    out.rename(again)
    _dlpprep_box(tmp_path, write_job)
    assert again.read_bytes() == out.read_bytes()  # reproducible with SOURCE_DATE_EPOCH
    a = open_archive(out)
    assert a.format == "sl1" and a.layer_count == 20 and a.resolution_px == (1620, 2560)
    assert a.pixel_pitch_um == pytest.approx((50.0, 50.0))
    # the current firmware (the SL1S profile's): layer 1 at 25 s, a straight line to 2 s that
    # reaches it on layer numFade = 10, each step truncated to whole ms
    step = (25000 - 2000) / 9
    want = [25.0] + [int(25000 - k * step) / 1000 for k in range(1, 9)] + [2.0] * 11
    assert a.layer_exposure_s == want
    assert a.bottom_layer_count == 1


FIRMWARE_TEXT_KEYS = {  # sla-fw slafw/configs/project.py: the TextValue keys of ProjectConfig
    "jobDir",
    "action",
    "fileCreationTimestamp",
    "printProfile",
    "materialName",
    "printerProfile",
    "printerModel",
    "printerVariant",
    "prusaSlicerVersion",
}


def firmware_reads(config_ini: str, names: list[str]) -> tuple[dict, list[str]]:
    """config.ini and the layer list as the SL1 firmware gets them, its rules restated from
    sla-fw (configs/ini.py ``_normalize_text``, project.py ``_check_filenames``): per
    ``name = value`` line, a text value not already in double quotes is wrapped in them;
    the result is parsed as TOML; layers are the ``.png`` entries whose name without the
    extension starts with jobDir, sorted."""
    import tomllib

    lines = []
    for raw in config_ini.replace("\r\n", "\n").split("\n"):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        m = re.match(r"(?P<name>\w+) *= *(?P<value>.+)", line)
        if not m:
            continue
        name, value = m["name"].strip(), m["value"].strip()
        if name in FIRMWARE_TEXT_KEYS and not re.fullmatch(r'".*"', value):
            value = f'"{value}"'
        lines.append(f"{name} = {value}")
    cfg = tomllib.loads("\n".join(lines))
    job = cfg["jobDir"]
    layers = sorted(
        n for n in names if n.lower().endswith(".png") and n.rsplit(".", 1)[0].startswith(job)
    )
    return cfg, layers


@pytest.mark.parametrize(
    "name",
    ['bone "A" \\ 1:1', "thumb", "C:\\scaffolds\\femur", "éponge poreuse 1:1 ✓", " padded "],
)
def test_firmware_reads_names_exactly(tmp_path, write_job, name):
    """An SL1S job named with quotes, backslashes, colons, unicode or edge spaces: the firmware's
    quoting + TOML parse gives the name back, its layer rule finds exactly the layers (the
    thumbnails never start with jobDir), and dlpprep's reader agrees. Default name .sl1s."""
    job = {
        "name": name,
        "printer": "prusa-sl1s",
        "printer_overrides": {"projector": {"resolution_px": [200, 160]}},
        "object": {"box": {"size_mm": [4, 4, 0.3]}},
        "layer_um": 50,
    }
    r = run_cli("build", write_job(job), "-q", "--no-check", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    (out,) = [p for p in tmp_path.iterdir() if p.suffix != ".yaml"]
    assert out.suffix == ".sl1s"
    with zipfile.ZipFile(out) as z:
        cfg, layers = firmware_reads(z.read("config.ini").decode("utf-8"), z.namelist())
    assert cfg["printProfile"] == name
    assert len(layers) == 6 == int(cfg["numFast"]) + int(cfg["numSlow"])
    assert all(not n.startswith("thumbnail") for n in layers)
    a = open_archive(out)
    assert a.layer_count == 6 and a.header["printProfile"] == name and not a.notes


def test_sl1s_output_named_sl1_is_warned(tmp_path, write_job):
    job = {
        "name": "box",
        "printer": "prusa-sl1s",
        "printer_overrides": {"projector": {"resolution_px": [200, 160]}},
        "object": {"box": {"size_mm": [4, 4, 0.1]}},
    }
    r = run_cli("build", write_job(job), "-o", tmp_path / "box.sl1", "-q", "--no-check")
    assert r.returncode == 0
    assert "ending in .sl1s" in r.stderr and "output.path" in r.stderr


@pytest.mark.parametrize("fade", [2, 5, 10])
def test_fade_schedules_by_firmware(fade):
    """Plan = estimate = reader for each firmware generation, against the rules written out."""
    from dlpprep.exposure import ExposurePlan

    new = ExposurePlan(2.0, 1, 25.0, fade, "prusa-sl1")
    assert new.time_s(0) == 25.0 and new.time_s(fade - 1) == 2.0 and new.time_s(fade) == 2.0
    if fade > 2:
        assert new.time_s(1) == int(25000 - (23000 / (fade - 1))) / 1000
    old = ExposurePlan(2.0, 3, 25.0, fade, "prusa-sl1-2022")
    loss = 23000 // (fade + 1)
    assert [old.time_s(k) for k in range(3)] == [25.0] * 3
    assert old.time_s(3) == (25000 - loss) / 1000 and old.time_s(fade + 3) == 2.0
    assert sl1_exposures(fade + 5, 25.0, 2.0, fade, "prusa-sl1") == [
        new.time_s(k) for k in range(fade + 5)
    ]


def test_sl1s_pad_gets_the_fade_and_says_so(tmp_path, write_job):
    """On the current firmware only layer 1 is a burn-in layer: a 0.5 mm pad (10 layers) is not
    claimed as burn-in; the warning names the key, the estimate follows the firmware."""
    import json

    job = {
        "name": "pad",
        "printer": "prusa-sl1s",
        "printer_overrides": {"projector": {"resolution_px": [200, 160]}},
        "object": {"box": {"size_mm": [3, 3, 0.5]}},
        "base": {"thickness_mm": 0.5, "margin_mm": 0.5},
        "output": {"path": "pad.sl1s", "format": "sl1"},
    }
    r = run_cli("build", write_job(job), "-q", "--no-check", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    text = " ".join(r.stderr.split())
    assert "exposes only the first 1 layer(s)" in text and "base.thickness_mm" in text
    with zipfile.ZipFile(tmp_path / "pad.sl1s") as z:
        info = json.loads(z.read("dlpprep.json"))
    assert info["exposure"]["schedule"] == "prusa-sl1"
    assert info["exposure"]["burn_in_layers"] == 1
    assert [x["exposure_s"] for x in info["layers"][:2]] == [25.0, int(25000 - 23000 / 9) / 1000]


def _entry_bytes(info: zipfile.ZipInfo) -> int:
    """One central directory entry's size: 46 B and its name, extra field and comment."""
    return 46 + len(info.filename.encode()) + len(info.extra) + len(info.comment)


def _directory_bytes(path: Path) -> int:
    """A zip's central directory size as zipfile's own entries add up."""
    with zipfile.ZipFile(path) as z:
        return sum(_entry_bytes(i) for i in z.infolist())


def test_the_zip_directory_limit_holds_the_longest_named_largest_job(tmp_path, write_job):
    """The zip directory's size as the end record gives it (zip64's when there is one) is what
    zipfile's entries add up to, for a dlpprep SL1 and a zip64 zip of 70 000 entries; an SL1
    of the longest job name (its layer prefix cut to 64 characters) scaled to MAX_LAYERS
    layers, each with a zip64 extra of 28 B, stays under MAX_CENTRAL_DIRECTORY_BYTES; past the
    limit, opening is refused before zipfile reads the directory."""
    from dlpprep.errors import ArchiveError
    from dlpprep.export import reading

    job = {
        "name": "n" * 200,
        "printer": "prusa-sl1s",
        "printer_overrides": {"projector": {"resolution_px": [200, 160]}},
        "object": {"box": {"size_mm": [4, 4, 0.3]}},
        "layer_um": 50,
    }
    run_cli("build", write_job(job), "-q", "--no-check", "-o", tmp_path / "long.sl1s", check=True)
    sl1 = tmp_path / "long.sl1s"
    z64 = tmp_path / "z64.zip"
    with zipfile.ZipFile(z64, "w") as z:
        for i in range(70_000):  # past 65 535 entries: the end record defers to zip64's
            z.writestr(str(i), b"")
    for p in (sl1, z64):
        assert reading.central_directory_bytes(p) == _directory_bytes(p), p.name
    with zipfile.ZipFile(sl1) as z:
        layers = [i for i in z.infolist() if re.fullmatch(r"n{64}\d{5}\.png", i.filename)]
        each = max(_entry_bytes(i) for i in layers) + 28
    assert len(layers) == 6
    fixed = _directory_bytes(sl1) - sum(_entry_bytes(i) for i in layers)
    assert fixed + each * reading.MAX_LAYERS <= reading.MAX_CENTRAL_DIRECTORY_BYTES
    limit = _directory_bytes(z64) - 1
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(reading, "MAX_CENTRAL_DIRECTORY_BYTES", limit)
        with pytest.raises(
            ArchiveError, match=f"z64.zip: its zip directory is {limit + 1:,} bytes"
        ):
            reading.open_zip(z64)
        mp.setattr(reading, "MAX_CENTRAL_DIRECTORY_BYTES", limit + 1)
        with reading.open_zip(z64) as z:
            assert len(z.namelist()) == 70_000
