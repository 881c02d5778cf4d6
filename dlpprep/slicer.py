"""Slicer: sample the scaffold field directly at each layer's mid-plane and pixel centres.

Layer k covers ``[k·h, (k+1)·h]`` and is sampled at ``z = (k+½)·h``; pixel (row i, col j) has its
centre at ``x = (j+½)·p_x``, ``y = (i+½)·p_y`` in build coordinates, before the profile's mirror.
Only the pixel window under the part's bounding box is evaluated; the lattice is evaluated
separably (:mod:`dlpprep.design.tpms`). One layer is in memory at a time.

Masks are 8-bit: 255 solid, 0 void; with anti-aliasing, grey levels are pixel coverage.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from dlpprep.design.architecture import Design
from dlpprep.design.objects import ImplicitObject
from dlpprep.design.tpms import separable_layer
from dlpprep.placement import Placement
from dlpprep.profiles import PrinterProfile

TILE_BYTES = 1 << 19  # float32 field tile of the binary path: in L2 with its output (measured)
AA_TILE_BYTES = 1 << 18  # float32 field tile of the anti-aliased path (it keeps a few)


class Shape(Protocol):
    """What the slicer needs of an object (implicit primitive or mesh)."""

    volume_mm3: float

    def bounds(self, rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds (lo, hi) of the rotated shape, before translation."""
        ...

    def layer_sdf(
        self, placement: Placement, z: float, xs: np.ndarray, ys: np.ndarray
    ) -> np.ndarray:
        """Signed distance (mm, < 0 inside) on the grid rows ``ys`` × columns ``xs`` at build
        height ``z``; any array that broadcasts to (len(ys), len(xs))."""
        ...


@dataclass(frozen=True)
class ImplicitShape:
    """An implicit primitive centred on the part origin."""

    obj: ImplicitObject

    @property
    def volume_mm3(self) -> float:
        return self.obj.volume_mm3

    def bounds(self, rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        e = self.obj.half_extent(rotation)
        return -e, e

    def layer_sdf(
        self, placement: Placement, z: float, xs: np.ndarray, ys: np.ndarray
    ) -> np.ndarray:
        return self.obj.sdf(*self._coords(placement, z, xs, ys))

    def layer_inside(
        self, placement: Placement, z: float, xs: np.ndarray, ys: np.ndarray
    ) -> np.ndarray:
        """``layer_sdf < 0`` without computing distances (the binary-mask path)."""
        return self.obj.inside(*self._coords(placement, z, xs, ys))

    def layer_inside_factors(
        self, placement: Placement, z: float, xs: np.ndarray, ys: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """(rows (H,), columns (W,)) boolean vectors whose outer and is :meth:`layer_inside`,
        when every test of the object reads rows alone or columns alone (a box or a
        cylinder's axis along the grid's axes); else None."""
        conds = getattr(self.obj, "inside_conditions", None)
        if conds is None:
            return None
        h, w = len(ys), len(xs)
        row, col = np.ones(h, dtype=bool), np.ones(w, dtype=bool)
        for c in conds(*self._coords(placement, z, xs, ys)):
            c = np.asarray(c)
            if c.size == 1:
                if not c.ravel()[0]:
                    return np.zeros(h, dtype=bool), col
            elif c.shape == (h, 1) and h != 1:
                row &= c[:, 0]
            elif c.shape == (1, w) and w != 1:
                col &= c[0]
            else:
                return None
        return row, col

    def points_sdf(
        self, placement: Placement, z: float, x: np.ndarray, y: np.ndarray
    ) -> np.ndarray:
        """Signed distance at build points (x[i], y[i]) of height z (1-D arrays)."""
        a, b, c = placement.layer_affine(z)  # python floats keep float32 points float32
        return self.obj.sdf(*(float(a[k]) * x + float(b[k]) * y + float(c[k]) for k in range(3)))

    @staticmethod
    def _coords(placement: Placement, z: float, xs: np.ndarray, ys: np.ndarray) -> list:
        a, b, c = placement.layer_affine(z)
        return [_affine_grid(a[k], b[k], c[k], xs, ys) for k in range(3)]


def _affine_grid(a: float, b: float, c: float, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """``a·x + b·y + c`` shaped (1, W), (H, 1) or (H, W): only what varies is stored."""
    a, b, c = float(a), float(b), float(c)  # python floats keep the dtype of xs and ys
    if a == 0.0 and b == 0.0:
        return np.full((1, 1), c, dtype=np.result_type(xs, ys))
    if b == 0.0:
        return (a * xs + c)[None, :]
    if a == 0.0:
        return (b * ys + c)[:, None]
    return (a * xs)[None, :] + (b * ys + c)[:, None]


@dataclass
class SliceSetup:
    """Everything needed to render any layer; small and picklable (sent to worker processes)."""

    printer: PrinterProfile
    shape: Shape
    placement: Placement
    layer_mm: float
    design: Design | None = None
    frame: str = "part"
    origin_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    antialias: str = "none"
    supersample: int = 4
    skin_mm: float = 0.0  # solid shell under the object's surface (dlpprep.design.skin)
    skin_faces: tuple[str, ...] = ("top", "bottom", "sides")
    grade: Any = None  # dlpprep.design.grading.Grade: C varying in space, N fixed

    @property
    def layer_count(self) -> int:
        return max(1, math.ceil(self.placement.height_mm / self.layer_mm - 1e-9))

    def layer_z(self, k: int) -> float:
        return (k + 0.5) * self.layer_mm


class Slicer:
    """Renders layer masks for a :class:`SliceSetup`."""

    def __init__(self, setup: SliceSetup):
        self.setup = setup
        pr = setup.printer
        self.width, self.height = pr.resolution
        self.px, self.py = pr.pixel_pitch_mm
        lo, hi = setup.placement.lo, setup.placement.hi
        margin = 1
        self.c0 = max(0, math.floor(lo[0] / self.px) - margin)
        self.c1 = min(self.width, math.ceil(hi[0] / self.px) + margin)
        self.r0 = max(0, math.floor(lo[1] / self.py) - margin)
        self.r1 = min(self.height, math.ceil(hi[1] / self.py) + margin)
        self.xs = (np.arange(self.c0, self.c1) + 0.5) * self.px
        self.ys = (np.arange(self.r0, self.r1) + 0.5) * self.py
        self._skin = None
        self._inside_cache: list[tuple[float, np.ndarray]] = []

    @property
    def window(self) -> tuple[int, int, int, int]:
        """(row0, row1, col0, col1) of the evaluated pixel window, before mirroring."""
        return self.r0, self.r1, self.c0, self.c1

    # -------------------------------------------------------------------- fields on the window

    def lattice_affine(self, z: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(a, b, c): the lattice's coordinates at build point (x, y, z) are a·x + b·y + c —
        the part's frame (the lattice turns with the part) or the printer's, shifted by the
        scaffold's origin_mm."""
        s = self.setup
        if s.frame == "machine":
            a, b = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
            c = np.array([0.0, 0.0, z])
        else:
            a, b, c = s.placement.layer_affine(z)
        return a, b, c + np.asarray(s.origin_mm, dtype=float)

    def lattice_value(self, z: float, xs: np.ndarray, ys: np.ndarray, derivatives: bool = False):
        """``g − C`` (network) or ``|g| − t`` (sheet) of the design on the grid, negative in the
        solid (and its x/y derivatives, per mm); C varies in space for a graded design."""
        sep, level = self._lattice_factors(z, xs, ys, derivatives)
        g = sep.value()
        sheet = self.setup.design.field_form == "sheet"  # |g| − t: a wall around the zero surface
        if sheet:
            sign = np.sign(g) if derivatives else None
            np.abs(g, out=g)
        g -= level
        if derivatives:
            gx, gy = sep.grad_xy()
            if sheet:
                gx *= sign
                gy *= sign
            return g, gx, gy
        return g

    def _graded_level(self, z: float, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Level constant of a graded design on the grid: (1, 1) per layer, else (H, W)-ish."""
        s, gr = self.setup, self.setup.grade
        if gr.axis is not None:
            a, b, c = s.placement.layer_affine(z)
            t = gr.fraction_along(_affine_grid(a[gr.axis], b[gr.axis], c[gr.axis], xs, ys))
        else:
            t = gr.fraction_depth(s.shape.layer_sdf(s.placement, z, xs, ys))
        return gr.level_at_fraction(t).astype(np.float32)

    def object_inside(self, z: float, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Boolean inside-the-object mask on the grid (a mesh fills its section directly);
        read-only. The last two on the window are kept: the checks' island classes reuse what
        rendering layers k and k−1 computed."""
        window = xs is self.xs and ys is self.ys
        if window:
            for zc, m in self._inside_cache:
                if zc == z:
                    return m
        shape, pl = self.setup.shape, self.setup.placement
        fill = getattr(shape, "layer_inside", None)
        inside = fill(pl, z, xs, ys) if fill is not None else shape.layer_sdf(pl, z, xs, ys) < 0
        out = np.broadcast_to(inside, (len(ys), len(xs)))
        if window:
            self._inside_cache = [*self._inside_cache[-1:], (z, out)]
        return out

    def skin_mask(self, k: int) -> np.ndarray | None:
        """Layer k's solid skin on the window (None without skin or on an empty layer)."""
        s = self.setup
        if s.skin_mm <= 0 or s.design is None:
            return None
        if self._skin is None:
            from dlpprep.design.skin import SkinField

            self._skin = SkinField(
                lambda j: self.object_inside(s.layer_z(j), self.xs, self.ys),
                s.layer_count,
                s.layer_mm,
                self.py,
                self.px,
                s.skin_mm,
                s.skin_faces,
            )
        return self._skin.mask(k)

    def solid_binary(
        self, z: float, xs: np.ndarray, ys: np.ndarray, skin: np.ndarray | None = None
    ) -> np.ndarray:
        """Boolean solid mask on the grid: inside the object and inside the lattice (or in
        ``skin``, a mask on the same grid)."""
        inside = self.object_inside(z, xs, ys)
        if self.setup.design is None:
            return inside
        rows = np.flatnonzero(inside.any(axis=1))
        if len(rows) == 0:
            return np.zeros(inside.shape, dtype=bool)
        cols = np.flatnonzero(inside.any(axis=0))
        r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
        # the lattice only where the object is on this layer (its section's bounding box)
        lattice = self.lattice_value(z, xs[c0:c1], ys[r0:r1]) < 0
        if skin is not None:
            lattice |= skin[r0:r1, c0:c1]
        out = np.zeros(inside.shape, dtype=bool)
        out[r0:r1, c0:c1] = lattice & inside[r0:r1, c0:c1]
        return out

    def _coverage_gradient(self, z: float, skin: np.ndarray | None = None) -> np.ndarray:
        """Coverage in [0, 1] per pixel from the fields and their gradients (one sample each):
        meshes and objects without a lattice (:meth:`_gradient_u8` does an implicit object's
        lattice)."""
        xs, ys, px, py = self.xs, self.ys, self.px, self.py
        shape, pl, hw = self.setup.shape, self.setup.placement, (len(self.ys), len(self.xs))
        implicit = isinstance(shape, ImplicitShape)
        cross_o = np.zeros(hw, dtype=bool)
        if implicit:  # |∇sdf| ≤ ~1: only pixels within a pixel of the edge need work
            sdf = np.asarray(
                np.broadcast_to(
                    shape.layer_sdf(pl, z, xs.astype(np.float32), ys.astype(np.float32)), hw
                ),
                dtype=np.float32,
            )
            cov, gx_o, gy_o = _sparse_coverage(sdf, px, py, cross_o)
        else:  # a sampled field (mesh): differences everywhere
            sdf = np.asarray(np.broadcast_to(shape.layer_sdf(pl, z, xs, ys), hw), dtype=np.float32)
            gx_o, gy_o = _central_differences(sdf, px, py)
            cov = edge_coverage(sdf, gx_o, gy_o, px, py, crossed=cross_o)
        if self.setup.design is None:
            return cov
        g, gx, gy = self.lattice_value(z, xs, ys, derivatives=True)
        cross_g = np.empty(hw, dtype=bool)
        cov_g = edge_coverage(g, gx, gy, px, py, crossed=cross_g)
        if skin is not None:  # skin pixels are solid wherever the object covers them
            cov_g[skin] = 1.0
            cross_g &= ~skin
        out = cov * cov_g
        both = np.flatnonzero(cross_o & cross_g)
        if both.size:  # a strut meets the wall inside the pixel: intersect the two tangent
            # half-planes on an 8×8 sub-grid of the pixel (cheap: only these pixels, linear)
            hpx, hpy = np.float32(0.5 * px), np.float32(0.5 * py)
            o = (sdf.ravel()[both], gx_o.ravel()[both] * hpx, gy_o.ravel()[both] * hpy)
            lat = (g.ravel()[both], gx.ravel()[both] * hpx, gy.ravel()[both] * hpy)
            out.ravel()[both] = _two_planes(*o, *lat)
        return out

    def _gradient_u8(self, z: float, skin: np.ndarray | None = None) -> np.ndarray:
        """The implicit-object branch of :meth:`_coverage_gradient`, straight to 8 bits.

        Every pixel no edge crosses is 0 or 255, so only crossed pixels carry a float
        coverage (same formulas and float32 values as :meth:`_coverage_gradient`). The
        lattice is evaluated in cache-sized row tiles of the object's section (its bounding
        rectangle plus one pixel), field and derivatives together, so nothing window-sized
        is float (:meth:`_lattice_tiles_u8`). A separable object (box) has its wall on its
        rectangle's border rows and columns alone.
        """
        xs, ys, px, py = self.xs, self.ys, self.px, self.py
        shape, pl, hw = self.setup.shape, self.setup.placement, (len(self.ys), len(self.xs))
        out = np.zeros(hw, dtype=np.uint8)
        rect = self._inside_rect(z)
        inside = None
        if rect is False:
            return out
        if rect is None:
            inside = np.ascontiguousarray(self.object_inside(z, xs, ys))
            band = np.flatnonzero(sign_band(inside))
            rows, cols = np.flatnonzero(inside.any(axis=1)), np.flatnonzero(inside.any(axis=0))
            if rows.size == 0:
                return out
            region = (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1)
        else:
            band = _rect_band(rect, *hw)
            region = rect
        # the lattice on the section's rectangle and one pixel round it (the band reaches
        # one pixel out); everything else is cut to 0 by the object
        r0, r1 = max(0, int(region[0]) - 1), min(hw[0], int(region[1]) + 1)
        c0, c1 = max(0, int(region[2]) - 1), min(hw[1], int(region[3]) + 1)
        band_g, band_hit, band_half = self._lattice_tiles_u8(z, out, (r0, r1, c0, c1), band)
        if skin is not None:
            out[skin] = 255
        if inside is not None:
            out *= inside
        else:
            _zero_outside(out, rect)
        # the lattice's own coverage at the band pixels (before the object cut it)
        in_cand = band_hit
        lat = (band_g < 0).astype(np.float32)
        lat[in_cand] = _half_span_area(
            band_g[in_cand], np.abs(band_half[0][in_cand]), np.abs(band_half[1][in_cand])
        )  # the same numbers as the crossed pixels' areas the tiles painted
        if skin is not None:
            sk = skin.ravel()[band]
            lat[sk], in_cand = 1.0, in_cand & ~sk
        keep = lat > 0
        idx, lattice_cov, in_cand = band[keep], lat[keep], in_cand[keep]
        g_b, hx_b, hy_b = band_g[keep], band_half[0][keep], band_half[1][keep]
        i, j = np.divmod(idx, hw[1])
        sdf_p, ox, oy = _object_edge(shape, pl, z, xs[j], ys[i], px, py)  # half changes
        ax, ay = np.abs(ox), np.abs(oy)
        crossed = np.abs(sdf_p) < ax + ay
        cov_o = (sdf_p < 0).astype(np.float32)
        cov_o[crossed] = _half_span_area(sdf_p[crossed], ax[crossed], ay[crossed])
        out.ravel()[idx] = _to_u8(lattice_cov * cov_o)
        sel = crossed & in_cand
        both = idx[sel]
        if both.size:  # as in _coverage_gradient: the two tangent half-planes on a sub-grid
            out.ravel()[both] = _to_u8(
                _two_planes(sdf_p[sel], ox[sel], oy[sel], g_b[sel], hx_b[sel], hy_b[sel])
            )
        return out

    def _lattice_tiles_u8(self, z: float, out: np.ndarray, region, band: np.ndarray):
        """Write the lattice's anti-aliased 8-bit coverage into ``out`` on ``region`` (r0, r1,
        c0, c1 of the window), by row tiles; return, at the window's flat indices ``band``
        (sorted, inside the region), the field, whether its tangent line crosses the pixel
        and its signed half changes across the pixel in x and y (∂g/∂x·px/2, ∂g/∂y·py/2).

        Per tile (~256 KB of float32, in cache): g and its two half changes as three small
        matrix products (the level folded into g's as one more rank-1 piece, the half pixel
        into the derivative factors), 0/255 from g's sign, and the pixels the tangent line
        crosses (|g| under the sum of the half changes' sizes) gathered for the area formula,
        which runs once per layer on all of them. Only the 8-bit output is window-sized."""
        w = len(self.xs)
        r0, r1, c0, c1 = region
        wr = c1 - c0
        sep, level = self._lattice_factors(z, self.xs, self.ys, derivatives=True)
        sheet = self.setup.design.field_form == "sheet"  # |g| − t: a wall around the zero surface
        v = sep.v[:, c0:c1]
        hx_v = np.ascontiguousarray(sep.dv[:, c0:c1]) * np.float32(0.5 * self.px)
        hy_u = sep.du * np.float32(0.5 * self.py)
        u_g, v_g, level_left = sep.u, np.ascontiguousarray(v), level
        if not sheet and np.ndim(level) == 0:  # g − level = [u, 1]·[v; −level]
            u_g = np.concatenate((sep.u, np.ones((len(sep.u), 1), np.float32)), axis=1)
            v_g = np.concatenate((v, np.full((1, wr), -level, np.float32)))
            level_left = None
        step = max(1, AA_TILE_BYTES // (4 * max(1, wr)))
        buf = np.empty((min(step, max(1, r1 - r0)), wr), dtype=np.float32)
        ag, hx, hy, hb = (np.empty_like(buf) for _ in range(4))
        hit_b = np.empty(buf.shape, dtype=bool)
        # band pixels by tile: band is sorted by flat index, so each tile's are one run
        tile_starts = np.arange(r0, r1, step)
        cuts = np.searchsorted(band, np.append(tile_starts, r1) * w)
        bi, bj = np.divmod(band, w)
        band_g, band_hx, band_hy = (np.zeros(band.size, dtype=np.float32) for _ in range(3))
        band_hit = np.zeros(band.size, dtype=bool)
        found = _Crossings(max(1024, (r1 - r0) * wr // 16))
        for t, r in enumerate(tile_starts):
            n = min(r + step, r1) - r
            g, a_t, hx_t, hy_t, h = buf[:n], ag[:n], hx[:n], hy[:n], hb[:n]
            np.matmul(u_g[r : r + n], v_g, out=g)
            np.matmul(sep.u[r : r + n], hx_v, out=hx_t)
            np.matmul(hy_u[r : r + n], v, out=hy_t)
            ba, bb = cuts[t], cuts[t + 1]
            loc = (bi[ba:bb] - r) * wr + (bj[ba:bb] - c0)  # band's flat indices in the tile
            if sheet:  # |g|: its derivatives take g's sign (only the band's keep their sign)
                sign = np.sign(g.ravel()[loc])
                np.abs(g, out=g)
            if level_left is not None:
                g -= level_left if np.ndim(level_left) == 0 else level_left[r : r + n, c0:c1]
            dst = out[r : r + n, c0:c1]
            np.less(g, 0, out=dst.view(np.bool_))
            dst *= np.uint8(255)
            band_g[ba:bb] = g.ravel()[loc]
            band_hx[ba:bb] = hx_t.ravel()[loc]
            band_hy[ba:bb] = hy_t.ravel()[loc]
            if sheet:
                band_hx[ba:bb] *= sign
                band_hy[ba:bb] *= sign
            # the tangent line crosses the pixel where |g| < |hx| + |hy|, tested on the whole
            # tile while it is in cache (~1 pixel in 20 is hit)
            np.abs(hx_t, out=hx_t)
            np.abs(hy_t, out=hy_t)
            np.add(hx_t, hy_t, out=h)
            np.abs(g, out=a_t)
            hit = np.flatnonzero(np.less(a_t, h, out=hit_b[:n]))
            if wr == w:  # the tile is whole rows of the window
                at = hit + r * w
            else:
                ti, tj = np.divmod(hit, wr)
                at = (ti + r) * w + (tj + c0)
            found.add(at, hit, g, hx_t, hy_t)
            band_hit[ba:bb] = hit_b[:n].ravel()[loc]
        _paint_crossed(out, found)
        return band_g, band_hit, (band_hx, band_hy)

    def _lattice_factors(self, z: float, xs: np.ndarray, ys: np.ndarray, derivatives: bool = False):
        """(separable lattice field on the grid xs × ys, with its derivative factors if asked;
        its level: a number, or an array that broadcasts to (len(ys), len(xs)) for a grade) at
        height z."""
        s, d = self.setup, self.setup.design
        assert d is not None
        a, b, c = self.lattice_affine(z)
        sep = separable_layer(
            d.poly, d.period_coefficient_per_mm, a, b, c, xs, ys, derivatives=derivatives
        )
        if s.grade is None:
            return sep, np.float32(d.level_constant)
        lv = self._graded_level(z, xs, ys)
        return sep, (np.broadcast_to(lv, (len(ys), len(xs))) if lv.size > 1 else lv.reshape(()))

    def _coverage_supersample(self, z: float, skin: np.ndarray | None = None) -> np.ndarray:
        """Reference coverage: k×k samples per pixel, averaged (rows in strips to bound memory)."""
        k = self.setup.supersample
        offs = (np.arange(k) + 0.5) / k - 0.5
        sub_x = (self.xs[:, None] + offs[None, :] * self.px).ravel()
        out = np.empty((len(self.ys), len(self.xs)), dtype=np.float32)
        strip = max(1, 2_000_000 // max(1, len(sub_x) * k))
        for r in range(0, len(self.ys), strip):
            ys = self.ys[r : r + strip]
            sub_y = (ys[:, None] + offs[None, :] * self.py).ravel()
            sub_skin = (
                None
                if skin is None
                else np.repeat(np.repeat(skin[r : r + len(ys)], k, axis=0), k, axis=1)
            )
            solid = self.solid_binary(z, sub_x, sub_y, sub_skin).astype(np.float32)
            out[r : r + len(ys)] = solid.reshape(len(ys), k, len(self.xs), k).mean(axis=(1, 3))
        return out

    # -------------------------------------------------------------------- layers

    def window_mask(self, k: int) -> np.ndarray:
        """uint8 mask of layer k on the evaluated window (not mirrored)."""
        z = self.setup.layer_z(k)
        mode = self.setup.antialias
        skin = self.skin_mask(k)
        if mode == "none":
            out = np.empty((len(self.ys), len(self.xs)), dtype=np.uint8)
            self.binary_into(k, out)
            return out
        if mode == "gradient":
            if self.setup.design is not None and isinstance(self.setup.shape, ImplicitShape):
                return self._gradient_u8(z, skin)
            cov = self._coverage_gradient(z, skin)
        else:
            cov = self._coverage_supersample(z, skin)
        return np.rint(cov * 255.0).astype(np.uint8)

    def binary_into(self, k: int, out: np.ndarray) -> int:
        """Write binary layer k (0/255) into every pixel of ``out``, a uint8 array shaped as
        the window (its old content is overwritten); return the number of solid pixels.

        A box (or a grid-aligned cylinder axis) is a rectangle of rows × columns on the
        layer: the lattice is then tested on that rectangle alone, in cache-sized row tiles,
        straight into ``out`` (no full-window float field, no inside mask, no copy), the
        solid counted per tile while it is in cache, and only the rest of the window zeroed."""
        z = self.setup.layer_z(k)
        skin = self.skin_mask(k)
        rect = self._inside_rect(z) if skin is None and self.setup.grade is None else None
        if rect is None:
            solid = self.solid_binary(z, self.xs, self.ys, skin)
            np.multiply(solid.view(np.uint8), np.uint8(255), out=out)
            return int(np.count_nonzero(solid))
        if rect is False:
            out[...] = 0
            return 0
        r0, r1, c0, c1 = rect
        _zero_outside(out, rect)
        view = out[r0:r1, c0:c1]
        if self.setup.design is None:
            view[...] = 255
            return view.size
        return self._lattice_solid_into(z, self.xs[c0:c1], self.ys[r0:r1], view)

    def _inside_rect(self, z: float):
        """(r0, r1, c0, c1) when the object's section is a rectangle of the window, False when
        it is empty, None when it is not separable."""
        fac = getattr(self.setup.shape, "layer_inside_factors", None)
        got = fac(self.setup.placement, z, self.xs, self.ys) if fac is not None else None
        if got is None:
            return None
        rows, cols = np.flatnonzero(got[0]), np.flatnonzero(got[1])
        if rows.size == 0 or cols.size == 0:
            return False
        if rows[-1] - rows[0] + 1 != rows.size or cols[-1] - cols[0] + 1 != cols.size:
            return None
        return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1

    def _lattice_solid_into(self, z: float, xs: np.ndarray, ys: np.ndarray, out: np.ndarray) -> int:
        """``out`` (uint8 view) = 255 where the lattice is solid, by row tiles of ~512 KB;
        returns the number of solid pixels."""
        sep, level = self._lattice_factors(z, xs, ys)  # (no grade: binary_into checked)
        sheet = self.setup.design.field_form == "sheet"
        step = max(1, TILE_BYTES // (4 * max(1, len(xs))))
        buf = np.empty((min(step, len(ys)), len(xs)), dtype=np.float32)
        solid = 0
        for r in range(0, len(ys), step):
            u = sep.u[r : r + step]
            g = buf[: len(u)]
            np.matmul(u, sep.v, out=g)
            if sheet:
                np.abs(g, out=g)
            # g − C < 0 ⇔ g < C exactly in IEEE arithmetic (the sign of a rounded difference
            # is that of the exact one), so one comparison replaces subtract-and-compare
            dst = out[r : r + len(u)]
            np.less(g, level, out=dst.view(np.bool_))
            solid += int(np.count_nonzero(dst))
            dst *= np.uint8(255)
        return solid

    def layer(self, k: int) -> np.ndarray:
        """Full-frame uint8 image of layer k as the projector shows it (mirror applied)."""
        return frame_image(self.setup.printer, self.window, self.window_mask(k))


def _to_u8(cov: np.ndarray) -> np.ndarray:
    """Coverage (float32) to the 8-bit grey level, as :meth:`Slicer.window_mask` rounds it."""
    return np.rint(np.asarray(cov, dtype=np.float32) * 255.0).astype(np.uint8)


class _Crossings:
    """The crossed pixels of a layer's tiles, gathered into buffers that grow by doubling:
    window flat index, g and the half changes' sizes |hx|, |hy| (no per-tile lists to join)."""

    def __init__(self, capacity: int):
        self.n = 0
        self.at = np.empty(capacity, dtype=np.int64)
        self.vals = np.empty((3, capacity), dtype=np.float32)

    def add(self, at: np.ndarray, hit: np.ndarray, g: np.ndarray, hx: np.ndarray, hy: np.ndarray):
        """Append a tile's crossed pixels: ``at`` their window flat indices, ``hit`` their flat
        indices in the tile's arrays g, |hx|, |hy|."""
        m, a = hit.size, self.n
        if a + m > self.at.size:
            cap = max(2 * self.at.size, a + m)
            self.at = np.concatenate((self.at[:a], np.empty(cap - a, dtype=np.int64)))
            grown = np.empty((3, cap), dtype=np.float32)
            grown[:, :a] = self.vals[:, :a]
            self.vals = grown
        self.at[a : a + m] = at
        v = self.vals[:, a : a + m]
        v[0], v[1], v[2] = g.ravel()[hit], hx.ravel()[hit], hy.ravel()[hit]
        self.n = a + m


def _paint_crossed(out: np.ndarray, found: _Crossings) -> None:
    """Write the lattice's pixel areas where its tangent line crosses (``found``) into
    ``out`` (the window, 8 bits)."""
    if found.n:
        out.ravel()[found.at[: found.n]] = _to_u8(_half_span_area(*found.vals[:, : found.n]))


def _object_edge(shape, pl, z, x, y, px, py):
    """Object distance at pixel centres (x, y) and, within a pixel of the wall, its signed half
    changes across the pixel in x and y (∂sdf/∂x·px/2, ∂sdf/∂y·py/2: the exact differences a
    quarter pixel either side of the centre; zero elsewhere); float32."""
    x32, y32 = x.astype(np.float32), y.astype(np.float32)
    sdf_p = shape.points_sdf(pl, z, x32, y32).astype(np.float32)
    near = np.flatnonzero(np.abs(sdf_p) < np.float32(px + py))
    xn, yn = x[near], y[near]
    dx, dy = 0.25 * px, 0.25 * py
    hx = np.zeros_like(sdf_p)
    hy = np.zeros_like(sdf_p)
    hx[near] = shape.points_sdf(pl, z, xn + dx, yn) - shape.points_sdf(pl, z, xn - dx, yn)
    hy[near] = shape.points_sdf(pl, z, xn, yn + dy) - shape.points_sdf(pl, z, xn, yn - dy)
    return sdf_p, hx, hy


def _two_planes(f_a, hx_a, hy_a, f_b, hx_b, hy_b) -> np.ndarray:
    """Coverage of the intersection of two tangent half-planes on an 8×8 pixel sub-grid: each
    field at the centre and its signed half changes across the pixel (∂f/∂x·px/2, ∂f/∂y·py/2)."""
    off = ((np.arange(8) + 0.5) / 4 - 1).astype(np.float32)  # sub-pixel centres, −1 … 1
    sx, sy = np.tile(off, 8)[None, :], np.repeat(off, 8)[None, :]
    ia = (f_a[:, None] + hx_a[:, None] * sx + hy_a[:, None] * sy) < 0
    ib = (f_b[:, None] + hx_b[:, None] * sx + hy_b[:, None] * sy) < 0
    return (ia & ib).mean(axis=1).astype(np.float32)


def _zero_outside(out: np.ndarray, rect: tuple[int, int, int, int]) -> None:
    """Zero ``out`` outside rows r0..r1 × columns c0..c1."""
    r0, r1, c0, c1 = rect
    out[:r0] = 0
    out[r1:] = 0
    out[:, :c0] = 0
    out[:, c1:] = 0


def _rect_band(rect: tuple[int, int, int, int], h: int, w: int) -> np.ndarray:
    """Sorted flat indices of :func:`sign_band` of a rectangle's inside mask on an h × w grid,
    in closed form: the rectangle grown by one pixel (within the grid) less its interior,
    the pixels whose 8 neighbours in the grid are all inside (a side on the grid's edge has
    no outside neighbour there)."""
    r0, r1, c0, c1 = rect
    dr0, dr1, dc0, dc1 = max(0, r0 - 1), min(h, r1 + 1), max(0, c0 - 1), min(w, c1 + 1)
    ir0, ir1 = r0 + (r0 > 0), r1 - (r1 < h)
    ic0, ic1 = c0 + (c0 > 0), c1 - (c1 < w)
    if r0 >= r1 or c0 >= c1 or dr0 >= dr1 or dc0 >= dc1:
        return np.zeros(0, dtype=np.int64)
    full = np.arange(dc0, dc1, dtype=np.int64)
    if ir0 >= ir1 or ic0 >= ic1:  # no interior: the whole grown rectangle
        return (np.arange(dr0, dr1, dtype=np.int64)[:, None] * w + full[None, :]).ravel()
    sides = np.concatenate((np.arange(dc0, ic0), np.arange(ic1, dc1))).astype(np.int64)
    parts = [
        np.arange(dr0, ir0, dtype=np.int64)[:, None] * w + full[None, :],
        np.arange(ir0, ir1, dtype=np.int64)[:, None] * w + sides[None, :],
        np.arange(ir1, dr1, dtype=np.int64)[:, None] * w + full[None, :],
    ]
    return np.concatenate([q.ravel() for q in parts])


def sign_band(inside: np.ndarray) -> np.ndarray:
    """Pixels that differ from one of their 8 neighbours: where an edge can cross a pixel."""
    band = np.zeros_like(inside)
    h, w = inside.shape
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):  # each pair of neighbours once
        ca = slice(0, w - dc) if dc >= 0 else slice(-dc, w)  # columns of the first pixel
        cb = slice(dc, w) if dc >= 0 else slice(0, w + dc)  # ... and of its neighbour
        diff = inside[: h - dr, ca] != inside[dr:, cb]
        band[: h - dr, ca] |= diff
        band[dr:, cb] |= diff
    return band


def _sparse_coverage(
    sdf: np.ndarray, px: float, py: float, crossed: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coverage of a distance-like field, computed only within a pixel of its zero level.

    Returns coverage and the (zero elsewhere) in-plane gradient by central differences;
    sets ``crossed`` where the tangent line crosses the pixel.
    """
    h, w = sdf.shape
    cov = np.less(sdf, 0).view(np.uint8).astype(np.float32)
    gx = np.zeros_like(sdf)
    gy = np.zeros_like(sdf)
    tmp = np.abs(sdf)
    idx = np.flatnonzero(tmp < np.float32(px + py))
    if idx.size == 0:
        return cov, gx, gy
    i, j = np.divmod(idx, w)
    jl, jr = np.maximum(j - 1, 0), np.minimum(j + 1, w - 1)
    il, ir = np.maximum(i - 1, 0), np.minimum(i + 1, h - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        fx = (sdf[i, jr] - sdf[i, jl]) / ((jr - jl) * np.float32(px))
        fy = (sdf[ir, j] - sdf[il, j]) / ((ir - il) * np.float32(py))
    fx = np.nan_to_num(fx, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)
    fy = np.nan_to_num(fy, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)
    f = sdf.ravel()[idx]
    half = np.abs(fx) * np.float32(0.5 * px) + np.abs(fy) * np.float32(0.5 * py)
    hit = np.abs(f) < half
    idx, f, fx, fy = idx[hit], f[hit], fx[hit], fy[hit]
    cov.ravel()[idx] = _pixel_area(f, fx, fy, px, py)
    gx.ravel()[idx] = fx
    gy.ravel()[idx] = fy
    crossed.ravel()[idx] = True
    return cov, gx, gy


def _central_differences(f: np.ndarray, px: float, py: float) -> tuple[np.ndarray, np.ndarray]:
    """(∂f/∂x, ∂f/∂y) per mm: central inside, one-sided at the window's edges."""
    gx = np.empty_like(f)
    gy = np.empty_like(f)
    h, w = f.shape
    if w > 1:
        np.subtract(f[:, 2:], f[:, :-2], out=gx[:, 1:-1])
        gx[:, 1:-1] *= np.float32(0.5 / px)
        gx[:, 0] = (f[:, 1] - f[:, 0]) / np.float32(px)
        gx[:, -1] = (f[:, -1] - f[:, -2]) / np.float32(px)
    else:
        gx[:] = 0
    if h > 1:
        np.subtract(f[2:], f[:-2], out=gy[1:-1])
        gy[1:-1] *= np.float32(0.5 / py)
        gy[0] = (f[1] - f[0]) / np.float32(py)
        gy[-1] = (f[-1] - f[-2]) / np.float32(py)
    else:
        gy[:] = 0
    return gx, gy


def frame_image(
    printer: PrinterProfile, window: tuple[int, int, int, int], mask: np.ndarray
) -> np.ndarray:
    """The full projector frame with ``mask`` at ``window`` (row0, row1, col0, col1), black
    elsewhere, then the profile's mirror (a view: no copy)."""
    rx, ry = printer.resolution
    r0, r1, c0, c1 = window
    img = np.zeros((ry, rx), dtype=np.uint8)
    img[r0:r1, c0:c1] = mask
    pj = printer.projector
    if pj.mirror_x:
        img = img[:, ::-1]
    if pj.mirror_y:
        img = img[::-1, :]
    return img


def edge_coverage(
    f: np.ndarray,
    fx: np.ndarray,
    fy: np.ndarray,
    px: float,
    py: float,
    crossed: np.ndarray | None = None,
) -> np.ndarray:
    """Area of each pixel on the solid side (f < 0) of the tangent line of f's zero level.

    The line is ``f + fx·dx + fy·dy = 0`` around the pixel centre; the exact area of a
    px × py rectangle on one side of a line is piecewise quadratic/linear in its offset.
    Only pixels the line crosses need the formula; ``crossed``, if given, receives their mask.
    """
    f = np.asarray(f, dtype=np.float32)
    half_span = np.abs(fx, dtype=np.float32)  # half the change of f across the pixel
    half_span *= np.float32(0.5 * px)
    tmp = np.abs(fy, dtype=np.float32)
    tmp *= np.float32(0.5 * py)
    half_span += tmp
    np.abs(f, out=tmp)
    partial = np.less(tmp, half_span, out=crossed)  # the tangent line crosses the pixel
    out = np.less(f, 0).view(np.uint8).astype(np.float32)
    idx = np.flatnonzero(partial)
    if idx.size == 0:
        return out
    # only crossed pixels need the area formula (a small fraction of a layer)
    fxp = np.asarray(fx, dtype=np.float32).ravel()[idx]
    fyp = np.asarray(fy, dtype=np.float32).ravel()[idx]
    area = _pixel_area(f.ravel()[idx], fxp, fyp, px, py)
    out.ravel()[idx] = area
    return out


def _pixel_area(f: np.ndarray, fx: np.ndarray, fy: np.ndarray, px: float, py: float) -> np.ndarray:
    """Area fraction of a px × py pixel where ``f + fx·dx + fy·dy < 0`` (1-D arrays, taken as
    float32; float32 out): :func:`_half_span_area` of the field's half changes across it."""
    f, fx, fy = (np.asarray(a, dtype=np.float32) for a in (f, fx, fy))
    hx = np.abs(fx)
    hx *= np.float32(0.5 * px)
    hy = np.abs(fy)
    hy *= np.float32(0.5 * py)
    return _half_span_area(f, hx, hy)


def _half_span_area(f: np.ndarray, hx: np.ndarray, hy: np.ndarray) -> np.ndarray:
    """Area fraction of a pixel on the solid side (< 0) of the line ``f + hx·u + hy·v = 0``,
    u, v ∈ [−1, 1] across it: f the field at the centre, hx, hy ≥ 0 half its change across
    the pixel in x and y (|∂f/∂x|·px/2, |∂f/∂y|·py/2); float32 arrays in and out.

    Exact for the line. With lo ≤ hi the two half changes and t = lo + hi − |f| (clamped to
    ≥ 0) how far the thinner side reaches in from its corner, that side's area is the corner's
    triangle min(t, 2·lo)²/(8·lo·hi) plus the strip beyond it, max(t − 2·lo, 0)/(2·hi): one
    formula, no branch per pixel, exactly 0 where the line misses the pixel. The solid side is
    the thinner one where f ≥ 0, the thicker (1 − area) where f < 0. Rounding: ~1e-7."""
    eps = np.float32(1e-30)
    lo, hi = np.minimum(hx, hy), np.maximum(hx, hy)
    t = lo + hi
    t -= np.abs(f)
    np.maximum(t, 0, out=t)
    two_lo, two_hi = lo + lo, np.maximum(hi + hi, eps)
    area = t - two_lo
    np.maximum(area, 0, out=area)
    area /= two_hi
    corner = np.minimum(t, two_lo)
    corner *= corner
    den = lo * two_hi
    den *= np.float32(4.0)
    corner /= np.maximum(den, eps, out=den)
    area += corner  # the thinner side's area, 0 … ½
    np.subtract(np.float32(0.5), area, out=area)
    np.copysign(area, f + np.float32(0.0), out=area)  # + 0: a −0 centre counts as f ≥ 0
    np.subtract(np.float32(0.5), area, out=area)
    return np.clip(area, 0.0, 1.0, out=area)
