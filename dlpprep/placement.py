"""Orientation and position of the part on the build area.

Build coordinates (mm): x along image columns, y along image rows, z up from the platform.
A part point ``p`` maps to build ``b = R·p + t``; the slicer needs the inverse on each layer,
``p = Rᵀ(b − t)``, which is affine in the pixel coordinates (:meth:`Placement.layer_affine`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from dlpprep.errors import PlacementError


def rotation_matrix(rx: float = 0.0, ry: float = 0.0, rz: float = 0.0) -> np.ndarray:
    """Rotation by rx about x, then ry about y, then rz about z (degrees, fixed axes)."""
    ax, ay, az = (math.radians(v) for v in (rx, ry, rz))
    cx, sx, cy, sy, cz, sz = (
        math.cos(ax),
        math.sin(ax),
        math.cos(ay),
        math.sin(ay),
        math.cos(az),
        math.sin(az),
    )
    mx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    my = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    mz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    r = mz @ my @ mx
    r[np.abs(r) < 1e-15] = 0.0  # exact zeros keep axis-aligned layers separable
    return r


def orientation_matrix(spec: Any) -> np.ndarray:
    """``vertical`` (0°), ``45`` or ``90`` (about x, as the paper tilted its cubes), or a
    mapping ``{rx, ry, rz}`` in degrees."""
    if spec in (None, "vertical", 0, "0"):
        return rotation_matrix()
    if spec in (45, "45"):
        return rotation_matrix(rx=45.0)
    if spec in (90, "90"):
        return rotation_matrix(rx=90.0)
    if isinstance(spec, dict):
        return rotation_matrix(**{k: float(v) for k, v in spec.items()})
    if hasattr(spec, "rx"):
        return rotation_matrix(spec.rx, spec.ry, spec.rz)
    raise PlacementError(
        f"unknown orientation {spec!r}",
        field="orientation",
        fix="use vertical, 45, 90 or {rx: .., ry: .., rz: ..}",
    )


@dataclass(frozen=True)
class Placement:
    """Rotation ``R`` (part → build) and translation ``t`` (mm); ``b = R·p + t``."""

    rotation: np.ndarray
    translation: np.ndarray
    lo: np.ndarray  # build-frame bounding box of the placed part
    hi: np.ndarray

    @property
    def height_mm(self) -> float:
        return float(self.hi[2] - self.lo[2])

    def layer_affine(self, z: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(a, b, c) with part coordinate ``p_k = a_k·x + b_k·y + c_k`` at build height z."""
        r, t = self.rotation, self.translation
        a = r[0, :].copy()
        b = r[1, :].copy()
        c = r[2, :] * (z - t[2]) - r[0, :] * t[0] - r[1, :] * t[1]
        return a, b, c

    def to_dict(self) -> dict[str, Any]:
        return {
            "rotation": self.rotation.round(12).tolist(),
            "translation_mm": self.translation.round(9).tolist(),
            "bbox_min_mm": self.lo.round(6).tolist(),
            "bbox_max_mm": self.hi.round(6).tolist(),
        }


def place(
    lo: np.ndarray,
    hi: np.ndarray,
    rotation: np.ndarray,
    area_mm: tuple[float, float],
    max_height_mm: float,
    position_mm: tuple[float, float] | None = None,
) -> Placement:
    """Put the rotated part (bounds ``lo``..``hi`` in the rotated frame, before translation) on
    the platform (min z = 0), centred on the build area unless ``position_mm`` gives its
    centre. A part that does not fit is a :class:`PlacementError`."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    size = hi - lo
    ax, ay = area_mm
    if position_mm is None:
        cx, cy = ax / 2.0, ay / 2.0
    else:
        cx, cy = position_mm
    t = np.array([cx - (lo[0] + hi[0]) / 2.0, cy - (lo[1] + hi[1]) / 2.0, -lo[2]])
    placed_lo, placed_hi = lo + t, hi + t
    eps = 1e-9
    if size[0] > ax + eps or size[1] > ay + eps:
        raise PlacementError(
            f"the part's footprint {size[0]:.2f} × {size[1]:.2f} mm does not fit the build area "
            f"{ax:g} × {ay:g} mm",
            field="object",
            fix="make it smaller, change the orientation, or choose a larger printer",
        )
    if size[2] > max_height_mm + eps:
        raise PlacementError(
            f"the part is {size[2]:.2f} mm tall; the printer's maximum is {max_height_mm:g} mm",
            field="object",
            fix="make it shorter or lay it down (orientation)",
        )
    if (
        placed_lo[0] < -eps
        or placed_lo[1] < -eps
        or placed_hi[0] > ax + eps
        or (placed_hi[1] > ay + eps)
    ):
        raise PlacementError(
            f"at position {list(position_mm or (cx, cy))} mm the part reaches outside the build "
            f"area ({placed_lo[0]:.2f}..{placed_hi[0]:.2f}, {placed_lo[1]:.2f}..{placed_hi[1]:.2f}"
            f" mm of {ax:g} × {ay:g})",
            field="position_mm",
            fix="move its centre inwards or leave position_mm out to centre it",
        )
    return Placement(rotation, t, placed_lo, placed_hi)
