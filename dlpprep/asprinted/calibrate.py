"""Working-curve calibration: a windowpane job and the Jacobs fit of measured pane thicknesses.

The job (:func:`windowpane_job`) exposes N square panes onto the vat floor with the build
platform removed, one pane per layer so that each gets its own light time (doses in geometric
steps from 0.6·Ec to 10·Ec of the nominal resin, rounded to the millisecond the ChiTuBox
G-code expresses). A tab on each pane carries its number cut out. Peel the films, measure each
pane's thickness (micrometer), and :func:`fit_working_curve` fits ``Cd = Dp·ln(E/Ec)`` by least
squares on ln E (panes thinner than ``min_thickness_um`` did not cure and are left out), with
95 % intervals from the regression's covariance (Student t).
"""

from __future__ import annotations

import csv
import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dlpprep.errors import DlpprepError
from dlpprep.exposure import ExposurePlan
from dlpprep.profiles import PrinterProfile, ResinProfile

LOW, HIGH = 0.6, 10.0  # dose range as multiples of the nominal Ec


@dataclass(frozen=True)
class PanePlan(ExposurePlan):
    """One light time per layer (one pane per layer)."""

    times_s: tuple[float, ...] = ()

    def time_s(self, k: int) -> float:
        return self.times_s[k]

    def to_dict(self) -> dict:
        return {**super().to_dict(), "times_s": list(self.times_s)}


@dataclass
class Pane:
    number: int  # 1-based, as cut into its tab
    seconds: float
    dose_mj_cm2: float
    box_px: tuple[int, int, int, int]  # row0, row1, col0, col1

    def to_dict(self, pitch_mm: tuple[float, float]) -> dict:
        r0, r1, c0, c1 = self.box_px
        return {
            "pane": self.number,
            "layer": self.number - 1,
            "exposure_s": self.seconds,
            "dose_mj_cm2": round(self.dose_mj_cm2, 4),
            "centre_mm": [
                round((c0 + c1) / 2 * pitch_mm[0], 3),
                round((r0 + r1) / 2 * pitch_mm[1], 3),
            ],
            "size_mm": [round((c1 - c0) * pitch_mm[0], 3), round((r1 - r0) * pitch_mm[1], 3)],
        }


def pane_doses(ec_mj_cm2: float, irradiance_mw_dm2: float, panes: int) -> list[tuple[float, float]]:
    """(seconds, dose) per pane: geometric from LOW·Ec to HIGH·Ec, times rounded to 1 ms."""
    out = []
    for k in range(panes):
        target = ec_mj_cm2 * LOW * (HIGH / LOW) ** (k / (panes - 1))
        t = round(target / (0.01 * irradiance_mw_dm2), 3)
        out.append((t, 0.01 * irradiance_mw_dm2 * t))
    return out


def _digits(text: str, height_px: int) -> np.ndarray:
    """``text`` as a boolean bitmap about ``height_px`` tall (Pillow's built-in font, scaled by
    whole pixels so that strokes stay solid)."""
    from PIL import Image, ImageDraw, ImageFont

    font = ImageFont.load_default()
    im = Image.new("L", (8 * len(text) + 8, 16), 0)
    ImageDraw.Draw(im).text((2, 1), text, fill=255, font=font)
    a = np.asarray(im) > 127
    rows, cols = np.flatnonzero(a.any(1)), np.flatnonzero(a.any(0))
    a = a[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    f = max(1, height_px // a.shape[0])
    return np.kron(a, np.ones((f, f), dtype=bool))


def _one_piece(img: np.ndarray) -> np.ndarray:
    """Only the largest solid piece: a digit's counter (the inside of 0, 4, 6, 8, 9) would
    otherwise cure as a loose bit."""
    from scipy import ndimage

    lab, n = ndimage.label(img > 0)
    if n <= 1:
        return img
    keep = np.argmax(np.bincount(lab.ravel())[1:]) + 1
    return np.where(lab == keep, img, 0).astype(np.uint8)


def pane_layout(printer: PrinterProfile, panes: int, pane_mm: float) -> list[tuple]:
    """Pane boxes (row0, row1, col0, col1) and their tab boxes in a grid of 4 columns."""
    (rx, ry), (px, py) = printer.resolution, printer.pixel_pitch_mm
    cols, rows = min(4, panes), math.ceil(panes / 4)
    gap_mm, tab_mm = 0.3 * pane_mm, 0.35 * pane_mm
    need_x = cols * pane_mm + (cols + 1) * gap_mm
    need_y = rows * (pane_mm + tab_mm) + (rows + 1) * gap_mm
    if need_x > rx * px or need_y > ry * py:
        raise DlpprepError(
            f"{panes} panes of {pane_mm:g} mm need {need_x:.1f} × {need_y:.1f} mm, the image is "
            f"{rx * px:.1f} × {ry * py:.1f} mm",
            field="--pane-mm",
            fix="give smaller panes or fewer",
        )
    x0 = (rx * px - need_x) / 2 + gap_mm
    y0 = (ry * py - need_y) / 2 + gap_mm
    out = []
    for k in range(panes):
        i, j = divmod(k, cols)
        left = x0 + j * (pane_mm + gap_mm)
        top = y0 + i * (pane_mm + tab_mm + gap_mm)
        tab = (
            round(top / py),
            round((top + tab_mm) / py),
            round(left / px),
            round((left + pane_mm) / px),
        )
        pane = (tab[1], round((top + tab_mm + pane_mm) / py), tab[2], tab[3])
        out.append((pane, tab))
    return out


def windowpane_job(
    printer: PrinterProfile,
    resin: ResinProfile,
    output: Path,
    fmt: str = "zip",
    panes: int = 10,
    pane_mm: float = 6.0,
) -> tuple[Path, list[Pane]]:
    """Write the windowpane archive (one pane per layer); returns its path and the panes."""
    from dlpprep.build import preview_png
    from dlpprep.export import (
        FORMATS,
        LAYER_TIME_FORMATS,
        ArchiveMeta,
        ArchiveTotals,
        LayerRecord,
        format_list,
    )
    from dlpprep.export.png import encode_gray

    if fmt not in LAYER_TIME_FORMATS:
        raise DlpprepError(
            f"format '{fmt}' has one light time for all layers; the panes need one each",
            field="--format",
            fix="use --format " + format_list(LAYER_TIME_FORMATS),
        )
    if panes < 8:
        raise DlpprepError(
            "at least 8 panes span the working curve", field="--panes", fix="give ≥ 8"
        )
    irr = printer.light.irradiance_mw_dm2
    doses = pane_doses(resin.critical_energy_mj_cm2, irr, panes)
    layout = pane_layout(printer, panes, pane_mm)
    rx, ry = printer.resolution
    plan = PanePlan(doses[0][0], 0, doses[0][0], 0, times_s=tuple(t for t, _ in doses))
    layer_mm = min(printer.build.layer_heights_um) / 1000.0
    info = {"calibration": {"kind": "windowpane", "resin": resin.id, "panes": []}}
    meta = ArchiveMeta(
        f"windowpane-{resin.id}",
        printer,
        layer_mm,
        panes,
        plan,
        resin.name,
        info,
        resin_density_g_ml=resin.density_g_ml,
    )
    result, records, top = [], [], np.full((ry, rx), -1, dtype=np.int32)
    writer = FORMATS[fmt].writer(output, meta)
    try:
        for k, ((t, dose), (pane, tab)) in enumerate(zip(doses, layout, strict=True)):
            img = np.zeros((ry, rx), dtype=np.uint8)
            img[pane[0] : pane[1], pane[2] : pane[3]] = 255
            img[tab[0] : tab[1], tab[2] : tab[3]] = 255
            label = _digits(str(k + 1), int(0.6 * (tab[1] - tab[0])))
            lr = tab[0] + (tab[1] - tab[0] - label.shape[0]) // 2
            lc = tab[2] + (tab[3] - tab[2] - label.shape[1]) // 2
            img[lr : lr + label.shape[0], lc : lc + label.shape[1]][label] = 0
            img = _one_piece(img)
            png = encode_gray(img)
            writer.add_layer(k, png)
            solid = float(np.count_nonzero(img))
            records.append(
                LayerRecord(k, (k + 1) * layer_mm, t, solid, hashlib.sha256(png).hexdigest())
            )
            top[img > 0] = k
            result.append(Pane(k + 1, t, dose, pane))
        info["calibration"]["panes"] = [p.to_dict(printer.pixel_pitch_mm) for p in result]
        px, py = printer.pixel_pitch_mm
        volume = sum(r.solid_px for r in records) * px * py * layer_mm
        step = max(1, math.ceil(max(rx, ry) / 400))
        totals = ArchiveTotals(
            volume, sum(plan.times_s), preview_png(top[::step, ::step], panes), records
        )
        path = writer.finish(totals)
    except BaseException:
        writer.abort()
        raise
    return path, result


# ------------------------------------------------------------------------------------ fit


@dataclass
class WorkingCurveFit:
    penetration_depth_um: float
    critical_energy_mj_cm2: float
    penetration_depth_interval_um: tuple[float, float]
    critical_energy_interval_mj_cm2: tuple[float, float]
    points_used: int
    points_below_ec: int
    residuals_um: list[float] = field(default_factory=list)
    rms_residual_um: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "penetration_depth_um": round(self.penetration_depth_um, 4),
            "critical_energy_mj_cm2": round(self.critical_energy_mj_cm2, 5),
            "penetration_depth_interval_um": [
                round(v, 4) for v in self.penetration_depth_interval_um
            ],
            "critical_energy_interval_mj_cm2": [
                round(v, 5) for v in self.critical_energy_interval_mj_cm2
            ],
            "interval": "95 % (Student t on the least-squares fit of thickness on ln E)",
            "points_used": self.points_used,
            "points_below_ec": self.points_below_ec,
            "residuals_um": [round(v, 3) for v in self.residuals_um],
            "rms_residual_um": round(self.rms_residual_um, 4),
        }


def fit_working_curve(
    doses_mj_cm2: list[float], thickness_um: list[float], min_thickness_um: float = 1.0
) -> WorkingCurveFit:
    """Least squares of thickness = Dp·ln E − Dp·ln Ec over the panes that cured.

    Dp is the slope; ln Ec = −intercept/slope, its variance by the delta method from the
    fit's covariance; the Ec interval is exp of the ln Ec interval.
    """
    from scipy import stats

    e = np.asarray(doses_mj_cm2, float)
    t = np.asarray(thickness_um, float)
    cured = t >= min_thickness_um
    x, y = np.log(e[cured]), t[cured]
    n = int(cured.sum())
    if n < 3 or np.ptp(x) <= 0:
        raise DlpprepError(
            f"{n} cured panes at distinct doses: the fit needs at least 3",
            field="thickness_um",
            fix="measure more panes (the job has ≥ 8)",
        )
    xm = x.mean()
    sxx = float(((x - xm) ** 2).sum())
    slope = float(((x - xm) * (y - y.mean())).sum() / sxx)
    intercept = float(y.mean() - slope * xm)
    if slope <= 0:
        raise DlpprepError(
            "thickness does not grow with dose",
            field="thickness_um",
            fix="check the pane order and units (µm)",
        )
    resid = y - (intercept + slope * x)
    dof = max(1, n - 2)
    s2 = float((resid**2).sum() / dof)
    var_m = s2 / sxx
    var_b = s2 * (1.0 / n + xm**2 / sxx)
    cov_bm = -s2 * xm / sxx
    q = float(stats.t.ppf(0.975, dof))
    ln_ec = -intercept / slope
    var_g = var_b / slope**2 + intercept**2 * var_m / slope**4 - 2 * intercept * cov_bm / slope**3
    sd_g = math.sqrt(max(var_g, 0.0))
    sd_m = math.sqrt(var_m)
    return WorkingCurveFit(
        slope,
        math.exp(ln_ec),
        (slope - q * sd_m, slope + q * sd_m),
        (math.exp(ln_ec - q * sd_g), math.exp(ln_ec + q * sd_g)),
        n,
        int((~cured).sum()),
        resid.tolist(),
        float(np.sqrt((resid**2).mean())),
    )


def read_thickness_csv(
    path: Path, pane_doses_by_number: dict[int, float] | None
) -> tuple[list[float], list[float]]:
    """(doses, thicknesses) from ``dose_mj_cm2,thickness_um`` or ``pane,thickness_um`` rows."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        raise DlpprepError(f"cannot read {path}: {e.strerror}", fix="check the path") from None
    if not rows:
        raise DlpprepError(f"{path} has no rows", fix="columns dose_mj_cm2,thickness_um")
    keys = {k.strip() for k in rows[0] if k}
    if "thickness_um" not in keys or not ({"dose_mj_cm2", "pane"} & keys):
        raise DlpprepError(
            f"{path} has columns {sorted(keys)}",
            field="columns",
            fix="give dose_mj_cm2,thickness_um or pane,thickness_um",
        )
    doses, thick = [], []
    for i, row in enumerate(rows, start=2):
        row = {k.strip(): (v or "").strip() for k, v in row.items() if k}
        try:
            tv = float(row["thickness_um"])
            if "dose_mj_cm2" in row and row["dose_mj_cm2"]:
                dv = float(row["dose_mj_cm2"])
            else:
                if pane_doses_by_number is None:
                    raise DlpprepError(
                        f"{path} gives panes, not doses",
                        field="--job",
                        fix="name the windowpane archive with --job so its doses are known",
                    )
                dv = pane_doses_by_number[int(row["pane"])]
        except (ValueError, KeyError):
            raise DlpprepError(
                f"{path} line {i}: not a number or an unknown pane", field="columns"
            ) from None
        if not (math.isfinite(dv) and dv > 0 and math.isfinite(tv) and tv >= 0):
            raise DlpprepError(f"{path} line {i}: dose must be > 0 and thickness ≥ 0")
        doses.append(dv)
        thick.append(tv)
    return doses, thick
