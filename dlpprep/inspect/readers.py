"""Opening an archive: its format found from its content, then read by that format's module.

The readers themselves live with their writers (``dlpprep/export/<format>.py``), the shared,
format-neutral reading (:class:`Archive`, bounded zip and file reading, layer decoding) in
:mod:`dlpprep.export.reading`; they are re-exported here for inspect, simulate and printer.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

from dlpprep.errors import ArchiveError
from dlpprep.export import EXTENSIONS, FORMATS, format_list
from dlpprep.export.folder import folder_files
from dlpprep.export.reading import (
    MAX_LAYERS,
    MAX_MEMBER_BYTES,
    MAX_TEXT_BYTES,
    Archive,
    decode_layer,
    open_zip,
    read_file,
    read_member,
)


def open_archive(path: str | Path) -> Archive:
    """Read an archive's description (not its layers); the format is found from its content
    by each registered format's ``detect``."""
    p = Path(path)
    if not p.exists():
        raise ArchiveError(f"archive not found: {p}", fix="check the path")
    folder = p.is_dir()
    if folder:
        names = folder_files(p)
    elif not p.is_file():
        raise ArchiveError(f"{p} is not a regular file", fix="give " + _what())
    elif not zipfile.is_zipfile(p):
        raise ArchiveError(f"{p} is not a zip archive or a PNG folder", fix="give " + _what())
    else:
        with open_zip(p) as zf:
            names = set(zf.namelist())
    for fmt in FORMATS.values():
        if fmt.detect(names, folder):
            return fmt.read(p)
    if folder:
        raise ArchiveError(f"{p} is a folder without run.gcode", fix="give " + _what())
    raise ArchiveError(
        f"{p} holds neither run.gcode (ChiTuBox) nor config.ini (SL1)", fix="give " + _what()
    )


def _what() -> str:
    """The formats inspect reads, for a message: ``a zip, sl1 or png archive (.zip, … or a
    folder)``."""
    return f"a {format_list()} archive ({', '.join(EXTENSIONS)} or a folder)"


__all__ = [
    "MAX_LAYERS",
    "MAX_MEMBER_BYTES",
    "MAX_TEXT_BYTES",
    "Archive",
    "decode_layer",
    "open_archive",
    "open_zip",
    "read_file",
    "read_member",
]
