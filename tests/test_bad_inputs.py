"""Bad inputs: every one gets exit 2 and one line naming the field, and nothing is touched.

The table runs the CLI in-process (click's runner; fast), in a folder of sentinel files whose
names, sizes, modes and contents are compared before and after. A few cases also run through
``sys.executable -m dlpprep``; signals are sent to a real build subprocess half-way through.
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
import tracemalloc
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dlpprep.cli import cli
from dlpprep.errors import DlpprepError
from dlpprep.safety import SIGNATURE
from tests.conftest import REPO, flip_member_bytes, rezip, run_cli, small_printer

NAN, INF = float("nan"), float("inf")

BASE: dict = {
    "name": "bad",
    "printer": "generic-dlp-1080p",
    "printer_overrides": small_printer(100, 100),
    "object": {"box": {"size_mm": [3, 3, 1]}},
    "scaffold": {"pore_um": 700, "strut_um": 300},
    "layer_um": 100,
}


def J(*changes: tuple[str, object], drop: tuple[str, ...] = ()) -> dict:
    """BASE with dotted keys set (``("object.box.size_mm", [...])``; list items by index)."""
    job = copy.deepcopy(BASE)
    for key, value in changes:
        *parents, last = key.split(".")
        d = job
        for p in parents:
            d = d[int(p)] if isinstance(d, list) else d.setdefault(p, {})
        if isinstance(d, list):
            d[int(last)] = value
        else:
            d[last] = value
    for key in drop:
        job.pop(key)
    return job


def _png(w: int, h: int, raw: bytes) -> bytes:
    """An 8-bit grey PNG whose IHDR declares w × h over the given (deflated) row data."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(raw, 9))
        + chunk(b"IEND", b"")
    )


# ------------------------------------------------------------------------------ fixtures


@pytest.fixture(scope="module")
def archives(tmp_path_factory) -> dict[str, Path]:
    """A small ChiTuBox zip and SL1 written by dlpprep, to be damaged by the cases."""
    d = tmp_path_factory.mktemp("archives")
    job = d / "a.yaml"
    job.write_text(yaml.safe_dump(J(("layer_um", 200))), encoding="utf-8")
    out = {}
    for fmt in ("zip", "sl1"):
        run_cli("build", job, "-q", "--no-check", "-o", d / f"a.{fmt}", check=True)
        out[fmt] = d / f"a.{fmt}"
    return out


def header_edit(key: str, value: str) -> Callable[[str, bytes], bytes]:
    """Set ``;key:value`` in run.gcode (added if missing)."""

    def edit(name: str, data: bytes) -> bytes:
        if name != "run.gcode":
            return data
        lines = data.decode().splitlines()
        hit = [i for i, ln in enumerate(lines) if ln.startswith(f";{key}:")]
        if hit:
            lines[hit[0]] = f";{key}:{value}"
        else:
            lines.insert(0, f";{key}:{value}")
        return ("\n".join(lines) + "\n").encode()

    return edit


def ini_edit(key: str, value: str) -> Callable[[str, bytes], bytes]:
    def edit(name: str, data: bytes) -> bytes:
        if name != "config.ini":
            return data
        lines = [ln for ln in data.decode().splitlines() if not ln.startswith(f"{key} ")]
        return ("\n".join([*lines, f"{key} = {value}"]) + "\n").encode()

    return edit


def member_edit(member: str, new: bytes) -> Callable[[str, bytes], bytes]:
    return lambda name, data: new if name == member else data


def corrupt_crc(src: Path, dst: Path) -> Path:
    """Flip one byte inside the stored data of 1.png (its CRC no longer matches)."""
    with zipfile.ZipFile(src) as z:
        half = z.getinfo("1.png").compress_size // 2
    return flip_member_bytes(src, dst, "1.png", [half])


def snapshot(root: Path) -> dict[str, tuple]:
    """Every path under root (hidden ones too) with its mode, size and content hash."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            st_ = p.lstat()
            digest = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else ""
            out[str(p.relative_to(root))] = (st_.st_mode, st_.st_size if p.is_file() else 0, digest)
    return out


@pytest.fixture
def sandbox(tmp_path: Path, monkeypatch, archives):
    """A working folder of sentinel files; the signal handlers a CLI run installs are undone."""
    (tmp_path / "keep.txt").write_text("the user's notes\n")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "keep2.txt").write_text("more notes\n")
    with zipfile.ZipFile(tmp_path / "foreign.zip", "w") as z:
        z.writestr("thesis.tex", "\\documentclass{article}")
    (tmp_path / "notes.html").write_text("<p>mine</p>\n")
    (tmp_path / "scan.stl").write_bytes(b"\0" * 84)
    (tmp_path / "link.zip").symlink_to(tmp_path / "keep.txt")
    shutil.copy(archives["zip"], tmp_path / "a.zip")
    shutil.copy(archives["sl1"], tmp_path / "a.sl1")
    monkeypatch.chdir(tmp_path)
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    yield tmp_path
    for s, h in saved.items():
        signal.signal(s, h)


def run_inproc(*args: str) -> tuple[int, str]:
    """The CLI in this process: (exit code, stdout + stderr); a non-exit exception fails."""
    res = CliRunner().invoke(cli, [str(a) for a in args])
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        raise AssertionError(f"dlpprep {' '.join(args)} raised {res.exception!r}")
    return res.exit_code, res.stdout + res.stderr


def expect_one_line_error(code: int, text: str, fragments: tuple[str, ...], exit_code: int = 2):
    assert code == exit_code, text
    assert "Traceback" not in text, text
    errors = [ln for ln in text.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, text
    for f in fragments:
        assert f in errors[0], f"{f!r} not in {errors[0]!r}"


# ------------------------------------------------------------------------------ the table


@dataclass
class Case:
    name: str
    args: tuple[str, ...]
    fragments: tuple[str, ...]
    job: dict | str | bytes | None = None  # written to job.yaml
    setup: Callable[[Path], None] | None = None
    extra: dict = field(default_factory=dict)


B = ("build", "job.yaml", "-q", "--no-check", "-j", "1")
I_ = ("inspect", "-q", "--no-features")


def _arc(name: str, edit=None, crc: bool = False, src: str = "a.zip"):
    def setup(d: Path) -> None:
        if crc:
            corrupt_crc(d / src, d / name)
        else:
            rezip(d / src, d / name, edit)

    return setup


def _mkdir(name: str, files: tuple[str, ...] = ()):
    def setup(d: Path) -> None:
        (d / name).mkdir()
        for f in files:
            (d / name / f).write_text("x")

    return setup


def _write(name: str, data: bytes | str):
    def setup(d: Path) -> None:
        p = d / name
        p.write_bytes(data if isinstance(data, bytes) else data.encode())

    return setup


def _nan_stl(d: Path) -> None:
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    tri[1, 0] = np.nan
    body = struct.pack("<I", 1) + np.zeros(3, np.float32).tobytes() + tri.tobytes() + b"\0\0"
    (d / "nan.stl").write_bytes(b"\0" * 80 + body)


_ZIP_DUP = "name: a\nname: b\nprinter: generic-dlp-1080p\nobject: {box: {size_mm: [3, 3, 1]}}\n"
_ALIASES = "a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
    f"{c}: &{c} [{', '.join(['*' + p] * 10)}]\n" for p, c in zip("abcdef", "bcdefg", strict=True)
)
_HUGE_PNG = _png(20000, 20000, b"\0" * 4000)
_DEEP_OVERRIDES = {"printer_overrides": {"notes": None}}
_d = _DEEP_OVERRIDES["printer_overrides"]
for _ in range(40):
    _d["x"] = {}
    _d = _d["x"]

CASES = [
    # --- NaN, infinity and ranges in the job
    Case("layer-nan", B, ("layer_um", "finite"), J(("layer_um", NAN))),
    Case("layer-inf", B, ("layer_um", "finite"), J(("layer_um", INF))),
    Case("layer-tiny", B, ("layer_um", "greater than or equal to 1"), J(("layer_um", 0.0001))),
    Case("layer-negative", B, ("layer_um",), J(("layer_um", -50))),
    Case("layer-string", B, ("layer_um",), J(("layer_um", "fast"))),
    Case("box-nan", B, ("object.box.size_mm",), J(("object.box.size_mm", [NAN, 3, 1]))),
    Case("box-inf", B, ("object.box.size_mm",), J(("object.box.size_mm", [3, INF, 1]))),
    Case("box-huge", B, ("object.box.size_mm",), J(("object.box.size_mm", [3, 3, 1e9]))),
    Case(
        "sphere-inf",
        B,
        ("object.sphere.diameter_mm",),
        J(("object", {"sphere": {"diameter_mm": INF}})),
    ),
    Case(
        "cylinder-nan",
        B,
        ("object.cylinder",),
        J(("object", {"cylinder": {"diameter_mm": 2, "height_mm": NAN}})),
    ),
    Case("rotation-nan", B, ("orientation",), J(("orientation", {"rx": NAN}))),
    Case("rotation-inf", B, ("orientation.rz", "finite"), J(("orientation", {"rz": -INF}))),
    Case("rotation-huge", B, ("orientation.rx", "3600"), J(("orientation", {"rx": 1e4}))),
    Case("key-with-newline", B, ("object.'\\n'", "unknown key"), J(("object.\n", 1))),
    Case("position-nan", B, ("position_mm",), J(("position_mm", [NAN, 0]))),
    Case("position-inf", B, ("position_mm",), J(("position_mm", [0, INF]))),
    Case("origin-nan", B, ("scaffold.origin_mm",), J(("scaffold.origin_mm", [0, NAN, 0]))),
    Case("pore-nan", B, ("scaffold.pore_um",), J(("scaffold.pore_um", NAN))),
    Case(
        "pore-strut-1um",
        B,
        ("scaffold.strut_um", "under one pixel"),
        J(("scaffold", {"pore_um": 1, "strut_um": 1})),
    ),
    Case(
        "pore-sub-pixel",
        B,
        ("scaffold.pore_um", "under one pixel"),
        J(("scaffold", {"pore_um": 30, "strut_um": 60})),
    ),
    Case(
        "strut-sub-pixel",
        B,
        ("scaffold.strut_um", "under one pixel"),
        J(("scaffold", {"pore_um": 60, "strut_um": 30})),
    ),
    Case("pore-sub-micron", B, ("scaffold.pore_um",), J(("scaffold.pore_um", 0.001))),
    Case(
        "porosity-nan",
        B,
        ("scaffold.porosity",),
        J(("scaffold", {"pore_um": 700, "porosity": NAN})),
    ),
    Case(
        "porosity-above-1",
        B,
        ("scaffold.porosity",),
        J(("scaffold", {"pore_um": 700, "porosity": 1.5})),
    ),
    Case("exposure-nan", B, ("exposure.layer_s",), J(("exposure", {"layer_s": NAN}))),
    Case(
        "burn-in-inf",
        B,
        ("exposure.burn_in.s",),
        J(("exposure", {"burn_in": {"layers": 2, "s": INF}})),
    ),
    Case("exposure-negative", B, ("exposure.layer_s",), J(("exposure", {"layer_s": -1}))),
    Case("supports-nan", B, ("supports.spacing_mm",), J(("supports", {"spacing_mm": NAN}))),
    Case("base-inf", B, ("base.thickness_mm",), J(("base", {"thickness_mm": INF}))),
    Case(
        "copies-huge",
        B,
        ("parts.0.copies",),
        J(
            ("parts", [{"object": {"box": {"size_mm": [1, 1, 1]}}, "copies": 10**30}]),
            drop=("object", "scaffold"),
        ),
    ),
    Case("packing-negative", B, ("packing.gap_mm",), J(("packing", {"gap_mm": -1}))),
    Case("jobs-in-job-zero", B, ("slicing.jobs",), J(("slicing", {"jobs": 0}))),
    Case(
        "too-many-layers",
        B,
        ("layer_um", "layers is above"),
        J(
            ("layer_um", 1),
            ("object.box.size_mm", [3, 3, 250]),
            ("printer_overrides.build.max_height_mm", 300),
        ),
    ),
    Case(
        "too-many-parts",
        B,
        ("parts", "at most 1000"),
        J(
            ("parts", [{"object": {"box": {"size_mm": [1, 1, 1]}}, "copies": 600}] * 2),
            drop=("object", "scaffold"),
        ),
    ),
    # --- printer profile numbers (overrides) and the frame size
    Case(
        "pitch-nan",
        B,
        ("printer_overrides.projector.pixel_pitch_um",),
        J(("printer_overrides.projector.pixel_pitch_um", [NAN, 50])),
    ),
    Case(
        "pitch-inf",
        B,
        ("printer_overrides.projector.pixel_pitch_um",),
        J(("printer_overrides.projector.pixel_pitch_um", [50, INF])),
    ),
    Case(
        "resolution-zero",
        B,
        ("printer_overrides.projector.resolution_px",),
        J(("printer_overrides.projector.resolution_px", [0, 100])),
    ),
    Case(
        "resolution-huge",
        B,
        ("printer_overrides.projector.resolution_px",),
        J(("printer_overrides.projector.resolution_px", [10**6, 10**6])),
    ),
    Case(
        "frame-beyond-cap",
        B,
        ("printer_overrides.projector.resolution_px", "limit"),
        J(("printer_overrides.projector.resolution_px", [60000, 60000])),
    ),
    Case(
        "irradiance-inf",
        B,
        ("printer_overrides.light.irradiance_mw_dm2",),
        J(("printer_overrides.light", {"irradiance_mw_dm2": INF})),
    ),
    Case(
        "profile-exposure-nan",
        B,
        ("printer_overrides.exposure.layer_s",),
        J(("printer_overrides.exposure", {"layer_s": NAN})),
    ),
    Case(
        "layer-heights-nan",
        B,
        ("printer_overrides.build.layer_heights_um",),
        J(("printer_overrides.build.layer_heights_um", [NAN])),
    ),
    Case("overrides-deep", B, ("printer_overrides", "nested"), J(*_DEEP_OVERRIDES.items())),
    # --- the file itself
    Case("duplicate-key", B, ("job.yaml", "'name' is given twice"), _ZIP_DUP),
    Case(
        "duplicate-nested-key",
        B,
        ("'size_mm' is given twice",),
        "name: a\nprinter: generic-dlp-1080p\n"
        "object: {box: {size_mm: [3, 3, 1], size_mm: [1, 1, 1]}}\n",
    ),
    Case("not-utf8", B, ("job.yaml", "not UTF-8", "line 1"), b"name: caf\xe9\nprinter: x\n"),
    Case("deep-yaml", B, ("job.yaml", "nested"), "a: " + "[" * 3000 + "]" * 3000 + "\n"),
    Case("alias-bomb", B, ("job.yaml", "more than"), _ALIASES),
    Case("not-a-mapping", B, ("must be a mapping",), "- 1\n- 2\n"),
    Case("empty-file", B, ("must be a mapping",), ""),
    Case("job-is-folder", ("build", "jobdir", "-q"), ("jobdir",), None, _mkdir("jobdir")),
    Case("unknown-key", B, ("scafold", "did you mean"), J(("scafold", {}))),
    Case("name-control-chars", B, ("name", "control"), J(("name", "a\x07b"))),
    Case("name-empty", B, ("name",), J(("name", ""))),
    Case(
        "printer-is-folder", B, ("printer", "not a file"), J(("printer", "./pdir/")), _mkdir("pdir")
    ),
    Case("resin-is-folder", B, ("resin", "not a file"), J(("resin", "rdir/")), _mkdir("rdir")),
    Case(
        "resin-nan",
        B,
        ("resin profile", "penetration_depth_um"),
        J(("resin", "r.yaml")),
        _write(
            "r.yaml",
            "id: r\nname: r\nnominal: true\n"
            "penetration_depth_um: .nan\ncritical_energy_mj_cm2: 10\n",
        ),
    ),
    Case(
        "mesh-is-folder",
        B,
        ("object.mesh.path",),
        J(("object", {"mesh": {"path": "mdir"}})),
        _mkdir("mdir"),
    ),
    Case(
        "mesh-nan-vertices",
        B,
        ("object.mesh.path", "NaN"),
        J(("object", {"mesh": {"path": "nan.stl"}})),
        _nan_stl,
    ),
    # --- outputs that would destroy something
    Case(
        "png-into-user-folder",
        (*B, "-o", "sub", "--format", "png"),
        ("--output", "sub", "did not write"),
        J(),
    ),
    Case("png-into-cwd", (*B, "-o", ".", "--format", "png"), ("--output", "holds an input"), J()),
    Case(
        "png-job-output-folder",
        B,
        ("output.path", "did not write"),
        J(("output", {"path": "sub", "format": "png"})),
    ),
    Case(
        "output-is-job-file",
        ("build", "job.zip", "-q", "-o", "job.zip"),
        ("--output", "is an input"),
        None,
        _write("job.zip", yaml.safe_dump(J())),
    ),
    Case(
        "output-path-is-job-file",
        ("build", "job.zip", "-q"),
        ("output.path", "is an input"),
        None,
        _write("job.zip", yaml.safe_dump(J(("output", {"path": "job.zip"})))),
    ),
    Case(
        "png-onto-user-file",
        (*B, "-o", "keep.txt", "--format", "png"),
        ("--output", "not a folder"),
        J(),
    ),
    Case(
        "output-foreign-zip",
        (*B, "-o", "foreign.zip"),
        ("foreign.zip", "not written by dlpprep"),
        J(),
    ),
    Case("output-under-file", (*B, "-o", "keep.txt/x.zip"), ("--output", "which is a file"), J()),
    Case("output-unwritable", (*B, "-o", "/proc/dlpprep-x.zip"), ("--output", "cannot write"), J()),
    Case("output-symlink", (*B, "-o", "link.zip"), ("--output", "symbolic link"), J()),
    Case(
        "output-folder-for-zip",
        (*B, "-o", "sub.zip"),
        ("--output", "names a folder"),
        J(),
        _mkdir("sub.zip"),
    ),
    Case(
        "format-vs-extension",
        (*B, "-o", "x.zip", "--format", "sl1"),
        ("--output", "contradicts"),
        J(),
    ),
    Case(
        "job-format-vs-extension",
        B,
        ("output.path", "contradicts"),
        J(("output", {"path": "x.sl1", "format": "zip"})),
    ),
    Case("unknown-extension", (*B, "-o", "x.txt"), ("--output", "'.txt'"), J()),
    # --- command-line numbers
    Case("jobs-zero", (*B, "--jobs", "0"), ("--jobs",), J()),
    Case("antialias-bogus", (*B, "--antialias", "best"), ("--antialias",), J()),
    Case(
        "design-porosity-nan",
        ("design", "--pore-um", "700", "--porosity", "nan"),
        ("--porosity", "finite"),
    ),
    Case(
        "design-pore-inf",
        ("design", "--pore-um", "inf", "--strut-um", "300"),
        ("--pore-um", "finite"),
    ),
    Case(
        "measure-c-nan", ("measure", "--grid", "11", "--c-min", "nan", "-q"), ("--c-min", "finite")
    ),
    Case(
        "preview-voxel-nan",
        ("preview", "job.yaml", "-o", "p.stl", "--voxel-um", "nan"),
        ("--voxel-um",),
        J(),
    ),
    Case(
        "inspect-irradiance-nan", (*I_, "a.zip", "--irradiance", "nan"), ("--irradiance", "finite")
    ),
    # --- other commands' outputs
    Case("report-onto-archive", (*I_, "a.zip", "--report", "a.zip"), ("--report", "is an input")),
    Case(
        "preview-onto-archive", (*I_, "a.zip", "--preview", "a.zip"), ("--preview", "is an input")
    ),
    Case(
        "report-onto-user-file",
        (*I_, "a.zip", "--report", "notes.html"),
        ("--report", "not written by dlpprep"),
    ),
    Case(
        "report-same-as-preview",
        (*I_, "a.zip", "--report", "r.png", "--preview", "r.png"),
        ("--report", "--preview"),
    ),
    Case(
        "report-under-file",
        (*I_, "a.zip", "--report", "keep.txt/r.html"),
        ("--report", "which is a file"),
    ),
    Case(
        "mesh-preview-onto-user-file",
        ("preview", "job.yaml", "-o", "scan.stl", "-q"),
        ("--output", "not written by dlpprep"),
        J(),
    ),
    Case(
        "mesh-preview-onto-job",
        ("preview", "job.stl", "-o", "job.stl", "-q"),
        ("--output", "is an input"),
        None,
        _write("job.stl", yaml.safe_dump(J())),
    ),
    Case(
        "measure-plot-onto-user-file",
        ("measure", "--grid", "11", "--plot", "notes.html", "-q"),
        ("--plot", "not written by dlpprep"),
    ),
    # --- archives: damaged members, headers, frames
    Case("output-empty", (*B, "-o", ""), ("--output", "names a folder"), J()),
    Case("output-root", (*B, "-o", "/"), ("--output", "names a folder"), J()),
    Case("output-trailing-slash", (*B, "-o", "newdir/"), ("--output", "names a folder"), J()),
    Case(
        "output-hard-link-to-job",
        ("build", "job.zip", "-q", "-o", "h.zip"),
        ("--output", "is an input"),
        None,
        lambda d: (_write("job.zip", yaml.safe_dump(J()))(d), os.link(d / "job.zip", d / "h.zip")),
    ),
    Case("report-empty-path", (*I_, "a.zip", "--report", ""), ("--report",)),
    Case("not-a-zip", (*I_, "keep.txt"), ("keep.txt", "not a zip")),
    Case(
        "png-chunk-crc",
        (*I_, "p.zip"),
        ("2.png", "IDAT", "CRC"),
        None,
        _arc("p.zip", lambda n, d: d[:60] + bytes([d[60] ^ 0xFF]) + d[61:] if n == "2.png" else d),
    ),
    Case("archive-is-device", (*I_, "/dev/null"), ("/dev/null", "not a regular file")),
    Case("crc-corrupt", (*I_, "c.zip"), ("1.png", "damaged", "CRC"), None, _arc("c.zip", crc=True)),
    Case(
        "png-huge-frame",
        (*I_, "h.zip"),
        ("1.png", "20000 × 20000", "larger than"),
        None,
        _arc("h.zip", member_edit("1.png", _HUGE_PNG)),
    ),
    Case(
        "png-huge-frame-header",
        (*I_, "h2.zip"),
        ("1.png", "20000 × 20000"),
        None,
        _arc(
            "h2.zip",
            lambda n, d: header_edit("resolutionY", "20000")(
                n, header_edit("resolutionX", "20000")(n, member_edit("1.png", _HUGE_PNG)(n, d))
            ),
        ),
    ),
    Case(
        "header-resolution-nan",
        (*I_, "r.zip"),
        ("resolutionX", "nan"),
        None,
        _arc("r.zip", header_edit("resolutionX", "nan")),
    ),
    Case(
        "header-resolution-zero",
        (*I_, "r.zip"),
        ("resolutionX",),
        None,
        _arc("r.zip", header_edit("resolutionX", "0")),
    ),
    Case(
        "header-resolution-text",
        (*I_, "r.zip"),
        ("resolutionY", "abc"),
        None,
        _arc("r.zip", header_edit("resolutionY", "abc")),
    ),
    Case(
        "header-layer-zero",
        (*I_, "l.zip"),
        ("layerHeight",),
        None,
        _arc("l.zip", header_edit("layerHeight", "0")),
    ),
    Case(
        "header-layer-negative",
        (*I_, "l.zip"),
        ("layerHeight", "-0.05"),
        None,
        _arc("l.zip", header_edit("layerHeight", "-0.05")),
    ),
    Case(
        "header-layer-inf",
        (*I_, "l.zip"),
        ("layerHeight", "inf"),
        None,
        _arc("l.zip", header_edit("layerHeight", "inf")),
    ),
    Case(
        "header-total-inf",
        (*I_, "t.zip"),
        ("totalLayer", "inf"),
        None,
        _arc("t.zip", header_edit("totalLayer", "inf")),
    ),
    Case(
        "header-bottom-nan",
        (*I_, "b.zip"),
        ("bottomLayerCount", "nan"),
        None,
        _arc("b.zip", header_edit("bottomLayerCount", "nan")),
    ),
    Case(
        "header-machine-zero",
        (*I_, "m.zip"),
        ("machineX",),
        None,
        _arc("m.zip", header_edit("machineX", "0")),
    ),
    Case(
        "header-machine-inf",
        (*I_, "m.zip"),
        ("machineY", "inf"),
        None,
        _arc("m.zip", header_edit("machineY", "inf")),
    ),
    Case(
        "header-exposure-nan",
        (*I_, "e.zip"),
        ("normalExposureTime",),
        None,
        _arc("e.zip", header_edit("normalExposureTime", "nan")),
    ),
    Case(
        "sl1-numfade-inf",
        (*I_, "f.sl1"),
        ("numFade", "inf"),
        None,
        _arc("f.sl1", ini_edit("numFade", "inf"), src="a.sl1"),
    ),
    Case(
        "sl1-layer-zero",
        (*I_, "z.sl1"),
        ("layerHeight",),
        None,
        _arc("z.sl1", ini_edit("layerHeight", "0"), src="a.sl1"),
    ),
    Case(
        "sl1-exposure-nan",
        (*I_, "x.sl1"),
        ("expTime", "nan"),
        None,
        _arc("x.sl1", ini_edit("expTime", "nan"), src="a.sl1"),
    ),
]


def _prepare(d: Path, case: Case) -> None:
    if isinstance(case.job, dict):
        (d / "job.yaml").write_text(yaml.safe_dump(case.job, sort_keys=False), encoding="utf-8")
    elif isinstance(case.job, str):
        (d / "job.yaml").write_text(case.job, encoding="utf-8")
    elif isinstance(case.job, bytes):
        (d / "job.yaml").write_bytes(case.job)
    if case.setup:
        case.setup(d)


def test_table_has_enough_named_cases():
    assert len(CASES) >= 60
    assert len({c.name for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input(sandbox: Path, case: Case):
    _prepare(sandbox, case)
    before = snapshot(sandbox)
    code, text = run_inproc(*case.args)
    expect_one_line_error(code, text, case.fragments)
    assert snapshot(sandbox) == before, "the command created, changed or removed a file"


@pytest.mark.parametrize("name", ["png-into-cwd", "output-is-job-file", "not-utf8", "crc-corrupt"])
def test_bad_input_through_the_real_cli(sandbox: Path, name: str):
    case = next(c for c in CASES if c.name == name)
    _prepare(sandbox, case)
    before = snapshot(sandbox)
    proc = run_cli(*case.args, cwd=sandbox)
    expect_one_line_error(proc.returncode, proc.stdout + proc.stderr, case.fragments)
    assert snapshot(sandbox) == before


# ------------------------------------------------------------------------------ outputs


def test_name_with_path_separators_stays_in_the_working_folder(sandbox: Path):
    job = sandbox / "sub" / "j.yaml"
    job.write_text(yaml.safe_dump(J(("name", "../../x"), ("layer_um", 250))))
    code, text = run_inproc("build", job, "-q", "--no-check")
    assert code == 0, text
    made = [p for p in sandbox.iterdir() if p.name.endswith(".zip") and "x" in p.name]
    assert [p.name for p in made] == ["____x.zip"]
    assert (
        not (sandbox.parent / "x.zip").exists() and not (sandbox.parent.parent / "x.zip").exists()
    )


def test_png_folder_replaced_only_while_it_holds_only_dlpprep_files(sandbox: Path):
    (sandbox / "job.yaml").write_text(yaml.safe_dump(J(("layer_um", 250))))
    for _ in range(2):  # a folder dlpprep wrote is replaced
        code, text = run_inproc(*B, "-o", "out", "--format", "png")
        assert code == 0, text
    names = sorted(p.name for p in (sandbox / "out").iterdir())
    assert ".dlpprep-folder" in names and "run.gcode" in names
    assert not [p for p in sandbox.iterdir() if p.name.startswith(".out")]  # no leftovers
    (sandbox / "out" / "my-notes.txt").write_text("mine")  # a user's file makes it theirs
    before = snapshot(sandbox)
    code, text = run_inproc(*B, "-o", "out", "--format", "png")
    expect_one_line_error(code, text, ("--output", "did not write"))
    assert snapshot(sandbox) == before


def test_own_archive_is_replaced_and_extension_derived(sandbox: Path):
    (sandbox / "job.yaml").write_text(yaml.safe_dump(J(("layer_um", 250))))
    for _ in range(2):
        code, text = run_inproc(*B, "-o", "part")
        assert code == 0, text
    assert zipfile.ZipFile(sandbox / "part.zip").testzip() is None
    code, text = run_inproc("inspect", "part.zip", "-q", "--report", "r.html", "--preview", "r.png")
    assert code == 0, text
    for f in ("r.html", "r.png"):  # signed, so a second run may replace them
        assert SIGNATURE in (sandbox / f).read_bytes()
    code, text = run_inproc("inspect", "part.zip", "-q", "--report", "r.html", "--preview", "r.png")
    assert code == 0, text
    from PIL import Image

    with Image.open(sandbox / "r.png") as im:  # the signed PNG is still a valid PNG
        im.load()
        assert im.info.get("Comment") == SIGNATURE.decode()


# ------------------------------------------------------------------------------ readers


def test_inflate_is_bounded_by_the_declared_frame():
    """A 1000 × 1000 PNG whose stream inflates to 200 MB is refused within a few frames of
    memory; the same frame honestly encoded decodes."""
    from dlpprep.inspect.readers import decode_layer

    bomb = _png(1000, 1000, b"\0" * 200_000_000)
    assert len(bomb) < 300_000
    tracemalloc.start()
    try:
        with pytest.raises(
            DlpprepError, match="bomb.png: the image data inflates beyond its declared 1000 × 1000"
        ):
            decode_layer(bomb, "bomb.png", (1000, 1000))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 10 * 1000 * 1001, peak  # a few frames, not 200 MB
    img = decode_layer(_png(1000, 1000, b"\0" * 1000 * 1001), "ok.png", (1000, 1000))
    assert img.shape == (1000, 1000) and not img.any()


@pytest.mark.parametrize(
    "doc",
    [b"[" * 200_000, b'{"a": [' + b"{}," * 900_000 + b"{}]}", b"{" + b" " * (64 << 20) + b"}"],
    ids=["nested-200k-deep", "900k-objects", "over-64-MiB"],
)
def test_unreadable_or_oversized_dlpprep_json_is_ignored_as_a_record(archives, tmp_path, doc):
    """dlpprep.json is a record, never trusted for geometry: one nested past the parser's
    depth, of more arrays and objects than MAX_JSON_CONTAINERS or over MAX_JSON_BYTES is
    ignored before it is parsed (not held as millions of objects): inspect reads the
    archive from run.gcode and its layers, print falls back to the generic profile and
    reaches the port (which does not exist here: exit 1, its own error line)."""
    from dlpprep.export.reading import (
        MAX_JSON_BYTES,
        MAX_JSON_CONTAINERS,
        dlpprep_doc,
        read_member,
    )
    from dlpprep.inspect import open_archive

    past = [len(doc) > MAX_JSON_BYTES, doc.count(b"{") > MAX_JSON_CONTAINERS, doc[:2] == b"[["]
    assert sum(past) == 1  # each case past one limit: size, count, or the parser's depth
    bad = rezip(archives["zip"], tmp_path / "j.zip", member_edit("dlpprep.json", doc))
    with zipfile.ZipFile(bad) as z:
        assert dlpprep_doc(set(z.namelist()), partial(read_member, z)) is None
    r = run_cli("inspect", "-q", "--no-features", "--json", str(bad), cwd=tmp_path)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    want = open_archive(archives["zip"]).layer_count  # from run.gcode and the layer PNGs
    assert json.loads(r.stdout)["layer_count"] == want
    r = run_cli("print", str(bad), "--port", "/dev/does-not-exist", cwd=tmp_path)
    assert r.returncode == 1 and "cannot open printer port" in r.stderr, r.stderr


def test_frame_larger_than_header_refused_before_decoding():
    from dlpprep.inspect.readers import decode_layer

    with pytest.raises(DlpprepError, match="larger than"):
        decode_layer(_png(200, 100, b"\0" * 201 * 100), "x.png", (100, 100))


# ------------------------------------------------------------------------------ signals

_SLOW_JOB = {
    "name": "slow",
    "printer": "generic-dlp-1080p",
    "object": {"box": {"size_mm": [30, 30, 20]}},
    "scaffold": {"pore_um": 700, "strut_um": 300},
    "layer_um": 25,
    "slicing": {"antialias": "gradient"},
}


def _procs_with(marker: str) -> list[int]:
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if marker in (d / "cmdline").read_bytes().decode(errors="replace"):
                    pids.append(int(d.name))
            except OSError:
                continue
    return pids


@pytest.mark.parametrize(
    "sig, code, jobs, fmt",
    [
        (signal.SIGTERM, 143, 2, "zip"),
        (signal.SIGINT, 130, 2, "zip"),
        (signal.SIGHUP, 129, 1, "zip"),
        (signal.SIGTERM, 143, 2, "png"),
    ],
)
def test_signal_mid_build_removes_temporaries(tmp_path: Path, sig, code, jobs, fmt):
    job = tmp_path / "slow.yaml"
    job.write_text(yaml.safe_dump(_SLOW_JOB))
    (tmp_path / "keep.txt").write_text("mine")
    out = tmp_path / ("slow.zip" if fmt == "zip" else "slow")
    proc = subprocess.Popen(
        [sys.executable, "-m", "dlpprep", "build", str(job), "-q", "--no-check",
         "--jobs", str(jobs), "-o", str(out), "--format", fmt],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )  # fmt: skip
    deadline = time.monotonic() + 120
    mid_way = False
    while time.monotonic() < deadline and proc.poll() is None:
        partial = list(tmp_path.glob(f".{out.name}.*.partial"))  # not the writability probe
        if partial:  # layers are being written: wait for some of them
            p = partial[0]
            size = p.stat().st_size if p.is_file() else len(list(p.iterdir()))
            if size > (50_000 if fmt == "zip" else 5):
                mid_way = True
                break
        time.sleep(0.02)
    assert mid_way, "the build did not get under way"
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == code, stderr
    assert "Traceback" not in stderr + stdout
    assert stderr.strip().splitlines()[-1].startswith("interrupted by " + sig.name), stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt", "slow.yaml"], stderr
    time.sleep(0.2)
    assert _procs_with(str(job)) == [], "workers outlived the build"


# ------------------------------------------------------------------------------ fuzzers

_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**20), 10**20)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.sampled_from([0, 1, 3, 50, 100, 0.5, -1, 1e-9, 1e9, "45", "vertical", "zip", "png"])
    | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=8,
)
_KEYS = [
    "name", "layer_um", "orientation", "position_mm", "object", "object.box.size_mm",
    "object.sphere", "scaffold.pore_um", "scaffold.strut_um", "scaffold.porosity",
    "scaffold.origin_mm", "scaffold.type", "scaffold.grade", "exposure", "exposure.layer_s",
    "printer_overrides.projector.pixel_pitch_um", "printer_overrides.projector.resolution_px",
    "printer_overrides.build", "output", "output.path", "slicing", "base", "supports", "parts",
    "boundary", "resin", "printer",
]  # fmt: skip


_key = st.sampled_from(_KEYS) | st.text(min_size=1, max_size=6).filter(lambda k: "." not in k)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(_key, _values), min_size=1, max_size=4))
def test_fuzz_job_values_give_a_job_or_a_one_line_error(tmp_path_factory, changes):
    """Random values (NaN, inf, huge, wrong types, nesting) at job keys: resolved, or a
    DlpprepError of one line; never another exception."""
    from dlpprep.build import resolve
    from dlpprep.job import parse_job

    d = tmp_path_factory.mktemp("fuzz")
    try:
        job = J(*changes)
    except (TypeError, IndexError, ValueError, AttributeError, KeyError):
        return  # the change does not fit the base's shape
    try:
        spec, base = parse_job(job, d)
        resolve(spec, base, d / "out.zip")
    except DlpprepError as e:
        assert "\n" not in str(e)


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=200) | st.text(max_size=200).map(str.encode))
def test_fuzz_job_file_bytes(tmp_path_factory, raw):
    from dlpprep.job import load_job

    p = tmp_path_factory.mktemp("fuzzraw") / "j.yaml"
    p.write_bytes(raw)
    try:
        load_job(p)
    except DlpprepError as e:
        assert "\n" not in str(e)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    st.sampled_from(["resolutionX", "resolutionY", "layerHeight", "totalLayer", "machineX",
                     "machineY", "bottomLayerCount", "normalExposureTime", "machineZ"]),
    st.sampled_from(["nan", "inf", "-inf", "0", "-1", "1e308", "abc", "", "3.5", "99999999"])
    | st.text(max_size=6),
)  # fmt: skip
def test_fuzz_archive_header_values(archives, tmp_path_factory, key, value):
    from dlpprep.inspect.readers import open_archive

    if "\n" in value or "\r" in value:
        return
    dst = rezip(
        archives["zip"], tmp_path_factory.mktemp("fuzzarc") / "f.zip", header_edit(key, value)
    )
    try:
        arc = open_archive(dst)
        next(arc.iter_layers())
    except DlpprepError as e:
        assert "\n" not in str(e)


def test_header_fuzz_helper_really_edits(archives, tmp_path):
    """The fuzzer's edit reaches the reader (else the fuzzer could not fail)."""
    from dlpprep.inspect.readers import open_archive

    dst = rezip(archives["zip"], tmp_path / "f.zip", header_edit("layerHeight", "0.125"))
    assert open_archive(dst).layer_height_mm == 0.125
    with zipfile.ZipFile(dst) as z:
        assert b";layerHeight:0.125" in z.read("run.gcode")
    assert io.BytesIO is not None


def test_disk_full_mid_build_is_one_line_and_leaves_nothing(sandbox: Path, monkeypatch):
    """ENOSPC while writing layers: exit 2 naming output.path; the temporary and the folders
    made for the output are gone."""
    import errno

    from dlpprep.export.chitubox import ChituboxZipWriter

    real = ChituboxZipWriter.add_layer

    def add_layer(self, index, png):
        if index == 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, index, png)

    monkeypatch.setattr(ChituboxZipWriter, "add_layer", add_layer)
    (sandbox / "job.yaml").write_text(yaml.safe_dump(J()))
    before = snapshot(sandbox)
    code, text = run_inproc(*B, "-o", "new/deeper/x.zip")
    expect_one_line_error(code, text, ("output.path", "No space left on device"))
    assert snapshot(sandbox) == before


def test_writers_claim_their_output_too(sandbox: Path):
    """Library callers get the same guard as the CLI: a writer refuses a foreign file."""
    from dlpprep.export import WRITERS, ArchiveMeta
    from dlpprep.exposure import ExposurePlan
    from dlpprep.profiles import load_printer

    meta = ArchiveMeta("x", load_printer("generic-dlp-1080p"), 0.05, 1, ExposurePlan(8, 0, 8))
    before = snapshot(sandbox)
    for fmt, target in (("zip", "foreign.zip"), ("sl1", "keep.txt"), ("png", "sub")):
        with pytest.raises(DlpprepError, match="dlpprep did not write|not written by dlpprep"):
            WRITERS[fmt](sandbox / target, meta)
    assert snapshot(sandbox) == before


@pytest.mark.parametrize("value", ["soon", "-5", "1e9", "99999999999999999999"])
def test_malformed_source_date_epoch_is_an_error(sandbox: Path, monkeypatch, value):
    (sandbox / "job.yaml").write_text(yaml.safe_dump(J()))
    monkeypatch.setenv("SOURCE_DATE_EPOCH", value)
    before = snapshot(sandbox)
    code, text = run_inproc(*B, "-o", "x.zip")
    expect_one_line_error(code, text, ("SOURCE_DATE_EPOCH",))
    assert snapshot(sandbox) == before


def test_yaml_merge_keys_may_be_overridden_but_own_keys_not_repeated():
    from dlpprep.yamlfile import parse_yaml

    doc = parse_yaml("a: &a {x: 1, y: 2}\nb:\n  <<: *a\n  y: 3\n", "t")
    assert doc["b"] == {"x": 1, "y": 3}
    with pytest.raises(DlpprepError, match="'z' is given twice"):
        parse_yaml("b: {<<: {x: 1}, z: 1, z: 2}\n", "t")
