"""Fast, valid 8-bit greyscale PNG encoding for layer masks.

Layer masks are mostly long runs of 0 and 255, so PNG filter 0 (none) with deflate level 1
compresses them as well as Pillow's adaptive filters at a fraction of the time
(docs/performance.md).
Deflate comes from ISA-L (``isal``, zlib-compatible streams) when installed, else the standard
library's zlib. The output is a plain PNG (IHDR colour type 0, bit depth 8, one IDAT, IEND)
that Pillow, PrusaSlicer and ChiTuBox read.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

try:  # ISA-L: same zlib stream format, several times faster at level 1
    from isal import isal_zlib as _deflate_lib

    DEFLATE_BACKEND = "isal"
except ImportError:  # pragma: no cover - exercised only where isal is missing
    _deflate_lib = zlib
    DEFLATE_BACKEND = "zlib"

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def encode_gray(image: np.ndarray, level: int = 1, backend: str | None = None) -> bytes:
    """Encode a 2-D uint8 array as an 8-bit greyscale PNG (filter 0 on every row)."""
    img = np.asarray(image)
    if img.ndim != 2 or img.dtype != np.uint8:
        raise ValueError("encode_gray needs a 2-D uint8 array")
    h, w = img.shape
    raw = np.zeros((h, w + 1), dtype=np.uint8)  # first byte of each row: filter type 0
    raw[:, 1:] = img
    lib = zlib if backend == "zlib" else _deflate_lib
    data = lib.compress(raw.tobytes(), level)
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    return PNG_SIGNATURE + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", data) + _chunk(b"IEND", b"")


def encode_rgb(image: np.ndarray, level: int = 6) -> bytes:
    """Encode an (H, W, 3) uint8 array as an 8-bit RGB PNG (for previews and thumbnails)."""
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError("encode_rgb needs an (H, W, 3) uint8 array")
    h, w, _ = img.shape
    raw = np.zeros((h, w * 3 + 1), dtype=np.uint8)
    raw[:, 1:] = img.reshape(h, w * 3)
    data = zlib.compress(raw.tobytes(), level)
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return PNG_SIGNATURE + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", data) + _chunk(b"IEND", b"")


def encode_gray_rows(rows: np.ndarray, level: int = 1) -> bytes:
    """The PNG of an image already laid out as PNG rows: an (H, W + 1) C-contiguous uint8
    array whose first column is each row's filter type (0) and the rest the pixels. Deflated
    in place, without the copies :func:`encode_gray` makes (renderers keep such a buffer)."""
    if rows.ndim != 2 or rows.dtype != np.uint8 or not rows.flags.c_contiguous:
        raise ValueError("encode_gray_rows needs a C-contiguous 2-D uint8 array")
    if rows[:, 0].any():
        raise ValueError("encode_gray_rows: the first column holds the filter type, 0")
    h, w1 = rows.shape
    data = _deflate_lib.compress(memoryview(rows).cast("B"), level)
    ihdr = struct.pack(">IIBBBBB", w1 - 1, h, 8, 0, 0, 0, 0)
    return PNG_SIGNATURE + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", data) + _chunk(b"IEND", b"")
