"""Archive readers: ChiTuBox zip, Prusa SL1/SL1S and PNG folders, from dlpprep or other tools.

Everything is read from the format's own files (``run.gcode`` header and body, ``config.ini``,
``prusaslicer.ini``, the layer PNGs), never from ``dlpprep.json``: that file is only kept as
``Archive.dlpprep`` so that the designed values can be compared with what the layers hold.
Layers are decoded one at a time (:meth:`Archive.iter_layers`).
"""

from __future__ import annotations

import io
import json
import math
import re
import struct
import tomllib
import zipfile
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dlpprep import exposure
from dlpprep.errors import ArchiveError
from dlpprep.export.chitubox import parse_header  # the same rule a strict reader applies
from dlpprep.safety import MAX_FRAME_PX, MAX_SIDE_PX

try:  # ISA-L inflates the same zlib streams several times faster
    from isal.isal_zlib import decompressobj as _inflater
except ImportError:  # pragma: no cover
    from zlib import decompressobj as _inflater

MAX_MEMBER_BYTES = 1 << 30  # no layer PNG or G-code of a real job is a GiB compressed or not
MAX_TEXT_BYTES = 256 << 20  # run.gcode, config.ini, prusaslicer.ini, dlpprep.json
MAX_LAYERS = 200_000

SL1_FIRST_SLOW_LAYERS = 3  # SL1 firmware: layers at expTimeFirst before the fade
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


@dataclass
class Archive:
    """What the archive says about itself, and access to its layers."""

    path: Path
    format: str  # "zip" | "sl1" | "png"
    layer_names: list[str]
    layer_height_mm: float
    resolution_px: tuple[int, int]  # (width, height) of the layer PNGs
    pixel_pitch_um: tuple[float, float]  # (along columns, along rows)
    layer_exposure_s: list[float]
    bottom_layer_count: int
    bottom_exposure_s: float
    exposure_s: float
    fade_layers: int = 0
    machine_z_mm: float | None = None
    mirror: tuple[bool, bool] | None = None
    machine: str = ""
    header: dict[str, str] = field(default_factory=dict)
    dlpprep: dict[str, Any] | None = None
    notes: list[str] = field(default_factory=list)  # inconsistencies found while reading

    @property
    def layer_count(self) -> int:
        return len(self.layer_names)

    # ------------------------------------------------------------------------------ layers

    def _read(self, name: str) -> bytes:
        if self.format == "png":
            return read_file(self.path / name, MAX_MEMBER_BYTES)
        with open_zip(self.path) as zf:
            return read_member(zf, name, MAX_MEMBER_BYTES)

    def read_layer(self, k: int) -> np.ndarray:
        name = self.layer_names[k]
        return decode_layer(self._read(name), name, self.resolution_px)

    def iter_layers(self, start: int = 0, stop: int | None = None) -> Iterator[np.ndarray]:
        """Layers ``start``..``stop``-1 in order as (H, W) uint8 arrays, one decoded at a time;
        a layer larger than the archive's resolution is an error (memory stays a few frames)."""
        names = self.layer_names[start:stop]
        if self.format == "png":
            for name in names:
                data = read_file(self.path / name, MAX_MEMBER_BYTES)
                yield decode_layer(data, name, self.resolution_px)
            return
        with open_zip(self.path) as zf:
            for name in names:
                yield decode_layer(
                    read_member(zf, name, MAX_MEMBER_BYTES), name, self.resolution_px
                )


def open_zip(path: Path) -> zipfile.ZipFile:
    """A zip archive opened for reading; a damaged one is a one-line :class:`ArchiveError`."""
    try:
        return zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as e:
        raise ArchiveError(f"{path.name} is not a readable zip archive: {e}") from None


def read_member(zf: zipfile.ZipFile, name: str, limit: int) -> bytes:
    """One member, CRC-checked, refused above ``limit`` bytes (declared or actual)."""
    where = Path(zf.filename or "archive").name
    try:
        info = zf.getinfo(name)
        if info.file_size > limit:
            raise ArchiveError(
                f"{where}: {name} declares {info.file_size:,} bytes, above the limit of {limit:,}"
            )
        with zf.open(info) as f:
            data = f.read(limit + 1)
    except KeyError:
        raise ArchiveError(f"{where}: no member {name}") from None
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, NotImplementedError) as e:
        raise ArchiveError(f"{where}: member {name} is damaged ({e})") from None
    except Exception as e:  # noqa: BLE001 - zlib.error and friends from a corrupt stream
        raise ArchiveError(f"{where}: member {name} is damaged ({e})") from None
    if len(data) > limit:
        raise ArchiveError(f"{where}: {name} is larger than {limit:,} bytes")
    return data


def read_file(path: Path, limit: int) -> bytes:
    """A file of a PNG folder, refused above ``limit`` bytes."""
    try:
        if path.stat().st_size > limit:
            raise ArchiveError(f"{path} is larger than {limit:,} bytes")
        return path.read_bytes()
    except OSError as e:
        raise ArchiveError(f"cannot read {path}: {e.strerror or e}") from None


def _text(data: bytes) -> str:
    return data.decode("utf-8", "replace")


def png_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNG's IHDR, or None when ``data`` is not a PNG."""
    if data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR" or len(data) < 24:
        return None
    return struct.unpack(">II", data[16:24])


def check_frame_size(size: tuple[int, int], name: str, limit: tuple[int, int] | None) -> None:
    """Refuse a layer image larger than ``limit`` (the archive's resolution) or the hard cap."""
    w, h = size
    if limit is not None and (w > limit[0] or h > limit[1]):
        raise ArchiveError(
            f"layer {name} is {w} × {h} px, larger than the archive's {limit[0]} × {limit[1]} px"
        )
    if w <= 0 or h <= 0 or max(w, h) > MAX_SIDE_PX or w * h > MAX_FRAME_PX:
        raise ArchiveError(
            f"layer {name} declares a {w} × {h} px image, outside 1 … {MAX_SIDE_PX} px a side "
            f"and {MAX_FRAME_PX:,} px a frame"
        )


def _fast_gray(data: bytes, name: str = "layer") -> np.ndarray | None:
    """Decode an 8-bit grey, non-interlaced PNG whose rows all use filter 0 (what dlpprep
    writes) with one inflate and no copy per row; None for anything else (Pillow decodes it)."""
    if data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
        return None
    w, h, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", data[16:29])
    if depth != 8 or colour != 0 or interlace != 0:
        return None
    pos, idat = 8, []
    while pos + 8 <= len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        if kind in (b"IHDR", b"IDAT"):  # the chunks used here must pass their CRC
            body = data[pos + 4 : pos + 8 + length]
            if data[pos + 8 + length : pos + 12 + length] != struct.pack(">I", zlib.crc32(body)):
                raise ArchiveError(
                    f"layer {name}: its PNG {kind.decode()} chunk fails its CRC",
                    fix="the archive is damaged; re-slice or re-copy it",
                )
        if kind == b"IDAT":
            idat.append(data[pos + 8 : pos + 8 + length])
        elif kind == b"IEND":
            break
        pos += 12 + length
    want = h * (w + 1)
    try:  # never inflate more than the image needs (a crafted stream could be GBs)
        raw = _inflater().decompress(b"".join(idat), want + 1)
    except Exception:  # noqa: BLE001 - corrupt stream: let Pillow report it
        return None
    if len(raw) > want:  # more pixels than the header declares: a crafted or broken image
        raise ArchiveError(
            f"layer {name}: the image data inflates beyond its declared {w} × {h} px",
            fix="the archive is damaged or crafted; re-slice it",
        )
    if len(raw) != want:
        return None
    rows = np.frombuffer(raw, dtype=np.uint8).reshape(h, w + 1)
    if rows[:, 0].any():
        return None
    return rows[:, 1:]


def decode_layer(
    data: bytes, name: str = "layer", limit: tuple[int, int] | None = None
) -> np.ndarray:
    """A layer PNG as 8-bit grey (colour images are converted as a printer would show them).

    The image's declared size is checked against ``limit`` (width, height) and the hard cap
    before anything is decoded.
    """
    from PIL import Image, UnidentifiedImageError

    size = png_size(data)
    if size is not None:
        check_frame_size(size, name, limit)
        fast = _fast_gray(data, name)
        if fast is not None:
            return fast
    try:
        with Image.open(io.BytesIO(data)) as im:
            check_frame_size(im.size, name, limit)
            if im.mode != "L":
                im = im.convert("L")
            return np.asarray(im, dtype=np.uint8)
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as e:
        raise ArchiveError(f"layer {name} is not a readable image: {e}") from None
    except Image.DecompressionBombError as e:
        raise ArchiveError(f"layer {name} is too large to decode: {e}") from None


def open_archive(path: str | Path) -> Archive:
    """Read an archive's description (not its layers); the format is found from its content."""
    p = Path(path)
    if not p.exists():
        raise ArchiveError(f"archive not found: {p}", fix="check the path")
    if p.is_dir():
        files = {f.name: f for f in p.iterdir() if f.is_file()}
        if "run.gcode" not in files:
            raise ArchiveError(
                f"{p} is a folder without run.gcode",
                fix="give a dlpprep PNG folder, a ChiTuBox zip or an SL1 file",
            )
        return _chitubox(
            p,
            "png",
            _text(read_file(files["run.gcode"], MAX_TEXT_BYTES)),
            set(files),
            lambda n: read_file(p / n, MAX_MEMBER_BYTES),
        )
    if not p.is_file():
        raise ArchiveError(f"{p} is not a regular file", fix="give a zip, SL1 or PNG folder")
    if not zipfile.is_zipfile(p):
        raise ArchiveError(
            f"{p} is not a zip archive or a PNG folder",
            fix="give a .zip (ChiTuBox), .sl1 (Prusa) or a PNG folder",
        )
    with open_zip(p) as zf:
        names = set(zf.namelist())
        if "config.ini" in names:
            return _sl1(p, zf, names)
        if "run.gcode" in names:
            gcode = _text(read_member(zf, "run.gcode", MAX_TEXT_BYTES))
            return _chitubox(p, "zip", gcode, names, lambda n: read_member(zf, n, MAX_MEMBER_BYTES))
    raise ArchiveError(
        f"{p} holds neither run.gcode (ChiTuBox) nor config.ini (SL1)",
        fix="give a ChiTuBox zip, an SL1/SL1S file or a PNG folder",
    )


def _dlpprep_json(names: set[str], read) -> dict[str, Any] | None:
    if "dlpprep.json" not in names:
        return None
    try:
        doc = json.loads(read("dlpprep.json"))
        return doc if isinstance(doc, dict) else None
    except (ValueError, KeyError, RecursionError, ArchiveError):
        return None


# ------------------------------------------------------------------------------ ChiTuBox

_M6054 = re.compile(r'M6054\s*"?([^";\s]+)"?')
_M106 = re.compile(r"M106\s+S(\d+(?:\.\d*)?)")
_G4 = re.compile(r"G4\s+(?:P(\d+(?:\.\d*)?)|S(\d+(?:\.\d*)?))")


def parse_gcode_layers(gcode: str) -> list[tuple[str, float, float | None]]:
    """(image, exposure s, z mm) for each image shown: light-on dwell time after each M6054."""
    layers: list[tuple[str, float, float | None]] = []
    image: str | None = None
    light, exposure, z = False, 0.0, None
    for raw in gcode.splitlines():
        line = raw.strip()
        if line.startswith(";currPos:"):
            try:
                v = float(line.split(":", 1)[1])
                z = v if math.isfinite(v) else z
            except ValueError:
                pass
            continue
        code = line.split(";", 1)[0].strip()
        if not code:
            continue
        m = _M6054.match(code)
        if m:
            if image is not None:
                layers.append((image, exposure, z))
            image, exposure, light = m.group(1), 0.0, False
            continue
        m = _M106.match(code)
        if m:
            light = float(m.group(1)) > 0
            continue
        m = _G4.match(code)
        if m and light and image is not None:
            exposure += float(m.group(1)) / 1000.0 if m.group(1) else float(m.group(2))
    if image is not None:
        layers.append((image, exposure, z))
    return layers


def _num(
    header: dict[str, str],
    *keys: str,
    default: float | None = None,
    lo: float = 0.0,
    hi: float = 1e9,
    lo_open: bool = False,
    where: str = "run.gcode",
) -> float | None:
    """The first of ``keys`` present in the header as a finite number in [lo, hi] (or (lo, hi]
    with ``lo_open``); a value that is not one is an error naming the key and the range."""
    for k in keys:
        v = header.get(k)
        if v in (None, ""):
            continue
        try:
            x = float(v)
        except ValueError:
            x = math.nan
        if not (math.isfinite(x) and (x > lo if lo_open else x >= lo) and x <= hi):
            bracket = "(" if lo_open else "["
            raise ArchiveError(
                f"{where} {k} = {v!r} is not a number in {bracket}{lo:g}, {hi:g}]",
                field=k,
                fix="the archive's header is damaged; re-slice it",
            )
        return x
    return default


def _chitubox(path: Path, fmt: str, gcode: str, names: set[str], read) -> Archive:
    header = parse_header(gcode)
    notes: list[str] = []
    shown = parse_gcode_layers(gcode)
    if shown:
        layer_names = [s[0] for s in shown]
        missing = [n for n in layer_names if n not in names]
        if missing:
            raise ArchiveError(f"run.gcode shows {missing[0]}, which is not in {path.name}")
        exposures = [s[1] for s in shown]
    else:  # header-only archives: 1.png … N.png
        pngs = sorted((n for n in names if re.fullmatch(r"\d+\.png", n)), key=lambda n: int(n[:-4]))
        layer_names = pngs
        exposures = []
    if not layer_names:
        raise ArchiveError(f"{path.name} has no layer images")
    if len(layer_names) > MAX_LAYERS:
        raise ArchiveError(f"{path.name} shows {len(layer_names):,} layers, above {MAX_LAYERS:,}")
    total = _num(header, "totalLayer", hi=MAX_LAYERS)
    if total is not None and int(total) != len(layer_names):
        notes.append(f"header totalLayer {int(total)} but {len(layer_names)} layers shown")
    bottom_n = int(_num(header, "bottomLayerCount", "bottomLayCount", default=0, hi=MAX_LAYERS))
    normal = _num(header, "normalExposureTime", default=None, hi=3600)
    bottom = _num(
        header, "bottomLayerExposureTime", "bottomLayExposureTime", default=normal, hi=3600
    )
    if not exposures or not any(exposures):
        exposures = [(bottom if k < bottom_n else normal) or 0.0 for k in range(len(layer_names))]
    if normal is None:
        normal = exposures[-1]
    if bottom is None:
        bottom = exposures[0]
    hx = _num(header, "resolutionX", lo=1, hi=MAX_SIDE_PX)
    hy = _num(header, "resolutionY", lo=1, hi=MAX_SIDE_PX)
    limit = (int(hx), int(hy)) if hx is not None and hy is not None else None
    first = decode_layer(read(layer_names[0]), layer_names[0], limit)
    h, w = first.shape
    rx, ry = limit or (w, h)
    if (rx, ry) != (w, h):
        notes.append(f"header resolution {rx} × {ry} but layer images are {w} × {h}")
    mx = _num(header, "machineX", lo=0, lo_open=True, hi=10_000)
    my = _num(header, "machineY", lo=0, lo_open=True, hi=10_000)
    if not mx or not my:
        raise ArchiveError(
            f"{path.name}: run.gcode gives no machineX/machineY",
            fix="the pixel pitch cannot be known without them",
        )
    layer_h = _num(header, "layerHeight", lo=0, lo_open=True, hi=10)
    zs = [s[2] for s in shown if s[2] is not None]
    if layer_h is None and len(zs) > 1:
        layer_h = float(np.median(np.diff(zs)))
    if not layer_h or not 0 < layer_h <= 10:
        raise ArchiveError(f"{path.name}: no layerHeight in run.gcode")
    mirror = header.get("mirror")
    return Archive(
        path=path,
        format=fmt,
        layer_names=layer_names,
        layer_height_mm=layer_h,
        resolution_px=(w, h),
        pixel_pitch_um=(mx / rx * 1000.0, my / ry * 1000.0),
        layer_exposure_s=exposures,
        bottom_layer_count=bottom_n,
        bottom_exposure_s=bottom,
        exposure_s=normal,
        machine_z_mm=_num(header, "machineZ", lo=0, lo_open=True, hi=10_000),
        mirror=(mirror == "1", False) if mirror in ("0", "1") else None,
        machine=header.get("machineType", ""),
        header=header,
        dlpprep=_dlpprep_json(names, read),
        notes=notes,
    )


# ------------------------------------------------------------------------------ SL1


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


def sl1_exposures(
    n: int, first: float, normal: float, fade: int, schedule: str = "prusa-sl1-2022"
) -> list[float]:
    """SL1 firmware plan under a firmware ``schedule`` (:mod:`dlpprep.exposure`)."""
    return exposure.sl1_exposures(n, first, normal, fade, schedule)


def sl1_schedule(cfg: dict[str, str], dj: dict[str, Any] | None) -> str:
    """The firmware generation an SL1 project is sliced for: PrusaSlicer 2.6+ targets the
    current firmware; dlpprep names its target in dlpprep.json; else the current firmware."""
    m = re.search(r"PrusaSlicer-(\d+)\.(\d+)", cfg.get("prusaSlicerVersion", ""))
    if m:
        return "prusa-sl1" if (int(m.group(1)), int(m.group(2))) >= (2, 6) else "prusa-sl1-2022"
    fw = ((dj or {}).get("printer") or {}).get("firmware")
    return fw if fw in exposure.FIRMWARE_SLOW_LAYERS else "prusa-sl1"


def _sl1(path: Path, zf: zipfile.ZipFile, names: set[str]) -> Archive:
    cfg = parse_ini(_text(read_member(zf, "config.ini", MAX_TEXT_BYTES)))
    printer = (
        parse_ini(_text(read_member(zf, "prusaslicer.ini", MAX_TEXT_BYTES)))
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
    exp = _num(cfg, "expTime", hi=3600, where=ini)
    layer_h = _num(cfg, "layerHeight", lo=0, lo_open=True, hi=10, where=ini)
    for key, v in (("expTime", exp), ("layerHeight", layer_h)):
        if v is None:
            raise ArchiveError(f"{path.name}: config.ini lacks a valid '{key}'", field=key)
    first_s = _num(cfg, "expTimeFirst", default=exp, hi=3600, where=ini)
    fade = int(_num(cfg, "numFade", default=0, hi=MAX_LAYERS, where=ini))
    mz = _num(printer, "max_print_height", lo=0, lo_open=True, hi=10_000, where="prusaslicer.ini")
    dj = _dlpprep_json(names, lambda n: read_member(zf, n, MAX_TEXT_BYTES))
    schedule = sl1_schedule(cfg, dj)
    return Archive(
        path=path,
        format="sl1",
        layer_names=layer_names,
        layer_height_mm=layer_h,
        resolution_px=(w, h),
        pixel_pitch_um=(size_c / cols * 1000.0, size_r / rows * 1000.0),
        layer_exposure_s=sl1_exposures(len(layer_names), first_s, exp, fade, schedule),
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
    dw = _num(disp, "display_width", lo=0, lo_open=True, hi=10_000, where=where)
    dh = _num(disp, "display_height", lo=0, lo_open=True, hi=10_000, where=where)
    px = _num(disp, "display_pixels_x", lo=1, hi=MAX_SIDE_PX, where=where)
    py = _num(disp, "display_pixels_y", lo=1, hi=MAX_SIDE_PX, where=where)
    return dw, dh, int(px), int(py)
