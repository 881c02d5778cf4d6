"""Archive formats: one module per format, one registry (as trimesh's ``exchange/``).

Each format is one line of :data:`FORMATS`: its name, the file extensions that name it (the
first is the one written; none for a folder), whether it is a file or a folder, and the module
that owns it. That module provides ``WRITER`` (an :class:`ArchiveWriter` subclass), ``read(path)
-> Archive`` and ``detect(names, folder) -> bool``; it is imported only when its code is used,
so the job schema and the CLI read the names here without loading numpy or any writer.
Everything that lists formats (job schema, profiles, ``--format`` choices, inspect's detection,
error messages) reads this table.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from dlpprep.errors import JobError
from dlpprep.safety import safe_file_stem


@dataclass(frozen=True)
class Format:
    """One archive format: ``name``, ``suffixes`` (written: the first), ``kind``, the
    ``module`` holding its ``WRITER``, ``read`` and ``detect``, and whether it carries a light
    time per layer (``layer_times``; else the firmware steps the exposure itself)."""

    name: str
    suffixes: tuple[str, ...]
    kind: Literal["archive", "folder"]
    module: str
    layer_times: bool

    @property
    def suffix(self) -> str:
        """The extension written (``""`` for a folder)."""
        return self.suffixes[0] if self.suffixes else ""

    def _code(self) -> Any:
        return importlib.import_module(self.module)

    @property
    def writer(self) -> type:
        """The format's ``ArchiveWriter`` subclass (``writer(path, meta)``)."""
        return self._code().WRITER

    @property
    def read(self) -> Callable[[Path], Any]:
        """``read(path)``: the archive's description, a :class:`dlpprep.export.reading.Archive`."""
        return self._code().read

    def detect(self, names: set[str], folder: bool) -> bool:
        """Whether a zip (or folder) with entries ``names`` is this format."""
        return self._code().detect(names, folder)


FORMATS: dict[str, Format] = {
    f.name: f
    for f in (
        Format("zip", (".zip",), "archive", "dlpprep.export.chitubox", layer_times=True),
        Format("sl1", (".sl1", ".sl1s"), "archive", "dlpprep.export.sl1", layer_times=False),
        Format("png", (), "folder", "dlpprep.export.folder", layer_times=True),
    )
}
FORMAT_NAMES: tuple[str, ...] = tuple(FORMATS)
# formats that can give every layer its own light time (run.gcode's G4 per layer)
LAYER_TIME_FORMATS: tuple[str, ...] = tuple(f.name for f in FORMATS.values() if f.layer_times)
# file extensions that name a format; a folder format has none
EXTENSIONS: dict[str, str] = {s: f.name for f in FORMATS.values() for s in f.suffixes}


def format_list(names: tuple[str, ...] = FORMAT_NAMES) -> str:
    """``zip, sl1 or png``: formats for a message."""
    return ", ".join(names[:-1]) + " or " + names[-1] if len(names) > 1 else "".join(names)


def output_kind(fmt: str) -> str:
    """``"folder"`` for a folder format, ``"archive"`` for the zip formats."""
    return FORMATS[fmt].kind


def format_for_path(path: Path | None, fmt: str | None, default: str, field: str) -> str:
    """The format to write: the one asked for, else the output's extension, else ``default``.

    A format that contradicts the extension, or an extension that names no format, is refused.
    """
    if fmt is not None and fmt not in FORMATS:
        raise JobError(
            f"unknown format '{fmt}'", field="output.format", fix="choose " + format_list()
        )
    if path is None:
        return fmt or default
    ext = path.suffix.lower()
    implied = EXTENSIONS.get(ext)
    if implied is None and ext and FORMATS[fmt or default].kind != "folder":
        folders = tuple(f.name for f in FORMATS.values() if f.kind == "folder")
        raise JobError(
            f"extension '{path.suffix}' of {path.name} names no archive format",
            field=field,
            fix=f"end the path in {format_list(tuple(EXTENSIONS))}, or use a folder name with "
            f"output.format {format_list(folders)}",
        )
    chosen = fmt or implied or default
    if implied is not None and chosen != implied:
        raise JobError(
            f"format {chosen} contradicts the extension of {path.name} ({implied})",
            field=field,
            fix=f"end the path in {FORMATS[chosen].suffix or 'no extension (a folder)'} "
            f"or choose format {implied}",
        )
    return chosen


def with_suffix_for(path: Path, fmt: str, suffix: str | None = None) -> Path:
    """``path`` with the format's extension (or ``suffix``, the printer's own, e.g. ``.sl1s``)
    added when it has none (``part`` → ``part.zip``)."""
    suffix = FORMATS[fmt].suffix if suffix is None else suffix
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
    if out is not None and FORMATS[fmt].kind != "folder":
        raw = str(output if output is not None else spec.output.path)
        if raw.endswith(("/", os.sep)) or out.name in ("", ".", "..") or out.is_dir():
            raise JobError(
                f"{raw or repr(raw)} names a folder, not a {fmt} file",
                field=where,
                fix=f"give a file name such as part{FORMATS[fmt].suffix}",
            )
    suffix = printer.suffix_for(fmt, FORMATS[fmt].suffix)  # the profile owns its extension
    if out is None:
        return Path.cwd() / (safe_file_stem(spec.name) + suffix), fmt
    return with_suffix_for(out, fmt, suffix), fmt


# what `from dlpprep.export import …` has always given, loaded on first use (the writers pull
# in numpy and the profiles, which themselves read FORMATS)
_COMMON = ("ArchiveMeta", "ArchiveTotals", "ArchiveWriter", "LayerRecord")


def __getattr__(name: str) -> Any:
    if name in _COMMON:
        return getattr(importlib.import_module("dlpprep.export.common"), name)
    if name == "WRITERS":
        return {f.name: f.writer for f in FORMATS.values()}
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "EXTENSIONS",
    "FORMATS",
    "FORMAT_NAMES",
    "LAYER_TIME_FORMATS",
    "WRITERS",
    "ArchiveMeta",
    "ArchiveTotals",
    "ArchiveWriter",
    "Format",
    "LayerRecord",
    "format_for_path",
    "format_list",
    "output_kind",
    "output_target",
    "with_suffix_for",
]
