"""Supports: tapered pillars (implicit cylinders and cones) from the pad to the part's underside.

Where they go is decided on the object's outer envelope (its inside test, never the lattice), so
no pillar enters a pore: a coarse height map ``H(x, y)`` of the envelope's underside is sampled
from the shape layer by layer; a point needs support if it is a lowest point (a local minimum of
``H``) or lies on a downward-facing surface steeper than ``angle_deg`` from vertical (for the
surface ``z = H``, ``sin θ = 1/√(1 + |∇H|²)``). One pillar per ``spacing_mm`` cell; inside a cell
the contact goes where the lattice is most solid just above the surface, so tips meet struts.

A pillar is a cylinder of ``diameter_mm`` up to ``tip_length_mm`` below the contact, then a cone
down to ``tip_diameter_mm`` (small, to break off), then that tip up to the contact. Its layer
cross-section is a disc, so the layer field is the exact planar distance ``|q − c| − r(z)``;
it is clipped to outside the object and combined with the part by ``min`` (union).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from dlpprep.design.architecture import Design
from dlpprep.placement import Placement


def _ndimage():
    """scipy.ndimage, imported on first use (it costs ~0.3 s of every CLI start otherwise)."""
    from scipy import ndimage

    return ndimage


@dataclass(frozen=True)
class SupportParams:
    tip_diameter_mm: float = 0.3
    diameter_mm: float = 0.4
    angle_deg: float = 30.0
    spacing_mm: float = 2.5
    height_mm: float = 1.0  # clearance between the pad and the part's lowest point
    tip_length_mm: float = 0.6


@dataclass
class Supports:
    """Pillars of one part: contact points (build mm), pillar base height."""

    x: np.ndarray
    y: np.ndarray
    z_top: np.ndarray
    z_base: float
    params: SupportParams
    kinds: np.ndarray  # "lowest", "overhang" or "stub" per pillar

    def __len__(self) -> int:
        return len(self.x)

    def count(self, kind: str) -> int:
        """Pillars of one kind."""
        return int(np.count_nonzero(self.kinds == kind))

    def subset(self, kind: str, below_z: float | None = None) -> Supports:
        """The pillars of one kind (with contacts at or above ``below_z`` when given)."""
        m = self.kinds == kind
        if below_z is not None:
            m &= self.z_top >= below_z
        return replace(self, x=self.x[m], y=self.y[m], z_top=self.z_top[m], kinds=self.kinds[m])

    def with_tips(self, x, y, z_top: float, kind: str) -> Supports:
        """These pillars plus tips at (x[i], y[i]) with contacts at ``z_top`` (mm)."""
        n = len(x)
        return replace(
            self,
            x=np.concatenate([self.x, np.asarray(x, dtype=float)]),
            y=np.concatenate([self.y, np.asarray(y, dtype=float)]),
            z_top=np.concatenate([self.z_top, np.full(n, float(z_top))]),
            kinds=np.concatenate([self.kinds, np.array([kind] * n, dtype=object)]),
        )

    @property
    def z_max(self) -> float:
        return float(self.z_top.max()) + self.params.tip_diameter_mm + 0.2 if len(self) else 0.0

    def radius(self, z: float) -> np.ndarray:
        """Pillar radius at height z (0 where a pillar is absent)."""
        p = self.params
        below = self.z_top - z  # distance under the contact
        frac = np.clip(below / max(p.tip_length_mm, 1e-9), 0.0, 1.0)
        r = p.tip_diameter_mm / 2 + (p.diameter_mm - p.tip_diameter_mm) / 2 * frac
        active = (z >= self.z_base) & (z <= self.z_top + p.tip_diameter_mm + 0.2)
        return np.where(active, r, 0.0)

    def layer_sdf(self, z: float, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Planar signed distance of the union of pillars at height z on the grid (mm): exact
        within a pixel or more around each disc, ``inf`` further away. All pillars at once:
        one stamp of pixel offsets per pillar, merged with ``np.minimum.at``."""
        out = np.full((len(ys), len(xs)), np.inf, dtype=np.float32)
        st = self._stamps(z, xs, ys, None)
        if st is not None:
            ic, jc, d = st
            np.minimum.at(out, (ic, jc), d)
        return out

    def layer_mask(
        self, z: float, xs: np.ndarray, ys: np.ndarray, select: np.ndarray | None = None
    ) -> np.ndarray:
        """``layer_sdf(z, xs, ys) < 0`` of the pillars in ``select`` (a boolean per pillar;
        all when None), without the distance image: the stamps' pixels inside a disc are set."""
        out = np.zeros((len(ys), len(xs)), dtype=bool)
        st = self._stamps(z, xs, ys, select)
        if st is not None:
            ic, jc, d = st
            inside = d < 0
            out[ic[inside], jc[inside]] = True
        return out

    def _stamps(self, z: float, xs: np.ndarray, ys: np.ndarray, select: np.ndarray | None):
        """(row, col, float32 distance) of every stamp pixel on the grid of the active pillars
        (in ``select``) at height z; None when there is none."""
        r = self.radius(z)
        on = r > 0
        if select is not None:
            on &= select
        on = np.flatnonzero(on)
        if not len(xs) or not len(ys) or not len(on):
            return None
        px = float(xs[1] - xs[0]) if len(xs) > 1 else 1.0
        py = float(ys[1] - ys[0]) if len(ys) > 1 else 1.0
        rmax = float(r[on].max())
        hx, hy = int(math.ceil(rmax / px)) + 1, int(math.ceil(rmax / py)) + 1
        cx = np.floor((self.x[on] - xs[0]) / px).astype(np.int64)
        cy = np.floor((self.y[on] - ys[0]) / py).astype(np.int64)
        jj = cx[:, None, None] + np.arange(-hx, hx + 2)[None, None, :]
        ii = cy[:, None, None] + np.arange(-hy, hy + 2)[None, :, None]
        jj, ii = np.broadcast_arrays(jj, ii)
        ok = (jj >= 0) & (jj < len(xs)) & (ii >= 0) & (ii < len(ys))
        jc, ic = np.clip(jj, 0, len(xs) - 1), np.clip(ii, 0, len(ys) - 1)
        dx = xs[jc] - self.x[on][:, None, None]
        dy = ys[ic] - self.y[on][:, None, None]
        d = (np.sqrt(dx * dx + dy * dy) - r[on][:, None, None]).astype(np.float32)
        return ic[ok], jc[ok], d[ok]

    def volume_mm3(self) -> float:
        """Analytic volume of the pillars before clipping (cylinder + frustum + tip)."""
        p = self.params
        r_, R = p.tip_diameter_mm / 2, p.diameter_mm / 2
        total = 0.0
        for zt in self.z_top:
            cone = min(p.tip_length_mm, zt - self.z_base)
            rb = r_ + (R - r_) * cone / max(p.tip_length_mm, 1e-9)
            total += math.pi * cone / 3 * (rb * rb + rb * r_ + r_ * r_)
            total += math.pi * R * R * max(0.0, zt - self.z_base - p.tip_length_mm)
        return total

    def to_dict(self) -> dict:
        return {
            "count": len(self),
            "lowest_points": self.count("lowest"),
            "overhangs": self.count("overhang"),
            "stubs": self.count("stub"),
            "base_z_mm": round(self.z_base, 6),
            "contacts_mm": [
                [round(float(a), 4), round(float(b), 4), round(float(c), 4)]
                for a, b, c in zip(self.x, self.y, self.z_top, strict=True)
            ],
        }


def _inside(shape, placement: Placement, z: float, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """The envelope's inside test on a grid, without distances where the shape offers it (a
    mesh's distance is a 2-D distance transform per call)."""
    if hasattr(shape, "layer_inside"):
        return shape.layer_inside(placement, z, xs, ys)
    return shape.layer_sdf(placement, z, xs, ys) < 0


def underside_height_map(shape, placement: Placement, grid_mm: float, dz_mm: float):
    """(xs, ys, H): the lowest build z at which each grid point is inside the object's envelope
    (inf where the object never covers it), sampled every ``dz_mm`` from the part's bottom."""
    lo, hi = placement.lo, placement.hi
    nx = max(2, int(math.ceil((hi[0] - lo[0]) / grid_mm)))
    ny = max(2, int(math.ceil((hi[1] - lo[1]) / grid_mm)))
    xs = lo[0] + (np.arange(nx) + 0.5) * (hi[0] - lo[0]) / nx
    ys = lo[1] + (np.arange(ny) + 0.5) * (hi[1] - lo[1]) / ny
    h = np.full((ny, nx), np.inf)
    z = lo[2] + dz_mm / 2
    while z < hi[2]:
        inside = np.broadcast_to(_inside(shape, placement, z, xs, ys), h.shape)
        new = inside & ~np.isfinite(h)
        h[new] = z - dz_mm / 2  # the surface lies within the half step below the sample
        if np.isfinite(h).all():
            break
        z += dz_mm
    return xs, ys, h


def _lattice(design: Design, placement: Placement, frame: str, origin, x, y, z) -> np.ndarray:
    b = np.stack([x, y, z])
    if frame == "machine":
        p = b
    else:
        p = placement.rotation.T @ (b - placement.translation[:, None])
    p = p + np.asarray(origin, dtype=float)[:, None]
    return design.field_at(p[0], p[1], p[2])


def plan_supports(
    shape,
    placement: Placement,
    params: SupportParams,
    z_base: float,
    layer_mm: float,
    design: Design | None = None,
    frame: str = "part",
    origin_mm=(0.0, 0.0, 0.0),
) -> Supports:
    """Contact points for one placed part (its placement already raised onto the supports)."""
    grid = max(0.1, 2 * layer_mm, params.spacing_mm / 40)
    xs, ys, h = underside_height_map(shape, placement, grid, layer_mm)
    finite = np.isfinite(h)
    hf = np.where(finite, h, np.nan)
    with np.errstate(invalid="ignore"):
        gy, gx = np.gradient(hf, ys, xs) if min(h.shape) > 1 else (hf * 0, hf * 0)
        slope = np.sqrt(gx * gx + gy * gy)
        sin_theta = 1.0 / np.sqrt(1.0 + slope * slope)  # angle of the surface from vertical
        overhang = (
            finite & np.isfinite(slope) & (sin_theta > math.sin(math.radians(params.angle_deg)))
        )
    lowest = finite & (
        h
        <= _ndimage().minimum_filter(
            np.where(finite, h, np.inf), size=3, mode="constant", cval=np.inf
        )
        + 1e-9
    )
    # keep pillars within the footprint
    rr = params.diameter_mm / 2
    inset = (
        (xs[None, :] >= placement.lo[0] + rr)
        & (xs[None, :] <= placement.hi[0] - rr)
        & (ys[:, None] >= placement.lo[1] + rr)
        & (ys[:, None] <= placement.hi[1] - rr)
    )
    lowest &= inset
    overhang &= inset
    score = np.zeros_like(h)
    cand = lowest | overhang
    if design is not None and cand.any():
        ii, jj = np.nonzero(cand)
        score[ii, jj] = _lattice(
            design, placement, frame, origin_mm, xs[jj], ys[ii], h[ii, jj] + layer_mm
        )
    cell_x = np.floor((xs - placement.lo[0]) / params.spacing_mm).astype(int)
    cell_y = np.floor((ys - placement.lo[1]) / params.spacing_mm).astype(int)
    picks: list[tuple[float, float, float, str]] = []
    for cy in np.unique(cell_y):
        rows = np.flatnonzero(cell_y == cy)
        for cx in np.unique(cell_x):
            cols = np.flatnonzero(cell_x == cx)
            sub = np.ix_(rows, cols)
            for mask, kind in ((lowest[sub], "lowest"), (overhang[sub], "overhang")):
                if mask.any():
                    s = np.where(mask, score[sub], np.inf)
                    i, j = np.unravel_index(int(np.argmin(s)), s.shape)
                    r, c = rows[i], cols[j]
                    picks.append((float(xs[c]), float(ys[r]), float(h[r, c]), kind))
                    break
    arr = np.array([p[:3] for p in picks], dtype=float).reshape(-1, 3)
    return Supports(
        arr[:, 0],
        arr[:, 1],
        arr[:, 2],
        z_base,
        params,
        np.array([p[3] for p in picks], dtype=object),
    )


def stub_tip(
    comp: np.ndarray,
    open_below: np.ndarray,
    xs: np.ndarray,
    ys: np.ndarray,
) -> tuple[float, float] | None:
    """Where a tip goes under a component of a layer that would start in mid-air (``comp``:
    its mask on its bounding box, whose pixel centres are ``xs``, ``ys``): the pixel centre
    (build mm) of its pixels whose column down to the pad is clear of the object
    (``open_below``, on the same box) that lies deepest inside the component (largest
    chessboard distance to its edge, so the tip's disc covers most of it; the first such
    pixel in raster order); None when no pixel of it can be reached."""
    nd = _ndimage()
    reach = comp & open_below
    if not reach.any():
        return None
    depth = nd.distance_transform_cdt(np.pad(comp, 1), metric="chessboard")[1:-1, 1:-1]
    r, c = np.unravel_index(int(np.argmax(np.where(reach, depth, -1))), comp.shape)
    return float(xs[c]), float(ys[r])
