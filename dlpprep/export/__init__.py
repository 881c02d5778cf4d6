"""Archive writers, one module per format behind one registry (as trimesh's ``exchange/``)."""

from __future__ import annotations

from dlpprep.export.chitubox import ChituboxZipWriter
from dlpprep.export.common import ArchiveMeta, ArchiveTotals, ArchiveWriter, LayerRecord
from dlpprep.export.folder import PngFolderWriter

WRITERS: dict[str, type[ArchiveWriter]] = {
    "zip": ChituboxZipWriter,
    "png": PngFolderWriter,
}

try:  # the SL1 writer lives in its own module
    from dlpprep.export.sl1 import Sl1Writer

    WRITERS["sl1"] = Sl1Writer
except ModuleNotFoundError as _e:  # pragma: no cover - until the module exists
    if _e.name != "dlpprep.export.sl1":
        raise

__all__ = ["WRITERS", "ArchiveMeta", "ArchiveTotals", "ArchiveWriter", "LayerRecord"]
