"""What every archive reader shares: the :class:`Archive` record, bounded zip and file
reading, layer PNG decoding with size checks, checked header numbers.

Format-neutral: each format's reader (``read`` in its module of :mod:`dlpprep.export`) builds an
:class:`Archive` from the format's own files with these helpers. Sizes are bytes, pixels px.
"""

from __future__ import annotations

import io
import json
import math
import struct
import zipfile
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dlpprep.errors import ArchiveError
from dlpprep.safety import MAX_FRAME_PX, MAX_SIDE_PX
from dlpprep.safety import MAX_LAYERS as MAX_LAYERS  # the readers' limit is the builder's

try:  # ISA-L inflates the same zlib streams several times faster
    from isal.isal_zlib import decompressobj as _inflater
except ImportError:  # pragma: no cover
    from zlib import decompressobj as _inflater

MAX_MEMBER_BYTES = 1 << 30  # no layer PNG or G-code of a real job is a GiB compressed or not
# a zip's central directory: 46 B an entry plus its name and extras; MAX_LAYERS layers with
# SL1 names of the longest prefix (64 characters) and zip64 extras take under 30 MB
MAX_CENTRAL_DIRECTORY_BYTES = 48 << 20
MAX_TEXT_BYTES = 256 << 20  # run.gcode
# dlpprep.json: ~200 B a layer, so 40 MB at MAX_LAYERS; its arrays and objects: one a layer
MAX_JSON_BYTES = 64 << 20
MAX_JSON_CONTAINERS = 4 * MAX_LAYERS
MAX_INI_BYTES = 4 << 20  # SL1 config.ini, prusaslicer.ini: a few KB in real archives
# a run.gcode's lines: 20 a layer at MAX_LAYERS (dlpprep writes 11 a layer). Its list of
# commands holds ~60 B a line, so this bounds what parsing a short-lined file can take.
MAX_GCODE_LINES = 4_000_000


@dataclass
class Archive:
    """What the archive says about itself, and access to its layers."""

    path: Path
    format: str  # a name of dlpprep.export.FORMATS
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
        if self.path.is_dir():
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
        if self.path.is_dir():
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
    """A zip archive opened for reading; a damaged one is a one-line :class:`ArchiveError`,
    as is one whose central directory (which ``zipfile`` parses whole on opening, ~0.5 KB of
    memory an entry) is over ``MAX_CENTRAL_DIRECTORY_BYTES``."""
    size = central_directory_bytes(path)
    if size is not None and size > MAX_CENTRAL_DIRECTORY_BYTES:
        raise ArchiveError(
            f"{path.name}: its zip directory is {size:,} bytes, above the limit of "
            f"{MAX_CENTRAL_DIRECTORY_BYTES:,} (no job of {MAX_LAYERS:,} layers needs as many)",
            fix="this is not an archive of a print job",
        )
    try:
        return zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as e:
        raise ArchiveError(f"{path.name} is not a readable zip archive: {e}") from None


_EOCD = struct.Struct("<4s4H2LH")  # end of central directory record (APPNOTE 4.3.16)
_ZIP64_LOCATOR = struct.Struct("<4sLQL")  # zip64 end of central directory locator (4.3.15)
_ZIP64_EOCD = struct.Struct("<4sQ2H2L4Q")  # zip64 end of central directory record (4.3.14)


def central_directory_bytes(path: Path) -> int | None:
    """The size (bytes) a zip's end record gives its central directory (the zip64 record's,
    when the end record defers to it), or None when no end record is found: then ``zipfile``
    itself decides, and refuses."""
    try:
        with open(path, "rb") as f:
            f.seek(0, 2)
            end = f.tell()
            start = max(0, end - _EOCD.size - 0xFFFF)  # the record, then a comment of ≤ 64 KB
            f.seek(start)
            tail = f.read()
            at = tail.rfind(b"PK\x05\x06")
            if at < 0 or len(tail) - at < _EOCD.size:
                return None
            size = _EOCD.unpack_from(tail, at)[5]
            loc = at - _ZIP64_LOCATOR.size
            if loc >= 0 and tail[loc : loc + 4] == b"PK\x06\x07":
                f.seek(_ZIP64_LOCATOR.unpack_from(tail, loc)[2])
                rec = f.read(_ZIP64_EOCD.size)
                if len(rec) == _ZIP64_EOCD.size and rec[:4] == b"PK\x06\x06":
                    return _ZIP64_EOCD.unpack(rec)[8]  # as zipfile reads it: zip64's, if any
            return None if size == 0xFFFFFFFF else size  # deferred to a record not found
    except OSError:
        return None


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
    except ArchiveError:  # the size refusal above, as it is
        raise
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


def as_text(data: bytes) -> str:
    """A text member as str (undecodable bytes replaced)."""
    return data.decode("utf-8", "replace")


def text_lines(text: str, name: str, limit: int | None = None) -> Iterator[str]:
    """``text``'s lines, broken at ``\\n``, ``\\r\\n`` or ``\\r`` as the printers' and UVtools'
    line readers break them, made a chunk at a time (a list of them all would hold ~60 B a
    line); an :class:`ArchiveError` above ``limit`` lines (``MAX_GCODE_LINES`` if None), raised
    here before any is made."""
    limit = MAX_GCODE_LINES if limit is None else limit
    cr = text.count("\r")
    breaks = text.count("\n") + cr - (text.count("\r\n") if cr else 0)
    count = breaks + (bool(text) and not text.endswith(("\n", "\r")))
    if count > limit:
        raise ArchiveError(
            f"{name} has {count:,} lines, above the limit of {limit:,}",
            fix="a real job has about a dozen a layer: re-export it from its slicer",
        )
    return _chunk_lines(text, cr > 0)


def _chunk_lines(text: str, cr: bool, chunk: int = 1 << 20) -> Iterator[str]:
    """The lines of ``text`` (``cr``: it holds a ``\\r``), split ``chunk`` characters or so at
    a time."""
    start = 0
    while start < len(text):
        cut = text.find("\n", start + chunk)  # the cut follows a \n: no \r\n is split
        end = len(text) if cut < 0 else cut + 1
        part = text[start:end]
        if cr:
            part = part.replace("\r\n", "\n").replace("\r", "\n")
        lines = part.split("\n")
        if part.endswith("\n"):
            lines.pop()
        yield from lines
        start = end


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


def dlpprep_doc(names: set[str], read: Callable[[str, int], bytes]) -> dict[str, Any] | None:
    """dlpprep.json as a dict (``read(name, limit)`` gives a member's bytes, refused above
    ``limit``), or None when absent, unreadable, above ``MAX_JSON_BYTES`` or of more than
    ``MAX_JSON_CONTAINERS`` arrays and objects (what it holds parsed is bounded). It is a
    record, never trusted for geometry: one that cannot be read is ignored."""
    if "dlpprep.json" not in names:
        return None
    try:
        data = read("dlpprep.json", MAX_JSON_BYTES)
        if data.count(b"{") + data.count(b"[") > MAX_JSON_CONTAINERS:
            return None
        doc = json.loads(data)
        return doc if isinstance(doc, dict) else None
    except (ValueError, KeyError, RecursionError, ArchiveError):
        return None


def header_num(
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
