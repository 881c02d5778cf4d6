"""Mesh objects (STL/OBJ/PLY): loaded and repaired once, sliced per layer by a scanline fill.

A layer's inside test is the mesh's cross-section at the build height, filled even-odd at the
pixel centres — no per-pixel ray casts, no voxelised mesh. Per layer:

1. the triangles whose z-range crosses the plane come from a z-bucket index built once;
2. each crossing triangle gives one segment (its two edges that straddle the plane). A vertex
   exactly on the plane counts as above it, and each edge point is computed from its lower to
   its upper end, so a shared edge gives bit-identical points in both of its triangles whatever
   their winding: the segments close into loops exactly;
3. each segment crosses the pixel rows whose centre y is in ``[y_lo, y_hi)`` (half-open, so a
   row through a shared endpoint counts it once); a crossing at x toggles every sample of its
   row with centre ≥ x, so a running XOR along the row is the even-odd rule (no sorting).

Even-odd needs no orientation, so flipped or inconsistent normals give byte-identical layers.
The mesh is rotated once per placement (cached), not per layer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import ndimage

from dlpprep.errors import JobError
from dlpprep.placement import Placement

UNIT_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4, "um": 0.001}
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb", ".gltf", ".3mf")


def open_edge_count(faces: np.ndarray) -> tuple[int, int]:
    """(edges used by one face, edges used by more than two faces) of a triangle list."""
    e = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return int(np.count_nonzero(counts == 1)), int(np.count_nonzero(counts > 2))


def load_trimesh(path: Path, units: str = "mm", scale: float = 1.0, field_: str = "object.mesh"):
    """Read a mesh file into a closed, outward-oriented ``trimesh.Trimesh`` in mm.

    Repairs what trimesh can (merged duplicate vertices, degenerate and duplicate faces removed,
    small holes filled, winding and normals made consistent and outward); a mesh still not
    closed is a :class:`JobError` naming its open edges.
    """
    import trimesh

    if not path.is_file():
        raise JobError(
            f"mesh file not found: {path}",
            field=f"{field_}.path",
            fix="check the path (relative paths are from the job file's folder)",
        )
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise JobError(
            f"unsupported mesh format '{path.suffix}' ({path.name})",
            field=f"{field_}.path",
            fix="use STL, OBJ or PLY",
        )
    try:
        loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as e:  # trimesh raises many kinds on malformed files
        raise JobError(f"cannot read mesh {path.name}: {e}", field=f"{field_}.path") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise JobError(f"mesh {path.name} has no triangles", field=f"{field_}.path")
    bad = int((~np.isfinite(loaded.vertices).all(axis=1)).sum())
    if bad:  # processing would drop them (and their triangles) without a word
        raise JobError(
            f"mesh {path.name} has {bad} vertices with NaN or infinite coordinates",
            field=f"{field_}.path",
            fix="repair or re-export the mesh",
        )
    loaded.process()  # what process=True at load does: merge duplicate vertices
    m = loaded
    factor = UNIT_MM[units] * scale
    if factor != 1.0:
        m.apply_scale(factor)
    m.merge_vertices()
    m.update_faces(m.nondegenerate_faces())
    m.update_faces(m.unique_faces())
    m.remove_unreferenced_vertices()
    if not m.is_watertight:
        trimesh.repair.fill_holes(m)
    if not m.is_watertight:
        open_, nonmanifold = open_edge_count(m.faces)
        what = f"{open_} open edge{'s' * (open_ != 1)}"
        if nonmanifold:
            what += f" and {nonmanifold} edges shared by more than two triangles"
        raise JobError(
            f"mesh {path.name} is not closed: {what} after repair",
            field=f"{field_}.path",
            fix="close the holes in a mesh editor (e.g. MeshLab: Fill Holes) and export again",
        )
    if not m.is_winding_consistent or m.volume < 0:
        trimesh.repair.fix_normals(m)
    return m


def even_odd_volume(m) -> float:
    """Volume enclosed by a closed mesh under the even-odd rule (what the slicer fills).

    Shells nested inside an odd number of others are cavities, whatever their normals say
    (trimesh's ``fix_normals`` turns every shell outward, cavities included).
    """
    bodies = m.split(only_watertight=False)
    if len(bodies) <= 1:
        return float(abs(m.volume))
    total = 0.0
    for i, body in enumerate(bodies):
        x, y, z = body.vertices[0]
        depth = sum(
            bool(
                scanline_fill(plane_segments(other.triangles, z), np.array([x]), np.array([y]))[
                    0, 0
                ]
            )
            for j, other in enumerate(bodies)
            if j != i
        )
        total += (-1.0) ** depth * abs(body.volume)
    return float(total)


@dataclass
class _Posed:
    """The mesh in build coordinates for one placement: vertices and a z-bucket index."""

    tri: np.ndarray  # (F, 3, 3) float64 triangle corners, build frame
    zlo: float
    bucket_mm: float
    starts: np.ndarray  # CSR: triangles of bucket b are order[starts[b]:starts[b+1]]
    order: np.ndarray


@dataclass
class MeshShape:
    """A closed triangle mesh centred on its bounding-box centre (the part origin).

    The part origin is the centre of the mesh's bounding box (as for implicit primitives), so
    the lattice phase does not depend on where the mesh sat in its file.
    """

    vertices: np.ndarray  # (V, 3) mm, part frame (centred)
    faces: np.ndarray  # (F, 3) int
    volume_mm3: float
    source: str = ""
    offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)  # file coords = part + offset
    _posed: dict = field(default_factory=dict, repr=False, compare=False)
    _last: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def triangle_count(self) -> int:
        return int(len(self.faces))

    def bounds(self, rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v = self.vertices @ np.asarray(rotation, float).T
        return v.min(axis=0), v.max(axis=0)

    def __getstate__(self) -> dict[str, Any]:  # caches are rebuilt in each worker
        state = self.__dict__.copy()
        state["_posed"], state["_last"] = {}, {}
        return state

    # ------------------------------------------------------------------ slicing

    def posed(self, placement: Placement) -> _Posed:
        """The rotated, translated mesh for ``placement`` (computed once, then cached)."""
        key = placement.rotation.tobytes() + placement.translation.tobytes()
        p = self._posed.get(key)
        if p is None:
            v = self.vertices @ placement.rotation.T + placement.translation
            tri = v[self.faces]
            zmin, zmax = tri[:, :, 2].min(axis=1), tri[:, :, 2].max(axis=1)
            zlo, zhi = float(zmin.min()), float(zmax.max())
            nb = int(min(4096, max(1, len(self.faces) // 8)))
            bucket = max((zhi - zlo) / nb, 1e-9)
            b0 = np.clip(((zmin - zlo) / bucket).astype(np.int64), 0, nb - 1)
            b1 = np.clip(((zmax - zlo) / bucket).astype(np.int64), 0, nb - 1)
            span = b1 - b0 + 1
            tri_id = np.repeat(np.arange(len(tri)), span)
            first = np.repeat(np.cumsum(span) - span, span)
            bidx = np.repeat(b0, span) + (np.arange(len(tri_id)) - first)
            srt = np.argsort(bidx, kind="stable")
            starts = np.searchsorted(bidx[srt], np.arange(nb + 1))
            p = _Posed(tri, zlo, bucket, starts, tri_id[srt])
            self._posed = {key: p}
        return p

    def section_segments(self, placement: Placement, z: float) -> np.ndarray:
        """(S, 2, 2) segments (x, y) of the cross-section at build height ``z``."""
        p = self.posed(placement)
        b = int(math.floor((z - p.zlo) / p.bucket_mm))
        if b == len(p.starts) - 1 and z <= p.zlo + p.bucket_mm * b:  # z at the very top
            b -= 1
        if b < 0 or b >= len(p.starts) - 1:
            return np.zeros((0, 2, 2))
        return plane_segments(p.tri[p.order[p.starts[b] : p.starts[b + 1]]], z)

    def layer_inside(
        self, placement: Placement, z: float, xs: np.ndarray, ys: np.ndarray
    ) -> np.ndarray:
        """Boolean (len(ys), len(xs)): pixel centres inside the section at build height z."""
        key = (z, len(xs), float(xs[0]), float(xs[-1]), len(ys), float(ys[0]), float(ys[-1]))
        hit = self._last.get("inside")
        if hit is not None and hit[0] == key:
            return hit[1]
        seg = self.section_segments(placement, z)
        mask = scanline_fill(seg, xs, ys)
        self._last["inside"] = (key, mask)
        return mask

    def layer_sdf(
        self, placement: Placement, z: float, xs: np.ndarray, ys: np.ndarray
    ) -> np.ndarray:
        """In-plane signed distance (mm, < 0 inside) from the filled section's 2-D distance
        transform: exact in sign at the pixel centres, pixel-accurate in value (for gradient
        anti-aliasing; supersampling is the sub-pixel reference for meshes)."""
        inside = self.layer_inside(placement, z, xs, ys)
        return signed_distance_2d(inside, _step(ys), _step(xs))


def plane_segments(cand: np.ndarray, z: float) -> np.ndarray:
    """(S, 2, 2) segments where triangles ``cand`` (F, 3, 3) cross the plane at height z."""
    above = cand[:, :, 2] >= z
    n_above = above.sum(axis=1)
    t = cand[(n_above == 1) | (n_above == 2)]
    if len(t) == 0:
        return np.zeros((0, 2, 2))
    up = t[:, :, 2] >= z
    # edges (0,1), (1,2), (2,0); crossing where the ends are on opposite sides
    a_idx = np.array([0, 1, 2])
    b_idx = np.array([1, 2, 0])
    pa, pb = t[:, a_idx], t[:, b_idx]
    cross = up[:, a_idx] != up[:, b_idx]
    lo = np.where(up[:, a_idx][..., None], pb, pa)  # the lower end of each edge
    hi = np.where(up[:, a_idx][..., None], pa, pb)
    lo, hi = lo[cross], hi[cross]  # row-major: two crossing edges per triangle, in order
    f = (z - lo[:, 2]) / (hi[:, 2] - lo[:, 2])
    pts = lo[:, :2] + f[:, None] * (hi[:, :2] - lo[:, :2])
    return pts.reshape(-1, 2, 2)


def _step(v: np.ndarray) -> float:
    return float(v[1] - v[0]) if len(v) > 1 else 1.0


def signed_distance_2d(inside: np.ndarray, dy: float, dx: float) -> np.ndarray:
    """Signed distance (< 0 inside) to the boundary halfway between inside and outside samples."""
    if not inside.any():
        return np.full(
            inside.shape, 0.5 * min(dx, dy) + max(inside.shape) * max(dx, dy), dtype=np.float32
        )
    if inside.all():
        return np.full(inside.shape, -0.5 * min(dx, dy), dtype=np.float32)
    half = 0.5 * min(dx, dy)
    d_in = ndimage.distance_transform_edt(inside, sampling=(dy, dx))
    d_out = ndimage.distance_transform_edt(~inside, sampling=(dy, dx))
    return np.where(inside, half - d_in, d_out - half).astype(np.float32)


def scanline_fill(seg: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Even-odd fill of closed polygons given as segments, sampled at ``xs`` × ``ys``.

    ``xs`` and ``ys`` are ascending sample coordinates (pixel centres). A sample is inside when
    a ray from it towards −x crosses the boundary an odd number of times.
    """
    h, w = len(ys), len(xs)
    mask = np.zeros((h, w), dtype=bool)
    if len(seg) == 0 or h == 0 or w == 0:
        return mask
    p0, p1 = seg[:, 0], seg[:, 1]
    swap = p0[:, 1] > p1[:, 1]
    a = np.where(swap[:, None], p1, p0)  # lower-y end
    b = np.where(swap[:, None], p0, p1)
    i0 = np.searchsorted(ys, a[:, 1], side="left")  # rows with a.y ≤ y < b.y
    i1 = np.searchsorted(ys, b[:, 1], side="left")
    n = i1 - i0
    keep = n > 0
    if not keep.any():
        return mask
    a, b, i0, n = a[keep], b[keep], i0[keep], n[keep]
    seg_id = np.repeat(np.arange(len(n)), n)
    first = np.repeat(np.cumsum(n) - n, n)
    row = np.repeat(i0, n) + (np.arange(len(seg_id)) - first)
    y = ys[row]
    ax, ay, bx, by = a[seg_id, 0], a[seg_id, 1], b[seg_id, 0], b[seg_id, 1]
    x = ax + (y - ay) * (bx - ax) / (by - ay)
    # a crossing at x toggles every sample with xs ≥ x: inside = running XOR along the row
    col = np.searchsorted(xs, x, side="left")
    rlo, rhi = int(row.min()), int(row.max()) + 1
    clo, chi = int(col.min()), int(col.max()) + 1
    toggle = np.zeros((rhi - rlo, chi - clo), dtype=bool)
    np.logical_xor.at(toggle, (row - rlo, col - clo), True)
    acc = np.logical_xor.accumulate(toggle, axis=1)
    odd = np.flatnonzero(acc[:, -1])
    if len(odd):  # only for a section that is not closed: drop each such row's last crossing
        last = np.full(rhi - rlo, -1)
        np.maximum.at(last, row - rlo, col - clo)
        for r in odd:
            acc[r, last[r] :] ^= True
    c_end = min(chi, w)
    mask[rlo:rhi, clo:c_end] = acc[:, : c_end - clo]
    return mask


def load_mesh_shape(mesh_spec: Any, base_dir: Path) -> MeshShape:
    """The job's ``object.mesh`` as a slicer :class:`~dlpprep.slicer.Shape`."""
    path = Path(mesh_spec.path)
    if not path.is_absolute():
        path = Path(base_dir) / path
    m = load_trimesh(path, mesh_spec.units, mesh_spec.scale)
    lo, hi = m.bounds
    centre = (lo + hi) / 2.0
    return MeshShape(
        vertices=np.ascontiguousarray(m.vertices - centre, dtype=np.float64),
        faces=np.ascontiguousarray(m.faces, dtype=np.int64),
        volume_mm3=even_odd_volume(m),
        source=path.name,
        offset_mm=tuple(float(c) for c in centre),
    )
