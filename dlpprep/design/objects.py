"""Implicit objects: signed distance (mm, negative inside) in part coordinates.

Each primitive is centred on the part origin. ``sdf`` takes broadcastable coordinate arrays so a
layer can pass (H, 1), (1, W) or (H, W) arrays and pay only for what varies. ``half_extent``
gives the axis-aligned half size after a rotation, for placement without sampling.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _all_of(*conds: np.ndarray) -> np.ndarray:
    """Logical and of broadcastable masks, smallest first: a layer's (1, W), (H, 1) and scalar
    tests then cost one full-size pass instead of one per test."""
    out, *rest = sorted(conds, key=np.size)
    for c in rest:
        out = out & c
    return out


@dataclass(frozen=True)
class Box:
    size_mm: tuple[float, float, float]

    def sdf(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Exact box distance: |max(q, 0)| + min(max(q), 0), q = |p| − h."""
        hx, hy, hz = (s / 2.0 for s in self.size_mm)
        qx, qy, qz = np.abs(x) - hx, np.abs(y) - hy, np.abs(z) - hz
        outside = np.sqrt(
            np.maximum(qx, 0.0) ** 2 + np.maximum(qy, 0.0) ** 2 + np.maximum(qz, 0.0) ** 2
        )
        inside = np.minimum(np.maximum(np.maximum(qx, qy), qz), 0.0)
        return outside + inside

    def inside(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """sdf < 0 without the distance: three comparisons, broadcast only at the end."""
        return _all_of(*self.inside_conditions(x, y, z))

    def inside_conditions(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> list:
        """The tests whose logical and is :meth:`inside`, each shaped like what it reads (a
        layer's (1, W) or (H, 1) tests stay vectors: the slicer uses them separably)."""
        hx, hy, hz = (s / 2.0 for s in self.size_mm)
        return [np.abs(x) < hx, np.abs(y) < hy, np.abs(z) < hz]

    def half_extent(self, rotation: np.ndarray) -> np.ndarray:
        return np.abs(rotation) @ (np.asarray(self.size_mm, dtype=float) / 2.0)

    @property
    def volume_mm3(self) -> float:
        return float(np.prod(self.size_mm))


@dataclass(frozen=True)
class Sphere:
    diameter_mm: float

    def sdf(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        return np.sqrt(x * x + y * y + z * z) - self.diameter_mm / 2.0

    def inside(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        return x * x + y * y + z * z < (self.diameter_mm / 2.0) ** 2

    def half_extent(self, rotation: np.ndarray) -> np.ndarray:
        return np.full(3, self.diameter_mm / 2.0)

    @property
    def volume_mm3(self) -> float:
        return float(np.pi / 6.0 * self.diameter_mm**3)


@dataclass(frozen=True)
class Cylinder:
    """Axis along the part's z."""

    diameter_mm: float
    height_mm: float

    def sdf(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Exact capped-cylinder distance."""
        dr = np.sqrt(x * x + y * y) - self.diameter_mm / 2.0
        dz = np.abs(z) - self.height_mm / 2.0
        outside = np.sqrt(np.maximum(dr, 0.0) ** 2 + np.maximum(dz, 0.0) ** 2)
        return outside + np.minimum(np.maximum(dr, dz), 0.0)

    def inside(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        return _all_of(*self.inside_conditions(x, y, z))

    def inside_conditions(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> list:
        """Disc test and axis test (separable where the axis lies along rows or columns)."""
        r2 = (self.diameter_mm / 2.0) ** 2
        return [x * x + y * y < r2, np.abs(z) < self.height_mm / 2.0]

    def half_extent(self, rotation: np.ndarray) -> np.ndarray:
        axis = rotation[:, 2]
        r, h = self.diameter_mm / 2.0, self.height_mm / 2.0
        return np.abs(axis) * h + r * np.sqrt(np.clip(1.0 - axis**2, 0.0, 1.0))

    @property
    def volume_mm3(self) -> float:
        return float(np.pi / 4.0 * self.diameter_mm**2 * self.height_mm)


@dataclass(frozen=True)
class Ellipsoid:
    """Full axes (a, b, c) in mm along part x, y, z."""

    size_mm: tuple[float, float, float]

    def sdf(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Signed distance, exact on the surface and in sign everywhere.

        The ellipsoid has no closed-form distance; this is the first-order estimate
        ``k0(k0 − 1)/k1`` (k0 = |p/r|, k1 = |p/r²|), whose error grows only away from the
        surface (a bound, within a few % for aspect ratios under 3 near the surface).
        """
        rx, ry, rz = (s / 2.0 for s in self.size_mm)
        k0 = np.sqrt((x / rx) ** 2 + (y / ry) ** 2 + (z / rz) ** 2)
        k1 = np.sqrt((x / rx**2) ** 2 + (y / ry**2) ** 2 + (z / rz**2) ** 2)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = k0 * (k0 - 1.0) / k1
        return np.where(k1 > 0, d, -min(rx, ry, rz))

    def inside(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        rx, ry, rz = (s / 2.0 for s in self.size_mm)
        return (x / rx) ** 2 + (y / ry) ** 2 + (z / rz) ** 2 < 1.0

    def half_extent(self, rotation: np.ndarray) -> np.ndarray:
        radii = np.asarray(self.size_mm, dtype=float) / 2.0
        return np.sqrt(((rotation * radii[None, :]) ** 2).sum(axis=1))

    @property
    def volume_mm3(self) -> float:
        return float(np.pi / 6.0 * np.prod(self.size_mm))


ImplicitObject = Box | Sphere | Cylinder | Ellipsoid
