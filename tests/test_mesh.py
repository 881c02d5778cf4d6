"""Mesh objects: loading and repair, even-odd sections, volume, orientation, lattice frame."""

from __future__ import annotations

import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import shapely
import trimesh

from dlpprep.build import resolve
from dlpprep.design.lattices.gyroid import GYROID
from dlpprep.design.mesh import MeshShape, load_mesh_shape, scanline_fill
from dlpprep.errors import JobError
from dlpprep.job import parse_job
from dlpprep.slicer import Slicer

from .conftest import EXAMPLES, run_cli, small_printer

VERTEBRA = EXAMPLES / "data" / "vertebra-L2-verse004.stl"


def _job(tmp_path: Path, obj: dict, **kw) -> dict:
    job = {
        "name": "t",
        "printer": "generic-dlp-1080p",
        "printer_overrides": kw.pop("overrides", small_printer(240, 240, 50.0)),
        "object": obj,
        "layer_um": kw.pop("layer_um", 50),
        "output": {"path": str(tmp_path / "out.zip")},
    }
    job.update(kw)
    return job


def _setup(tmp_path: Path, job: dict):
    spec, base = parse_job(job, tmp_path)
    return resolve(spec, base).setup.part


def _layers(setup) -> np.ndarray:
    s = Slicer(setup)
    return np.stack([s.layer(k) for k in range(setup.layer_count)])


# ----------------------------------------------------------------------------- sections


def test_scanline_fill_square_with_hole_matches_pixel_centres():
    outer = [(0.2, 0.2), (3.8, 0.2), (3.8, 3.8), (0.2, 3.8)]
    inner = [(1.0, 1.0), (1.0, 2.9), (3.1, 2.9), (3.1, 1.0)]  # either orientation: even-odd
    seg = np.array(
        [[outer[i], outer[(i + 1) % 4]] for i in range(4)]
        + [[inner[i], inner[(i + 1) % 4]] for i in range(4)]
    )
    xs = ys = np.arange(0.05, 4.0, 0.1)
    got = scanline_fill(seg, xs, ys)
    x, y = np.meshgrid(xs, ys)
    want = (x >= 0.2) & (x < 3.8) & (y >= 0.2) & (y < 3.8)
    want &= ~((x >= 1.0) & (x < 3.1) & (y >= 1.0) & (y < 2.9))
    assert np.array_equal(got, want)


def test_vertebra_section_stays_within_one_pixel_of_trimesh_polygons():
    """No inside pixel lies more than one pixel outside trimesh's own section polygons, and the
    filled area matches the polygons' area."""
    shape = load_mesh_shape(SimpleNamespace(path=str(VERTEBRA), units="mm", scale=1.0), Path())
    from dlpprep.placement import orientation_matrix, place

    r = orientation_matrix({"rx": 30, "ry": 10, "rz": 20})
    lo, hi = shape.bounds(r)
    pl = place(lo, hi, r, (140, 100), 110)
    posed = trimesh.Trimesh(shape.vertices @ r.T + pl.translation, shape.faces, process=False)
    p = 0.1
    xs = (np.arange(int(pl.lo[0] / p) - 1, int(pl.hi[0] / p) + 2) + 0.5) * p
    ys = (np.arange(int(pl.lo[1] / p) - 1, int(pl.hi[1] / p) + 2) + 0.5) * p
    for z in np.linspace(0.5, pl.height_mm - 0.5, 7):
        inside = shape.layer_inside(pl, float(z), xs, ys)
        sec = posed.section(plane_origin=[0, 0, z], plane_normal=[0, 0, 1])
        planar, _ = sec.to_2D(to_2D=np.eye(4))
        polys = shapely.union_all(list(planar.polygons_full))
        rr, cc = np.nonzero(inside)
        near = shapely.contains_xy(polys.buffer(p * 1.0001), xs[cc], ys[rr])
        assert near.all(), f"z={z:.2f}: {np.count_nonzero(~near)} pixels outside"
        assert inside.sum() * p * p == pytest.approx(polys.area, rel=0.01)


def test_vertebra_volume_equals_mesh_volume_times_solid_fraction(tmp_path):
    """Coarse version of the vertebra build (200 µm pixels and layers, design scaled ×4 so it is
    resolved as at 50 µm): the solid volume is mesh volume × solid fraction within 2 %."""
    job = _job(
        tmp_path,
        {"mesh": {"path": str(VERTEBRA)}},
        overrides=small_printer(500, 450, 200.0),
        layer_um=200,
        scaffold={"pore_um": 2800, "strut_um": 800},
    )
    setup = _setup(tmp_path, job)
    s = Slicer(setup)
    solid = sum(np.count_nonzero(s.window_mask(k)) for k in range(setup.layer_count))
    vol = solid * 0.2**3
    want = setup.shape.volume_mm3 * (1 - setup.design.porosity)
    assert vol == pytest.approx(want, rel=0.02)
    assert setup.shape.volume_mm3 == pytest.approx(53618.4, rel=1e-4)


# ----------------------------------------------------------------------------- repair


def _small_vertebra(tmp_path: Path, faces_fn=None, name="v.stl") -> Path:
    m = trimesh.load(VERTEBRA)
    m.apply_scale(0.1)
    if faces_fn is not None:
        m = trimesh.Trimesh(m.vertices, faces_fn(m.faces.copy()), process=False)
    path = tmp_path / name
    m.export(path)
    return path


def test_flipped_and_inconsistent_normals_give_byte_identical_layers(tmp_path):
    """All normals flipped (the vertebra) and a random 30 % flipped (a torus: a hole and a
    nested-free shell) slice to the same bytes as the original."""
    rng = np.random.default_rng(3)
    sc = {"pore_um": 700, "strut_um": 200}
    torus = trimesh.creation.torus(3.0, 1.2, major_sections=48, minor_sections=24)
    torus.export(tmp_path / "torus.stl")
    f = torus.faces.copy()
    pick = rng.random(len(f)) < 0.3
    f[pick] = f[pick][:, ::-1]
    trimesh.Trimesh(torus.vertices, f, process=False).export(tmp_path / "torus_mixed.stl")
    _small_vertebra(tmp_path, None, "ok.stl")
    _small_vertebra(tmp_path, lambda f: f[:, ::-1], "flipped.stl")
    orient = {"rx": 20, "ry": 0, "rz": 15}
    for a, b in (("ok.stl", "flipped.stl"), ("torus.stl", "torus_mixed.stl")):
        la, lb = (
            _layers(
                _setup(
                    tmp_path,
                    _job(tmp_path, {"mesh": {"path": name}}, scaffold=sc, orientation=orient),
                )
            )
            for name in (a, b)
        )
        assert la.any()
        assert np.array_equal(la, lb), (a, b)


def test_flipped_mesh_cli_archives_have_identical_layer_pngs(tmp_path, write_job):
    ok = _small_vertebra(tmp_path, None, "ok.stl")
    flipped = _small_vertebra(tmp_path, lambda f: f[:, ::-1], "flipped.stl")
    names = []
    for path in (ok, flipped):
        job = _job(
            tmp_path, {"mesh": {"path": path.name}}, scaffold={"pore_um": 700, "strut_um": 200}
        )
        job["output"] = {"path": f"{path.stem}.zip"}
        run_cli("build", write_job(job, path.stem), "-q", check=True)
        names.append(tmp_path / f"{path.stem}.zip")
    with zipfile.ZipFile(names[0]) as a, zipfile.ZipFile(names[1]) as b:
        pngs = [n for n in a.namelist() if n[0].isdigit()]
        assert len(pngs) == 98
        assert all(a.read(n) == b.read(n) for n in pngs)


def test_small_hole_is_filled_and_large_hole_is_an_error_naming_open_edges(tmp_path):
    box = trimesh.creation.box((4, 4, 4))
    holed = trimesh.Trimesh(box.vertices, box.faces[1:], process=False)  # one triangle missing
    holed.export(tmp_path / "one.stl")
    shape = load_mesh_shape(SimpleNamespace(path="one.stl", units="mm", scale=1.0), tmp_path)
    assert shape.volume_mm3 == pytest.approx(64.0)

    sphere = trimesh.creation.icosphere(3, radius=2.0)
    cap = sphere.vertices[sphere.faces].mean(axis=1)[:, 2] < 1.5  # remove a polar cap
    trimesh.Trimesh(sphere.vertices, sphere.faces[cap], process=False).export(tmp_path / "cap.stl")
    with pytest.raises(JobError, match=r"not closed: \d+ open edges"):
        load_mesh_shape(SimpleNamespace(path="cap.stl", units="mm", scale=1.0), tmp_path)


def test_missing_and_open_mesh_are_one_line_errors_exit_2(tmp_path, write_job):
    job = _job(tmp_path, {"mesh": {"path": "nope/bone.stl"}})
    proc = run_cli("build", write_job(job), "-q")
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "mesh file not found" in proc.stderr
    assert str(tmp_path / "nope" / "bone.stl") in proc.stderr
    assert not (tmp_path / "out.zip").exists()

    sphere = trimesh.creation.icosphere(2, radius=2.0)
    keep = sphere.vertices[sphere.faces].mean(axis=1)[:, 2] < 1.2
    trimesh.Trimesh(sphere.vertices, sphere.faces[keep], process=False).export(tmp_path / "o.stl")
    proc = run_cli("build", write_job(_job(tmp_path, {"mesh": {"path": "o.stl"}})), "-q")
    assert proc.returncode == 2 and "open edges" in proc.stderr and "Traceback" not in proc.stderr


def test_formats_and_units_load_the_same_part(tmp_path):
    m = trimesh.load(VERTEBRA)
    # 9.3 mm; a scale off the pixel grid (the CT mesh's stair steps at 0.1 would sit exactly
    # on pixel centres, where float32 (binary STL) and decimal (ASCII) rounding differ)
    m.apply_scale(0.1037)
    m.export(tmp_path / "v.stl")
    m.export(tmp_path / "v_ascii.stl", file_type="stl_ascii")
    m.export(tmp_path / "v.obj")
    m.export(tmp_path / "v.ply")
    cm = m.copy()
    cm.apply_scale(0.1)  # the same part, in cm
    cm.export(tmp_path / "v_cm.stl")
    half = m.copy()
    half.apply_scale(2.0)
    half.export(tmp_path / "v_x2.stl")
    ref = None
    for path, units, scale in [
        ("v.stl", "mm", 1.0),
        ("v_ascii.stl", "mm", 1.0),
        ("v.obj", "mm", 1.0),
        ("v.ply", "mm", 1.0),
        ("v_cm.stl", "cm", 1.0),
        ("v_x2.stl", "mm", 0.5),
    ]:
        job = _job(tmp_path, {"mesh": {"path": path, "units": units, "scale": scale}})
        layers = _layers(_setup(tmp_path, job))
        if ref is None:
            ref = layers
            continue
        diff = np.count_nonzero(layers != ref) / np.count_nonzero(ref)
        assert diff < 1e-3, path  # float rounding of scaled vertices only


# ----------------------------------------------------------------------------- orientation


def test_rx45_box_as_mesh_and_as_implicit_box_agree_within_half_a_percent(tmp_path):
    trimesh.creation.box((6, 4, 5)).export(tmp_path / "box.stl")
    sc = {"pore_um": 700, "strut_um": 200}
    common = {"scaffold": sc, "orientation": 45}
    mesh = _layers(_setup(tmp_path, _job(tmp_path, {"mesh": {"path": "box.stl"}}, **common)))
    impl = _layers(_setup(tmp_path, _job(tmp_path, {"box": {"size_mm": [6, 4, 5]}}, **common)))
    assert mesh.shape == impl.shape
    diff = np.count_nonzero(mesh != impl) / np.count_nonzero(impl)
    assert diff < 0.005, diff


def test_build_reports_bounding_box_and_layer_count_before_slicing(tmp_path, write_job):
    path = _small_vertebra(tmp_path)
    job = _job(tmp_path, {"mesh": {"path": path.name}}, orientation=45)
    proc = run_cli("build", write_job(job), check=True)
    lo, hi = MeshShape.bounds(_setup(tmp_path, job).shape, np.eye(3))
    first = proc.stderr.splitlines()[0]
    assert "part 9.00 × " in first and "at 45°" in first and " layers of 50 µm" in first
    assert proc.stderr.index("layers of") < proc.stderr.index("wrote")
    assert np.allclose(hi - lo, [9.0, 8.1, 4.9])


# ----------------------------------------------------------------------------- lattice frame


def _naive_check(setup, frame_part: bool, origin) -> None:
    s = Slicer(setup)
    d = setup.design
    pl = setup.placement
    x, y = np.meshgrid(s.xs, s.ys)
    for k in range(0, setup.layer_count, 7):
        z = setup.layer_z(k)
        b = np.stack([x, y, np.full_like(x, z)])
        p = np.einsum("ji,j...->i...", pl.rotation, b - pl.translation[:, None, None])
        q = (p if frame_part else b) + np.asarray(origin, float)[:, None, None]
        g = GYROID.evaluate(*q, d.period_coefficient_per_mm) - d.level_constant
        inside = s.object_inside(z, s.xs, s.ys)
        want = inside & (g < 0)
        got = s.window_mask(k) > 0
        clear = np.abs(g) > 1e-4  # float32 evaluation in the slicer
        assert np.array_equal(got[clear], want[clear]), k


@pytest.mark.parametrize("frame", ["part", "machine"])
def test_lattice_frame_and_origin_for_meshes(tmp_path, frame):
    path = _small_vertebra(tmp_path)
    origin = [0.3, -0.2, 0.45]
    sc = {"pore_um": 700, "strut_um": 200, "frame": frame, "origin_mm": origin}
    job = _job(
        tmp_path,
        {"mesh": {"path": path.name}},
        scaffold=sc,
        orientation={"rx": 35, "ry": -20, "rz": 10},
    )
    _naive_check(_setup(tmp_path, job), frame == "part", origin)


def test_machine_frame_lattice_does_not_turn_with_the_part(tmp_path):
    trimesh.creation.box((8, 8, 8)).export(tmp_path / "cube.stl")
    out = {}
    for frame in ("part", "machine"):
        for rz in (0, 30):
            sc = {"pore_um": 700, "strut_um": 200, "frame": frame}
            job = _job(
                tmp_path,
                {"mesh": {"path": "cube.stl"}},
                scaffold=sc,
                orientation={"rx": 0, "ry": 0, "rz": rz},
                layer_um=200,
            )
            s = Slicer(_setup(tmp_path, job))
            win = s.window_mask(20)[
                s.height // 2 - 30 - s.r0 : s.height // 2 + 30 - s.r0,
                s.width // 2 - 30 - s.c0 : s.width // 2 + 30 - s.c0,
            ]
            out[frame, rz] = win
    assert np.array_equal(out["machine", 0], out["machine", 30])  # centre: inside both cubes
    assert not np.array_equal(out["part", 0], out["part", 30])
