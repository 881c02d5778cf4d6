"""Inspect a slice archive before printing: read it back, recompute, check (docs/inspect.md).

:func:`inspect_archive` reads any archive dlpprep writes (and plain ChiTuBox zips and SL1 files
from other tools), streams its layers once for areas, envelope, islands and the montage, once
more (cropped to the part) for feature sizes, then checks the exposure plan against the resin's
working curve. Nothing is taken from ``dlpprep.json`` but the *designed* values to compare with
and, when no profile is named, the printer's irradiance and the resin id.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from dlpprep.inspect.analysis import (
    Analysis,
    LayerStats,
    analysis_from_stats,
    collect_issues,
)
from dlpprep.inspect.curing import check_exposure
from dlpprep.inspect.features import measure_sampled
from dlpprep.inspect.parallel import analyse_layers, fork_map
from dlpprep.inspect.parts import PartsMask
from dlpprep.inspect.readers import Archive, open_archive
from dlpprep.islands import Island
from dlpprep.profiles import PrinterProfile, ResinProfile

__all__ = ["Analysis", "Archive", "Island", "inspect_archive", "open_archive"]

DEFAULT_WINDOW_MM = 1.0
# below this measured porosity (and without a designed pore) a part is solid: its few void
# pixels are the envelope's facets, not pores, and get no pore size
POROUS_AT_LEAST = 0.05


def inspect_archive(
    path: str | Path | Archive,
    *,
    resin: ResinProfile | None = None,
    irradiance_mw_dm2: float | None = None,
    threshold: int = 128,
    min_support_px: int = 1,
    features: bool = True,
    feature_band: bool = False,
    progress: Callable[[str, int, int], None] | None = None,
    jobs: int | None = None,
    stats: list[LayerStats] | None = None,
) -> Analysis:
    """Everything ``dlpprep inspect`` reports, as an :class:`Analysis`.

    Feature sizes are measured on sampled sections (:func:`~dlpprep.inspect.features.
    measure_sampled`): three bands of the stack, or one mid-height band with
    ``feature_band`` (the post-build check). ``stats``: per-layer statistics already computed
    by the renderer (``dlpprep build``), so only the feature bands are read back.
    """
    archive = path if isinstance(path, Archive) else open_archive(path)
    n = archive.layer_count
    step = (lambda what: lambda done: progress(what, done, n)) if progress else (lambda what: None)
    if stats is None:
        res = analyse_layers(archive, threshold, min_support_px, step("layers"), jobs)
    else:
        mask = PartsMask.from_doc(archive.dlpprep, archive.layer_height_mm)
        res = analysis_from_stats(archive, threshold, stats, mask if stats[0].parts else None)
    res.designed = _designed(archive)
    if features and res.bbox is not None:
        res.features = _feature_sizes(res, archive, threshold, feature_band, jobs)
    if resin is None:
        resin = _resin_from_json(archive)
    if irradiance_mw_dm2 is None:
        irradiance_mw_dm2 = _irradiance_from_json(archive)
    if resin is not None and irradiance_mw_dm2:
        res.exposure = check_exposure(
            archive.layer_exposure_s,
            archive.bottom_layer_count,
            archive.layer_height_mm,
            irradiance_mw_dm2,
            resin.penetration_depth_um,
            resin.critical_energy_mj_cm2,
            resin.overcure_margin,
            resin.print_through_factor,
            resin.name,
        )
    res.issues = collect_issues(res)
    return res


def _feature_sizes(
    res: Analysis, archive: Archive, threshold: int, band: bool, jobs: int | None = None
):
    """Realised strut (and, in a porous part, pore) sizes on sampled sections, the bands on
    ``jobs`` processes; on a plate, of its first part alone (pad and pillars left out,
    :mod:`dlpprep.inspect.parts`)."""
    sizes = [v for k, v in res.designed.items() if k in ("strut_um", "pore_um")]
    window = 0.6 * max(sizes) / 1000.0 if sizes else DEFAULT_WINDOW_MM
    window = max(window, 3 * max(archive.pixel_pitch_um) / 1000.0)
    read, bbox, hulls, solid = archive.iter_layers, res.bbox, res.hulls, res.solid_px
    porosity = res.porosity
    if res.parts is not None:
        pa = res.parts
        if pa.first_bbox is None:
            return None
        bbox, hulls, porosity = pa.first_bbox, pa.first_hulls, pa.porosity
        solid = [st.coverage if st else 0.0 for st in pa.first_layers]

        def read(lo, hi):
            return pa.mask.masked_layers(archive.iter_layers(lo, hi), 0, lo)

    nz = [k for k, s in enumerate(solid) if s > 0]
    porous = "pore_um" in res.designed or (porosity or 0.0) >= POROUS_AT_LEAST
    return measure_sampled(
        read,
        archive.layer_count,
        bbox,
        hulls,
        archive.pixel_pitch_um,
        archive.layer_height_mm,
        threshold,
        window,
        cell_mm=res.designed.get("cell_size_mm"),
        bands=(0.5,) if band else (0.25, 0.5, 0.75),
        pores=porous,
        solid_layers=(nz[0], nz[-1] + 1),
        mapper=lambda fn, bands: fork_map(fn, bands, jobs),
    )


def _designed(archive: Archive) -> dict[str, float]:
    """The design's intended numbers, from dlpprep.json when the archive carries one."""
    doc = archive.dlpprep or {}
    d = doc.get("design") or {}
    out: dict[str, float] = {}
    for key in ("porosity", "pore_um", "strut_um", "level_constant", "cell_size_mm"):
        if isinstance(d.get(key), int | float):
            out[key] = float(d[key])
    return out


def _resin_from_json(archive: Archive) -> ResinProfile | None:
    from dlpprep.errors import DlpprepError
    from dlpprep.profiles import load_resin

    rid = ((archive.dlpprep or {}).get("job") or {}).get("resin")
    if not rid:
        return None
    try:
        return load_resin(rid)
    except DlpprepError:
        return None


def _irradiance_from_json(archive: Archive) -> float | None:
    pr = (archive.dlpprep or {}).get("printer") or {}
    try:
        return float(PrinterProfile.model_validate(pr).light.irradiance_mw_dm2)
    except Exception:  # noqa: BLE001 - no usable printer record: the caller names one
        return None
