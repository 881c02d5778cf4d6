"""Build plate: several placed parts, their supports and a base pad, rendered as one layer.

Each placed copy keeps its own single-part :class:`~dlpprep.slicer.SliceSetup` (shape, design,
orientation, placement raised onto the pad and supports) and so its own :class:`Slicer`; a plate
layer is the union (max) of the part layers, the supports' pillars and the pad, on the full frame.
:class:`PlateSetup` / :class:`PlateSlicer` have the surface ``build.render_layers`` uses
(``layer_count``, ``layer_z``, ``antialias``, ``placement``; ``window``, ``layer(k)``).

``boundary: prune`` needs the layer below (what was kept there), so it is sequential per part:
:meth:`PlateSetup.prepare` runs it once in the parent, on each part's pixel window only, before
the parallel render, and stores the few removed pixels per layer; workers then render any layer
independently and clear those pixels. The same pass finds and classifies the islands and
measures part, support and pad volume for the build summary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from dlpprep.design.architecture import Design
from dlpprep.errors import PlacementError
from dlpprep.exposure import ExposurePlan
from dlpprep.islands import (
    SPECK_PX,
    Island,
    LayerComponents,
    summary_lines,
)
from dlpprep.packing import Footprint, pack
from dlpprep.part import ResolvedPart, copy_setup, resolve_part
from dlpprep.placement import Placement, place
from dlpprep.profiles import PrinterProfile
from dlpprep.slicer import ImplicitShape, Slicer, SliceSetup, frame_image
from dlpprep.supports import SupportParams, Supports, plan_supports, stub_tip

Rect = tuple[int, int, int, int]  # (row0, row1, col0, col1), before mirroring


def boundary_mode(b: Any) -> tuple[str, float]:
    """(mode, skin_mm) from ``keep | prune | skin`` or ``{mode, skin_mm}``."""
    if b is None:
        return "keep", 0.15
    if isinstance(b, str):
        return b, 0.15
    return b.mode, b.skin_mm


def _one_bare_part(spec: Any) -> bool:
    """True for a job of one object with no pad, no supports and its walls kept as they are:
    a plate of one part that renders exactly as that part (:attr:`PlateSetup.bare`)."""
    return not (
        spec.parts is not None
        or spec.base is not None
        or (spec.supports is not None and spec.supports.enabled)
        or boundary_mode(spec.boundary)[0] != "keep"
    )


@dataclass
class PlacedPart:
    name: str
    setup: SliceSetup
    mode: str
    skin_mm: float
    supports: Supports | None
    window: Rect


@dataclass
class PlateSetup:
    """Everything needed to render any plate layer; picklable (sent to worker processes)."""

    printer: PrinterProfile
    layer_mm: float
    parts: list[PlacedPart]
    pad_layers: int = 0
    pad_rects: list[Rect] = field(default_factory=list)
    antialias: str = "none"
    skin_angle_deg: float = 30.0
    removed: dict[tuple[int, int], np.ndarray] = field(default_factory=dict)
    islands: list[Island] = field(default_factory=list)
    stats: dict[str, Any] = field(default_factory=dict)
    prepared: bool = False

    @property
    def bare(self) -> bool:
        """One part with no pad, no supports and its walls kept: the plate is that part alone,
        rendered by the part's own :class:`Slicer` on its own window, islands classified as
        each layer is rendered (nothing to plan in :meth:`prepare`)."""
        p = self.parts[0]
        return (
            len(self.parts) == 1
            and self.pad_layers == 0
            and not self.pad_rects
            and p.supports is None
            and p.mode == "keep"
        )

    @property
    def part(self) -> SliceSetup:
        """The slice setup of the plate's only part (a job with ``object:``)."""
        if len(self.parts) != 1:
            raise ValueError(f"a plate of {len(self.parts)} parts has no single part")
        return self.parts[0].setup

    @property
    def grade(self) -> Any:
        """The grade (dlpprep.design.grading.Grade) the parts share, or None."""
        grades = [p.setup.grade for p in self.parts]
        return grades[0] if all(g is grades[0] for g in grades) else None

    @property
    def skin_mm(self) -> float:
        """The largest scaffold skin of the parts (build.render_layers chunks layers by it)."""
        return max(p.setup.skin_mm for p in self.parts)

    @property
    def height_mm(self) -> float:
        return max(p.setup.placement.hi[2] for p in self.parts)

    @property
    def layer_count(self) -> int:
        return max(1, math.ceil(self.height_mm / self.layer_mm - 1e-9))

    def layer_z(self, k: int) -> float:
        return (k + 0.5) * self.layer_mm

    @property
    def placement(self) -> Placement:
        """The plate's bounding box as an identity placement (for summaries)."""
        lo = np.min([p.setup.placement.lo for p in self.parts], axis=0)
        hi = np.max([p.setup.placement.hi for p in self.parts], axis=0)
        lo[2] = 0.0
        return Placement(np.eye(3), np.zeros(3), lo, hi)

    def slicer(self) -> PlateSlicer | Slicer:
        """The renderer of any layer: a bare plate's part slicer, else the plate's."""
        return Slicer(self.parts[0].setup) if self.bare else PlateSlicer(self)

    def burn_in_plan(self, plan: ExposurePlan) -> tuple[ExposurePlan, list[str]]:
        """Pad layers are exposed as burn-in layers (where the firmware lets the job say so)."""
        slow = plan.firmware_slow_layers
        if slow is not None and self.pad_layers > slow:
            note = (
                f"the {plan.schedule} firmware exposes only the first {slow} layer(s) at the "
                f"burn-in time; the other {self.pad_layers - slow} of the {self.pad_layers} pad "
                "layers get the fade (a thinner pad: base.thickness_mm)"
            )
            return plan, [note]
        if self.pad_layers > plan.burn_in_layers:
            note = (
                f"burn-in raised from {plan.burn_in_layers} to {self.pad_layers} layers to "
                f"cover the base pad"
            )
            return replace(plan, burn_in_layers=self.pad_layers), [note]
        return plan, []

    # ------------------------------------------------------------------ the sequential pass

    def prepare(self) -> None:
        """Prune (where asked), support stubs, find islands and measure volumes, one part
        window at a time (a bare plate has nothing to plan)."""
        if self.prepared or self.bare:
            return
        sl = PlateSlicer(self, apply_removed=False)
        px, py = self.printer.pixel_pitch_mm
        voxel = px * py * self.layer_mm
        parts_stats = [self._prepare_part(sl, i, voxel) for i in range(len(self.parts))]
        pad_px = sum((r1 - r0) * (c1 - c0) for r0, r1, c0, c1 in self.pad_rects)
        self.stats = {
            "parts": parts_stats,
            "pad_mm3": pad_px * self.pad_layers * voxel,
            "part_mm3": sum(s["part_mm3"] for s in parts_stats),
            "supports_mm3": sum(s["supports_mm3"] for s in parts_stats),
            "pruned_mm3": sum(s["pruned_mm3"] for s in parts_stats),
        }
        self.prepared = True

    def _prepare_part(self, sl: PlateSlicer, i: int, voxel: float) -> dict[str, Any]:
        """The sequential pass over part i's window, bottom to top.

        Layer k is rendered with the supports planned so far; every 8-connected component
        that would start in mid-air (nothing under it on what layer k−1 kept) and has pixels
        whose column down to the pad is clear of the object's envelope gets a support tip
        under its most interior such pixel (:func:`~dlpprep.supports.stub_tip`); the pillar is
        added to layer k−1, so the component now rests on it. What is still unsupported is
        pruned (``boundary: prune``) or reported as an island."""
        p = self.parts[i]
        kept_prev = prev = env_prev = clear_prev = covered = None
        removed = part_px = sup_px = 0
        stub_mm3 = 0.0
        z_lo, z_hi = p.setup.placement.lo[2], p.setup.placement.hi[2]
        sup_top = p.supports.z_max if p.supports is not None else 0.0
        for k in range(self.layer_count):
            z = self.layer_z(k)
            if k < self.pad_layers or (z > z_hi + self.layer_mm and z > sup_top):
                solid = sl.part_mask(i, k) >= 128
                prev, env_prev, kept_prev = solid, None, solid
                continue
            lay = sl.part_layers(i, k, envelope=True)
            solid = lay["solid"] >= 128
            ref = kept_prev if p.mode == "prune" else prev
            comps = LayerComponents(solid, ref)  # labelled once, for tips, prune and islands
            if p.supports is not None and ref is not None and covered is not None:
                tips = self._stub_tips(sl, i, k, comps, ~covered)
                if tips is not None:
                    stub_mm3 += tips.volume_mm3()
                    under = sl.pillar_mask(i, tips, self.layer_z(k - 1), clear_prev)
                    prev, kept_prev = prev | under, kept_prev | under
                    comps.hold(under)
                    sup_top = max(sup_top, p.supports.z_max)
            if p.mode == "prune":
                gone = comps.free_mask_flat()  # what no tip holds: not connected below
                if len(gone):
                    self.removed[(i, k)] = gone.astype(np.int32)
                    removed += len(gone)
                    solid = solid.copy()
                    solid.flat[gone] = False
                    comps.drop_free()
                kept_prev = solid
            env = lay["envelope"]
            near = lay["near"]
            if not (z_lo - self.layer_mm <= z <= z_hi + self.layer_mm):
                env = None
            if prev is not None:
                self.islands += comps.islands(k, prev, env, env_prev, near, p.name)
            box = comps.box  # nothing solid outside it
            sup, sbox = lay["support"][box], solid[box]
            sup_px += int(np.count_nonzero(sbox & sup))
            part_px += int(np.count_nonzero(sbox & ~sup))
            prev, env_prev, clear_prev = solid, env, lay["clear"]
            covered = ~lay["clear"] if covered is None else (covered | ~lay["clear"])
        return {
            "name": p.name,
            "part_mm3": part_px * voxel,
            "supports_mm3": sup_px * voxel + stub_mm3,
            "pruned_mm3": removed * voxel,
            "supports": 0 if p.supports is None else len(p.supports),
            "stub_supports": 0 if p.supports is None else p.supports.count("stub"),
            "boundary": p.mode,
        }

    def _stub_min_px(self, p: PlacedPart) -> float:
        """Smallest component that gets a stub tip: with ``keep`` every island of 3+ pixels
        (the lattice is kept as designed); with ``prune`` only those at least the tip's
        cross-section (slivers where a strut meets a tilted wall are pruned instead, for a
        small fraction of the volume a tip each would cost)."""
        if p.mode != "prune" or p.supports is None:
            return float(SPECK_PX)
        px, py = self.printer.pixel_pitch_mm
        r = p.supports.params.tip_diameter_mm / 2
        return max(float(SPECK_PX), math.pi * r * r / (px * py))

    def _stub_tips(self, sl, i, k, comps: LayerComponents, open_below) -> Supports | None:
        """Tips for layer k's components that rest on nothing below (``comps``: the layer's
        components, held where over what the layer below kept) and can be reached from the pad
        (``open_below``); adds them to part i's supports, returns the new ones."""
        ids = comps.free_ids()
        if len(ids) == 0:
            return None
        sizes = comps.sizes()
        ids = ids[sizes[ids] >= self._stub_min_px(self.parts[i])]
        if len(ids) == 0:
            return None
        xs, ys = sl.window_axes(i)
        box = comps.box
        xs, ys, reach = xs[box[1]], ys[box[0]], open_below[box]
        found = []
        for j in ids:
            (rs, cs), mask = comps.component(j)
            found.append(stub_tip(mask, reach[rs, cs], xs[cs], ys[rs]))
        found = [t for t in found if t is not None]
        if not found:
            return None
        p = self.parts[i]
        z_top = self.layer_z(k) - self.layer_mm / 2  # the bottom of layer k
        new = p.supports.with_tips([t[0] for t in found], [t[1] for t in found], z_top, "stub")
        tips = replace(
            new,
            x=new.x[len(p.supports) :],
            y=new.y[len(p.supports) :],
            z_top=new.z_top[len(p.supports) :],
            kinds=new.kinds[len(p.supports) :],
        )
        p.supports = new
        return tips

    def summary_lines(self) -> list[str]:
        """Build-summary lines: parts, volumes, pruning and classified islands (none for a bare
        plate: its islands are reported by the build's checks)."""
        if self.bare:
            return []
        self.prepare()
        s = self.stats
        n_sup = sum(p["supports"] for p in s["parts"])
        n_stub = sum(p["stub_supports"] for p in s["parts"])
        stubs = f", {n_stub} under strut stubs" if n_stub else ""
        lines = [
            f"plate: {len(self.parts)} part(s); resin: parts {s['part_mm3']:.1f} mm³, supports "
            f"{s['supports_mm3']:.1f} mm³ ({n_sup} pillars{stubs}), pad {s['pad_mm3']:.1f} mm³ "
            f"({self.pad_layers} burn-in layers)"
        ]
        if any(p["boundary"] == "prune" for p in s["parts"]):
            base = s["part_mm3"] + s["pruned_mm3"]
            pct = 100.0 * s["pruned_mm3"] / base if base else 0.0
            lines.append(
                f"boundary prune removed {s['pruned_mm3']:.2f} mm³ ({pct:.2f} % of the "
                "parts) of strut stubs that would start in mid-air"
            )
        lines += summary_lines(self.islands, layer_offset=1)
        lines += self._island_fixes()
        return lines

    def _island_fixes(self) -> list[str]:
        """For islands of 3+ pixels: the job key that removes each class."""
        kinds = {i.kind for i in self.islands if i.pixels >= SPECK_PX}
        modes = {p.mode for p in self.parts}
        out = []
        if kinds & {"boundary-stub", "interior"} and "keep" in modes:
            out.append("  fix: 'boundary: prune' removes the stubs that start in mid-air")
        if "overhang" in kinds and any(p.supports is None for p in self.parts):
            out.append(
                "  fix: 'supports: {enabled: true}' puts tips under the overhangs (with 'base:')"
            )
        if kinds and not out:
            out.append(
                "  fix: 'boundary: prune' removes what no support tip can reach "
                "(docs/build-plate.md)"
            )
        return out

    def info(self) -> dict[str, Any] | None:
        """The plate's record for dlpprep.json (None for a bare plate: the job's own record
        describes its one part)."""
        if self.bare:
            return None
        self.prepare()
        return {
            "parts": [
                {
                    "name": p.name,
                    "placement": p.setup.placement.to_dict(),
                    "boundary": p.mode,
                    "design": p.setup.design.to_dict() if p.setup.design else None,
                    **(
                        {"grade": p.setup.grade.to_dict(p.setup.design)}
                        if p.setup.grade is not None
                        else {}
                    ),
                    "supports": p.supports.to_dict() if p.supports is not None else None,
                    "pixel_window": list(p.window),
                }
                for p in self.parts
            ],
            "pad": {"layers": self.pad_layers, "rects_px": [list(r) for r in self.pad_rects]},
            "volumes_mm3": {k: round(v, 4) for k, v in self.stats.items() if k != "parts"},
            "islands": [i.to_dict() for i in self.islands],
        }


class PlateSlicer:
    """Renders plate layers: union of part layers, supports and pad, on the full frame."""

    def __init__(self, setup: PlateSetup, apply_removed: bool = True):
        self.setup = setup
        self.apply_removed = apply_removed
        pr = setup.printer
        self.width, self.height = pr.resolution
        self.px, self.py = pr.pixel_pitch_mm
        self.shapes = [_shared_section(p.setup.shape) for p in setup.parts]
        self.slicers = [
            Slicer(replace(p.setup, shape=sh))
            for p, sh in zip(setup.parts, self.shapes, strict=True)
        ]
        # tips bite this far into the envelope (one pixel or layer) so that contact does not
        # hinge on where the pixel grid falls; pillars never reach further into the pores
        self.bite_mm = max(self.px, self.py, setup.layer_mm)
        rects = [p.window for p in setup.parts] + list(setup.pad_rects)
        self.r0 = min(r[0] for r in rects)
        self.r1 = max(r[1] for r in rects)
        self.c0 = min(r[2] for r in rects)
        self.c1 = max(r[3] for r in rects)

    @property
    def window(self) -> tuple[int, int, int, int]:
        return self.r0, self.r1, self.c0, self.c1

    def window_axes(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Pixel-centre x and y (build mm) of part i's window."""
        r0, r1, c0, c1 = self.setup.parts[i].window
        return (np.arange(c0, c1) + 0.5) * self.px, (np.arange(r0, r1) + 0.5) * self.py

    def pillar_mask(self, i: int, supports: Supports, z: float, clear: np.ndarray) -> np.ndarray:
        """Pixels of ``supports``' pillars at height z on part i's window, where ``clear``."""
        xs, ys = self.window_axes(i)
        return supports.layer_mask(z, xs, ys) & clear

    def _envelope(self, i: int, z: float, xs, ys, exact: bool) -> dict[str, np.ndarray]:
        """The object's section on the window: ``inside``; ``clear`` (outside or within the tip
        bite of the surface); ``near`` (within the boundary band: an array, or for meshes a
        function computing it on demand); ``sdf`` when exact.

        Implicit shapes give exact distances cheaply. A mesh's distance is a 2-D distance
        transform per layer (~0.5 s on a 1600 × 1800 window), so unless ``exact`` is asked
        for, ``clear`` and ``near`` come from erosion/dilation of its section by squares of the
        same radii in whole pixels, chessboard metric (the mesh distance is pixel-accurate
        either way; separable min/max filters cost ~5 ms where a disc erosion costs ~100)."""
        pl, shape = self.setup.parts[i].setup.placement, self.shapes[i]
        shape_out = (len(ys), len(xs))
        band = 2.0 * max(self.px, self.py, self.setup.layer_mm)
        if exact or isinstance(shape, ImplicitShape):
            sdf = np.broadcast_to(shape.layer_sdf(pl, z, xs, ys), shape_out)
            return {
                "inside": sdf < 0,
                "clear": sdf >= -self.bite_mm,
                "near": np.abs(sdf) <= band,
                "sdf": sdf,
            }
        inside = np.broadcast_to(shape.layer_inside(pl, z, xs, ys), shape_out)
        pitch = min(self.px, self.py)
        deep = _square_filter(inside, self.bite_mm / pitch, grow=False)
        n = band / pitch

        memo: list[np.ndarray] = []

        def near() -> np.ndarray:  # only when an island is classified; once per layer
            if not memo:
                grown = _square_filter(inside, n, grow=True)
                memo.append(grown & ~_square_filter(inside, n, grow=False))
            return memo[0]

        return {"inside": inside, "clear": ~deep, "near": near}

    def part_layers(self, i: int, k: int, envelope: bool = False) -> dict[str, np.ndarray]:
        """Part i's window on layer k: ``solid`` uint8 (part ∪ skin ∪ supports ∪ pad),
        ``support`` bool; with ``envelope``, the object's section: ``envelope`` (inside),
        ``clear`` and ``near`` (see :meth:`_envelope`)."""
        s, p, sl = self.setup, self.setup.parts[i], self.slicers[i]
        r0, r1, c0, c1 = p.window
        xs, ys = self.window_axes(i)
        out = np.zeros((r1 - r0, c1 - c0), dtype=np.uint8)
        sup = np.zeros(out.shape, dtype=bool)
        res: dict[str, np.ndarray] = {"solid": out, "support": sup}
        if k < s.pad_layers:
            for a0, a1, b0, b1 in s.pad_rects:
                out[
                    max(a0, r0) - r0 : max(0, min(a1, r1) - r0),
                    max(b0, c0) - c0 : max(0, min(b1, c1) - c0),
                ] = 255
            return res
        z = s.layer_z(k)
        pl = p.setup.placement
        in_part = pl.lo[2] - s.layer_mm <= z <= pl.hi[2] + s.layer_mm
        env = None
        pillars_here = p.supports is not None and z <= p.supports.z_max
        if envelope or p.mode == "skin" or pillars_here:
            env = self._envelope(i, z, xs, ys, exact=p.mode == "skin")
        if in_part:
            wm = sl.window_mask(k)
            a, b = sl.r0 - r0, sl.c0 - c0
            view = out[a : a + wm.shape[0], b : b + wm.shape[1]]
            np.maximum(view, wm, out=view)
            if p.mode == "skin":
                out[self._skin(p, z, xs, ys, env["sdf"])] = 255
        stubs = None
        if pillars_here:
            sp = p.supports
            held = (sp.kinds == "stub") & (sp.z_top >= z) if self.apply_removed else None
            if held is not None and held.any():  # stubs under their contacts: clear columns
                stubs = sp.layer_mask(z, xs, ys, held) & env["clear"]
                pillars = (sp.layer_mask(z, xs, ys, ~held) & env["clear"]) | stubs
            else:
                pillars = sp.layer_mask(z, xs, ys) & env["clear"]
            np.maximum(out, pillars.view(np.uint8) * np.uint8(255), out=out)  # = out[pillars] = 255
            sup |= pillars
        if self.apply_removed:
            gone = s.removed.get((i, k))
            if gone is not None:
                out.flat[gone] = 0
            if stubs is not None:  # planned after pruning below them: never pruned away
                np.maximum(out, stubs.view(np.uint8) * np.uint8(255), out=out)
        if envelope and env is not None:
            res["envelope"] = env["inside"]
            res["clear"] = env["clear"]
            res["near"] = env["near"]
            if "sdf" in env:
                res["sdf"] = env["sdf"]
        return res

    def _skin(self, p: PlacedPart, z: float, xs, ys, sdf: np.ndarray) -> np.ndarray:
        """Solid band of ``skin_mm`` inside the object's downward-facing walls only: walls whose
        outward normal points down more than ``skin_angle_deg`` from vertical (numerical normal
        of the layer distance: central difference in z, np.gradient in x/y)."""
        band = (sdf < 0) & (sdf > -p.skin_mm)
        if not band.any():
            return band
        pl, sh = p.setup.placement, p.setup.shape
        dz = 0.5 * min(self.px, self.setup.layer_mm)
        up = np.broadcast_to(sh.layer_sdf(pl, z + dz, xs, ys), sdf.shape)
        dn = np.broadcast_to(sh.layer_sdf(pl, z - dz, xs, ys), sdf.shape)
        gz = (up - dn) / (2 * dz)
        if min(sdf.shape) > 1:
            gy, gx = np.gradient(np.asarray(sdf, dtype=np.float64), self.py, self.px)
        else:
            gx = gy = np.zeros(sdf.shape)
        norm = np.sqrt(gx * gx + gy * gy + gz * gz)
        with np.errstate(invalid="ignore", divide="ignore"):
            nz = np.where(norm > 0, gz / norm, 0.0)
        # the outward normal is +∇sdf: downward-facing where it has a negative z component
        return band & (nz < -math.sin(math.radians(self.setup.skin_angle_deg)))

    def binary_into(self, k: int, out: np.ndarray) -> int:
        """Layer k on the plate window written into ``out`` (uint8, window shape); returns
        its solid pixels."""
        out[...] = self.window_mask(k)
        return int(np.count_nonzero(out))

    def part_mask(self, i: int, k: int) -> np.ndarray:
        return self.part_layers(i, k)["solid"]

    def window_mask(self, k: int) -> np.ndarray:
        """uint8 layer on the plate window (not mirrored)."""
        out = np.zeros((self.r1 - self.r0, self.c1 - self.c0), dtype=np.uint8)
        if k < self.setup.pad_layers:
            for a0, a1, b0, b1 in self.setup.pad_rects:
                out[a0 - self.r0 : a1 - self.r0, b0 - self.c0 : b1 - self.c0] = 255
        for i, p in enumerate(self.setup.parts):
            r0, r1, c0, c1 = p.window
            view = out[r0 - self.r0 : r1 - self.r0, c0 - self.c0 : c1 - self.c0]
            np.maximum(view, self.part_mask(i, k), out=view)
        return out

    def layer(self, k: int) -> np.ndarray:
        """Full-frame uint8 image of layer k as the projector shows it (mirror applied)."""
        return frame_image(self.setup.printer, self.window, self.window_mask(k))


class _SharedSection:
    """A mesh whose section is filled once per layer: the part window's fill (the plate
    pass's envelope) is sliced for the part slicer's smaller window. Exact: the even-odd
    scanline fill decides each pixel centre alone, and both grids are the same pixel centres
    (``(col + 0.5) · pitch``), so a sub-grid's fill is a slice of the larger one."""

    def __init__(self, shape):
        self._shape = shape
        self._last: tuple | None = None

    def __getattr__(self, name: str):  # everything else is the mesh's own
        if name.startswith("__") or name == "_shape":  # copy/pickle probing an empty object
            raise AttributeError(name)
        return getattr(self._shape, name)

    def layer_inside(self, pl: Placement, z: float, xs: np.ndarray, ys: np.ndarray):
        last = self._last
        if last is not None and last[0] == z and last[1] is pl:
            cols, rows = _sub_run(last[2], xs), _sub_run(last[3], ys)
            if cols is not None and rows is not None:
                return last[4][rows, cols]
        mask = self._shape.layer_inside(pl, z, xs, ys)
        self._last = (z, pl, xs, ys, mask)
        return mask


def _sub_run(big: np.ndarray, small: np.ndarray) -> slice | None:
    """The slice of ``big`` equal to ``small`` (both ascending pixel centres), else None."""
    if not len(small) or not len(big):
        return None
    o = int(np.searchsorted(big, small[0]))
    if o + len(small) <= len(big) and np.array_equal(big[o : o + len(small)], small):
        return slice(o, o + len(small))
    return None


def _shared_section(shape):
    """Meshes get :class:`_SharedSection`; implicit shapes are cheap to sample as they are."""
    return _SharedSection(shape) if hasattr(shape, "section_segments") else shape


def _ndimage():
    """scipy.ndimage, imported on first use (it costs ~0.3 s of every CLI start otherwise)."""
    from scipy import ndimage

    return ndimage


def _square_filter(mask: np.ndarray, radius_px: float, grow: bool) -> np.ndarray:
    """``mask`` dilated (``grow``) or eroded by a square of half-side ``radius_px`` (at least 1
    pixel), as separable max/min filters on the mask's bounding box (plus the radius);
    outside the window counts as outside the object."""
    nd = _ndimage()
    r = max(1, int(math.floor(radius_px + 1e-9)))
    out = np.zeros(mask.shape, dtype=bool)
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    if not len(rows):
        return out
    box = np.s_[
        max(0, rows[0] - r) : rows[-1] + r + 1,
        max(0, cols[0] - r) : cols[-1] + r + 1,
    ]
    m = mask[box]
    if r <= 4:  # a few shifted ORs/ANDs beat scipy's 1-D filters on boolean layers
        out[box] = _shift_filter(_shift_filter(m, r, 0, grow), r, 1, grow)
        return out
    f = nd.maximum_filter1d if grow else nd.minimum_filter1d
    m = m.astype(np.uint8)
    m = f(f(m, 2 * r + 1, axis=0, mode="constant", cval=0), 2 * r + 1, axis=1, mode="constant")
    out[box] = m.astype(bool)
    return out


def _shift_filter(m: np.ndarray, r: int, axis: int, grow: bool) -> np.ndarray:
    """Boolean max (``grow``) or min over a window of 2r+1 along ``axis``; outside is False."""
    n = m.shape[axis]
    out = m.copy()
    op = np.logical_or if grow else np.logical_and

    def span(a: int, b: int) -> tuple[slice, ...]:
        s = [slice(None), slice(None)]
        s[axis] = slice(a, b)
        return tuple(s)

    for d in range(1, r + 1):
        if d >= n:
            if not grow:
                out[...] = False
            break
        op(out[span(0, n - d)], m[span(d, n)], out=out[span(0, n - d)])  # d further on
        op(out[span(d, n)], m[span(0, n - d)], out=out[span(d, n)])  # d back
        if not grow:  # past the edge counts as outside
            out[span(0, d)] = False
            out[span(n - d, n)] = False
    return out


# ---------------------------------------------------------------------- from the job file


def _px_rect(
    x0: float, x1: float, y0: float, y1: float, printer: PrinterProfile, margin_px: int = 0
) -> Rect:
    px, py = printer.pixel_pitch_mm
    w, h = printer.resolution
    return (
        max(0, math.floor(y0 / py + 1e-9) - margin_px),
        min(h, math.ceil(y1 / py - 1e-9) + margin_px),
        max(0, math.floor(x0 / px + 1e-9) - margin_px),
        min(w, math.ceil(x1 / px - 1e-9) + margin_px),
    )


def _lift(pl: Placement, dz: float) -> Placement:
    d = np.array([0.0, 0.0, dz])
    return Placement(pl.rotation, pl.translation + d, pl.lo + d, pl.hi + d)


def plate_setup(
    spec: Any, base_dir: Path, printer: PrinterProfile
) -> tuple[PlateSetup, Design | None]:
    """Every job's setup: place every copy of every part (a job with ``object:`` is a plate of
    one part), plan supports and pads; every check before slicing. Returns the plate and the
    design its parts share (None when they differ or have none)."""
    ix, iy = printer.image_extent_mm
    area = (min(printer.build.area_mm[0], ix), min(printer.build.area_mm[1], iy))
    layer_mm = spec.layer_um / 1000.0
    base = spec.base
    sup = spec.supports if spec.supports is not None and spec.supports.enabled else None
    pad_layers = math.ceil(base.thickness_mm / layer_mm - 1e-9) if base else 0
    z0 = pad_layers * layer_mm + (sup.height_mm if sup else 0.0)
    margin = base.margin_mm if base and not base.shared else 0.0
    top_mode = boundary_mode(spec.boundary)

    resolved, footprints = _resolve_entries(spec, base_dir, margin)
    centres = _centres(spec, footprints, area)
    parts: list[PlacedPart] = []
    pad_rects: list[Rect] = []
    it = iter(zip(footprints, centres, strict=True))
    for part in resolved:
        e = part.entry
        mode, skin_mm = boundary_mode(e.boundary) if e.boundary is not None else top_mode
        base_supports: Supports | None = None
        first: Placement | None = None
        for _c in range(e.copies):
            fp, centre = next(it)
            pl = place(
                part.lo, part.hi, part.rotation, area, printer.build.max_height_mm - z0, centre
            )
            pl = _lift(pl, z0)
            setup = copy_setup(part, printer, pl, layer_mm, spec.slicing)
            supports = None
            if sup is not None:
                if base_supports is None or setup.frame == "machine":  # machine: per copy
                    supports = _plan(sup, part.shape, pl, pad_layers * layer_mm, layer_mm, setup)
                    if base_supports is None:
                        base_supports, first = supports, pl
                else:  # the lattice moves with the copy: the same contacts, translated
                    d = pl.translation - first.translation
                    supports = replace(
                        base_supports, x=base_supports.x + d[0], y=base_supports.y + d[1]
                    )
            x0, y0 = pl.lo[0] - margin, pl.lo[1] - margin
            x1, y1 = pl.hi[0] + margin, pl.hi[1] + margin
            if base and not base.shared:
                pad_rects.append(_px_rect(x0, x1, y0, y1, printer))
            g = max(0.0, (sup.diameter_mm / 2 if sup else 0.0) - margin)  # pillars past the pad
            window = _px_rect(x0 - g, x1 + g, y0 - g, y1 + g, printer, 1)
            parts.append(PlacedPart(fp.name, setup, mode, skin_mm, supports, window))
    if base and base.shared:
        pad_rects.append(_shared_pad_rect(parts, base.margin_mm, area, printer))
    designs = [p.setup.design for p in parts]
    common = designs[0] if all(d == designs[0] for d in designs) else None
    plate = PlateSetup(
        printer,
        layer_mm,
        parts,
        pad_layers,
        pad_rects,
        spec.slicing.antialias,
        sup.angle_deg if sup else 30.0,
    )
    return plate, common


def _centres(spec: Any, footprints: list[Footprint], area) -> list:
    """Each copy's footprint centre (mm), or None for "centred on the build area" (a single
    part placed by :func:`~dlpprep.placement.place`, which names ``object`` when it does not
    fit); a plate of several is packed, naming the part that does not fit."""
    if _one_bare_part(spec):
        return [footprints[0].centre_mm]
    if len(footprints) == 1 and footprints[0].centre_mm is None:
        fp = footprints[0]
        if fp.width_mm <= area[0] and fp.depth_mm <= area[1]:
            return [(area[0] / 2.0, area[1] / 2.0)]
    return pack(footprints, area, spec.packing.gap_mm)  # raises, naming it


def _entries(spec: Any) -> list[tuple[Any, str, str]]:
    """(entry, label, field prefix) of each part: ``parts:``, or the job's own ``object:``."""
    if spec.parts is None:
        from dlpprep.job import PartSpec

        e = PartSpec(
            object=spec.object,
            scaffold=spec.scaffold,
            orientation=spec.orientation,
            position_mm=spec.position_mm,
        )
        return [(e, f"part 1 ({spec.object.kind})", "scaffold")]
    return [
        (e, e.name or f"part {n + 1} ({e.object.kind})", f"parts.{n}.scaffold")
        for n, e in enumerate(spec.parts)
    ]


def _resolve_entries(spec: Any, base_dir: Path, margin: float) -> tuple[list, list[Footprint]]:
    """Each entry resolved (:func:`dlpprep.part.resolve_part`); one footprint per copy."""
    resolved: list[ResolvedPart] = []
    footprints: list[Footprint] = []
    for entry, label, prefix in _entries(spec):
        part = resolve_part(entry, base_dir, label, prefix)
        resolved.append(part)
        copies = entry.copies
        for c in range(copies):
            footprints.append(
                Footprint(
                    label if copies == 1 else f"{label} #{c + 1}",
                    float(part.hi[0] - part.lo[0]) + 2 * margin,
                    float(part.hi[1] - part.lo[1]) + 2 * margin,
                    tuple(entry.position_mm) if entry.position_mm else None,
                )
            )
    return resolved, footprints


def _plan(sup, shape, pl: Placement, z_base: float, layer_mm: float, setup) -> Supports:
    """Envelope contacts of one copy (stub tips follow in :meth:`PlateSetup.prepare`)."""
    params = SupportParams(
        sup.tip_diameter_mm,
        sup.diameter_mm,
        sup.angle_deg,
        sup.spacing_mm,
        sup.height_mm,
        sup.tip_length_mm,
    )
    return plan_supports(
        shape, pl, params, z_base, layer_mm, setup.design, setup.frame, setup.origin_mm
    )


def _shared_pad_rect(parts: list[PlacedPart], m: float, area, printer: PrinterProfile) -> Rect:
    """One pad ``m`` mm around all parts, inside the build area."""
    lo = np.min([p.setup.placement.lo for p in parts], axis=0)
    hi = np.max([p.setup.placement.hi for p in parts], axis=0)
    if lo[0] - m < 0 or lo[1] - m < 0 or hi[0] + m > area[0] or hi[1] + m > area[1]:
        raise PlacementError(
            f"the shared pad ({m:g} mm around all parts) reaches outside the build area",
            field="base.margin_mm",
            fix="reduce the margin or print fewer parts",
        )
    return _px_rect(lo[0] - m, hi[0] + m, lo[1] - m, hi[1] + m, printer)
