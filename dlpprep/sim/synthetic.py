"""Small ChiTuBox-style job archives for dry runs against the mock printer (and the tests).

Same layout as ``dlpprep build --format zip`` writes (docs/formats.md), with tiny 8×8 layer images,
so the printer link can be exercised without slicing anything.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

from PIL import Image

from dlpprep.export.chitubox import run_gcode
from dlpprep.export.common import ArchiveMeta, ArchiveTotals
from dlpprep.exposure import ExposurePlan
from dlpprep.profiles import load_printer


def _png(value: int) -> bytes:
    buf = io.BytesIO()
    Image.new("L", (8, 8), value).save(buf, format="PNG")
    return buf.getvalue()


def job_gcode(
    layers: int,
    *,
    layer_mm: float = 0.05,
    exposure_s: float = 30.0,
    burn_in_layers: int = 2,
    burn_in_s: float = 60.0,
    lift_mm: float = 5.0,
    lift_speed: float = 60.0,
    retract_speed: float = 150.0,
    wait_s: float = 1.0,
) -> str:
    """``run.gcode`` for a ``layers``-layer job, written by the ChiTuBox writer's own code."""
    printer = load_printer(
        "generic-dlp-1080p",
        {
            "motion": {
                "lift_mm": lift_mm,
                "lift_speed_mm_min": lift_speed,
                "retract_speed_mm_min": retract_speed,
                "wait_before_exposure_s": wait_s,
            }
        },
    )
    plan = ExposurePlan(exposure_s, burn_in_layers, burn_in_s)
    meta = ArchiveMeta("synthetic", printer, layer_mm, layers, plan)
    return run_gcode(meta, ArchiveTotals(0.0, 0.0, b"", []))


def write_archive(
    path: str | Path, layers: int, *, pad_to: int = 0, printer: str = "generic-dlp-1080p", **kw
) -> Path:
    """Write a synthetic job archive; ``pad_to`` adds a stored filler entry to reach a size."""
    path = Path(path)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as z:
        z.writestr("run.gcode", job_gcode(layers, **kw))
        for k in range(layers):
            z.writestr(f"{k + 1}.png", _png(255 if k % 2 else 128))
        z.writestr("preview.png", _png(200))
        z.writestr("dlpprep.json", json.dumps({"printer": {"id": printer}, "layers": layers}))
        if pad_to:
            import os
            import random

            have = sum(i.compress_size + 30 + len(i.filename) for i in z.infolist())
            filler = max(0, pad_to - have - 200)
            rnd = random.Random(layers).randbytes(filler) if filler else b""
            z.writestr("filler.bin", rnd or os.urandom(0))
    return path
