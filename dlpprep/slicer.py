"""Slicer: sample the scaffold field directly at each layer's mid-plane and pixel centres.

Layer k covers ``[k·h, (k+1)·h]`` and is sampled at ``z = (k+½)·h``; pixel (row i, col j) has its
centre at ``x = (j+½)·p_x``, ``y = (i+½)·p_y`` in build coordinates, before the profile's mirror.
Only the pixel window under the part's bounding box is evaluated; the lattice is evaluated
separably (:mod:`dlpprep.design.tpms`). One layer is in memory at a time.

Masks are 8-bit: 255 solid, 0 void; with anti-aliasing, grey levels are pixel coverage.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from dlpprep.design.architecture import Design
from dlpprep.design.objects import ImplicitObject
from dlpprep.design.tpms import separable_layer
from dlpprep.placement import Placement
from dlpprep.profiles import PrinterProfile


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

    @staticmethod
    def _coords(placement: Placement, z: float, xs: np.ndarray, ys: np.ndarray) -> list:
        a, b, c = placement.layer_affine(z)
        return [_affine_grid(a[k], b[k], c[k], xs, ys) for k in range(3)]


def _affine_grid(a: float, b: float, c: float, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """``a·x + b·y + c`` shaped (1, W), (H, 1) or (H, W): only what varies is stored."""
    if a == 0.0 and b == 0.0:
        return np.full((1, 1), c)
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
    extra: dict = field(default_factory=dict)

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

    @property
    def window(self) -> tuple[int, int, int, int]:
        """(row0, row1, col0, col1) of the evaluated pixel window, before mirroring."""
        return self.r0, self.r1, self.c0, self.c1

    # -------------------------------------------------------------------- fields on the window

    def lattice_value(self, z: float, xs: np.ndarray, ys: np.ndarray, derivatives: bool = False):
        """``g − C`` (network) or ``|g| − t`` (sheet) of the design on the grid, negative in the
        solid (and its x/y derivatives, per mm); C varies in space for a graded design."""
        s = self.setup
        d = s.design
        assert d is not None
        if s.frame == "machine":
            a, b = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
            c = np.array([0.0, 0.0, z])
        else:
            a, b, c = s.placement.layer_affine(z)
        c = c + np.asarray(s.origin_mm, dtype=float)
        sep = separable_layer(
            d.poly, d.period_coefficient_per_mm, a, b, c, xs, ys, derivatives=derivatives
        )
        g = sep.value()
        level = np.float32(d.level_constant) if s.grade is None else self._graded_level(z, xs, ys)
        sheet = d.field_form == "sheet"  # |g| − t: a wall around the zero surface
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
        """Boolean inside-the-object mask on the grid (a mesh fills its section directly)."""
        shape, pl = self.setup.shape, self.setup.placement
        fill = getattr(shape, "layer_inside", None)
        inside = fill(pl, z, xs, ys) if fill is not None else shape.layer_sdf(pl, z, xs, ys) < 0
        return np.broadcast_to(inside, (len(ys), len(xs)))

    def skin_mask(self, k: int) -> np.ndarray | None:
        """Layer k's solid skin on the window (None without skin or on an empty layer)."""
        s = self.setup
        if s.skin_mm <= 0 or s.design is None:
            return None
        if self._skin is None:
            from dlpprep.design.skin import SkinField

            self._skin = SkinField(
                lambda j: self.object_inside(s.layer_z(j), self.xs, self.ys), s.layer_count,
                s.layer_mm, self.py, self.px, s.skin_mm, s.skin_faces,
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
        """Coverage in [0, 1] per pixel from the fields and their gradients (one sample each)."""
        xs, ys, px, py = self.xs, self.ys, self.px, self.py
        shape, pl, hw = self.setup.shape, self.setup.placement, (len(self.ys), len(self.xs))

        def sdf_at(x: np.ndarray, y: np.ndarray) -> np.ndarray:
            return np.broadcast_to(shape.layer_sdf(pl, z, x, y), hw).astype(np.float32)

        # in-plane gradient by central differences between neighbouring pixels (the sampled
        # field is all there is for a mesh); one sample a pixel
        sdf = sdf_at(xs, ys)
        if min(hw) > 1:
            gy_o, gx_o = np.gradient(sdf, np.float32(py), np.float32(px))
        else:
            gx_o = gy_o = np.zeros_like(sdf)
        cov = edge_coverage(sdf, gx_o, gy_o, px, py)
        if self.setup.design is None:
            return cov
        g, gx, gy = self.lattice_value(z, xs, ys, derivatives=True)
        cov_g = edge_coverage(g, gx, gy, px, py)
        if skin is not None:  # skin pixels are solid wherever the object covers them
            cov_g[skin] = 1.0
        both = (cov > 0) & (cov < 1) & (cov_g > 0) & (cov_g < 1)
        out = cov * cov_g
        if both.any():  # a strut meets the wall inside the pixel: intersect the two tangent
            # half-planes on an 8×8 sub-grid of the pixel (cheap: only these pixels, linear)
            off = ((np.arange(8) + 0.5) / 8 - 0.5).astype(np.float32)
            ox = np.tile(off, 8)[None, :] * np.float32(px)
            oy = np.repeat(off, 8)[None, :] * np.float32(py)
            ia = (sdf[both][:, None] + gx_o[both][:, None] * ox + gy_o[both][:, None] * oy) < 0
            ib = (g[both][:, None] + gx[both][:, None] * ox + gy[both][:, None] * oy) < 0
            out[both] = (ia & ib).mean(axis=1)
        return out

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
            sub_skin = None if skin is None else np.repeat(
                np.repeat(skin[r : r + len(ys)], k, axis=0), k, axis=1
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
            solid = self.solid_binary(z, self.xs, self.ys, skin)
            return solid.astype(np.uint8) * np.uint8(255)
        if mode == "gradient":
            cov = self._coverage_gradient(z, skin)
        else:
            cov = self._coverage_supersample(z, skin)
        return np.rint(cov * 255.0).astype(np.uint8)

    def layer(self, k: int) -> np.ndarray:
        """Full-frame uint8 image of layer k as the projector shows it (mirror applied)."""
        return frame_image(self.setup.printer, self.window, self.window_mask(k))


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
    f: np.ndarray, fx: np.ndarray, fy: np.ndarray, px: float, py: float
) -> np.ndarray:
    """Area of each pixel on the solid side (f < 0) of the tangent line of f's zero level.

    The line is ``f + fx·dx + fy·dy = 0`` around the pixel centre; the exact area of a
    px × py rectangle on one side of a line is piecewise quadratic/linear in its offset.
    """
    f = np.asarray(f, dtype=np.float32)
    a = np.abs(np.asarray(fx, dtype=np.float32)) * np.float32(px)  # change of f across pixel
    b = np.abs(np.asarray(fy, dtype=np.float32)) * np.float32(py)
    span = a + b
    out = (f < 0).astype(np.float32)
    partial = np.abs(f) < span * np.float32(0.5)  # the tangent line crosses the pixel
    if not partial.any():
        return out
    # only crossed pixels need the area formula (a small fraction of a layer)
    fp, ap, bp, sp = f[partial], a[partial], b[partial], span[partial]
    hi_, lo_ = np.maximum(ap, bp), np.minimum(ap, bp)
    s = sp * np.float32(0.5) - fp  # how far the solid half-plane reaches in, 0..span
    eps = np.float32(1e-12)
    two_ab = np.maximum(np.float32(2.0) * hi_ * lo_, eps)
    corner = s * s / two_ab
    middle = (s - lo_ * np.float32(0.5)) / np.maximum(hi_, eps)
    far = np.float32(1.0) - (sp - s) ** 2 / two_ab
    area = np.where(s < lo_, corner, np.where(s < hi_, middle, far))
    out[partial] = np.clip(area, 0.0, 1.0)
    return out
