"""PNG folder: the ChiTuBox layout unzipped (``1.png …``, ``run.gcode``, ``dlpprep.json``).

Written into a temporary folder beside the target and renamed into place when complete. The
folder carries dlpprep's marker (``.dlpprep-folder``); an existing target is replaced only when
it is empty or holds that marker and nothing but the files dlpprep writes (checked before the
build by :func:`dlpprep.safety.claim_output` and again here), file by file, never by ``rmtree``.
Read back (:func:`read`) by the ChiTuBox reader, from the folder's files.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from dlpprep import __version__
from dlpprep.export.chitubox import ChituboxZipWriter, layer_name, read_layout, run_gcode
from dlpprep.export.common import ArchiveMeta, ArchiveTotals, dlpprep_json
from dlpprep.export.reading import MAX_TEXT_BYTES, Archive, as_text, read_file
from dlpprep.safety import (
    FOLDER_MARKER,
    TEMPORARIES,
    claim_output,
    folder_entries,
    keep_output,
    make_parents,
    make_temp_dir,
    remove_made_tree,
)


class PngFolderWriter(ChituboxZipWriter):
    format = "png"

    def __init__(self, path: Path, meta: ArchiveMeta):  # noqa: D107 - no zip here
        self.path = claim_output(path, "folder", field="output.path")
        self.meta = meta
        make_parents(self.path)
        self.tmp = make_temp_dir(self.path)  # registered: removed on error or signal

    def add_layer(self, index: int, png: bytes) -> None:
        (self.tmp / layer_name(index)).write_bytes(png)

    def finish(self, totals: ArchiveTotals) -> Path:
        (self.tmp / "preview.png").write_bytes(totals.preview_png)
        (self.tmp / "run.gcode").write_text(run_gcode(self.meta, totals), encoding="ascii")
        (self.tmp / "dlpprep.json").write_bytes(dlpprep_json(self.meta, totals, self.format))
        marker = {"tool": "dlpprep", "version": __version__, "format": self.format}
        (self.tmp / FOLDER_MARKER).write_text(json.dumps(marker) + "\n", encoding="ascii")
        self.tmp.chmod(0o755)
        move_folder_onto(self.tmp, self.path)
        TEMPORARIES.keep(self.tmp)
        keep_output(self.path)
        return self.path

    def abort(self) -> None:
        remove_made_tree(self.tmp)


WRITER = PngFolderWriter


def move_folder_onto(made: Path, target: Path) -> None:
    """Rename the finished folder ``made`` to ``target``, replacing an empty folder or one dlpprep
    wrote there (set aside first, its files then removed one by one)."""
    aside = _move_aside(target)
    try:
        os.rename(made, target)  # onto an empty folder or a new name
    except BaseException:
        if aside is not None:
            os.rename(aside, target)
        raise
    if aside is not None:
        _remove_dlpprep_folder(aside)


def _move_aside(path: Path) -> Path | None:
    """Rename a non-empty PNG folder dlpprep wrote (marker checked again) out of the way."""
    if not path.exists() or not folder_entries(path):
        return None
    aside = path.with_name(f".{path.name}.{os.getpid()}.old")
    os.rename(path, aside)
    return aside


def _remove_dlpprep_folder(path: Path) -> None:
    """Remove the files dlpprep wrote in ``path`` one by one, then the folder if empty."""
    for f in folder_entries(path):
        f.unlink()
    path.rmdir()


def folder_files(path: Path) -> set[str]:
    """Names of the regular files in a folder (what detection and the reader see)."""
    return {f.name for f in path.iterdir() if f.is_file()}


def detect(names: set[str], folder: bool) -> bool:
    """A PNG folder: a folder with ``run.gcode``."""
    return folder and "run.gcode" in names


def read(path: Path) -> Archive:
    """The description of a PNG folder (not its layers), as the ChiTuBox reader reads a zip."""
    gcode = as_text(read_file(path / "run.gcode", MAX_TEXT_BYTES))
    return read_layout(
        path, "png", gcode, folder_files(path), lambda n, limit: read_file(path / n, limit)
    )
