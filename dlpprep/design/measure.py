"""Virtual measurements of a TPMS unit cell, as Walker et al. (2017, §2.6) made them, and more.

One 1 mm cell (N = 2π rad/mm) sampled on a node grid of ``grid`` points per axis, x_i = i/(grid−1)
mm (the paper: 749³; odd, so the cell centre and the space diagonal lie on samples). For each
level constant:

* **porosity, mesh** — marching cubes (Lorensen & Cline 1987; scikit-image's Lewiner variant)
  of the scaffold field, closed at the cell faces, solid volume by the divergence theorem:
  ``V = ∮ x n_x dA`` (F = x·e_x, div F = 1), summed triangle by triangle (exact for the mesh).
  With F = x·e_x, planes z = const contribute nothing, so the cell is processed in z slabs and
  the slab meshes never need closing: memory is one slab, whatever the grid.
  The cell faces are closed by one pad layer of a large positive value (void): the crossing on
  an edge to the pad lies within |f|/1e6 of the face, so the caps are the faces themselves.
* **porosity, voxels** — the fraction of void samples on the periodic grid (the node grid
  without its repeated last plane in each axis).
* **strut and pore along the feature line** (the [111] space diagonal for the gyroid) — the
  field at the grid's samples on that line, crossings refined by cubic interpolation through
  the four nearest samples, runs of solid and void averaged over the periodic line. Beside it
  the closed form of the calibration (:mod:`dlpprep.design.gyroid`, :mod:`.calibration`).
* **largest inscribed sphere of pore and strut** — ``scipy.ndimage.distance_transform_edt`` on
  a periodic sample (wrap-padded by half a cell) locates the sphere; its radius is then refined
  against the analytic surface (ray casting from the centre, the centre moved by Nelder–Mead to
  maximise the nearest hit), so it does not carry the EDT's half-voxel bias. Accuracy ~1 µm per
  1 mm cell (tested against the EDT converging on finer grids).
* **surface area per unit volume** — the area of the marching-cubes surface inside the cell
  (caps excluded) per cell volume (mm²/mm³ = 1/mm), and per solid volume. Fig. 8 (right).

All sizes in µm for the 1 mm cell; they scale as 1/N, porosity and ratios not at all.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass

import numpy as np
from scipy import ndimage
from scipy.optimize import minimize
from scipy.spatial import cKDTree
from skimage.measure import marching_cubes

from dlpprep.design import gyroid as gy
from dlpprep.design.calibration import FeatureLine, apply_field
from dlpprep.design.lattices import LATTICES
from dlpprep.design.tpms import TrigPolynomial, separable_layer

N_CELL = 2.0 * math.pi  # 1 mm cell
_PAD = np.float32(1e6)  # void beyond the faces: caps within |f|/1e6 of a grid step from the faces

Progress = Callable[[int], None] | None


@dataclass
class Row:
    """One level constant's measurements (1 mm cell; µm, fractions, 1/mm)."""

    level_constant: float
    porosity_mesh: float
    porosity_voxel: float
    porosity_calibration: float
    strut_um_111: float
    pore_um_111: float
    strut_um_closed: float
    pore_um_closed: float
    strut_um_sphere: float
    pore_um_sphere: float
    surface_area_per_volume_per_mm: float
    surface_area_per_solid_volume_per_mm: float
    paper_porosity_eq7: float | None = None
    paper_pore_um_eq9: float | None = None
    paper_strut_um_eq10: float | None = None

    def to_dict(self) -> dict:
        return asdict(self)


# ------------------------------------------------------------------------------ field on the cell


def cell_plane(
    poly: TrigPolynomial,
    form: str,
    level: float,
    xs: np.ndarray,
    z: float,
    n: float = N_CELL,
    ys: np.ndarray | None = None,
) -> np.ndarray:
    """Scaffold field (negative in the solid) on the plane at height z: rows y, columns x."""
    one, zero = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    ys = xs if ys is None else ys
    g = separable_layer(poly, n, one, zero, np.array([0.0, 0.0, z]), xs, ys).value()
    return apply_field(g, np.float32(level), form).astype(np.float32, copy=False)


def mesh_measures(
    poly: TrigPolynomial,
    form: str,
    level: float,
    grid: int,
    slab: int = 24,
    progress: Progress = None,
) -> tuple[float, float, float]:
    """(solid volume mm³, surface area mm², voxel solid fraction) of one 1 mm cell.

    Marching cubes per z slab of ``slab`` cube layers (memory ~ slab·grid² floats); the solid
    volume is ``Σ x̄·(n_x A)`` over the triangles, closed at the faces by the pad (module doc).
    """
    if grid < 5:
        raise ValueError("grid must be at least 5")
    h = 1.0 / (grid - 1)
    xs = np.arange(grid) * h
    volume = area = 0.0
    void_voxels = 0
    cap_eps = 1e-3 * h
    k0 = 0
    planes: dict[int, np.ndarray] = {}
    while k0 < grid - 1:
        k1 = min(grid - 1, k0 + slab)
        ks = list(range(k0 - (1 if k0 == 0 else 0), k1 + 1 + (1 if k1 == grid - 1 else 0)))
        block = np.empty((len(ks), grid + 2, grid + 2), dtype=np.float32)
        for i, k in enumerate(ks):
            if k < 0 or k > grid - 1:
                block[i] = _PAD
                continue
            p = planes.pop(k, None)
            if p is None:
                p = cell_plane(poly, form, level, xs, k * h)
                if k < grid - 1:  # voxels on the periodic grid (last plane repeats the first)
                    void_voxels += int(np.count_nonzero(p[:-1, :-1] >= 0))
            block[i, 1:-1, 1:-1] = p
            block[i, 0, :] = block[i, -1, :] = _PAD
            block[i, :, 0] = block[i, :, -1] = _PAD
            if k == k1:
                planes[k] = p  # shared with the next slab
        z0 = (ks[0]) * h
        if block.min() < 0 < block.max():
            v, f, _, _ = marching_cubes(block, 0.0, spacing=(h, h, h), allow_degenerate=False)
            v = v.astype(np.float64)
            v[:, 0] += z0
            v[:, 1:] -= h  # the pad column/row sits at −h
            tri = v[f]  # (T, 3, 3) in (z, y, x)
            cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]) * 0.5
            volume += float(np.sum(tri[:, :, 2].mean(axis=1) * cross[:, 2]))
            on_face = np.zeros(len(f), dtype=bool)
            for ax in range(3):
                c = tri[:, :, ax]
                on_face |= np.all(c <= cap_eps, axis=1) | np.all(c >= 1.0 - cap_eps, axis=1)
            area += float(np.linalg.norm(cross[~on_face], axis=1).sum())
        if progress:
            progress(k1 - k0)
        k0 = k1
    m = grid - 1
    return volume, area, 1.0 - void_voxels / m**3


# ------------------------------------------------------------------------------ chords on a line


def _cubic_root(y: np.ndarray, j: int) -> float:
    """Root in [j, j+1] of the cubic through samples j−1..j+2 (periodic y), as a sample offset."""
    n = len(y)
    pts = np.array([y[(j + d) % n] for d in (-1, 0, 1, 2)], dtype=np.float64)
    coef = np.polyfit(np.array([-1.0, 0.0, 1.0, 2.0]), pts, 3)
    roots = np.roots(coef)
    real = roots[np.abs(roots.imag) < 1e-9].real
    real = real[(real >= -1e-9) & (real <= 1 + 1e-9)]
    if len(real) == 0:  # fall back to the linear crossing
        return j + pts[1] / (pts[1] - pts[2])
    return j + float(real[np.argmin(np.abs(real - pts[1] / (pts[1] - pts[2])))])


def line_chords(values: np.ndarray, step_mm: float) -> tuple[float, float]:
    """(mean void run, mean solid run) in mm of periodic samples ``values`` (negative: solid)."""
    y = np.asarray(values, dtype=np.float64)
    neg = y < 0
    idx = np.nonzero(neg != np.roll(neg, -1))[0]
    if len(idx) < 2:
        return math.nan, math.nan
    roots = np.array([_cubic_root(y, int(j)) for j in idx])
    lengths = np.diff(np.append(roots, roots[0] + len(y))) * step_mm
    solid_after = neg[(idx + 1) % len(y)]
    return float(lengths[~solid_after].mean()), float(lengths[solid_after].mean())


def feature_line_samples(
    poly: TrigPolynomial, form: str, level: float, line: FeatureLine, grid: int
) -> tuple[np.ndarray, float]:
    """The field at the grid's sample spacing along the feature line over one period.

    For the gyroid's [111] diagonal these are exactly the grid samples (i, i, i)/(grid − 1).
    Returns (values without the repeated end, step in mm).
    """
    s = np.arange(grid - 1) * (2.0 * math.pi / (grid - 1))  # reduced units along the line
    g = poly.evaluate(*line.points(s), 1.0)
    return apply_field(g, level, form), line.norm / (grid - 1)


# ------------------------------------------------------------------------------ inscribed spheres


def inscribed_sphere_diameter(
    poly: TrigPolynomial,
    form: str,
    level: float,
    phase: str,
    m: int = 48,
    fine: int = 128,
    max_candidates: int = 4,
) -> float:
    """Diameter (mm, 1 mm cell) of the largest sphere inside the ``phase`` ("pore"|"strut").

    The EDT of an m³ periodic sample (wrap-padded by half a cell) locates the sphere; the
    surface around it is then meshed by marching cubes at spacing 1/``fine`` mm, and the centre
    is moved (Nelder–Mead) to maximise the distance to the nearest surface vertex (a k-d tree).
    Vertices are 1/fine apart, so the nearest vertex overestimates the distance to the surface
    by < (1/(2·fine))²/(2r) — under 0.1 µm here; marching cubes places the surface to O(h²).
    """
    t = (np.arange(m) + 0.5) / m
    f = cell_plane_stack(poly, form, level, t)
    mask = f >= 0 if phase == "pore" else f < 0
    w = m // 2
    padded = np.pad(mask, w, mode="wrap")
    dist = ndimage.distance_transform_edt(padded, sampling=1.0 / m)[w:-w, w:-w, w:-w]
    # candidates: EDT peaks within 1.5 voxels of the maximum (the true sphere may sit at a
    # slightly lower grid peak), distinct by more than 2 voxels; each refined, the best kept
    peaks = (dist == ndimage.maximum_filter(dist, size=5, mode="wrap")) & (
        dist >= dist.max() - 1.5 / m
    )
    order = np.argsort(dist[peaks])[::-1]
    cand = np.argwhere(peaks)[order]
    chosen: list[np.ndarray] = []
    for k in cand:
        if all(np.abs(k - q).max() > 2 for q in chosen):
            chosen.append(k)
        if len(chosen) == max_candidates:
            break
    return 2.0 * max(
        _refine_sphere(
            poly,
            form,
            level,
            phase,
            np.array([t[k[2]], t[k[1]], t[k[0]]]),
            float(dist[tuple(k)]),
            m,
            fine,
        )
        for k in chosen
    )


def _refine_sphere(
    poly: TrigPolynomial,
    form: str,
    level: float,
    phase: str,
    start: np.ndarray,
    r0: float,
    m: int,
    fine: int,
) -> float:
    """Radius of the largest sphere near ``start`` against a local fine marching-cubes mesh."""
    half = r0 + 4.0 / m
    n = int(math.ceil(2.0 * half * fine)) + 1
    lo = start - half
    ax = np.arange(n) / fine
    sign = np.float32(1.0 if phase == "pore" else -1.0)
    box = (
        np.stack(
            [cell_plane(poly, form, level, lo[0] + ax, float(lo[2] + z), ys=lo[1] + ax) for z in ax]
        )
        * sign
    )  # [z, y, x], > 0 in the phase
    verts, _, _, _ = marching_cubes(box, 0.0, spacing=(1.0 / fine,) * 3)
    tree = cKDTree(verts[:, ::-1] + lo)  # back to (x, y, z)

    def neg_radius(c: np.ndarray) -> float:
        d = float(tree.query(c)[0])
        g = poly.evaluate(np.array(c[0]), np.array(c[1]), np.array(c[2]), N_CELL)
        return -d if sign * float(apply_field(g, level, form)) > 0 else d

    best = start
    for size in (1.0 / m, 0.25 / m):  # a restart: the max-min objective is not smooth
        res = minimize(
            neg_radius,
            best,
            method="Nelder-Mead",
            options={
                "xatol": 1e-6,
                "fatol": 1e-8,
                "maxiter": 2000,
                "initial_simplex": best + np.vstack([np.zeros(3), np.eye(3) * size]),
            },
        )
        best = res.x
    return -float(res.fun)


def cell_plane_stack(poly: TrigPolynomial, form: str, level: float, t: np.ndarray) -> np.ndarray:
    """Field on the grid t³ of the 1 mm cell, indexed [z, y, x] (small grids only)."""
    return np.stack([cell_plane(poly, form, level, t, float(z)) for z in t])


# ------------------------------------------------------------------------------ a level, a sweep


def measure_level(
    type: str,
    level: float,
    grid: int = 201,
    *,
    slab: int = 24,
    sphere_grid: int = 48,
    spheres: bool = True,
    progress: Progress = None,
) -> Row:
    """All measurements at one level constant (see module docstring)."""
    lattice = LATTICES[type]
    cal = lattice.calibration
    poly, form, line = lattice.poly, lattice.form, lattice.line
    vol, area, solid_vox = mesh_measures(poly, form, level, grid, slab, progress)
    vals, step = feature_line_samples(poly, form, level, line, grid)
    pore, strut = line_chords(vals, step)
    pore_c, strut_c = cal.sizes(level, N_CELL, "exact")
    if spheres:  # the EDT that locates a sphere gets ≥ 6 samples across the phase's chord
        pore_s = inscribed_sphere_diameter(
            poly, form, level, "pore", _edt_grid(sphere_grid, pore_c)
        )
        strut_s = inscribed_sphere_diameter(
            poly, form, level, "strut", _edt_grid(sphere_grid, strut_c)
        )
    else:
        pore_s = strut_s = math.nan
    row = Row(
        level_constant=float(level),
        porosity_mesh=1.0 - vol,
        porosity_voxel=1.0 - solid_vox,
        porosity_calibration=float(cal.porosity(level, "exact")),
        strut_um_111=strut * 1000.0,
        pore_um_111=pore * 1000.0,
        strut_um_closed=strut_c * 1000.0,
        pore_um_closed=pore_c * 1000.0,
        strut_um_sphere=strut_s * 1000.0,
        pore_um_sphere=pore_s * 1000.0,
        surface_area_per_volume_per_mm=area,
        surface_area_per_solid_volume_per_mm=area / vol if vol > 0 else math.nan,
    )
    if type == "gyroid":
        row.paper_porosity_eq7 = gy.paper_porosity_from_c(level)
        row.paper_pore_um_eq9 = gy.paper_pore_um_2pi(level)
        row.paper_strut_um_eq10 = gy.paper_strut_um_2pi(level)
    return row


def _edt_grid(base: int, chord_mm: float) -> int:
    return int(np.clip(math.ceil(6.0 / max(chord_mm, 1e-3)), base, 64))


def default_levels(
    type: str, c_min: float | None = None, c_max: float | None = None, steps: int = 15
) -> np.ndarray:
    """The sweep: the paper's C ∈ [−1.4, 1.4] for the gyroid, else 95 % of the usable range."""
    lo, hi = LATTICES[type].level_range
    if type == "gyroid":
        lo_d, hi_d = -1.4, 1.4
    else:
        lo_d, hi_d = lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo)
    return np.linspace(lo_d if c_min is None else c_min, hi_d if c_max is None else c_max, steps)


def sweep(
    type: str, levels: Iterable[float], grid: int = 201, *, progress: Progress = None, **kw
) -> list[Row]:
    """:func:`measure_level` over ``levels``."""
    return [measure_level(type, float(c), grid, progress=progress, **kw) for c in levels]


def residuals(rows: list[Row]) -> dict[str, float]:
    """Largest |difference| of the measurements from the paper's fits and the closed form."""
    out: dict[str, float] = {}

    def mx(vals: list[float]) -> float:
        vals = [abs(v) for v in vals if v is not None and not math.isnan(v)]
        return max(vals) if vals else math.nan

    out["porosity_mesh_vs_calibration"] = mx(
        [r.porosity_mesh - r.porosity_calibration for r in rows]
    )
    out["porosity_voxel_vs_calibration"] = mx(
        [r.porosity_voxel - r.porosity_calibration for r in rows]
    )
    out["pore_um_111_vs_closed"] = mx([r.pore_um_111 - r.pore_um_closed for r in rows])
    out["strut_um_111_vs_closed"] = mx([r.strut_um_111 - r.strut_um_closed for r in rows])
    if rows and rows[0].paper_porosity_eq7 is not None:
        out["porosity_mesh_vs_eq7"] = mx([r.porosity_mesh - r.paper_porosity_eq7 for r in rows])
        out["pore_um_111_vs_eq9"] = mx([r.pore_um_111 - r.paper_pore_um_eq9 for r in rows])
        out["strut_um_111_vs_eq10"] = mx([r.strut_um_111 - r.paper_strut_um_eq10 for r in rows])
    out["pore_sphere_over_111_min"] = min(
        (r.pore_um_sphere / r.pore_um_111 for r in rows if not math.isnan(r.pore_um_sphere)),
        default=math.nan,
    )
    out["pore_sphere_over_111_max"] = max(
        (r.pore_um_sphere / r.pore_um_111 for r in rows if not math.isnan(r.pore_um_sphere)),
        default=math.nan,
    )
    return out
