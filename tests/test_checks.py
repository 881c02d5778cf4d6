"""Print-readiness checks in the pipeline: the render workers' statistics equal what `inspect`
finds in the archive; parallel reading equals sequential; sampled feature sizes against the
exact transform; islands against an independent flood fill; solid parts get no pore warning."""

from __future__ import annotations

import os
from collections import deque
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from dlpprep.build import build, resolve
from dlpprep.inspect import inspect_archive, open_archive
from dlpprep.inspect import parallel as par
from dlpprep.inspect.analysis import analysis_from_stats
from dlpprep.inspect.features import measure, measure_sampled
from dlpprep.islands import floating
from dlpprep.job import parse_job
from tests.conftest import EXAMPLES, run_cli, small_printer


def _cube45(tmp_path: Path, mirror_x: bool = False, mirror_y: bool = False, size=(6, 6, 4)):
    side = int(max(size[0], (size[1] + size[2]) / 2**0.5) * 20) + 20  # 50 µm pixels
    over = small_printer(side + 20, side)
    over["projector"].update(mirror_x=mirror_x, mirror_y=mirror_y)
    job = {
        "name": "c45",
        "printer": "generic-dlp-1080p",
        "printer_overrides": over,
        "object": {"box": {"size_mm": list(size)}},
        "scaffold": {"type": "gyroid", "pore_um": 1000, "strut_um": 300},
        "orientation": 45,
        "layer_um": 50,
    }
    spec, base = parse_job(job, tmp_path)
    return resolve(spec, base, tmp_path / "c45.zip")


def _same(a, b) -> None:
    assert a.shape == b.shape and a.box == b.box
    assert a.coverage == pytest.approx(b.coverage, abs=1e-9)
    np.testing.assert_array_equal(a.hull, b.hull)
    assert a.islands == b.islands


@pytest.mark.parametrize("mirror", [(False, False), (True, False), (True, True)])
def test_worker_statistics_equal_the_archive_read_back(tmp_path, mirror):
    job = _cube45(tmp_path, *mirror)
    result = build(job, jobs=2, check=True)
    read = par.archive_layer_stats(open_archive(result.path), jobs=1)
    assert len(result.stats) == len(read) == result.layers
    for a, b in zip(result.stats, read, strict=True):
        _same(a, b)
    # and the stitched analysis is the one `inspect` reports
    via_workers = analysis_from_stats(open_archive(result.path), 128, result.stats)
    via_inspect = inspect_archive(result.path, features=False)
    assert [i.to_dict() for i in via_workers.islands] == [i.to_dict() for i in via_inspect.islands]
    assert via_workers.empty_layers == via_inspect.empty_layers
    assert via_workers.envelope_px == via_inspect.envelope_px
    assert len(via_inspect.islands) > 0  # a 45° lattice starts with floating strut ends
    # the workers classify each island (dlpprep.islands): one class per archive island
    assert sum(len(s.classified) for s in result.stats) == len(via_inspect.islands)


def test_parallel_chunks_equal_one_pass(tmp_path, monkeypatch):
    job = _cube45(tmp_path)
    path = build(job, jobs=1).path
    monkeypatch.setattr(par, "CHUNK_LAYERS", 5)  # many chunk starts, each re-reading k−1
    one = par.archive_layer_stats(open_archive(path), jobs=1)
    two = par.archive_layer_stats(open_archive(path), jobs=2)
    for a, b in zip(one, two, strict=True):
        _same(a, b)


def test_sampled_feature_sizes_match_the_exact_transform(tmp_path):
    """On sampled sections the sizes are within one pixel of the whole-stack transform."""
    job = _cube45(tmp_path, size=(8, 8, 8))
    path = build(job, jobs=2).path
    res = inspect_archive(path, features=False)
    arc = open_archive(path)
    n = arc.layer_count
    exact = measure(
        arc.iter_layers(), res.bbox, res.hulls, arc.pixel_pitch_um, 0.05, 128, 0.6, None
    )
    nz = [k for k, s in enumerate(res.solid_px) if s > 0]
    args = (arc.iter_layers, n, res.bbox, res.hulls, arc.pixel_pitch_um, 0.05, 128, 0.6)
    kw = dict(cell_mm=job.design.cell_size_mm, bands=(0.25, 0.5, 0.75))
    sampled = measure_sampled(*args, **kw, solid_layers=(nz[0], nz[-1] + 1))
    pitch = 50.0
    assert sampled.strut_um <= exact.strut_um + 1e-9  # a sample never exceeds the whole
    assert exact.strut_um - sampled.strut_um <= pitch
    assert exact.pore_um - sampled.pore_um <= pitch
    assert 0.9 * 300 <= sampled.strut_um <= 1.2 * 300
    # the bands on two forked processes (as inspect runs them): the same sizes
    pooled = measure_sampled(
        *args,
        **kw,
        solid_layers=(nz[0], nz[-1] + 1),
        mapper=lambda fn, bands: par.fork_map(fn, bands, 2),
    )
    assert pooled == sampled


def test_fork_map_runs_a_closure_in_order_and_raises_its_error():
    """fork_map's function is inherited, not pickled (here a local closure over a generator,
    neither of which pickles); results come back in order; a worker's exception reaches the
    caller."""
    unpicklable = (i for i in range(3))
    base = {"n": 7}

    def add(x: int) -> tuple[int, int]:
        assert unpicklable is not None
        return x + base["n"], os.getpid()

    got = par.fork_map(add, list(range(6)), 2)
    assert [g[0] for g in got] == [7, 8, 9, 10, 11, 12]
    assert os.getpid() not in {g[1] for g in got}  # run in the workers

    def fail(x: int) -> int:
        raise ValueError(f"item {x}")

    with pytest.raises(ValueError, match="item"):
        par.fork_map(fail, [1, 2], 2)
    assert par.fork_map(add, [1], 2) == [(8, os.getpid())]  # one item: in turn


def _flood_islands(solid: np.ndarray, below: np.ndarray) -> list[tuple[int, tuple]]:
    """Reference: breadth-first 8-connected flood fill, components with no pixel over below."""
    h, w = solid.shape
    seen = np.zeros_like(solid)
    out = []
    for r0 in range(h):
        for c0 in range(w):
            if not solid[r0, c0] or seen[r0, c0]:
                continue
            q, pix = deque([(r0, c0)]), []
            seen[r0, c0] = True
            while q:
                r, c = q.popleft()
                pix.append((r, c))
                for dr in (-1, 0, 1):
                    for dc in (-1, 0, 1):
                        rr, cc = r + dr, c + dc
                        if 0 <= rr < h and 0 <= cc < w and solid[rr, cc] and not seen[rr, cc]:
                            seen[rr, cc] = True
                            q.append((rr, cc))
            if not any(below[r, c] for r, c in pix):
                rs = np.array([p[0] for p in pix]) + 0.5
                cs = np.array([p[1] for p in pix]) + 0.5
                out.append((len(pix), (float(cs.mean()), float(rs.mean()))))
    return out


@settings(max_examples=200, deadline=None)
@given(
    st.integers(1, 16),
    st.integers(1, 16),
    st.integers(0, 2**32 - 1),
    st.floats(0.05, 0.8),
    st.floats(0.0, 0.8),
)
def test_islands_equal_a_flood_fill(h, w, seed, density, below_density):
    """Same islands, same sizes and centroids, in the same order (raster order of each
    island's first pixel); the pixels handed back group exactly the islands' pixels."""
    rng = np.random.default_rng(seed)
    solid = rng.random((h, w)) < density
    below = rng.random((h, w)) < below_density
    pixels: list = []
    got = [(n, (round(x, 9), round(y, 9))) for n, (x, y) in floating(solid, below, 1, pixels)]
    ref = [(n, (round(x, 9), round(y, 9))) for n, (x, y) in _flood_islands(solid, below)]
    assert got == ref
    if ref:
        idx, ids = pixels[0]
        assert len(idx) == sum(n for n, _ in ref) and len(np.unique(ids)) == len(ref)
        lab, _ = ndimage.label(solid, structure=np.ones((3, 3), dtype=bool))
        for i in np.unique(ids):  # one number: one whole component of the layer
            comp = np.flatnonzero(lab.ravel() == lab.ravel()[idx[ids == i][0]])
            assert np.array_equal(np.sort(idx[ids == i]), comp)


def test_solid_cylinder_gets_no_pore_warning(tmp_path):
    out = tmp_path / "cyl.zip"
    r = run_cli("build", EXAMPLES / "walker2017-solid-cylinder.yaml", "-o", out, "-q", check=True)
    assert "pore" not in r.stderr
    res = inspect_archive(out)
    assert res.porosity < 0.05 and res.features.pore_um is None
    assert not any("pore" in i for i in res.issues)


def test_build_checks_by_default_and_no_check_skips(tmp_path, write_job):
    """The paper's 45° cube standing on its edge (no pad, no supports): the default build says
    what is wrong with it; --no-check says nothing."""
    job = write_job(
        {
            "name": "c45",
            "printer": "envisiontec-perfactory-p3-mini-multilens",
            "resin": "ppf-def",
            "object": {"box": {"size_mm": [10, 10, 10]}},
            "scaffold": {"type": "gyroid", "pore_um": 1400, "strut_um": 400},
            "orientation": 45,
            "layer_um": 50,
            "exposure": {"layer_s": 30, "burn_in": {"layers": 3, "s": 60}},
        }
    )
    out = tmp_path / "c45.zip"
    r = run_cli("build", job, "-o", out, "-q")
    assert r.returncode == 0, r.stderr
    said = " ".join(r.stderr.split())
    assert "checked 283 layers" in said and "empty layer(s): 1–4" in said
    assert "65 island(s)" in said and "boundary-stub" in said
    r = run_cli("build", job, "-o", out, "-q", "--no-check")
    assert r.returncode == 0 and "checked" not in r.stderr and "island" not in r.stderr


def test_plate_parts_are_measured_apart_from_pad_and_supports(tmp_path, write_job):
    """Two tilted porous cubes on pillars and a pad: the parts read their design, the whole
    archive (pad and pillars folded in) does not."""
    job = write_job(
        {
            "name": "two",
            "printer": "envisiontec-perfactory-p3-mini-multilens",
            "printer_overrides": {
                "projector": {"resolution_px": [400, 240]},
                "build": {"area_mm": [20, 12]},
            },
            "parts": [
                {
                    "name": "cube",
                    "object": {"box": {"size_mm": [6, 6, 6]}},
                    "scaffold": {"pore_um": 1400, "strut_um": 400},
                    "orientation": 45,
                    "copies": 2,
                }
            ],
            "supports": {"enabled": True},
            "boundary": "keep",
            "base": {"thickness_mm": 0.5, "margin_mm": 0.5},
        }
    )
    out = tmp_path / "two.zip"
    r = run_cli("build", job, "-o", out, "-q", check=True)
    said = " ".join(r.stderr.split())  # the console wraps lines
    assert "of the parts in their envelopes (designed 0.8825" in said, said
    res = inspect_archive(out)
    parts = res.to_dict()["parts"]
    assert parts["names"] == ["cube #1", "cube #2"]
    assert abs(parts["porosity"] - 0.8825) < 0.01
    # the renderer's own count of part pixels (supports and pad apart), from dlpprep.json:
    # clearing the pillars' footprints takes a little of the part near each contact (more since
    # every strut stub gets a pillar of its own: 5.7 % on this plate)
    rendered = res.archive.dlpprep["plate"]["volumes_mm3"]["part_mm3"]
    assert 0.9 * rendered <= parts["solid_volume_mm3"] <= rendered + 1e-6
    assert res.solid_volume_mm3 > 1.2 * parts["solid_volume_mm3"]  # pad and pillars
    assert 0.9 * 400 <= res.features.strut_um <= 1.15 * 400
    assert 0.9 * 1400 <= res.features.pore_um <= 1.15 * 1400


def test_worker_island_classes_equal_the_whole_window_classifier(tmp_path):
    """The workers classify each island on a small box around it; dlpprep.islands on the whole
    window (envelope, distance band as the plate's prepare pass) gives the same classes."""
    from dlpprep.islands import classify_layer
    from dlpprep.slicer import Slicer

    job = _cube45(tmp_path, mirror_x=True, size=(6, 6, 6))
    result = build(job, jobs=2, check=True)
    setup = job.setup.part
    sl = Slicer(setup)
    band = 2.0 * max(sl.px, sl.py, setup.layer_mm)
    seen = 0
    for k in range(1, result.layers):
        z = setup.layer_z(k)
        cur, prev = sl.window_mask(k) >= 128, sl.window_mask(k - 1) >= 128
        env = sl.object_inside(z, sl.xs, sl.ys)
        env_prev = sl.object_inside(setup.layer_z(k - 1), sl.xs, sl.ys)
        sdf = np.broadcast_to(setup.shape.layer_sdf(setup.placement, z, sl.xs, sl.ys), cur.shape)
        want = classify_layer(k, cur, prev, env, env_prev, np.abs(sdf) <= band)
        assert result.stats[k].classified == want, k
        seen += len(want)
    kinds = {i.kind for s in result.stats for i in s.classified}
    assert seen > 0 and "boundary-stub" in kinds


def test_parallel_inspect_ends_its_readers_quietly(tmp_path, write_job):
    """inspect (and simulate, which runs it) on enough layers to use the reader pool: the
    readers end without a word when the pool closes (they used to print the parent's
    SIGTERM handler's traceback)."""
    job = write_job(
        {
            "name": "tall",
            "printer": "envisiontec-perfactory-p3-mini-multilens",
            "resin": "ppf-def",
            "printer_overrides": {"projector": {"resolution_px": [120, 120]}},
            "object": {"box": {"size_mm": [3, 3, 3]}},
            "scaffold": {"pore_um": 900, "strut_um": 400},
            "boundary": "prune",
        }
    )
    out = tmp_path / "tall.zip"
    run_cli("build", job, "-o", out, "-q", "--no-check", check=True)
    for args in (("inspect", out, "--json"), ("simulate", out, "--json", "-q")):
        r = run_cli(*args)
        assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
