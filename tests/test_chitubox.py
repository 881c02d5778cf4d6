"""ChiTuBox zip as UVtools reads it (UVtools.Core ChituboxZipFile.DecodeInternally, restated):
every line of run.gcode starting with ';' is split on ':' and its second piece taken as the
value of the key before it; ``antiAliasLevel`` is read (default 1); ``preview.png`` and
``preview_cropping.png`` are the two previews."""

from __future__ import annotations

import io
import json
import zipfile

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from dlpprep.errors import ArchiveError
from dlpprep.export import chitubox
from dlpprep.export.reading import (
    MAX_GCODE_LINES,
    MAX_JSON_BYTES,
    MAX_JSON_CONTAINERS,
    MAX_LAYERS,
    _chunk_lines,
    text_lines,
)
from dlpprep.inspect import open_archive
from dlpprep.sim.synthetic import job_gcode

from .conftest import REPO, run_cli, small_printer


def uvtools_header(gcode: str) -> dict[str, str]:
    """Header values as UVtools gets them: ``line.Split(':')[1].Trim()`` for ';' lines."""
    out: dict[str, str] = {}
    for line in gcode.splitlines():
        if not line or line[0] != ";":
            continue
        parts = line.split(":")
        if len(parts) < 2:
            continue
        out[parts[0].strip(" ;")] = parts[1].strip()
    return out


def _build(tmp_path, write_job, name, resin=None, antialias="none", supersample=4):
    job = {
        "name": name,
        "printer": "generic-dlp-1080p",
        "printer_overrides": small_printer(120, 100),
        "object": {"box": {"size_mm": [2, 2, 0.2]}},
        "slicing": {"antialias": antialias, "supersample": supersample},
        "output": {"path": "out.zip", "format": "zip"},
    }
    if resin:
        job["resin"] = resin
    r = run_cli("build", write_job(job), "-q", "--no-check", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    return tmp_path / "out.zip"


@pytest.mark.parametrize("name", ["ratio 1:1", "a:b:c", "crâne; 2:1 ✓"])
def test_header_values_survive_the_colon_split(tmp_path, write_job, name):
    out = _build(tmp_path, write_job, name, resin="ppf-def")
    with zipfile.ZipFile(out) as z:
        gcode = z.read("run.gcode").decode("ascii")
    ours = open_archive(out).header
    theirs = uvtools_header(gcode)
    for key, value in ours.items():
        assert ":" not in value, (key, value)
        assert theirs[key] == value, key  # UVtools reads every header value whole
    assert theirs["fileName"].startswith("ratio 1-1") or "-" in theirs["fileName"]
    assert theirs["resin"] == ours["resin"] and "PPF" in theirs["resin"]


@pytest.mark.parametrize(
    "antialias,supersample,level",
    [("none", 4, "1"), ("gradient", 4, "16"), ("supersample", 8, "8")],
)
def test_antialias_level_and_previews(tmp_path, write_job, antialias, supersample, level):
    out = _build(tmp_path, write_job, "aa", antialias=antialias, supersample=supersample)
    with zipfile.ZipFile(out) as z:
        head = uvtools_header(z.read("run.gcode").decode("ascii"))
        assert head["antiAliasLevel"] == level
        sizes = {n: Image.open(io.BytesIO(z.read(n))).size for n in z.namelist() if "preview" in n}
    assert sizes == {"preview.png": (954, 850), "preview_cropping.png": (168, 150)}
    assert open_archive(out).header["antiAliasLevel"] == level


def test_one_run_gcode_parser_for_inspect_and_printer():
    """inspect and the printer read run.gcode with the ChiTuBox module's parser: same images,
    light times and z; a file without ;LAYER_START sections has one layer per M6054 (inspect
    reads it, the printer refuses it)."""
    from dlpprep.export.chitubox import parse_run_gcode
    from dlpprep.printer.gcode import parse_gcode

    text = job_gcode(4, layer_mm=0.05, exposure_s=3.0, burn_in_layers=1, burn_in_s=9.0)
    g, job = parse_run_gcode(text), parse_gcode(text)
    assert g.sectioned and job.layers == g.layers
    assert [(la.image, la.exposure_s) for la in g.layers] == [
        ("1.png", 9.0),
        ("2.png", 3.0),
        ("3.png", 3.0),
        ("4.png", 3.0),
    ]
    assert [la.z for la in g.layers] == pytest.approx([0.05, 0.1, 0.15, 0.2])
    plain = "".join(
        f';currPos:{k * 0.1 + 0.1:.1f}\nM6054"{k + 1}.png"\nM106 S255\nG4 P{700 * (k + 1)}\n'
        "M106 S0\nG4 P500\n"
        for k in range(3)
    )
    g = parse_run_gcode(";layerHeight:0.1\n\nG28 Z0\n" + plain)
    assert not g.sectioned and g.start == ["G28 Z0"]
    assert [(la.image, la.exposure_s, la.z) for la in g.layers] == [
        ("1.png", 0.7, 0.1),
        ("2.png", 1.4, 0.2),
        ("3.png", pytest.approx(2.1), 0.3),
    ]
    with pytest.raises(ArchiveError, match="LAYER_START"):
        parse_gcode(plain)


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet="G1; \r\n", max_size=80), st.integers(1, 9))
def test_run_gcode_lines_break_where_the_printers_line_readers_break_them(text, chunk):
    """Lines end at \\n, \\r\\n or \\r (UVtools' StreamReader.ReadLine; Marlin's SD reader ends
    a line at either character): for text of these characters, exactly str.splitlines, at
    any chunk size; the count checked against the limit is the number of lines."""
    want = text.splitlines()
    assert list(_chunk_lines(text, "\r" in text, chunk)) == want
    assert list(text_lines(text, "run.gcode", limit=len(want))) == want
    if want:
        with pytest.raises(ArchiveError, match=f"has {len(want):,} lines, above the limit"):
            text_lines(text, "run.gcode", limit=len(want) - 1)


def test_run_gcode_past_its_line_or_layer_limit_is_refused(monkeypatch):
    """A run.gcode of more lines than MAX_GCODE_LINES is refused from its line count before a
    line is parsed (short lines would otherwise hold ~60 B each, parsed); one of more
    layers than MAX_LAYERS when the layer past the limit begins."""
    text = job_gcode(4, layer_mm=0.05, exposure_s=3.0, burn_in_layers=1, burn_in_s=9.0)
    n = len(text.splitlines())
    monkeypatch.setattr("dlpprep.export.reading.MAX_GCODE_LINES", n - 1)
    with pytest.raises(ArchiveError, match=f"run.gcode has {n:,} lines, above the limit"):
        chitubox.parse_run_gcode(text)
    monkeypatch.setattr("dlpprep.export.reading.MAX_GCODE_LINES", n)
    assert len(chitubox.parse_run_gcode(text).layers) == 4
    monkeypatch.setattr(chitubox, "MAX_LAYERS", 3)
    with pytest.raises(ArchiveError, match="run.gcode has more than 3 layers"):
        chitubox.parse_run_gcode(text)
    plain = "".join(f'M6054 "{k + 1}.png"\nM106 S255\nG4 P100\nM106 S0\n' for k in range(4))
    with pytest.raises(ArchiveError, match="run.gcode has more than 3 layers"):
        chitubox.parse_run_gcode(plain)  # layers begun by M6054 alone count the same


def test_the_largest_job_dlpprep_builds_reads_back_under_the_readers_limits(tmp_path, write_job):
    """dlpprep's own run.gcode at MAX_LAYERS layers stays under MAX_GCODE_LINES, and its
    dlpprep.json under MAX_JSON_BYTES and MAX_JSON_CONTAINERS (per layer measured on a
    built archive, what is not per layer added once)."""
    with zipfile.ZipFile(_build(tmp_path, write_job, "lines")) as z:
        lines = z.read("run.gcode").decode("ascii").splitlines()
        doc = z.read("dlpprep.json")
    starts = [i for i, line in enumerate(lines) if line.startswith(";LAYER_START")]
    per_layer = starts[1] - starts[0]
    fixed = len(lines) - per_layer * len(starts)
    assert len(starts) >= 2 and per_layer <= 12
    assert per_layer * MAX_LAYERS + fixed <= MAX_GCODE_LINES
    records = json.loads(doc)["layers"]
    assert len(records) == len(starts)
    one = max(len(json.dumps(r, indent=2)) + 2 for r in records)  # as written, or wider
    assert len(doc) + one * (MAX_LAYERS - len(records)) <= MAX_JSON_BYTES
    braces = doc.count(b"{") + doc.count(b"[")
    per = max(json.dumps(r).count("{") + json.dumps(r).count("[") for r in records)
    assert per * MAX_LAYERS + braces <= MAX_JSON_CONTAINERS


def test_header_weight_is_volume_times_the_resin_profiles_density(tmp_path, write_job):
    """The header's weight (g) is its volume (ml) times the job's resin density, read from
    the resin profile (1.45 g/ml here), not a fixed 1.1."""
    resin = (REPO / "profiles" / "resins" / "standard-grey.yaml").read_text(encoding="utf-8")
    (tmp_path / "dense.yaml").write_text(
        resin.replace("density_g_ml: 1.1", "density_g_ml: 1.45"), encoding="utf-8"
    )
    out = _build(tmp_path, write_job, "dense", resin="dense.yaml")
    header = uvtools_header(zipfile.ZipFile(out).read("run.gcode").decode("ascii"))
    ml = float(header["volume"])
    assert ml > 0 and float(header["weight"]) == pytest.approx(ml * 1.45, abs=1e-4)
