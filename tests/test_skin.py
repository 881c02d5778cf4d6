"""Solid skin: the streamed 3-D distance against a full 3-D distance transform, and in builds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy import ndimage

from dlpprep.build import resolve
from dlpprep.design.skin import SkinField
from dlpprep.job import parse_job
from dlpprep.slicer import Slicer

from .conftest import EXAMPLES, run_cli, small_printer

VERTEBRA = EXAMPLES / "data" / "vertebra-L2-verse004.stl"
SPACING = (0.05, 0.04, 0.05)  # dz, dy, dx: anisotropic on purpose


def _blobs(shape=(30, 44, 40), seed=1) -> np.ndarray:
    """A lumpy object with a cavity: union of random balls minus one."""
    rng = np.random.default_rng(seed)
    z, y, x = (np.arange(n)[:, None, None] for n in shape)
    z, y, x = np.broadcast_arrays(
        z * SPACING[0], y.reshape(1, -1, 1) * SPACING[1], x.reshape(1, 1, -1) * SPACING[2]
    )
    inside = np.zeros(shape, dtype=bool)
    for _ in range(6):
        c = rng.uniform([0.4, 0.4, 0.4], [1.1, 1.4, 1.6])
        r = rng.uniform(0.25, 0.5)
        inside |= (z - c[0]) ** 2 + (y - c[1]) ** 2 + (x - c[2]) ** 2 < r * r
    inside &= (z - 0.75) ** 2 + (y - 0.9) ** 2 + (x - 1.0) ** 2 > 0.12**2
    inside[:, :, :2] = False  # touch nothing at the window edge but the padding
    return inside


def _reference(inside: np.ndarray, faces=("top", "bottom", "sides")) -> np.ndarray:
    """3-D distance (mm) from each sample to the nearest outside sample of the chosen faces,
    by scipy's 3-D EDT on the padded stack (layers beyond the stack are outside)."""
    pad = np.pad(inside, 12)
    if len(faces) == 3:
        target = ~pad
    else:
        target = np.zeros_like(pad)
        out = ~pad
        if "top" in faces:
            target[1:] |= out[1:] & pad[:-1]
        if "bottom" in faces:
            target[:-1] |= out[:-1] & pad[1:]
        if "sides" in faces:
            target |= out & ndimage.binary_dilation(
                pad,
                structure=np.array(
                    [
                        [[0, 0, 0], [0, 0, 0], [0, 0, 0]],
                        [[0, 1, 0], [1, 1, 1], [0, 1, 0]],
                        [[0, 0, 0], [0, 0, 0], [0, 0, 0]],
                    ],
                    bool,
                ),
            )
    d = ndimage.distance_transform_edt(~target, sampling=SPACING)
    return d[12:-12, 12:-12, 12:-12]


@pytest.mark.parametrize(
    "faces", [("top", "bottom", "sides"), ("top", "bottom"), ("sides",), ("top",)]
)
def test_streamed_skin_equals_full_3d_distance_transform(faces):
    inside = _blobs()
    t = 0.2137
    skin = SkinField(lambda j: inside[j], len(inside), *SPACING, t, faces)
    limit = t + 0.5 * min(SPACING)
    want = inside & (_reference(inside, faces) <= limit)
    # visit layers out of order too: the cache must not depend on the order
    order = list(range(len(inside)))[::3] + list(range(len(inside)))[::-1]
    for k in order:
        got = skin.mask(k)
        got = np.zeros(inside.shape[1:], bool) if got is None else got
        assert np.array_equal(got, want[k]), k
    assert want.any() and (inside & ~want).any()


def _build_layers(tmp_path: Path, job: dict):
    spec, base = parse_job(job, tmp_path)
    setup = resolve(spec, base).setup.part
    s = Slicer(setup)
    solid = np.stack([s.window_mask(k) > 0 for k in range(setup.layer_count)])
    inside = np.stack(
        [s.object_inside(setup.layer_z(k), s.xs, s.ys) for k in range(setup.layer_count)]
    )
    return setup, solid, inside


def _vertebra(tmp_path: Path, scale=0.2) -> str:
    m = trimesh.load(VERTEBRA)
    m.apply_scale(scale)
    m.export(tmp_path / "v.stl")
    return "v.stl"


@pytest.mark.parametrize("obj", ["mesh", "sphere"])
def test_every_voxel_within_the_skin_depth_is_solid(tmp_path, obj):
    o = (
        {"mesh": {"path": _vertebra(tmp_path)}}
        if obj == "mesh"
        else {"sphere": {"diameter_mm": 12}}
    )
    job = {
        "name": "skin",
        "printer": "generic-dlp-1080p",
        "printer_overrides": small_printer(200, 180, 100.0),
        "object": o,
        "layer_um": 100,
        "scaffold": {"pore_um": 1400, "strut_um": 400, "skin_um": 300},
        "orientation": {"rx": 30, "ry": 0, "rz": 10},
    }
    setup, solid, inside = _build_layers(tmp_path, job)
    pitch = (setup.layer_mm, *setup.printer.pixel_pitch_mm[::-1])
    d = ndimage.distance_transform_edt(np.pad(inside, 6), sampling=pitch)[6:-6, 6:-6, 6:-6]
    shell = inside & (d <= 0.3)
    assert shell.sum() > 1000
    assert solid[shell].all(), f"{np.count_nonzero(~solid[shell])} skin voxels are void"
    assert not solid[~inside].any()
    deep = inside & (d > 0.3 + 0.4)  # the interior stays porous
    porosity = 1 - solid[deep].mean()
    assert porosity == pytest.approx(setup.design.porosity, abs=0.03)


def test_porosity_inside_the_object_without_skin_is_the_designs(tmp_path):
    job = {
        "name": "noskin",
        "printer": "generic-dlp-1080p",
        "printer_overrides": small_printer(200, 180, 100.0),
        "object": {"mesh": {"path": _vertebra(tmp_path)}},
        "layer_um": 100,
        "scaffold": {"pore_um": 1400, "strut_um": 400},
    }
    setup, solid, inside = _build_layers(tmp_path, job)
    porosity = 1 - solid.sum() / inside.sum()
    assert porosity == pytest.approx(setup.design.porosity, abs=0.01)


def test_skin_faces_top_bottom_leaves_the_sides_open(tmp_path):
    base = {
        "name": "lid",
        "printer": "generic-dlp-1080p",
        "printer_overrides": small_printer(100, 100, 100.0),
        "object": {"box": {"size_mm": [8, 8, 3]}},
        "layer_um": 100,
    }
    sc = {"pore_um": 1400, "strut_um": 400, "skin_um": 300}
    _, lid, inside = _build_layers(
        tmp_path, {**base, "scaffold": {**sc, "skin_faces": ["top", "bottom"]}}
    )
    _, full, _ = _build_layers(tmp_path, {**base, "scaffold": sc})
    _, none, _ = _build_layers(tmp_path, {**base, "scaffold": {"pore_um": 1400, "strut_um": 400}})
    n = len(inside)
    assert n == 30
    for k in (0, 1, 2, n - 3, n - 2, n - 1):  # 300 µm lid and floor: solid over the whole box
        assert np.array_equal(lid[k], inside[k]) and np.array_equal(full[k], inside[k])
    mid = slice(4, n - 4)
    ring = inside[mid] & ~ndimage.binary_erosion(
        inside[mid], iterations=3, structure=np.ones((1, 3, 3), bool)
    )
    assert full[mid][ring].all()  # the full skin closes the sides
    assert np.array_equal(lid[mid], none[mid])  # the lid skin leaves them as the lattice cut
    assert 1 - lid[mid][ring].mean() > 0.5


def test_skin_keys_in_the_job_file(tmp_path, write_job):
    job = {
        "name": "k",
        "printer": "generic-dlp-1080p",
        "printer_overrides": small_printer(60, 60, 100.0),
        "object": {"box": {"size_mm": [4, 4, 1]}},
        "layer_um": 100,
        "output": {"path": str(tmp_path / "k.zip")},
        "scaffold": {
            "pore_um": 1400,
            "strut_um": 400,
            "skin_um": 200,
            "skin_faces": ["top", "side"],
        },
    }
    proc = run_cli("build", write_job(job), "-q")
    assert proc.returncode == 2 and "skin_faces" in proc.stderr
    job["scaffold"]["skin_faces"] = ["top", "sides"]
    run_cli("build", write_job(job), "-q", check=True)
    assert (tmp_path / "k.zip").is_file()
