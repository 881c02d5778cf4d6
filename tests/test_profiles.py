"""Profiles: every bundled profile validates, sources are stated, overrides and user folders."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import yaml

from dlpprep.errors import ProfileError
from dlpprep.profiles import available, load_printer, load_resin

from .conftest import REPO, run_cli

REQUIRED_PRINTERS = {
    "envisiontec-perfactory-micro-advantage",
    "envisiontec-perfactory-p3-mini-multilens",
    "envisiontec-d4k",
    "prusa-sl1s",
    "generic-dlp-1080p",
}


def test_required_profiles_exist_and_validate():
    assert REQUIRED_PRINTERS <= set(available("printers"))
    assert {"ppf-def"} <= set(available("resins")) and len(available("resins")) >= 2
    for pid in available("printers"):
        p = load_printer(pid)
        for section in (p.projector, p.build, p.light, p.exposure, p.motion):
            assert section.source or section.nominal
    for rid in available("resins"):
        load_resin(rid)


def test_d4k_and_sl1s_geometry():
    d4k = load_printer("envisiontec-d4k")
    assert d4k.image_extent_mm == pytest.approx((140, 83))
    assert d4k.build.max_height_mm == 110
    sl1s = load_printer("prusa-sl1s")
    assert sl1s.resolution == (1620, 2560) and sl1s.projector.orientation == "portrait"


def test_section_without_source_or_nominal_is_rejected(tmp_path: Path):
    data = yaml.safe_load((REPO / "profiles/printers/generic-dlp-1080p.yaml").read_text())
    del data["light"]["nominal"]
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ProfileError, match="light.*source"):
        load_printer(str(path))


def test_retired_keys_load_and_other_unknown_keys_do_not(tmp_path: Path):
    """technology, light.wavelength_nm and serial.protocol left the schema (nothing read them):
    a profile still carrying them loads as before; a misspelt key is still refused."""
    data = yaml.safe_load((REPO / "profiles/printers/generic-dlp-1080p.yaml").read_text())
    plain = load_printer("generic-dlp-1080p")
    data["technology"] = "bottom-up-dlp"
    data["light"]["wavelength_nm"] = 405
    data["serial"] = {"protocol": "marlin", "nominal": True}
    path = tmp_path / "old.yaml"
    path.write_text(yaml.safe_dump(data))
    old = load_printer(str(path))
    assert old.model_dump(exclude={"id"}) == plain.model_dump(exclude={"id"})
    assert "wavelength_nm" not in old.model_dump()["light"]
    data["light"]["wavelenght_nm"] = 405
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ProfileError, match=r"light\.wavelenght_nm: unknown key"):
        load_printer(str(path))


def test_user_profile_folder_shadows_and_adds(tmp_path: Path, monkeypatch):
    (tmp_path / "printers").mkdir()
    data = yaml.safe_load((REPO / "profiles/printers/generic-dlp-1080p.yaml").read_text())
    data["model"] = "My lab printer"
    (tmp_path / "printers" / "lab-printer.yaml").write_text(yaml.safe_dump(data))
    monkeypatch.setenv("DLPPREP_PROFILES", str(tmp_path))
    assert load_printer("lab-printer").model == "My lab printer"


def test_overrides_merge_deeply():
    p = load_printer("generic-dlp-1080p", {"projector": {"pixel_pitch_um": [40, 40]}})
    assert p.projector.pixel_pitch_um == (40, 40) and p.projector.resolution_px == (1920, 1080)


def test_profiles_cli_list_and_show():
    out = run_cli("profiles", "list", check=True).stdout
    for pid in REQUIRED_PRINTERS:
        assert pid in out
    shown = yaml.safe_load(run_cli("profiles", "show", "envisiontec-d4k", check=True).stdout)
    assert shown["projector"]["resolution_px"] == [2800, 1660]
    assert yaml.safe_load(run_cli("profiles", "show", "ppf-def", check=True).stdout)["name"]
    bad = run_cli("profiles", "show", "nope")
    assert bad.returncode == 2 and "no printer profile" in bad.stderr


def test_wheel_ships_the_profiles(tmp_path: Path):
    """An installed (not editable) dlpprep must find profiles/: they are in the wheel."""
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(REPO)],
        check=True,
        capture_output=True,
    )
    wheel = next(tmp_path.glob("dlpprep-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    for pid in REQUIRED_PRINTERS:
        assert f"dlpprep/bundled_profiles/printers/{pid}.yaml" in names
    assert "dlpprep/bundled_profiles/resins/ppf-def.yaml" in names
