"""Deterministic packing of part footprints on the build area (shelf packing with a stated gap).

Footprints are axis-aligned rectangles (the placed part's x/y extent plus its pad margin).
Shelf ("first fit decreasing height") packing is predictable rather than optimal: sort by depth,
then width, then input order; fill rows left to right with ``gap_mm`` between rectangles, stack
rows front to back, and centre the whole layout on the area. The same input always gives the same
positions. A footprint that does not fit is a :class:`PlacementError` naming it.
"""

from __future__ import annotations

from dataclasses import dataclass

from dlpprep.errors import PlacementError

EPS = 1e-9


@dataclass(frozen=True)
class Footprint:
    """A rectangle to place: ``name`` for messages, size in mm; ``centre_mm`` if fixed."""

    name: str
    width_mm: float
    depth_mm: float
    centre_mm: tuple[float, float] | None = None


@dataclass(frozen=True)
class Rect:
    x0: float
    y0: float
    x1: float
    y1: float

    def overlaps(self, other: Rect, gap: float = 0.0) -> bool:
        """True if the rectangles come closer than ``gap`` (touching at exactly gap is fine)."""
        return (
            self.x0 < other.x1 + gap - EPS
            and other.x0 < self.x1 + gap - EPS
            and self.y0 < other.y1 + gap - EPS
            and other.y0 < self.y1 + gap - EPS
        )


def _rect(cx: float, cy: float, f: Footprint) -> Rect:
    return Rect(cx - f.width_mm / 2, cy - f.depth_mm / 2, cx + f.width_mm / 2, cy + f.depth_mm / 2)


def pack(
    footprints: list[Footprint], area_mm: tuple[float, float], gap_mm: float = 2.0
) -> list[tuple[float, float]]:
    """Centres (mm) for each footprint, in input order. Fixed footprints keep their centre;
    the others are shelf-packed (they must not come within ``gap_mm`` of a fixed one)."""
    ax, ay = area_mm
    centres: list[tuple[float, float] | None] = [f.centre_mm for f in footprints]
    free = [i for i, f in enumerate(footprints) if f.centre_mm is None]
    for i in free:
        f = footprints[i]
        if f.width_mm > ax + EPS or f.depth_mm > ay + EPS:
            raise PlacementError(
                f"{f.name} ({f.width_mm:.2f} × {f.depth_mm:.2f} mm with its pad margin) does not "
                f"fit the build area {ax:g} × {ay:g} mm",
                field="parts",
                fix="make it smaller, change its orientation or the pad margin",
            )
    order = sorted(free, key=lambda i: (-footprints[i].depth_mm, -footprints[i].width_mm, i))
    # rows: list of (y_offset, depth, [(i, x_offset)])
    rows: list[list] = []
    x = y = row_depth = 0.0
    row: list[tuple[int, float]] = []
    unplaced: list[int] = []
    for i in order:
        f = footprints[i]
        if row and x + gap_mm + f.width_mm > ax + EPS:
            rows.append([y, row_depth, row])
            y += row_depth + gap_mm
            x, row_depth, row = 0.0, 0.0, []
        if y + f.depth_mm > ay + EPS:
            unplaced.append(i)
            continue
        start = x + gap_mm if row else 0.0
        row.append((i, start))
        x = start + f.width_mm
        row_depth = max(row_depth, f.depth_mm)
    if row:
        rows.append([y, row_depth, row])
    if unplaced:
        names = ", ".join(footprints[i].name for i in sorted(unplaced))
        raise PlacementError(
            f"{len(unplaced)} of {len(footprints)} parts do not fit the build area "
            f"{ax:g} × {ay:g} mm with a {gap_mm:g} mm gap: {names}",
            field="parts",
            fix="print fewer copies, reduce packing.gap_mm, or use a larger printer",
        )
    if rows:
        total_d = rows[-1][0] + rows[-1][1]
        oy = (ay - total_d) / 2.0
        for y0, depth, members in rows:
            width = members[-1][1] + footprints[members[-1][0]].width_mm
            ox = (ax - width) / 2.0
            for i, x0 in members:
                f = footprints[i]
                centres[i] = (ox + x0 + f.width_mm / 2.0, oy + y0 + depth / 2.0)
    out = [c for c in centres if c is not None]
    assert len(out) == len(footprints)
    check_layout(footprints, out, area_mm, gap_mm)
    return out


def check_layout(
    footprints: list[Footprint],
    centres: list[tuple[float, float]],
    area_mm: tuple[float, float],
    gap_mm: float,
) -> None:
    """Every rectangle inside the area and at least ``gap_mm`` from every other."""
    ax, ay = area_mm
    rects = [_rect(cx, cy, f) for (cx, cy), f in zip(centres, footprints, strict=True)]
    for r, f in zip(rects, footprints, strict=True):
        if r.x0 < -EPS or r.y0 < -EPS or r.x1 > ax + EPS or r.y1 > ay + EPS:
            raise PlacementError(
                f"{f.name} at [{(r.x0 + r.x1) / 2:.3f}, {(r.y0 + r.y1) / 2:.3f}] mm "
                f"reaches outside the build area {ax:g} × {ay:g} mm",
                field="parts.position_mm",
                fix="move it inwards or leave position_mm out",
            )
    for a in range(len(rects)):
        for b in range(a + 1, len(rects)):
            if rects[a].overlaps(rects[b], gap_mm):
                raise PlacementError(
                    f"{footprints[a].name} and {footprints[b].name} overlap or come closer than "
                    f"the {gap_mm:g} mm gap",
                    field="parts.position_mm",
                    fix="move one of them or leave position_mm out",
                )
