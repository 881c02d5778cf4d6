"""PNG folder: the ChiTuBox layout unzipped (``1.png …``, ``run.gcode``, ``dlpprep.json``).

Written into a temporary folder beside the target and renamed into place when complete.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from dlpprep.errors import ArchiveError
from dlpprep.export.chitubox import ChituboxZipWriter, layer_name, run_gcode
from dlpprep.export.common import ArchiveMeta, ArchiveTotals, dlpprep_json


class PngFolderWriter(ChituboxZipWriter):
    format = "png"
    suffix = ""

    def __init__(self, path: Path, meta: ArchiveMeta):  # noqa: D107 - no zip here
        self.path = Path(path)
        self.meta = meta
        if self.path.exists() and not self.path.is_dir():
            raise ArchiveError(f"{self.path} exists and is not a folder", field="output.path")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = Path(
            tempfile.mkdtemp(prefix=f".{self.path.name}.", suffix=".partial", dir=self.path.parent)
        )

    def add_layer(self, index: int, png: bytes) -> None:
        (self.tmp / layer_name(index)).write_bytes(png)

    def finish(self, totals: ArchiveTotals) -> Path:
        (self.tmp / "preview.png").write_bytes(totals.preview_png)
        (self.tmp / "run.gcode").write_text(run_gcode(self.meta, totals), encoding="ascii")
        (self.tmp / "dlpprep.json").write_bytes(dlpprep_json(self.meta, totals, self.format))
        self.tmp.chmod(0o755)
        if self.path.exists():
            shutil.rmtree(self.path)
        self.tmp.rename(self.path)
        return self.path

    def abort(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)
