"""``dlpprep simulate``: an archive's layers through the dose model, against the design.

The design side is what ``inspect`` reads from the archive (envelope, porosity, feature sizes,
:func:`dlpprep.inspect.inspect_archive`); the prediction is streamed once for the volumes,
closed voids, cross-sections and the optional PNG stack, and once more for feature sizes, which
``inspect``'s own measure (:func:`dlpprep.inspect.features.measure`) takes on the predicted
layers (a voxel solid where half its samples cured) inside the design's envelope.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dlpprep.asprinted.dose import DoseModel, irradiance_grid
from dlpprep.asprinted.simulate import THRESHOLD, PredictedLayer, predict
from dlpprep.asprinted.voids import ClosedVoids
from dlpprep.errors import DlpprepError
from dlpprep.inspect import Analysis, inspect_archive
from dlpprep.inspect.readers import Archive
from dlpprep.profiles import PrinterProfile, ResinProfile


@dataclass
class Simulation:
    """What the resin is predicted to cure, with the design beside it."""

    model: DoseModel
    design: Analysis
    window: tuple[int, int, int, int]
    added_px: list[float] = field(default_factory=list)  # per layer, in layer-voxels
    removed_px: list[float] = field(default_factory=list)
    cured_px: list[float] = field(default_factory=list)
    closed_void_px: float = 0.0  # layer voxels (void where under half the samples cured)
    sections: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    features: Any = None
    output_dir: Path | None = None
    source: Archive | None = None  # the masks simulated (default: the design's archive)

    @property
    def archive(self) -> Archive:
        return self.source if self.source is not None else self.design.archive

    def to_dict(self) -> dict[str, Any]:
        a, d, m = self.archive, self.design, self.model
        design_solid = float(sum(d.solid_px))
        env = float(sum(d.envelope_px))
        cured = float(sum(self.cured_px))
        void = env - cured
        normal = a.exposure_s
        out = {
            "archive": str(a.path),
            "model": m.to_dict(),
            "exposure_s": normal,
            "cure_depth_um": round(m.cure_depth_um(normal), 3),
            "print_through_um": round(m.print_through_um(normal), 3),
            "solid_added_fraction": round(sum(self.added_px) / design_solid, 5)
            if design_solid
            else None,
            "solid_removed_fraction": round(sum(self.removed_px) / design_solid, 5)
            if design_solid
            else None,
            "designed": {
                "porosity": None if d.porosity is None else round(d.porosity, 5),
                "features": d.features.to_dict() if d.features else None,
                "design": d.designed or None,
            },
            "as_printed": {
                "porosity": round(1.0 - cured / env, 5) if env > 0 else None,
                "closed_void_fraction": round(self.closed_void_px / void, 5) if void > 0 else None,
                "solid_volume_mm3": round(cured * d.voxel_mm3, 4),
                "features": self.features.to_dict() if self.features else None,
            },
            "window_px": list(self.window),
            "layer_added_px": [round(v, 2) for v in self.added_px],
            "layer_removed_px": [round(v, 2) for v in self.removed_px],
        }
        if self.output_dir is not None:
            out["output_dir"] = str(self.output_dir)
        return out


def model_for(
    archive: Archive,
    resin: ResinProfile | None,
    printer: PrinterProfile | None,
    z_samples: int = 4,
) -> DoseModel:
    """The dose model of an archive: resin and printer as named, else from its dlpprep.json."""
    from dlpprep.inspect import _resin_from_json

    resin = resin or _resin_from_json(archive)
    if resin is None:
        raise DlpprepError(
            "no resin profile for the working curve", field="--resin", fix="name one"
        )
    if printer is None:
        rec = (archive.dlpprep or {}).get("printer")
        try:
            printer = PrinterProfile.model_validate(rec) if rec else None
        except Exception:  # noqa: BLE001 - an unusable record: the user names the printer
            printer = None
    if printer is None:
        raise DlpprepError(
            "the archive does not say its printer's irradiance", field="--printer", fix="name one"
        )
    light = printer.light
    px, py = archive.pixel_pitch_um
    sigma = getattr(light, "blur_sigma_um", None) or 0.0
    grid = None
    if getattr(light, "irradiance_map", None):
        w, h = archive.resolution_px
        grid = irradiance_grid(light.irradiance_map, (h, w))
    return DoseModel(
        dp_um=resin.penetration_depth_um,
        ec_mj_cm2=resin.critical_energy_mj_cm2,
        layer_um=archive.layer_height_mm * 1000.0,
        irradiance_mw_dm2=light.irradiance_mw_dm2,
        z_samples=z_samples,
        blur_sigma_px=(sigma / py, sigma / px),
        irradiance_map=grid,
    )


def simulate_archive(
    archive: Archive,
    model: DoseModel,
    *,
    features: bool = True,
    output_dir: Path | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    design: Analysis | None = None,
) -> Simulation:
    """Predict the cured solid of an archive and compare it with the design it holds (or with
    ``design``, inspect's analysis of another archive of the same frame: the uncorrected one)."""
    if design is None:
        design = inspect_archive(archive, features=features, progress=progress)
    if design.bbox is None:
        raise DlpprepError(f"{archive.path} has no solid layer to simulate")
    w, h = archive.resolution_px
    g = model.blur_margin_px + 1  # a rim of void around the part: the outside
    r0, r1, c0, c1 = design.bbox
    window = (max(0, r0 - g), min(h, r1 + g), max(0, c0 - g), min(w, c1 + g))
    sim = Simulation(model, design, window, source=archive)
    staging = _staging_dir(output_dir, (archive.path,)) if output_dir is not None else None
    try:
        _stream(sim, staging, progress)
        if features and design.features is not None:
            sim.features = _predicted_features(sim)
        if staging is not None:
            _write_json(sim, staging)
            _publish(staging, Path(output_dir))
            sim.output_dir = Path(output_dir)
    except BaseException:
        if staging is not None:
            from dlpprep.safety import TEMPORARIES

            TEMPORARIES.remove(staging)  # this run's staging folder (registered), if still there
        raise
    return sim


def _staging_dir(target: Path, inputs: tuple[Path, ...]) -> Path:
    """A registered temporary folder beside ``target``, which must be new or an empty folder
    (never an input, never a folder holding one); removed again if the run fails or is stopped."""
    from dlpprep.safety import claim_output, make_parents, make_temp_dir

    target = claim_output(target, "folder", inputs=inputs, field="-o")
    if target.exists() and any(target.iterdir()):
        raise DlpprepError(
            f"{target} exists and is not an empty folder",
            field="-o",
            fix="name a new folder; dlpprep never writes over existing files",
        )
    make_parents(target)
    return make_temp_dir(target)


def _publish(staging: Path, target: Path) -> None:
    """Rename the finished prediction onto ``target`` (new, or an empty folder)."""
    from dlpprep.safety import TEMPORARIES, keep_output

    os.rename(staging, target)  # onto a new name or an empty folder, in one step
    TEMPORARIES.keep(staging)
    keep_output(target)


def _layers(sim: Simulation, lo: int = 0, hi: int | None = None) -> Iterator[PredictedLayer]:
    """Predicted layers lo..hi−1 (reading K layers beyond hi, whose light reaches them)."""
    a = sim.archive
    n = a.layer_count
    hi = n if hi is None else hi
    k = sim.model.lookahead_layers(sim.model.dose_mj_cm2(max(a.layer_exposure_s)))
    stop = min(n, hi + k)
    for p in predict(a.iter_layers(lo, stop), a.layer_exposure_s[lo:stop], sim.model, sim.window):
        if p.index + lo >= hi:
            return
        p.index += lo
        yield p


def _stream(sim: Simulation, staging: Path | None, progress) -> None:
    """One pass: per-layer added/removed/cured, closed voids, sections, PNGs."""
    from dlpprep.export.png import encode_gray

    a, n = sim.archive, sim.model.z_samples
    r0, r1, c0, c1 = sim.window
    mid_r, mid_c = (r1 - r0) // 2, (c1 - c0) // 2
    voids = ClosedVoids()
    xz_d, xz_p, yz_d, yz_p = [], [], [], []
    w, h = a.resolution_px
    frame = np.zeros((h, w), dtype=np.uint8) if staging is not None else None
    designs = None  # the design's masks when they are not the ones simulated
    if sim.source is not None and sim.source is not sim.design.archive:
        designs = (m[r0:r1, c0:c1] >= THRESHOLD for m in sim.design.archive.iter_layers())
    for p in _layers(sim):
        cured = p.cured
        design = p.design if designs is None else next(designs)
        sim.cured_px.append(float(np.count_nonzero(cured)) / n)
        sim.added_px.append(float(np.count_nonzero(cured & ~design)) / n)
        sim.removed_px.append(float(np.count_nonzero(~cured & design)) / n)
        voids.push(2 * cured.sum(axis=0, dtype=np.uint8) < n)  # the layer's voxel: void
        for s in range(n):
            # copies: a view would keep the whole layer alive
            xz_d.append(design[mid_r].copy())
            xz_p.append(cured[s, mid_r].copy())
            yz_d.append(design[:, mid_c].copy())
            yz_p.append(cured[s, :, mid_c].copy())
            if frame is not None:
                frame[r0:r1, c0:c1] = np.where(cured[s], 255, 0)
                (staging / f"z{p.index * n + s:05d}.png").write_bytes(encode_gray(frame))
        if progress:
            progress("simulate", p.index + 1, a.layer_count)
    sim.closed_void_px = float(voids.finish())
    # rows: z upwards from the platform (flipped for display by the report)
    sim.sections = {"xz": (np.array(xz_d), np.array(xz_p)), "yz": (np.array(yz_d), np.array(yz_p))}


def _predicted_features(sim: Simulation):
    """Strut and pore sizes of the predicted solid, as ``inspect`` measures the design: one
    voxel per layer, solid where at least half of the layer's samples cured (the design's own
    voxels are whole layers), inside the design's envelope."""
    from dlpprep.inspect.features import measure

    d, n = sim.design, sim.model.z_samples
    r0, _, c0, _ = sim.window
    br0, br1, bc0, bc1 = d.bbox
    bbox = (br0 - r0, br1 - r0, bc0 - c0, bc1 - c0)
    shift = np.array([c0, r0], dtype=float)
    hulls = [v - shift if len(v) else v for v in d.hulls]

    def voxels():
        for p in _layers(sim):
            yield np.where(2 * p.cured.sum(axis=0) >= n, 255, 0).astype(np.uint8)

    return measure(
        voxels(),
        bbox,
        hulls,
        sim.archive.pixel_pitch_um,
        sim.archive.layer_height_mm,
        128,
        d.features.window_mm,
    )


def _write_json(sim: Simulation, folder: Path) -> None:
    a, n = sim.archive, sim.model.z_samples
    h = a.layer_height_mm
    zs = [round((k + (s + 0.5) / n) * h, 6) for k in range(a.layer_count) for s in range(n)]
    doc = {
        "tool": "dlpprep simulate",
        "archive": str(a.path),
        "images": "z00000.png … one per sample, 255 = cured, full frame",
        "z_mm": zs,
        "pixel_pitch_um": list(a.pixel_pitch_um),
        "model": sim.model.to_dict(),
    }
    (folder / "predicted.json").write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
