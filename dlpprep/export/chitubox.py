"""ChiTuBox-style slice zip: ``run.gcode`` + ``1.png … N.png`` + ``preview.png`` and
``preview_cropping.png`` (docs/formats.md).

``run.gcode`` starts with ``;key:value`` header lines (strict readers stop at the first
non-header line, so the header comes first), then the start block and, per layer, show the
image, lift and retract, wait, light on for the exposure, light off. Absolute mm, feeds mm/min.
PNGs are stored uncompressed in the zip (they are deflated already); text entries are deflated.

As UVtools reads it (``ChituboxZipFile.DecodeInternally``): every line starting with ``;`` is
split on ``:`` and the second piece kept, so no header value holds a ``:``
(:func:`header_text`); ``antiAliasLevel`` (1–16) says how many grey levels the layers use; the
two previews are ``preview.png`` (954 × 850) and ``preview_cropping.png`` (168 × 150).
"""

from __future__ import annotations

import unicodedata

from dlpprep.export.common import (
    ArchiveMeta,
    ArchiveTotals,
    ArchiveWriter,
    dlpprep_json,
    fmt_num,
)
from dlpprep.export.sl1 import thumbnail

HEADER_KEYS = (
    "fileName",
    "machineType",
    "estimatedPrintTime",
    "volume",
    "resin",
    "weight",
    "layerHeight",
    "resolutionX",
    "resolutionY",
    "machineX",
    "machineY",
    "machineZ",
    "projectType",
    "normalExposureTime",
    "bottomLayExposureTime",
    "bottomLayerExposureTime",
    "normalDropSpeed",
    "normalLayerLiftHeight",
    "normalLayerLiftSpeed",
    "bottomLayCount",
    "bottomLayerCount",
    "mirror",
    "totalLayer",
    "bottomLayerLiftHeight",
    "bottomLayerLiftSpeed",
    "bottomLightOffTime",
    "lightOffTime",
    "antiAliasLevel",
)
PREVIEWS = (("preview.png", (954, 850)), ("preview_cropping.png", (168, 150)))


def header_text(value: str) -> str:
    """A header value every reader reads whole: ASCII (accents dropped), one line, no ``:``
    (UVtools keeps only what precedes a second ``:``) and no ``;``."""
    text = unicodedata.normalize("NFKD", value).encode("ascii", "ignore").decode("ascii")
    text = "".join(" " if ord(c) < 32 or ord(c) == 127 else c for c in text)
    return " ".join(text.replace(":", "-").replace(";", ",").split())


def antialias_level(meta: ArchiveMeta) -> int:
    """``antiAliasLevel`` for the layers written: 1 without anti-aliasing; supersampling
    s × s: s (clamped to 2–16); gradient (exact pixel coverage, any grey): 16."""
    mode = meta.info.get("antialias", "none")
    if mode == "gradient":
        return 16
    if mode == "supersample":
        s = int(((meta.info.get("job") or {}).get("slicing") or {}).get("supersample", 4))
        return min(16, max(2, s))
    return 1


def layer_name(index: int) -> str:
    """Zip entry of layer ``index`` (0-based): 1-based, no padding."""
    return f"{index + 1}.png"


class ChituboxZipWriter(ArchiveWriter):
    format = "zip"
    suffix = ".zip"

    def add_layer(self, index: int, png: bytes) -> None:
        self.zip.add(layer_name(index), png, compress=False)

    def _finish(self, totals: ArchiveTotals) -> None:
        for name, size in PREVIEWS:
            self.zip.add(name, thumbnail(totals.preview_png, size))
        self.zip.add("run.gcode", run_gcode(self.meta, totals).encode("ascii"), compress=True)
        self.zip.add("dlpprep.json", dlpprep_json(self.meta, totals, self.format), compress=True)


def gcode_header(meta: ArchiveMeta, totals: ArchiveTotals) -> dict[str, str]:
    """The ``;key:value`` header of ``run.gcode``, in the order strict readers expect."""
    m, pr, plan = meta, meta.printer, meta.plan
    mo = pr.motion
    (rx, ry), (ax, ay) = pr.resolution, pr.build.area_mm
    mirror = int(pr.projector.mirror_x or pr.projector.mirror_y)
    ml = totals.volume_mm3 / 1000.0
    bottom_lift = mo.burn_in_lift_mm if mo.burn_in_lift_mm is not None else mo.lift_mm
    bottom_speed = (
        mo.burn_in_lift_speed_mm_min
        if mo.burn_in_lift_speed_mm_min is not None
        else mo.lift_speed_mm_min
    )
    values = {
        "fileName": header_text(m.name) or "job",
        "machineType": header_text(pr.machine_type or f"{pr.vendor} {pr.model}"),
        "estimatedPrintTime": fmt_num(totals.print_time_s, 1),
        "volume": fmt_num(ml, 4),
        "resin": header_text(m.resin_name or "") or "normal",
        "weight": fmt_num(ml * 1.1, 4),
        "layerHeight": fmt_num(m.layer_mm, 4),
        "resolutionX": str(rx),
        "resolutionY": str(ry),
        "machineX": fmt_num(ax, 3),
        "machineY": fmt_num(ay, 3),
        "machineZ": fmt_num(pr.build.max_height_mm, 3),
        "projectType": "LCD_mirror" if mirror else "Normal",
        "normalExposureTime": fmt_num(plan.layer_s, 3),
        "bottomLayExposureTime": fmt_num(plan.burn_in_s, 3),
        "bottomLayerExposureTime": fmt_num(plan.burn_in_s, 3),
        "normalDropSpeed": fmt_num(mo.retract_speed_mm_min, 2),
        "normalLayerLiftHeight": fmt_num(mo.lift_mm, 3),
        "normalLayerLiftSpeed": fmt_num(mo.lift_speed_mm_min, 2),
        "bottomLayCount": str(plan.burn_in_layers),
        "bottomLayerCount": str(plan.burn_in_layers),
        "mirror": str(mirror),
        "totalLayer": str(m.layer_count),
        "bottomLayerLiftHeight": fmt_num(bottom_lift, 3),
        "bottomLayerLiftSpeed": fmt_num(bottom_speed, 2),
        "bottomLightOffTime": fmt_num(mo.wait_before_exposure_s, 3),
        "lightOffTime": fmt_num(mo.wait_before_exposure_s, 3),
        "antiAliasLevel": str(antialias_level(meta)),
    }
    return {k: values[k] for k in HEADER_KEYS}


def run_gcode(meta: ArchiveMeta, totals: ArchiveTotals) -> str:
    """The whole ``run.gcode``: header, start block, one block per layer, end block."""
    m, pr, plan = meta, meta.printer, meta.plan
    mo = pr.motion
    lines = [f";{k}:{v}" for k, v in gcode_header(meta, totals).items()]
    lines += [
        "",
        ";START_GCODE_BEGIN",
        "G21;units mm",
        "G90;absolute positioning",
        "M17;motors on",
        "M106 S0;light off",
        "G28 Z0;home platform",
        ";START_GCODE_END",
        "",
    ]
    wait_ms = round(mo.wait_before_exposure_s * 1000)
    for k in range(m.layer_count):
        z = (k + 1) * m.layer_mm
        bottom = k < plan.burn_in_layers
        lift = mo.burn_in_lift_mm if bottom and mo.burn_in_lift_mm is not None else mo.lift_mm
        speed = (
            mo.burn_in_lift_speed_mm_min
            if bottom and mo.burn_in_lift_speed_mm_min is not None
            else mo.lift_speed_mm_min
        )
        lines += [
            f";LAYER_START:{k}",
            f";currPos:{z:.3f}",
            f'M6054 "{k + 1}.png";show layer image',
            f"G0 Z{z + lift:.3f} F{fmt_num(speed, 1)};lift",
            f"G0 Z{z:.3f} F{fmt_num(mo.retract_speed_mm_min, 1)};retract",
            f"G4 P{wait_ms};wait before exposure",
            "M106 S255;light on",
            f"G4 P{round(plan.time_s(k) * 1000)};exposure",
            "M106 S0;light off",
            ";LAYER_END",
            "",
        ]
    top = min(pr.build.max_height_mm, m.layer_count * m.layer_mm + max(mo.lift_mm, 5.0))
    lines += [
        ";END_GCODE_BEGIN",
        "M106 S0;light off",
        f"G0 Z{top:.3f} F{fmt_num(mo.lift_speed_mm_min, 1)};raise platform",
        "M18;motors off",
        ";END_GCODE_END",
        "",
    ]
    return "\n".join(lines)


def parse_header(gcode: str) -> dict[str, str]:
    """The ``;key:value`` lines before the first non-header line, as a strict reader does."""
    out: dict[str, str] = {}
    for line in gcode.splitlines():
        if not line.startswith(";") or ":" not in line:
            break
        key, _, value = line[1:].partition(":")
        out[key.strip()] = value.strip()
    return out
