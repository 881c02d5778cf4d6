"""Build plate end to end: six 5 mm porous cubes at 45° on a shrunk P3 Mini (50 µm pixels)."""

import io
import zipfile

import numpy as np
import pytest
import yaml
from PIL import Image
from scipy import ndimage

from dlpprep.build import resolve
from dlpprep.job import parse_job
from dlpprep.plate import PlateSetup
from dlpprep.slicer import Slicer, SliceSetup

from .conftest import run_cli

SMALL = {"projector": {"resolution_px": [500, 400]}, "build": {"area_mm": [25, 20]}}


def _job(tmp_path, boundary="prune", supports=True, base=True, copies=6, name="six"):
    data = {
        "name": name,
        "printer": "envisiontec-perfactory-p3-mini-multilens",
        "printer_overrides": SMALL,
        "parts": [
            {
                "name": "cube",
                "object": {"box": {"size_mm": [5, 5, 5]}},
                "scaffold": {"pore_um": 1400, "strut_um": 400},
                "orientation": 45,
                "copies": copies,
            }
        ],
        "supports": {"enabled": supports},
        "boundary": boundary,
        "output": {"path": f"{name}.zip"},
    }
    if base:
        data["base"] = {"thickness_mm": 0.5, "margin_mm": 0.5}
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def _islands_from_archive(path):
    """Independent check: 8-connected components of layer k with no pixel on layer k−1."""
    with zipfile.ZipFile(path) as z:
        n = sum(1 for f in z.namelist() if f[:-4].isdigit())
        prev, found = None, []
        for k in range(n):
            m = np.asarray(Image.open(io.BytesIO(z.read(f"{k + 1}.png")))) > 127
            if prev is not None:
                lab, cnt = ndimage.label(m, structure=np.ones((3, 3)))
                hit = np.unique(lab[m & prev])
                sizes = np.bincount(lab.ravel(), minlength=cnt + 1)
                found += [(k, int(sizes[i])) for i in range(1, cnt + 1) if i not in hit]
            prev = m
    return found


def test_six_cubes_supports_pad_prune_have_no_islands(tmp_path):
    job = _job(tmp_path)
    r = run_cli("build", str(job), "-q", "-j", "2", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "islands: none" in r.stderr and "prune removed" in r.stderr
    found = _islands_from_archive(tmp_path / "six.zip")
    assert [f for f in found if f[1] >= 3] == []


def test_without_supports_keep_reports_classified_islands(tmp_path):
    job = _job(tmp_path, boundary="keep", supports=False, name="keep")
    r = run_cli("build", str(job), "-q", "-j", "2", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "boundary-stub:" in r.stderr and "starting on layers" in r.stderr
    spec, base = parse_job(yaml.safe_load(job.read_text()), tmp_path)
    plate = resolve(spec, base).setup
    plate.prepare()
    stubs = [i for i in plate.islands if i.kind == "boundary-stub"]
    assert stubs and len(stubs) % 6 == 0 or len(stubs) > 6
    # the archive sees the same islands the classifier counted
    found = _islands_from_archive(tmp_path / "keep.zip")
    assert len(found) == len(plate.islands)


def test_eight_copies_placed_inside_without_overlap_every_time(tmp_path):
    data = yaml.safe_load(_job(tmp_path, copies=8, base=False).read_text())
    data["printer_overrides"] = {
        "projector": {"resolution_px": [800, 500]},
        "build": {"area_mm": [40, 25]},
    }
    spec, base = parse_job(data, tmp_path)
    a = resolve(spec, base).setup
    b = resolve(spec, base).setup
    boxes = [(p.setup.placement.lo, p.setup.placement.hi) for p in a.parts]
    assert len(boxes) == 8
    again = [(p.setup.placement.lo, p.setup.placement.hi) for p in b.parts]
    assert all(
        np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1])
        for x, y in zip(boxes, again, strict=True)
    )
    for lo, hi in boxes:
        assert lo[0] >= 0 and lo[1] >= 0 and hi[0] <= 40 and hi[1] <= 25
    for i in range(8):
        for j in range(i + 1, 8):
            (li, hi_), (lj, hj) = boxes[i], boxes[j]
            assert (
                hi_[0] + 2 <= lj[0] + 1e-9
                or hj[0] + 2 <= li[0] + 1e-9
                or (hi_[1] + 2 <= lj[1] + 1e-9 or hj[1] + 2 <= li[1] + 1e-9)
            )


def test_plate_that_does_not_fit_names_the_parts(tmp_path):
    job = _job(tmp_path, copies=12, name="many")
    r = run_cli("build", str(job), cwd=tmp_path)
    assert r.returncode == 2
    assert "do not fit" in r.stderr and "cube #12" in r.stderr
    assert not (tmp_path / "many.zip").exists()


def test_a_single_object_job_is_a_bare_plate_of_one_part(tmp_path):
    spec, base = parse_job(
        {
            "name": "one",
            "printer": "envisiontec-perfactory-p3-mini-multilens",
            "object": {"box": {"size_mm": [2, 2, 2]}},
        },
        tmp_path,
    )
    plate = resolve(spec, base).setup
    assert isinstance(plate, PlateSetup) and plate.bare and len(plate.parts) == 1
    assert isinstance(plate.part, SliceSetup)
    assert isinstance(plate.slicer(), Slicer)  # rendered by the part's own slicer


@pytest.mark.parametrize(
    "extra,msg",
    [
        ({"object": {"box": {"size_mm": [1, 1, 1]}}}, "exactly one of object"),
        ({"orientation": 45}, "inside each part"),
        ({"supports": {"tip_diameter_mm": 1.0}}, "tip_diameter_mm"),
    ],
)
def test_bad_plate_jobs_are_clear_errors(tmp_path, extra, msg):
    data = yaml.safe_load(_job(tmp_path).read_text())
    data.update(extra)
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(data))
    r = run_cli("build", str(p), cwd=tmp_path)
    assert r.returncode == 2 and msg in r.stderr and "Traceback" not in r.stderr


def test_skin_closes_downward_walls(tmp_path):
    """Skin closes the downward-facing walls: far fewer stubs than keep (those left start at
    the vertical walls, which skin leaves open by design)."""
    counts = {}
    for mode in ("keep", "skin"):
        data = yaml.safe_load(_job(tmp_path, boundary=mode, copies=1, supports=False).read_text())
        spec, base = parse_job(data, tmp_path)
        plate = resolve(spec, base).setup
        plate.prepare()
        counts[mode] = len([i for i in plate.islands if i.kind == "boundary-stub"])
    assert counts["skin"] < counts["keep"] / 2


def test_strict_refusal_leaves_no_archive_and_keeps_the_previous_one(tmp_path):
    """--strict on a job with islands: exit 2, the warnings name the job keys that fix them,
    nothing of this run is left and a file already at the output path is untouched."""
    job = _job(tmp_path, boundary="keep", supports=False, copies=1, name="loose")
    r = run_cli("build", str(job), "-q", "-j", "2", cwd=tmp_path)  # an earlier dlpprep archive
    assert r.returncode == 0, r.stderr
    before = (tmp_path / "loose.zip").read_bytes()
    r = run_cli("build", str(job), "-q", "-j", "2", "--strict", cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert "'boundary: prune'" in r.stderr and "'supports: {enabled: true}'" in r.stderr
    assert (tmp_path / "loose.zip").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["loose.yaml", "loose.zip"]


def test_strict_success_writes_the_archive(tmp_path):
    data = {
        "name": "held",
        "printer": "envisiontec-perfactory-p3-mini-multilens",
        "printer_overrides": SMALL,
        "object": {"box": {"size_mm": [3, 3, 1]}},
        "output": {"path": "held.zip"},
    }
    job = tmp_path / "held.yaml"
    job.write_text(yaml.safe_dump(data))
    r = run_cli("build", str(job), "-q", "-j", "2", "--strict", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert zipfile.is_zipfile(tmp_path / "held.zip")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["held.yaml", "held.zip"]


def test_summary_layers_are_one_based_and_a_45_plate_says_45(tmp_path):
    """The summary's island layers are the archive's file numbers (1.png is layer 1)."""
    import re

    job = _job(tmp_path, boundary="keep", supports=False, copies=1, name="num")
    r = run_cli("build", str(job), "-q", "-j", "2", "--no-check", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    head = " ".join(r.stderr.split("→")[0].split())
    assert "at 45°" in head and "vertical" not in head
    found = _islands_from_archive(tmp_path / "num.zip")  # 0-based indices, any size
    first = re.search(r"starting on layers (\d+)", " ".join(r.stderr.split()))
    assert first and int(first.group(1)) == min(k for k, _ in found) + 1
    assert "fix: 'boundary: prune'" in r.stderr
