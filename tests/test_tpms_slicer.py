"""Separable layer evaluation, placement, anti-aliasing coverage."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dlpprep import slicer as slicer_mod
from dlpprep.design import design_scaffold
from dlpprep.design.lattices.gyroid import GYROID
from dlpprep.design.objects import Box, Cylinder, Ellipsoid, Sphere
from dlpprep.design.tpms import separable_layer
from dlpprep.placement import orientation_matrix, place, rotation_matrix
from dlpprep.profiles import load_printer
from dlpprep.slicer import ImplicitShape, Slicer, SliceSetup, edge_coverage

from .conftest import small_printer

angles = st.floats(-180, 180, allow_nan=False)


@settings(max_examples=30, deadline=None)
@given(rx=angles, ry=angles, rz=angles, z=st.floats(0, 5))
def test_separable_layer_equals_naive_evaluation(rx, ry, rz, z):
    r = rotation_matrix(rx, ry, rz)
    pl = place(-np.ones(3), np.ones(3), r, (10, 10), 10)
    a, b, c = pl.layer_affine(z)
    xs, ys = np.linspace(0, 4, 37), np.linspace(0, 3, 29)
    n = 2.3
    sep = separable_layer(GYROID, n, a, b, c, xs, ys, derivatives=True, dtype=np.float64)
    x, y = np.meshgrid(xs, ys)
    p = [a[k] * x + b[k] * y + c[k] for k in range(3)]
    assert np.allclose(sep.value(), GYROID.evaluate(*p, n), atol=1e-9)
    grad = GYROID.gradient(*p, n)
    gx = sum(grad[k] * a[k] for k in range(3))
    gy = sum(grad[k] * b[k] for k in range(3))
    sx, sy = sep.grad_xy()
    assert np.allclose(sx, gx, atol=1e-8) and np.allclose(sy, gy, atol=1e-8)


def test_vertical_gyroid_is_rank_three():
    pl = place(-np.ones(3), np.ones(3), orientation_matrix("vertical"), (10, 10), 10)
    a, b, c = pl.layer_affine(0.3)
    sep = separable_layer(GYROID, 2.0, a, b, c, np.arange(5.0), np.arange(4.0))
    assert sep.u.shape[1] == 3


@pytest.mark.parametrize("obj", [Box((3, 4, 5)), Cylinder(3, 5), Sphere(4), Ellipsoid((2, 3, 5))])
@pytest.mark.parametrize("spec", ["vertical", "45", "90", {"rx": 10, "ry": 20, "rz": 30}])
def test_half_extent_bounds_the_sampled_object(obj, spec):
    r = orientation_matrix(spec)
    e = obj.half_extent(r)
    g = np.linspace(-4, 4, 81)
    bx, by, bz = np.meshgrid(g, g, g, indexing="ij")
    p = np.einsum("ji,j...->i...", r, np.stack([bx, by, bz]))  # p = Rᵀ b
    inside = obj.sdf(*p) < 0
    for axis in range(3):
        coords = (bx, by, bz)[axis][inside]
        assert coords.max() <= e[axis] + 1e-9 and coords.min() >= -e[axis] - 1e-9
        assert coords.max() >= e[axis] - 0.15  # tight to the grid step


def test_box_sdf_is_exact_distance():
    b = Box((2, 2, 2))
    assert b.sdf(np.array(3.0), np.array(0.0), np.array(0.0)) == pytest.approx(2.0)
    assert b.sdf(np.array(2.0), np.array(2.0), np.array(0.0)) == pytest.approx(math.sqrt(2))
    assert b.sdf(np.array(0.5), np.array(0.0), np.array(0.0)) == pytest.approx(-0.5)


def _setup(spec="vertical", antialias="none", size=(6, 6, 4), pitch=50.0, px=160):
    pr = load_printer("generic-dlp-1080p", small_printer(px, px, pitch))
    shape = ImplicitShape(Box(size))
    r = orientation_matrix(spec)
    lo, hi = shape.bounds(r)
    pl = place(lo, hi, r, pr.build.area_mm, pr.build.max_height_mm)
    d = design_scaffold("gyroid", 1400, 400)
    return SliceSetup(pr, shape, pl, 0.05, d, antialias=antialias, supersample=8)


def test_layer_count_and_45_degrees_is_sqrt2_taller():
    assert _setup().layer_count == 80
    s45 = _setup("45", size=(4, 4, 4))
    assert s45.layer_count == math.ceil(4 * math.sqrt(2) / 0.05)


def test_mirror_flips_columns():
    s = _setup(size=(2, 6, 2))
    s.placement = place(*s.shape.bounds(np.eye(3)), np.eye(3), (8, 8), 10, position_mm=(2, 4))
    plain = Slicer(s).layer(10)
    s.printer = s.printer.model_copy(
        update={"projector": s.printer.projector.model_copy(update={"mirror_x": True})}
    )
    assert np.array_equal(Slicer(s).layer(10), plain[:, ::-1])


def test_gradient_antialiasing_matches_supersampling_on_edge_pixels():
    """Grey levels within 1/16 of 8×8 supersampled coverage on ≥ 99 % of edge pixels."""
    ok = total = 0
    for spec in ("vertical", "45"):
        aa = Slicer(_setup(spec, "gradient", size=(6, 6, 3)))
        ref = Slicer(_setup(spec, "supersample", size=(6, 6, 3)))
        for k in (7, 23, 41):
            a = aa.window_mask(k).astype(float) / 255
            b = ref.window_mask(k).astype(float) / 255
            edge = (b > 0) & (b < 1)
            total += edge.sum()
            ok += (np.abs(a - b)[edge] <= 1 / 16).sum()
    assert total > 500
    assert ok / total >= 0.99, ok / total


def test_edge_coverage_straight_edge_is_exact():
    # f = x - 0.3 px over pixels centred at 0, 1, 2 (unit pitch): solid where x < 0.3
    f = np.array([[-0.3, 0.7, 1.7]])
    cov = edge_coverage(f, np.ones_like(f), np.zeros_like(f), 1.0, 1.0)
    assert np.allclose(cov, [[0.8, 0.0, 0.0]])
    # diagonal edge through a pixel centre covers half of it
    cov = edge_coverage(np.array([[0.0]]), np.array([[1.0]]), np.array([[1.0]]), 1.0, 1.0)
    assert cov[0, 0] == pytest.approx(0.5)


def test_rect_band_is_the_sign_band_of_the_rectangle():
    rng = np.random.default_rng(3)
    for _ in range(500):
        h, w = (int(v) for v in rng.integers(1, 9, 2))
        r0, c0 = int(rng.integers(0, h)), int(rng.integers(0, w))
        r1, c1 = int(rng.integers(r0 + 1, h + 1)), int(rng.integers(c0 + 1, w + 1))
        inside = np.zeros((h, w), dtype=bool)
        inside[r0:r1, c0:c1] = True
        got = slicer_mod._rect_band((r0, r1, c0, c1), h, w)
        assert np.array_equal(got, np.flatnonzero(slicer_mod.sign_band(inside)))


@pytest.mark.parametrize("spec", ["vertical", "45"])
def test_gradient_tiles_do_not_change_the_layer(monkeypatch, spec):
    """Anti-aliased layers are the same whatever the row tile (one row per tile, or all)."""
    s = Slicer(_setup(spec, "gradient", size=(6, 6, 3)))
    ref = [s.window_mask(k) for k in (7, 23)]
    for tile in (1, 1 << 30):
        monkeypatch.setattr(slicer_mod, "AA_TILE_BYTES", tile)
        for k, want in zip((7, 23), ref, strict=True):
            assert np.array_equal(s.window_mask(k), want)


def _clipped_square_area(f: float, fx: float, fy: float, px: float, py: float) -> float:
    """Area fraction of the px × py pixel (centred on 0) where f + fx·x + fy·y < 0, by clipping
    the square's polygon to the half-plane (Sutherland–Hodgman) and the shoelace formula."""
    square = [(-px / 2, -py / 2), (px / 2, -py / 2), (px / 2, py / 2), (-px / 2, py / 2)]
    val = [f + fx * x + fy * y for x, y in square]
    poly = []
    for k in range(4):
        (xa, ya), (xb, yb), va, vb = square[k], square[(k + 1) % 4], val[k], val[(k + 1) % 4]
        if va < 0:
            poly.append((xa, ya))
        if (va < 0) != (vb < 0):
            t = va / (va - vb)
            poly.append((xa + t * (xb - xa), ya + t * (yb - ya)))
    area = 0.5 * abs(
        sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(poly, poly[1:] + poly[:1], strict=True))
    )
    return area / (px * py)


# a field's slope per mm: 0, or at least 1e-3 (below that the line's change across a pixel is
# under 1e-4 of the field's unit, and the area of an edge through the centre is ill-posed)
_SLOPE = st.just(0.0) | st.floats(1e-3, 30) | st.floats(-30, -1e-3)


@settings(max_examples=300, deadline=None)
@given(
    f=st.floats(-0.2, 0.2),
    fx=_SLOPE,
    fy=_SLOPE,
    pitch=st.sampled_from([(0.05, 0.05), (0.019, 0.019), (0.03, 0.05)]),
)
def test_pixel_area_is_the_clipped_square(f, fx, fy, pitch):
    """The closed-form area under a tangent line is the polygon clipping's, to float32."""
    px, py = pitch
    got = slicer_mod._pixel_area(
        np.array([f], np.float32), np.array([fx], np.float32), np.array([fy], np.float32), px, py
    )
    f32 = [float(np.float32(v)) for v in (f, fx, fy)]
    assert got.dtype == np.float32
    assert got[0] == pytest.approx(_clipped_square_area(*f32, px, py), abs=2e-4)


@settings(max_examples=200, deadline=None)
@given(
    h=st.lists(st.floats(0, 10, width=32), min_size=2, max_size=2),
    beyond=st.floats(1.0, 4.0),
    sign=st.sampled_from([-1.0, 1.0]),
)
def test_half_span_area_outside_the_line_reach_is_0_or_1(h, beyond, sign):
    """A centre beyond the half changes' sum (past float32 rounding) from the line: the pixel
    is all solid (f < 0) or all void, exactly; an exact 0 (either sign) with no slope is void,
    as f < 0 is."""
    hx, hy = (np.array([v], np.float32) for v in h)
    f = np.array([sign * (beyond * (h[0] + h[1]) * (1 + 1e-5) + 1e-6)], np.float32)
    got = slicer_mod._half_span_area(f, hx, hy)
    assert got[0] == (1.0 if sign < 0 else 0.0)
    z = np.zeros(2, np.float32)
    assert slicer_mod._half_span_area(np.array([0.0, -0.0], np.float32), z, z).tolist() == [0, 0]


@pytest.mark.parametrize(
    "spec,shape",
    [
        ("vertical", None),  # a box: its rectangle alone, the rest of the window zeroed
        ("45", None),  # not separable: the whole window
        ("90", Cylinder(4, 5)),  # a lying cylinder: a rectangle that changes per layer
    ],
)
def test_binary_into_overwrites_a_used_buffer_and_counts_its_solid(spec, shape):
    """The build reuses one frame buffer for every layer: binary_into writes every pixel
    (whatever the buffer held) and returns the solid count of what it wrote."""
    s = _setup(spec, size=(4, 4, 3))
    if shape is not None:
        pl_r = orientation_matrix(spec)
        lo, hi = ImplicitShape(shape).bounds(pl_r)
        pl = place(lo, hi, pl_r, s.printer.build.area_mm, s.printer.build.max_height_mm)
        s = SliceSetup(s.printer, ImplicitShape(shape), pl, 0.05, s.design)
    sl = Slicer(s)
    r0, r1, c0, c1 = sl.window
    dirty = np.full((r1 - r0, c1 - c0), 200, dtype=np.uint8)
    for k in (0, s.layer_count // 2, s.layer_count - 1):
        ref = np.zeros_like(dirty)
        want = sl.binary_into(k, ref)
        got = sl.binary_into(k, dirty)
        assert np.array_equal(dirty, ref)
        assert got == want == np.count_nonzero(ref)
        assert set(np.unique(dirty)) <= {0, 255}


def test_crossings_grow_and_keep_every_tile_in_order():
    """The crossed-pixel buffers start small and grow: what comes out is every tile's pixels
    in order, with their window flat indices (whole-row tiles and tiles narrower than a row)."""
    rng = np.random.default_rng(5)
    w, wr, c0 = 12, 7, 3
    found = slicer_mod._Crossings(1)
    want_at, want_vals = [], []
    for r in range(0, 30, 3):
        g, hx, hy = (rng.normal(size=(3, wr)).astype(np.float32) for _ in range(3))
        hit = np.flatnonzero(rng.random(3 * wr) < 0.4)
        whole = r % 2 == 0
        i, j = np.divmod(hit, wr)
        want_at.append(hit + r * w if whole else (i + r) * w + j + c0)
        found.add(want_at[-1], hit, g, hx, hy)
        want_vals.append(np.stack([x.ravel()[hit] for x in (g, hx, hy)]))
    assert np.array_equal(found.at[: found.n], np.concatenate(want_at))
    assert np.array_equal(found.vals[:, : found.n], np.concatenate(want_vals, axis=1))
