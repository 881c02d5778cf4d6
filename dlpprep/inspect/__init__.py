"""Inspect a slice archive before printing: read it back, recompute, check (docs/inspect.md).

:func:`inspect_archive` reads any archive dlpprep writes (and plain ChiTuBox zips and SL1 files
from other tools), streams its layers once for areas, envelope, islands and the montage, once
more (cropped to the part) for feature sizes, then checks the exposure plan against the resin's
working curve. Nothing is taken from ``dlpprep.json`` but the *designed* values to compare with
and, when no profile is named, the printer's irradiance and the resin id.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

from dlpprep.inspect.analysis import Analysis, Island, analyse_layers, collect_issues
from dlpprep.inspect.curing import check_exposure
from dlpprep.inspect.features import measure
from dlpprep.inspect.readers import Archive, open_archive
from dlpprep.profiles import PrinterProfile, ResinProfile

__all__ = ["Analysis", "Archive", "Island", "inspect_archive", "open_archive"]

DEFAULT_WINDOW_MM = 1.0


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
) -> Analysis:
    """Everything ``dlpprep inspect`` reports, as an :class:`Analysis`.

    ``feature_band`` measures feature sizes on a mid-height band of the stack (a periodic
    lattice repeats, and it keeps post-build checks quick) instead of the whole stack.
    """
    archive = path if isinstance(path, Archive) else open_archive(path)
    n = archive.layer_count
    step = (lambda what: lambda done: progress(what, done, n)) if progress else (lambda what: None)
    res = analyse_layers(archive, threshold, min_support_px, step("layers"))
    res.designed = _designed(archive)
    if features and res.bbox is not None:
        sizes = [v for k, v in res.designed.items() if k in ("strut_um", "pore_um")]
        window = 0.6 * max(sizes) / 1000.0 if sizes else DEFAULT_WINDOW_MM
        window = max(window, 3 * max(archive.pixel_pitch_um) / 1000.0)
        lo, hi = 0, n
        if feature_band:  # a band of the stack, two windows plus one cell tall, mid-height
            cell = res.designed.get("cell_size_mm", 2 * window)
            half = math.ceil((2 * window + cell) / archive.layer_height_mm / 2)
            lo, hi = max(0, n // 2 - half), min(n, n // 2 + half + 1)
        res.features = measure(
            archive.iter_layers(lo, hi),
            res.bbox,
            res.hulls,
            archive.pixel_pitch_um,
            archive.layer_height_mm,
            threshold,
            window,
            step("features"),
            first_layer=lo,
        )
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
