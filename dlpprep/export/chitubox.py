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

This module owns the format: the writer, the one ``run.gcode`` parser
(:func:`parse_run_gcode`, which ``inspect`` and the printer driver both use) and the reader
(:func:`read`), which takes everything from ``run.gcode`` and the layer PNGs, never from
``dlpprep.json``.
"""

from __future__ import annotations

import math
import re
import unicodedata
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

from dlpprep.errors import ArchiveError
from dlpprep.export.common import (
    ArchiveMeta,
    ArchiveTotals,
    ArchiveWriter,
    dlpprep_json,
    fmt_num,
)
from dlpprep.export.reading import (
    MAX_LAYERS,
    MAX_MEMBER_BYTES,
    MAX_TEXT_BYTES,
    Archive,
    as_text,
    decode_layer,
    dlpprep_doc,
    header_num,
    open_zip,
    read_member,
    text_lines,
)
from dlpprep.export.sl1 import thumbnail
from dlpprep.safety import MAX_SIDE_PX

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

TYPICAL_RESIN_DENSITY_G_ML = 1.1  # the header's weight (g) when the job names no resin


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

    def add_layer(self, index: int, png: bytes) -> None:
        self.zip.add(layer_name(index), png, compress=False)

    def _finish(self, totals: ArchiveTotals) -> None:
        for name, size in PREVIEWS:
            self.zip.add(name, thumbnail(totals.preview_png, size))
        self.zip.add("run.gcode", run_gcode(self.meta, totals).encode("ascii"), compress=True)
        self.zip.add("dlpprep.json", dlpprep_json(self.meta, totals, self.format), compress=True)


WRITER = ChituboxZipWriter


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
        "weight": fmt_num(ml * (m.resin_density_g_ml or TYPICAL_RESIN_DENSITY_G_ML), 4),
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


def parse_header(gcode: str, name: str = "run.gcode") -> dict[str, str]:
    """The ``;key:value`` lines before the first non-header line, as a strict reader does
    (``name``: the file's, for errors)."""
    out: dict[str, str] = {}
    for line in text_lines(gcode, name):
        if not _header_item(line, out):
            break
    return out


def _header_item(line: str, header: dict[str, str]) -> bool:
    """Put a ``;key:value`` line into ``header``; False for a line that ends the header."""
    if not line.startswith(";") or ":" not in line:
        return False
    key, _, value = line[1:].partition(":")
    header[key.strip()] = value.strip()
    return True


# ------------------------------------------------------------------------------ reading

_M6054 = re.compile(r'M6054\s*"?([^";\s]+)"?', re.IGNORECASE)
_WORD = re.compile(r"[A-Za-z]\d+(?:\.\d+)?")
_MARKERS = (
    ("START_GCODE_BEGIN", "start"),
    ("START_GCODE_END", "body"),
    ("END_GCODE_BEGIN", "end"),
    ("END_GCODE_END", "body"),
    ("LAYER_END", "body"),
)


@dataclass
class GcodeLayer:
    """One layer of ``run.gcode``: ``number`` 1-based, ``z`` (mm, from ``;currPos``), the image
    ``M6054`` shows, the light-on dwell ``exposure_s`` (s) and its commands, comments stripped."""

    number: int
    z: float | None = None
    image: str | None = None
    exposure_s: float = 0.0
    commands: list[str] = field(default_factory=list)


@dataclass
class RunGcode:
    """``run.gcode`` split into header, start block, layers and end block. ``sectioned``: the
    layers are ``;LAYER_START … ;LAYER_END`` sections; else each ``M6054`` begins one."""

    header: dict[str, str]
    start: list[str]
    layers: list[GcodeLayer]
    end: list[str]
    sectioned: bool


_PARAMS = {c: re.compile(rf"(?:^|\s){c}(-?\d+(?:\.\d*)?|-?\.\d+)", re.IGNORECASE) for c in "PS"}


def _param(cmd: str, letter: str) -> float | None:
    m = _PARAMS[letter].search(cmd)
    return float(m.group(1)) if m else None


def _current_z(line: str, z: float | None) -> float | None:
    try:
        v = float(line.split(":", 1)[1])
    except ValueError:
        return z
    return v if math.isfinite(v) else z


_LAYER_START = re.compile(r"(?:\A|[\r\n])\s*;LAYER_START")  # a line that starts one


def parse_run_gcode(text: str, name: str = "run.gcode") -> RunGcode:
    """The one ``run.gcode`` parser: header by the strict readers' rule (:func:`parse_header`),
    layers by ``;LAYER_START`` sections (or by ``M6054`` in files without them), exposure (s)
    as the ``G4`` dwell while ``M106 S>0`` holds the light on (``G4 P`` ms, ``G4 S`` s).
    Lines are read one at a time; a file above ``MAX_GCODE_LINES`` lines or ``MAX_LAYERS``
    layers is an :class:`ArchiveError` naming ``name`` (what it holds parsed is bounded)."""
    lines = text_lines(text, name)  # checks the line count before any is made
    sectioned = _LAYER_START.search(text) is not None
    g = RunGcode({}, [], [], [], sectioned)
    section, layer, light, z, in_header = "body", None, False, None, True
    for raw in lines:
        if in_header:  # the header is read in the same pass (parse_header's rule)
            in_header = _header_item(raw, g.header)
        line = raw.strip()
        if line[:1] == ";":  # a comment: a section marker, the layer's height, or nothing
            marker = next((m for m in _MARKERS if line.startswith(m[0], 1)), None)
            if marker is not None or line.startswith(";LAYER_START"):
                section = marker[1] if marker else "layer"
                layer = _new_layer(g, None, name) if marker is None else None
                light = False
            elif line[1:9].lower() == "currpos:":
                z = _current_z(line, z)
                if sectioned and layer is not None:
                    layer.z = z
            continue
        cmd = line.split(";", 1)[0].rstrip()
        if not cmd:
            continue
        word = m.group(0).upper() if (m := _WORD.match(cmd)) else ""
        if word == "M6054" and not sectioned and section in ("body", "layer"):
            layer, section, light = _new_layer(g, z, name), "layer", False
        if section == "layer" and layer is not None:
            light = _step_layer(layer, word, cmd, light)
        elif section == "start" or (section == "body" and not g.layers):
            g.start.append(cmd)
        else:
            g.end.append(cmd)
    return g


def _new_layer(g: RunGcode, z: float | None, name: str) -> GcodeLayer:
    """A new last layer of ``g`` (at ``z`` mm); refused past ``MAX_LAYERS``."""
    if len(g.layers) >= MAX_LAYERS:
        raise ArchiveError(
            f"{name} has more than {MAX_LAYERS:,} layers",
            fix="no real job has as many: re-export it from its slicer",
        )
    layer = GcodeLayer(len(g.layers) + 1, z=z)
    g.layers.append(layer)
    return layer


def _step_layer(layer: GcodeLayer, word: str, cmd: str, light: bool) -> bool:
    """Add ``cmd`` to ``layer`` (image, light-on dwell); returns whether the light is on."""
    layer.commands.append(cmd)
    if word == "M6054":
        m = _M6054.match(cmd)
        layer.image = m.group(1) if m else None
    elif word == "M106":
        s = _param(cmd, "S")
        light = s is None or s > 0
    elif word == "M107":
        light = False
    elif word == "G4" and light:
        p, s = _param(cmd, "P"), _param(cmd, "S")
        layer.exposure_s += (p or 0.0) / 1000.0 + (s or 0.0)
    return light


def detect(names: set[str], folder: bool) -> bool:
    """A ChiTuBox zip: a zip with ``run.gcode`` and no SL1 ``config.ini``."""
    return not folder and "run.gcode" in names and "config.ini" not in names


def read(path: Path) -> Archive:
    """The description of a ChiTuBox zip (not its layers), from ``run.gcode`` and the PNGs."""
    with open_zip(path) as zf:
        names = set(zf.namelist())
        gcode = as_text(read_member(zf, "run.gcode", MAX_TEXT_BYTES))
        return read_layout(path, "zip", gcode, names, partial(read_member, zf))


def read_layout(
    path: Path, fmt: str, gcode: str, names: set[str], read: Callable[[str, int], bytes]
) -> Archive:
    """An :class:`Archive` from ``run.gcode`` text and the entries ``names`` (``read(name,
    limit)`` gives one's bytes, refused above ``limit``): shared by the zip and the PNG
    folder."""
    g = parse_run_gcode(
        gcode, f"{path.name}: run.gcode" if fmt == "zip" else str(path / "run.gcode")
    )
    header, notes = g.header, []
    shown = [layer for layer in g.layers if layer.image is not None]
    layer_names, exposures = _shown_layers(path, shown, names)
    total = header_num(header, "totalLayer", hi=MAX_LAYERS)
    if total is not None and int(total) != len(layer_names):
        notes.append(f"header totalLayer {int(total)} but {len(layer_names)} layers shown")
    bottom_n = int(
        header_num(header, "bottomLayerCount", "bottomLayCount", default=0, hi=MAX_LAYERS)
    )
    normal = header_num(header, "normalExposureTime", default=None, hi=3600)
    bottom = header_num(
        header, "bottomLayerExposureTime", "bottomLayExposureTime", default=normal, hi=3600
    )
    if not exposures or not any(exposures):
        exposures = [(bottom if k < bottom_n else normal) or 0.0 for k in range(len(layer_names))]
    normal = exposures[-1] if normal is None else normal
    bottom = exposures[0] if bottom is None else bottom
    hx = header_num(header, "resolutionX", lo=1, hi=MAX_SIDE_PX)
    hy = header_num(header, "resolutionY", lo=1, hi=MAX_SIDE_PX)
    limit = (int(hx), int(hy)) if hx is not None and hy is not None else None
    h, w = decode_layer(read(layer_names[0], MAX_MEMBER_BYTES), layer_names[0], limit).shape
    rx, ry = limit or (w, h)
    if (rx, ry) != (w, h):
        notes.append(f"header resolution {rx} × {ry} but layer images are {w} × {h}")
    mx = header_num(header, "machineX", lo=0, lo_open=True, hi=10_000)
    my = header_num(header, "machineY", lo=0, lo_open=True, hi=10_000)
    if not mx or not my:
        raise ArchiveError(
            f"{path.name}: run.gcode gives no machineX/machineY",
            fix="the pixel pitch cannot be known without them",
        )
    mirror = header.get("mirror")
    return Archive(
        path=path,
        format=fmt,
        layer_names=layer_names,
        layer_height_mm=_layer_height(path, header, shown),
        resolution_px=(w, h),
        pixel_pitch_um=(mx / rx * 1000.0, my / ry * 1000.0),
        layer_exposure_s=exposures,
        bottom_layer_count=bottom_n,
        bottom_exposure_s=bottom,
        exposure_s=normal,
        machine_z_mm=header_num(header, "machineZ", lo=0, lo_open=True, hi=10_000),
        mirror=(mirror == "1", False) if mirror in ("0", "1") else None,
        machine=header.get("machineType", ""),
        header=header,
        dlpprep=dlpprep_doc(names, read),
        notes=notes,
    )


def _shown_layers(
    path: Path, shown: list[GcodeLayer], names: set[str]
) -> tuple[list[str], list[float]]:
    """Layer entries and light times (s) as run.gcode shows them; header-only archives:
    ``1.png … N.png`` without times."""
    if shown:
        layer_names = [str(layer.image) for layer in shown]
        missing = [n for n in layer_names if n not in names]
        if missing:
            raise ArchiveError(f"run.gcode shows {missing[0]}, which is not in {path.name}")
        exposures = [layer.exposure_s for layer in shown]
    else:
        pngs = (n for n in names if re.fullmatch(r"\d+\.png", n))
        layer_names, exposures = sorted(pngs, key=lambda n: int(n[:-4])), []
    if not layer_names:
        raise ArchiveError(f"{path.name} has no layer images")
    if len(layer_names) > MAX_LAYERS:
        raise ArchiveError(f"{path.name} shows {len(layer_names):,} layers, above {MAX_LAYERS:,}")
    return layer_names, exposures


def _layer_height(path: Path, header: dict[str, str], shown: list[GcodeLayer]) -> float:
    """``layerHeight`` (mm), else the median step of the layers' ``;currPos``."""
    layer_h = header_num(header, "layerHeight", lo=0, lo_open=True, hi=10)
    zs = [layer.z for layer in shown if layer.z is not None]
    if layer_h is None and len(zs) > 1:
        layer_h = float(np.median(np.diff(zs)))
    if not layer_h or not 0 < layer_h <= 10:
        raise ArchiveError(f"{path.name}: no layerHeight in run.gcode")
    return layer_h
