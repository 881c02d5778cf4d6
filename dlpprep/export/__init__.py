"""Archive writers, one module per format behind one registry (as trimesh's ``exchange/``)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from dlpprep.errors import JobError
from dlpprep.export.chitubox import ChituboxZipWriter
from dlpprep.export.common import ArchiveMeta, ArchiveTotals, ArchiveWriter, LayerRecord
from dlpprep.export.folder import PngFolderWriter
from dlpprep.export.sl1 import Sl1Writer
from dlpprep.safety import safe_file_stem

WRITERS: dict[str, type[ArchiveWriter]] = {
    "zip": ChituboxZipWriter,
    "png": PngFolderWriter,
    "sl1": Sl1Writer,
}

# file extensions that name a format; a PNG folder has none of these
EXTENSIONS: dict[str, str] = {".zip": "zip", ".sl1": "sl1", ".sl1s": "sl1"}


def output_kind(fmt: str) -> str:
    """``"folder"`` for the PNG folder, ``"archive"`` for the zip formats."""
    return "folder" if fmt == "png" else "archive"


def format_for_path(path: Path | None, fmt: str | None, default: str, field: str) -> str:
    """The format to write: the one asked for, else the output's extension, else ``default``.

    A format that contradicts the extension, or an extension that names no format, is refused.
    """
    if fmt is not None and fmt not in WRITERS:
        raise JobError(f"unknown format '{fmt}'", field="output.format", fix=_choices())
    if path is None:
        return fmt or default
    ext = path.suffix.lower()
    implied = EXTENSIONS.get(ext)
    if implied is None and ext and (fmt or default) != "png":
        raise JobError(
            f"extension '{path.suffix}' of {path.name} names no archive format",
            field=field,
            fix="end the path in .zip or .sl1, or use a folder name with output.format png",
        )
    chosen = fmt or implied or default
    if implied is not None and chosen != implied:
        raise JobError(
            f"format {chosen} contradicts the extension of {path.name} ({implied})",
            field=field,
            fix=f"end the path in {WRITERS[chosen].suffix or 'no extension (a folder)'} "
            f"or choose format {implied}",
        )
    return chosen


def with_suffix_for(path: Path, fmt: str, suffix: str | None = None) -> Path:
    """``path`` with the format's extension (or ``suffix``, the printer's own, e.g. ``.sl1s``)
    added when it has none (``part`` → ``part.zip``)."""
    suffix = WRITERS[fmt].suffix if suffix is None else suffix
    return path.with_name(path.name + suffix) if suffix and not path.suffix else path


def output_target(
    spec: Any, base_dir: Path, printer: Any, output: str | Path | None, fmt: str | None
) -> tuple[Path, str]:
    """Output path and format: ``-o``, else ``output.path`` (relative to the job's folder), else
    the job name (made a safe file name) in the current folder; the format agrees with it."""
    if output is not None:
        out, where = Path(output), "--output"
    elif spec.output.path:
        out, where = Path(spec.output.path).expanduser(), "output.path"
        out = out if out.is_absolute() else base_dir / out
    else:
        out, where = None, "name"
    fmt = format_for_path(out, fmt or spec.output.format, printer.archive_format, where)
    if out is not None and fmt != "png":
        raw = str(output if output is not None else spec.output.path)
        if raw.endswith(("/", os.sep)) or out.name in ("", ".", "..") or out.is_dir():
            raise JobError(
                f"{raw or repr(raw)} names a folder, not a {fmt} file",
                field=where,
                fix=f"give a file name such as part{WRITERS[fmt].suffix}",
            )
    suffix = printer.suffix_for(fmt, WRITERS[fmt].suffix)  # the profile owns its extension
    if out is None:
        return Path.cwd() / (safe_file_stem(spec.name) + suffix), fmt
    return with_suffix_for(out, fmt, suffix), fmt


def _choices() -> str:
    return "choose one of " + ", ".join(sorted(WRITERS))


__all__ = [
    "EXTENSIONS",
    "WRITERS",
    "ArchiveMeta",
    "ArchiveTotals",
    "ArchiveWriter",
    "LayerRecord",
    "format_for_path",
    "output_kind",
    "output_target",
    "with_suffix_for",
]
