r"""Prusa SL1/SL1S archive (``.sl1``; the SL1S profile names it ``.sl1s``), as PrusaSlicer 2.5
writes it and the SL1 firmware (sla-fw) reads it.

A zip with ``config.ini`` (``key = value`` lines, no section header, keys sorted as PrusaSlicer
sorts them), ``prusaslicer.ini`` (the printer description), one 8-bit grey PNG per layer named
``<jobDir>00000.png`` (0-based, five digits) and ``thumbnail/thumbnail400x400.png``,
``thumbnail/thumbnail800x480.png``.

Orientation and mirroring (checked against PrusaSlicer 2.5, ``tests/test_sl1.py``): the layer
PNG is the image as sent, ``resolution_px`` of the profile (1620 × 2560 for the SL1S). For a
portrait display PrusaSlicer's ``display_pixels_x`` is the PNG's height. A PrusaSlicer bed point
(X, Y) lands at PNG column ``Y/p`` and row ``(display_width − X)/p`` with the SL1S's
``display_mirror_x = 1``, a proper rotation of dlpprep's build frame (x = column, y = row), so the
SL1S profile needs no mirror in dlpprep. Flipping PNG columns toggles ``display_mirror_x``,
flipping rows toggles ``display_mirror_y``; in landscape rows run against PrusaSlicer's Y, so
the unmirrored image there is ``display_mirror_y = 1``.

Exposure: the printer profile's ``firmware`` decides how the firmware steps from ``expTimeFirst``
to ``expTime`` over ``numFade`` layers (:mod:`dlpprep.exposure`); the plan and the estimate use
the same rule.

What the firmware does with config.ini (sla-fw ``slafw/configs/ini.py``, ``project.py``): each
``name = value`` line's text value is wrapped in double quotes unless it already is one, then the
whole file is parsed as TOML. A bare value holding ``"`` or ``\`` (or a control character) is
therefore written here as a TOML basic string, quoted and escaped, which the firmware leaves as
it is and TOML decodes back to the text; every other value stays bare, as PrusaSlicer writes it.
Layers are every ``.png`` whose name starts with ``jobDir``: :func:`job_dir` never gives a
prefix of another entry (the thumbnails).

This module owns the format: the writer and the reader (:func:`read`), which takes everything
from config.ini, prusaslicer.ini and the layer PNGs, never from ``dlpprep.json``.
"""

from __future__ import annotations

import io
import re
import time
import tomllib
import zipfile
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from dlpprep import __version__, exposure
from dlpprep.errors import ArchiveError
from dlpprep.export.common import (
    ArchiveTotals,
    ArchiveWriter,
    creation_time_utc,
    dlpprep_json,
    fmt_num,
)
from dlpprep.export.png import encode_rgb
from dlpprep.export.reading import (
    MAX_INI_BYTES,
    MAX_LAYERS,
    MAX_MEMBER_BYTES,
    Archive,
    as_text,
    decode_layer,
    dlpprep_doc,
    header_num,
    open_zip,
    read_member,
)
from dlpprep.profiles import PrinterProfile
from dlpprep.safety import MAX_SIDE_PX

THUMBNAILS = ((400, 400), (800, 480))
OTHER_ENTRIES = tuple(f"thumbnail/thumbnail{w}x{h}.png" for w, h in THUMBNAILS) + (
    "config.ini",
    "prusaslicer.ini",
    "dlpprep.json",
)
TEXT_KEYS = {
    "action",
    "fileCreationTimestamp",
    "jobDir",
    "materialName",
    "printProfile",
    "printerModel",
    "printerProfile",
    "printerVariant",
    "prusaSlicerVersion",
}

CONFIG_KEYS = (
    "action",
    "expTime",
    "expTimeFirst",
    "expUserProfile",
    "fileCreationTimestamp",
    "hollow",
    "jobDir",
    "layerHeight",
    "materialName",
    "numFade",
    "numFast",
    "numSlow",
    "printProfile",
    "printTime",
    "printerModel",
    "printerProfile",
    "printerVariant",
    "prusaSlicerVersion",
    "usedMaterial",
)


def job_dir(name: str) -> str:
    """``jobDir`` (the layer file prefix): the job name in characters any firmware accepts,
    never a prefix of another entry of the archive (the firmware would count it as a layer)."""
    s = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._") or "job"
    s = s[:64]
    while any(e[:-4].startswith(s) for e in OTHER_ENTRIES if e.endswith(".png")):
        s += "_"
    return s


def ini_value(key: str, value: str) -> str:
    """A config.ini value the firmware's quoting and TOML parse read back as ``value``: bare
    unless it holds a character that breaks ``"value"`` as a TOML string, else a TOML basic
    string with escapes. Newlines never split a line."""
    bad = any(c in value for c in '"\\') or any(ord(c) < 32 or ord(c) == 127 for c in value)
    if key not in TEXT_KEYS or not (bad or value != value.strip()):
        return value
    out = []
    for c in value:
        if c in '"\\':
            out.append("\\" + c)
        elif ord(c) < 32 or ord(c) == 127:
            out.append(f"\\u{ord(c):04x}")
        else:
            out.append(c)
    return '"' + "".join(out) + '"'


def layer_name(prefix: str, index: int) -> str:
    return f"{prefix}{index:05d}.png"


def format_timestamp(t: time.struct_time) -> str:
    """``YYYY-MM-DD at HH:MM:SS UTC`` as in PrusaSlicer's config.ini."""
    return time.strftime("%Y-%m-%d at %H:%M:%S UTC", t)


def display_settings(printer: PrinterProfile) -> dict[str, str]:
    """PrusaSlicer's display_* keys for the profile's projector (see the module docstring)."""
    pj = printer.projector
    (rx, ry), (px, py) = pj.resolution_px, printer.pixel_pitch_mm
    if pj.orientation == "portrait":  # PNG width = display_pixels_y
        pixels, size = (ry, rx), (ry * py, rx * px)
        mirror = (not pj.mirror_x, pj.mirror_y)
    else:
        pixels, size = (rx, ry), (rx * px, ry * py)
        mirror = (pj.mirror_x, not pj.mirror_y)
    return {
        "display_height": fmt_num(size[1], 4),
        "display_mirror_x": str(int(mirror[0])),
        "display_mirror_y": str(int(mirror[1])),
        "display_orientation": pj.orientation,
        "display_pixels_x": str(pixels[0]),
        "display_pixels_y": str(pixels[1]),
        "display_width": fmt_num(size[0], 4),
    }


def ini_text(values: dict[str, str]) -> str:
    """``key = value`` lines, sorted by key (byte order, as PrusaSlicer writes them), text
    values as :func:`ini_value` gives them."""
    return "".join(f"{k} = {ini_value(k, values[k])}\n" for k in sorted(values))


def thumbnail(preview_png: bytes, size: tuple[int, int]) -> bytes:
    """The build preview scaled into a ``size`` canvas (aspect kept, dark border)."""
    from PIL import Image

    w, h = size
    canvas = np.full((h, w, 3), (24, 24, 28), dtype=np.uint8)
    with Image.open(io.BytesIO(preview_png)) as im:
        im = im.convert("RGB")
        scale = min(w / im.width, h / im.height)
        tw, th = max(1, round(im.width * scale)), max(1, round(im.height * scale))
        small = np.asarray(im.resize((tw, th), Image.Resampling.NEAREST))
    y0, x0 = (h - th) // 2, (w - tw) // 2
    canvas[y0 : y0 + th, x0 : x0 + tw] = small
    return encode_rgb(canvas)


class Sl1Writer(ArchiveWriter):
    format = "sl1"

    def __init__(self, path, meta):  # noqa: D107 - prefix from the job name
        super().__init__(path, meta)
        self.prefix = job_dir(meta.name)

    def add_layer(self, index: int, png: bytes) -> None:
        self.zip.add(layer_name(self.prefix, index), png, compress=False)

    def _finish(self, totals: ArchiveTotals) -> None:
        self.zip.add("config.ini", ini_text(self.config(totals)).encode("utf-8"), compress=True)
        self.zip.add("prusaslicer.ini", ini_text(self.printer_ini()).encode("utf-8"), compress=True)
        for size in THUMBNAILS:
            self.zip.add(
                f"thumbnail/thumbnail{size[0]}x{size[1]}.png", thumbnail(totals.preview_png, size)
            )
        self.zip.add("dlpprep.json", dlpprep_json(self.meta, totals, self.format), compress=True)

    def config(self, totals: ArchiveTotals) -> dict[str, str]:
        m, pr, plan = self.meta, self.meta.printer, self.meta.plan
        values = {
            "action": "print",
            "expTime": fmt_num(plan.layer_s, 3),
            "expTimeFirst": fmt_num(plan.burn_in_s, 3),
            "expUserProfile": "0",
            "fileCreationTimestamp": format_timestamp(creation_time_utc()),
            "hollow": "0",
            "jobDir": self.prefix,
            "layerHeight": fmt_num(m.layer_mm, 4),
            "materialName": m.resin_name or "",
            "numFade": str(plan.fade_layers),
            "numFast": str(m.layer_count),
            "numSlow": "0",
            "printProfile": m.name,
            "printTime": f"{totals.print_time_s:.6f}",
            "printerModel": pr.machine_type or pr.model,
            "printerProfile": pr.model,
            "printerVariant": "default",
            "prusaSlicerVersion": f"dlpprep-{__version__}",
            "usedMaterial": f"{totals.volume_mm3 / 1000.0:.6f}",
        }
        return {k: values[k] for k in CONFIG_KEYS}

    def printer_ini(self) -> dict[str, str]:
        m, pr, plan = self.meta, self.meta.printer, self.meta.plan
        d = display_settings(pr)
        w, h = float(d["display_width"]), float(d["display_height"])
        values = {
            **d,
            "bed_shape": f"0x0,{fmt_num(w, 4)}x0,{fmt_num(w, 4)}x{fmt_num(h, 4)},0x{fmt_num(h, 4)}",
            "exposure_time": fmt_num(plan.layer_s, 3),
            "initial_exposure_time": fmt_num(plan.burn_in_s, 3),
            "faded_layers": str(plan.fade_layers),
            "layer_height": fmt_num(m.layer_mm, 4),
            "initial_layer_height": fmt_num(m.layer_mm, 4),
            "max_print_height": fmt_num(pr.build.max_height_mm, 3),
            "printer_model": pr.machine_type or pr.model,
            "printer_settings_id": pr.id,
            "printer_technology": "SLA",
            "printer_variant": "default",
            "sla_material_settings_id": _one_line(m.resin_name or ""),
            "sla_print_settings_id": _one_line(m.name),
        }
        return values


WRITER = Sl1Writer


def _one_line(text: str) -> str:
    """Text for a ``key = value`` line of prusaslicer.ini: control characters become spaces."""
    return "".join(" " if ord(c) < 32 or ord(c) == 127 else c for c in text).strip()


# ------------------------------------------------------------------------------ reading

# printers whose prusaslicer.ini may be missing (PrusaSlicer 2.5 PrusaResearch.ini)
_SL1_DISPLAYS = {
    "SL1": {
        "display_width": "120.96",
        "display_height": "68.04",
        "display_pixels_x": "2560",
        "display_pixels_y": "1440",
        "display_orientation": "portrait",
    },
    "SL1S": {
        "display_width": "128",
        "display_height": "81",
        "display_pixels_x": "2560",
        "display_pixels_y": "1620",
        "display_orientation": "portrait",
    },
}


def parse_ini(text: str) -> dict[str, str]:
    """``key = value`` lines without sections (SL1 config.ini and prusaslicer.ini); a value in
    double quotes is a TOML basic string (how dlpprep writes text the SL1 firmware's own
    quoting would break) and is unescaped."""
    out: dict[str, str] = {}
    for line in text.splitlines():
        if not line.strip() or line.lstrip().startswith(("#", ";", "[")) or "=" not in line:
            continue
        k, _, v = line.partition("=")
        v = v.strip()
        if len(v) >= 2 and v[0] == v[-1] == '"':
            try:
                v = tomllib.loads(f"v = {v}")["v"]
            except tomllib.TOMLDecodeError:
                pass
        out[k.strip()] = v
    return out


def sl1_schedule(cfg: dict[str, str], dj: dict[str, Any] | None) -> str:
    """The firmware generation an SL1 project is sliced for: PrusaSlicer 2.6+ targets the
    current firmware; dlpprep names its target in dlpprep.json; else the current firmware."""
    m = re.search(r"PrusaSlicer-(\d+)\.(\d+)", cfg.get("prusaSlicerVersion", ""))
    if m:
        return "prusa-sl1" if (int(m.group(1)), int(m.group(2))) >= (2, 6) else "prusa-sl1-2022"
    fw = ((dj or {}).get("printer") or {}).get("firmware")
    return fw if fw in exposure.FIRMWARE_SLOW_LAYERS else "prusa-sl1"


def detect(names: set[str], folder: bool) -> bool:
    """An SL1/SL1S archive: a zip with ``config.ini``."""
    return not folder and "config.ini" in names


def read(path: Path) -> Archive:
    """The description of an SL1/SL1S archive (not its layers)."""
    with open_zip(path) as zf:
        return _read(path, zf, set(zf.namelist()))


def _read(path: Path, zf: zipfile.ZipFile, names: set[str]) -> Archive:
    """The description of an open SL1 archive, from config.ini, prusaslicer.ini and the PNGs."""
    cfg = parse_ini(as_text(read_member(zf, "config.ini", MAX_INI_BYTES)))
    printer = (
        parse_ini(as_text(read_member(zf, "prusaslicer.ini", MAX_INI_BYTES)))
        if "prusaslicer.ini" in names
        else {}
    )
    notes: list[str] = []
    prefix = cfg.get("jobDir", "")
    # the firmware's rule (sla-fw Project._check_filenames): every .png whose name without
    # the extension starts with jobDir is a layer, in sorted order
    layer_names = sorted(
        n
        for n in names
        if n.lower().endswith(".png") and n[:-4].startswith(prefix) and not n.endswith("/")
    )
    if not layer_names:
        raise ArchiveError(f"{path.name}: no layer images {prefix}00000.png …")
    if len(layer_names) > MAX_LAYERS:
        raise ArchiveError(f"{path.name} stores {len(layer_names):,} layers, above {MAX_LAYERS:,}")
    pat = re.compile(re.escape(prefix) + r"(\d{5})\.png")
    numbers = [int(m.group(1)) if (m := pat.fullmatch(n)) else -1 for n in layer_names]
    if numbers != list(range(len(layer_names))):
        notes.append(
            "layer images are not exactly jobDir00000.png … in order (the firmware takes every "
            f"PNG starting with '{prefix}' as a layer)"
        )
    try:
        declared = int(cfg.get("numFast", "0")) + int(cfg.get("numSlow", "0"))
    except ValueError:
        declared = -1
    if declared != len(layer_names):
        notes.append(f"config.ini declares {declared} layers but {len(layer_names)} are stored")
    model = cfg.get("printerModel", printer.get("printer_model", ""))
    disp = {**_SL1_DISPLAYS.get(model, {}), **printer}
    dw, dh, px_x, px_y = _sl1_display(disp, path, model)
    portrait = disp.get("display_orientation", "landscape") == "portrait"
    cols, rows = (px_y, px_x) if portrait else (px_x, px_y)
    size_c, size_r = (dh, dw) if portrait else (dw, dh)
    name0 = layer_names[0]
    first = decode_layer(read_member(zf, name0, MAX_MEMBER_BYTES), name0, (cols, rows))
    h, w = first.shape
    if (w, h) != (cols, rows):
        notes.append(
            f"prusaslicer.ini display gives {cols} × {rows} px images, layers are {w} × {h}"
        )
    ini = "config.ini"
    exp = header_num(cfg, "expTime", hi=3600, where=ini)
    layer_h = header_num(cfg, "layerHeight", lo=0, lo_open=True, hi=10, where=ini)
    for key, v in (("expTime", exp), ("layerHeight", layer_h)):
        if v is None:
            raise ArchiveError(f"{path.name}: config.ini lacks a valid '{key}'", field=key)
    first_s = header_num(cfg, "expTimeFirst", default=exp, hi=3600, where=ini)
    fade = int(header_num(cfg, "numFade", default=0, hi=MAX_LAYERS, where=ini))
    mz = header_num(
        printer, "max_print_height", lo=0, lo_open=True, hi=10_000, where="prusaslicer.ini"
    )
    dj = dlpprep_doc(names, partial(read_member, zf))
    schedule = sl1_schedule(cfg, dj)
    return Archive(
        path=path,
        format="sl1",
        layer_names=layer_names,
        layer_height_mm=layer_h,
        resolution_px=(w, h),
        pixel_pitch_um=(size_c / cols * 1000.0, size_r / rows * 1000.0),
        layer_exposure_s=exposure.sl1_exposures(len(layer_names), first_s, exp, fade, schedule),
        bottom_layer_count=min(exposure.FIRMWARE_SLOW_LAYERS[schedule], len(layer_names)),
        bottom_exposure_s=first_s,
        exposure_s=exp,
        fade_layers=fade,
        machine_z_mm=mz if mz else 150.0 if model in _SL1_DISPLAYS else None,
        mirror=(disp.get("display_mirror_x") == "1", disp.get("display_mirror_y") == "1"),
        machine=model,
        header={**cfg, **{f"prusaslicer.{k}": v for k, v in printer.items()}},
        dlpprep=dj,
        notes=notes,
    )


def _sl1_display(disp: dict[str, str], path: Path, model: str) -> tuple[float, float, int, int]:
    """Display width, height (mm) and pixels (x, y), each checked finite and in range."""
    if not all(k in disp for k in ("display_width", "display_height")) or not all(
        k in disp for k in ("display_pixels_x", "display_pixels_y")
    ):
        raise ArchiveError(
            f"{path.name}: no display size in prusaslicer.ini and unknown printer model '{model}'"
        )
    where = "prusaslicer.ini"
    dw = header_num(disp, "display_width", lo=0, lo_open=True, hi=10_000, where=where)
    dh = header_num(disp, "display_height", lo=0, lo_open=True, hi=10_000, where=where)
    px = header_num(disp, "display_pixels_x", lo=1, hi=MAX_SIDE_PX, where=where)
    py = header_num(disp, "display_pixels_y", lo=1, hi=MAX_SIDE_PX, where=where)
    return dw, dh, int(px), int(py)
