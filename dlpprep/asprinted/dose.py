"""The dose model of a bottom-up DLP print (docs/as-printed.md), vectorised over pixels.

Layer j occupies z ∈ [j·h, (j+1)·h] (z from the platform); its light enters at (j+1)·h and
decays as exp(−d/Dp) towards the platform, through the new layer into every layer below it.
The dose at (x, y, z) is

    D(x, y, z) = Σ_{j: (j+1)h ≥ z} E_j · I(x,y)/I₀ · (M_j ⊛ G_σ)(x,y) · exp(−((j+1)h − z)/Dp)

with E_j = 0.01 · irradiance [mW/dm²] · t_j [s] in mJ/cm², M_j the mask as a fraction of full
light (value/255, grey linear), G_σ the projector's Gaussian blur and I/I₀ the relative
irradiance map. Resin cures where D ≥ Ec. Assumed: doses add (reciprocity), no oxygen
inhibition, Dp the same in liquid and cured resin.

Writing B_j for the dose at the top of layer j from the layers j and above, the geometric series
gives B_j = A_j + a·B_{j+1} with a = exp(−h/Dp) and A_j layer j's light field; the dose at
depth u below the top of layer j is B_j · exp(−u/Dp). So the whole stack costs two
multiply-adds per pixel and layer (:func:`dlpprep.asprinted.simulate.predict`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

DEFAULT_Z_SAMPLES = 4
DEFAULT_TOLERANCE = 1e-3  # dose neglected by the truncated series, as a fraction of Ec


@dataclass(frozen=True)
class DoseModel:
    """Working curve, layer, light and sampling: everything the dose of a voxel depends on."""

    dp_um: float  # penetration depth Dp, µm
    ec_mj_cm2: float  # critical energy Ec, mJ/cm²
    layer_um: float  # layer thickness h, µm
    irradiance_mw_dm2: float  # I₀ on the build plane
    z_samples: int = DEFAULT_Z_SAMPLES  # samples per layer, at (s + ½)·h/N above its bottom
    blur_sigma_px: tuple[float, float] = (0.0, 0.0)  # (rows, columns)
    irradiance_map: np.ndarray | None = field(default=None, compare=False)  # (H, W) I/I₀
    tolerance: float = DEFAULT_TOLERANCE

    @property
    def attenuation(self) -> float:
        """a = exp(−h/Dp): what one layer of resin lets through."""
        return math.exp(-self.layer_um / self.dp_um)

    def dose_mj_cm2(self, seconds: float) -> float:
        """E = 0.01 · irradiance · t (mJ/cm²) at full light."""
        return 0.01 * self.irradiance_mw_dm2 * seconds

    def sample_heights_um(self) -> np.ndarray:
        """Heights of the N samples above the bottom of their layer, µm."""
        n = self.z_samples
        return (np.arange(n) + 0.5) * self.layer_um / n

    def sample_thresholds(self) -> np.ndarray:
        """B_j at or above these cures sample s: Ec / exp(−(h − z_s)/Dp), float32."""
        depth = self.layer_um - self.sample_heights_um()
        return (self.ec_mj_cm2 * np.exp(depth / self.dp_um)).astype(np.float32)

    def lookahead_layers(self, max_dose_mj_cm2: float) -> int:
        """Layers K above a voxel whose light counts: the rest sums to < tolerance·Ec.

        Σ_{i≥K} E·aⁱ = E·a^K/(1 − a) < tol·Ec  ⇒  K = ⌈ln(tol·Ec·(1 − a)/E) / ln a⌉ (≥ 1).
        """
        a = self.attenuation
        peak = max(max_dose_mj_cm2, self.ec_mj_cm2) * self.peak_relative_irradiance
        bound = self.tolerance * self.ec_mj_cm2 * (1.0 - a) / peak
        return max(1, math.ceil(math.log(bound) / math.log(a)))

    @property
    def peak_relative_irradiance(self) -> float:
        return 1.0 if self.irradiance_map is None else max(1.0, float(self.irradiance_map.max()))

    @property
    def blur_margin_px(self) -> int:
        """Pixels beyond the part that the blurred light reaches (4 σ)."""
        return math.ceil(4.0 * max(self.blur_sigma_px)) + (1 if max(self.blur_sigma_px) else 0)

    def light_field(
        self,
        mask: np.ndarray,
        seconds: float,
        window: tuple[int, int, int, int] | None = None,
    ) -> np.ndarray:
        """A_j: layer dose at full depth 0 (mJ/cm²) of a mask crop (uint8) as float32.

        ``window`` = (row0, row1, col0, col1) of the crop in the frame, for the irradiance map.
        """
        e = np.float32(self.dose_mj_cm2(seconds) / 255.0)
        a = mask.astype(np.float32)
        if max(self.blur_sigma_px) > 0:
            from scipy import ndimage

            a = ndimage.gaussian_filter(a, self.blur_sigma_px, mode="constant", truncate=4.0)
        a *= e
        if self.irradiance_map is not None:
            r0, r1, c0, c1 = window or (0, mask.shape[0], 0, mask.shape[1])
            a *= self.irradiance_map[r0:r1, c0:c1]
        return a

    def cure_depth_um(self, seconds: float) -> float:
        """Jacobs' cure depth of one large window at full light, Dp·ln(E/Ec), µm (0 below Ec)."""
        e = self.dose_mj_cm2(seconds)
        return self.dp_um * math.log(e / self.ec_mj_cm2) if e > self.ec_mj_cm2 else 0.0

    def print_through_um(self, seconds: float, roof_layers: int | None = None) -> float:
        """Depth a uniform roof of n layers at ``seconds`` each cures into the void below it.

        D(d) = E·a·(1 − aⁿ)/(1 − a)·exp(−d/Dp) at depth d under the roof, so the cured depth is
        Dp·ln(E·a·(1 − aⁿ)/(Ec·(1 − a))); ``roof_layers`` None: a deep roof (n → ∞).
        """
        a = self.attenuation
        e = self.dose_mj_cm2(seconds)
        series = a / (1 - a) if roof_layers is None else a * (1 - a**roof_layers) / (1 - a)
        x = e * series / self.ec_mj_cm2
        return self.dp_um * math.log(x) if x > 1 else 0.0

    def to_dict(self) -> dict:
        return {
            "penetration_depth_um": self.dp_um,
            "critical_energy_mj_cm2": self.ec_mj_cm2,
            "layer_um": self.layer_um,
            "irradiance_mw_dm2": self.irradiance_mw_dm2,
            "z_samples": self.z_samples,
            "blur_sigma_px": list(self.blur_sigma_px),
            "irradiance_map": self.irradiance_map is not None,
            "truncation_tolerance_of_ec": self.tolerance,
            "assumptions": "doses add; no oxygen inhibition; Dp unchanged on curing",
        }


def irradiance_grid(path, shape: tuple[int, int]) -> np.ndarray:
    """A CSV grid of relative irradiance (rows top to bottom of the image, cells evenly over
    the frame) interpolated bilinearly to ``shape`` = (H, W) pixels, float32."""
    from pathlib import Path

    from scipy import ndimage

    from dlpprep.errors import ProfileError

    p = Path(path)
    try:
        grid = np.loadtxt(p, delimiter=",", dtype=float, ndmin=2)
    except (OSError, ValueError) as e:
        raise ProfileError(
            f"{p}: {e}".splitlines()[0],
            field="light.irradiance_map",
            fix="give a CSV of numbers, one row per line",
        ) from None
    if grid.size == 0 or not np.all(np.isfinite(grid)) or grid.min() <= 0:
        raise ProfileError(
            f"{p} must hold positive finite numbers",
            field="light.irradiance_map",
            fix="measured irradiance divided by light.irradiance_mw_dm2",
        )
    h, w = shape
    gr, gc = grid.shape
    # cell centres at (i + ½)/g of the frame; pixel centres at (r + ½)/H
    rows = ((np.arange(h) + 0.5) / h) * gr - 0.5
    cols = ((np.arange(w) + 0.5) / w) * gc - 0.5
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    out = ndimage.map_coordinates(grid, [rr, cc], order=1, mode="nearest")
    return out.astype(np.float32)
