"""The plate pass's one-labelling-per-layer components and its square filters, checked against
plain definitions written here (scipy's label on the whole layer, binary morphology)."""

from __future__ import annotations

import json
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from dlpprep.islands import SPECK_PX, LayerComponents
from dlpprep.plate import _square_filter

EIGHT = np.ones((3, 3), dtype=bool)


def _layers(seed: int):
    rng = np.random.default_rng(seed)
    h, w = (int(v) for v in rng.integers(1, 40, 2))
    cur = rng.random((h, w)) < rng.uniform(0.05, 0.7)
    below = rng.random((h, w)) < rng.uniform(0.0, 0.6)
    extra = rng.random((h, w)) < 0.05
    return cur, below, extra


def _free_components(cur, below):
    """{first pixel (r, c): size} of the 8-connected components of cur with no pixel on below."""
    lab, n = ndimage.label(cur, structure=EIGHT)
    out = {}
    for i in range(1, n + 1):
        m = lab == i
        if not (m & below).any():
            r, c = np.argwhere(m)[0]
            out[(int(r), int(c))] = int(m.sum())
    return out


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_free_components_match_the_definition(seed):
    cur, below, extra = _layers(seed)
    comps = LayerComponents(cur, below)
    want = _free_components(cur, below)
    got = comps.islands(5, below)  # no envelope: classes speck | island
    assert {(i.row, i.col): i.pixels for i in got} == want
    assert all((i.kind == "speck") == (i.pixels < SPECK_PX) for i in got)
    json.dumps([i.__dict__ for i in got])  # dlpprep.json lists them: plain ints
    # the sizes and pixels the tip planning uses
    ids = comps.free_ids()
    sizes = comps.sizes()
    assert sorted(int(sizes[j]) for j in ids) == sorted(want.values())
    lab, _ = ndimage.label(cur, structure=EIGHT)
    r0, c0 = comps.origin
    for j in ids:
        (rs, cs), mask = comps.component(j)
        rr, cc = np.nonzero(mask)
        whole = lab == lab[rr[0] + rs.start + r0, cc[0] + cs.start + c0]
        expect = np.zeros(cur.shape, dtype=bool)
        expect[rr + rs.start + r0, cc + cs.start + c0] = True
        assert (expect == whole).all()
    # holding more (a tip's pillar under the layer) frees fewer; pruning removes the rest
    comps.hold(extra)
    want2 = _free_components(cur, below | extra)
    assert {(i.row, i.col): i.pixels for i in comps.islands(5, below)} == want2
    gone = comps.free_mask_flat()
    assert len(gone) == sum(want2.values())
    assert (np.diff(gone) > 0).all()
    kept = cur.copy()
    kept.flat[gone] = False
    assert _free_components(kept, below | extra) == {}


def test_first_layer_and_empty_layer_have_no_islands():
    cur = np.zeros((6, 7), dtype=bool)
    cur[2:4, 2:4] = True
    assert LayerComponents(cur, None).islands(0, cur) == []
    empty = LayerComponents(np.zeros((6, 7), dtype=bool), cur)
    assert empty.islands(1, cur) == [] and len(empty.free_mask_flat()) == 0


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([0.5, 1.0, 2.0, 3.3, 4.0, 6.0]))
def test_square_filter_is_binary_morphology(seed, radius):
    rng = np.random.default_rng(seed)
    h, w = (int(v) for v in rng.integers(1, 30, 2))
    m = rng.random((h, w)) < rng.uniform(0.2, 0.97)
    r = max(1, int(math.floor(radius + 1e-9)))
    square = np.ones((2 * r + 1, 2 * r + 1), dtype=bool)
    assert (_square_filter(m, radius, grow=True) == ndimage.binary_dilation(m, square)).all()
    eroded = ndimage.binary_erosion(m, square, border_value=0)
    assert (_square_filter(m, radius, grow=False) == eroded).all()


def test_shared_section_is_the_meshs_own_fill(tmp_path):
    """The part slicer's window reads a slice of the part window's fill: the same pixels as
    the mesh filling the smaller grid itself (a torus: a section with a hole)."""
    from types import SimpleNamespace

    import trimesh

    from dlpprep.design.mesh import load_mesh_shape
    from dlpprep.placement import Placement
    from dlpprep.plate import _SharedSection

    trimesh.creation.torus(3.0, 1.2, major_sections=40, minor_sections=20).export(
        tmp_path / "t.stl"
    )
    mesh = load_mesh_shape(SimpleNamespace(path="t.stl", units="mm", scale=1.0), tmp_path)
    pl = Placement(np.eye(3), np.array([5.0, 5.0, 1.2]), np.array([0.8, 0.8, 0]), np.ones(3))
    shared = _SharedSection(mesh)
    pitch = 0.05
    big_x, big_y = (np.arange(0, 200) + 0.5) * pitch, (np.arange(3, 190) + 0.5) * pitch
    sub_x, sub_y = (np.arange(17, 181) + 0.5) * pitch, (np.arange(20, 150) + 0.5) * pitch
    for z in (0.3, 1.2, 2.05):
        full = shared.layer_inside(pl, z, big_x, big_y).copy()
        part = shared.layer_inside(pl, z, sub_x, sub_y)
        assert shared._last[2] is big_x  # answered from the big grid's fill
        assert part.any() and (part == mesh.layer_inside(pl, z, sub_x, sub_y)).all()
        assert (full == mesh.layer_inside(pl, z, big_x, big_y)).all()
