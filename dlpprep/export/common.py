"""What every archive writer shares: metadata, deterministic zip entries, atomic output.

Writers receive encoded layers one at a time (never the whole stack) and write them straight
into a temporary file beside the target, renamed into place only when the archive is complete;
an error or Ctrl-C removes the temporary file, so no partial archive is ever left behind.
"""

from __future__ import annotations

import json
import os
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dlpprep import __version__
from dlpprep.errors import DlpprepError
from dlpprep.exposure import ExposurePlan
from dlpprep.profiles import PrinterProfile
from dlpprep.safety import TEMPORARIES, claim_output, keep_output, make_parents, make_temp_file

FIXED_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


MAX_EPOCH = 4354819199  # 2107-12-31 23:59:59 UTC, the last time a zip entry can hold


def source_date_epoch() -> int | None:
    """``SOURCE_DATE_EPOCH`` (reproducible-builds convention) as an int, if set; a malformed
    value is an error, as the convention asks (not silently the clock)."""
    v = os.environ.get("SOURCE_DATE_EPOCH")
    if v is None or not v.strip():
        return None
    try:
        epoch = int(v)
    except ValueError:
        epoch = -1
    if not 0 <= epoch <= MAX_EPOCH:
        raise DlpprepError(
            f"{v!r} is not a time in seconds since 1970 up to {MAX_EPOCH}",
            field="SOURCE_DATE_EPOCH",
            fix="unset it or give an integer",
        )
    return epoch


def zip_time() -> tuple[int, int, int, int, int, int]:
    """Entry timestamp: fixed at 1980-01-01 unless SOURCE_DATE_EPOCH is set."""
    epoch = source_date_epoch()
    if epoch is None:
        return FIXED_ZIP_TIME
    t = time.gmtime(max(epoch, 315532800))  # zip cannot express times before 1980
    return (t.tm_year, t.tm_mon, t.tm_mday, t.tm_hour, t.tm_min, t.tm_sec & ~1)


def creation_time_utc() -> time.struct_time:
    """A creation time a format requires: SOURCE_DATE_EPOCH when set, else the clock."""
    epoch = source_date_epoch()
    return time.gmtime(epoch if epoch is not None else time.time())


@dataclass
class LayerRecord:
    index: int
    z_mm: float
    exposure_s: float
    solid_px: float
    sha256: str


@dataclass
class ArchiveMeta:
    """What a writer needs to know about the job (geometry is already in the layers)."""

    name: str
    printer: PrinterProfile
    layer_mm: float
    layer_count: int
    plan: ExposurePlan
    resin_name: str | None = None
    info: dict[str, Any] = field(default_factory=dict)  # job, design, placement for dlpprep.json
    resin_density_g_ml: float | None = None  # the resin profile's; None: no resin named


@dataclass
class ArchiveTotals:
    """Filled in while layers stream by; passed to ``finish``."""

    volume_mm3: float
    print_time_s: float
    preview_png: bytes
    records: list[LayerRecord]


class DeterministicZip:
    """A zip file whose bytes depend only on the entries written (fixed times and attributes)."""

    def __init__(self, fileobj: Any):
        self._time = zip_time()
        self._zf = zipfile.ZipFile(fileobj, "w", allowZip64=True)

    def add(self, name: str, data: bytes, compress: bool = False) -> None:
        info = zipfile.ZipInfo(name, date_time=self._time)
        info.compress_type = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
        info.create_system = 3
        info.external_attr = 0o100644 << 16
        self._zf.writestr(info, data, compresslevel=6 if compress else None)

    def close(self) -> None:
        self._zf.close()


class AtomicFile:
    """A temporary file in the target's folder, renamed over the target on :meth:`commit`."""

    def __init__(self, target: Path):
        self.target = Path(target)
        make_parents(self.target)  # folders made here are removed again if the run fails
        fd, self.tmp = make_temp_file(self.target)  # registered: removed on error or signal
        self.file = os.fdopen(fd, "w+b")

    def commit(self) -> None:
        self.file.flush()
        os.fsync(self.file.fileno())
        self.file.close()
        os.chmod(self.tmp, 0o644)
        os.replace(self.tmp, self.target)
        TEMPORARIES.keep(self.tmp)
        keep_output(self.target)

    def abort(self) -> None:
        try:
            self.file.close()
        finally:
            TEMPORARIES.remove(self.tmp)


def dlpprep_json(meta: ArchiveMeta, totals: ArchiveTotals, fmt: str) -> bytes:
    """The job, profile, design, exposure and per-layer sha256; no clock time (reproducible)."""
    doc = {
        "tool": {"name": "dlpprep", "version": __version__},
        "format": fmt,
        "name": meta.name,
        "printer": meta.printer.model_dump(mode="json"),
        "resin": meta.resin_name,
        "layer_height_mm": meta.layer_mm,
        "layer_count": meta.layer_count,
        "exposure": meta.plan.to_dict(),
        "solid_volume_mm3": round(totals.volume_mm3, 6),
        "estimated_print_time_s": round(totals.print_time_s, 3),
        **meta.info,
        "layers": [
            {
                "index": r.index,
                "z_mm": round(r.z_mm, 6),
                "exposure_s": r.exposure_s,
                "solid_px": round(r.solid_px, 3),
                "sha256": r.sha256,
            }
            for r in totals.records
        ],
    }
    return (json.dumps(doc, indent=1, sort_keys=False, ensure_ascii=False) + "\n").encode()


class ArchiveWriter:
    """Base class: subclasses name the format (its name in ``dlpprep.export.FORMATS``, which
    also holds its extension) and implement ``add_layer`` and ``_finish``."""

    format: str = ""

    def __init__(self, path: Path, meta: ArchiveMeta):
        self.path = claim_output(path, "archive", field="output.path")  # never a foreign file
        source_date_epoch()  # a malformed value stops before any file is made
        self.meta = meta
        self._atomic = AtomicFile(self.path)
        self.zip = DeterministicZip(self._atomic.file)

    def add_layer(self, index: int, png: bytes) -> None:
        raise NotImplementedError

    def _finish(self, totals: ArchiveTotals) -> None:
        raise NotImplementedError

    def finish(self, totals: ArchiveTotals) -> Path:
        self._finish(totals)
        self.zip.close()
        self._atomic.commit()
        return self.path

    def abort(self) -> None:
        try:
            self.zip.close()
        except Exception:  # noqa: BLE001 - the file is being thrown away
            pass
        self._atomic.abort()

    def __enter__(self) -> ArchiveWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()


def fmt_num(v: float, digits: int = 3) -> str:
    """Compact decimal: 0.05 → '0.05', 30.0 → '30'."""
    s = f"{v:.{digits}f}".rstrip("0").rstrip(".")
    return s if s not in ("", "-0") else "0"
