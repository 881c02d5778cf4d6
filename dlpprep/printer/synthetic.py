"""Small ChiTuBox-style job archives for dry runs against the mock printer (and the tests).

Same layout as ``dlpprep build --format zip`` writes (DESIGN.md §5), with tiny 8×8 layer images,
so the printer link can be exercised without slicing anything.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

from PIL import Image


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
    """``run.gcode`` text for a ``layers``-layer job in the ChiTuBox layout."""
    lines = [
        ";fileName:synthetic",
        ";machineType:dlpprep synthetic",
        f";layerHeight:{layer_mm}",
        f";normalExposureTime:{exposure_s}",
        f";bottomLayExposureTime:{burn_in_s}",
        f";bottomLayCount:{burn_in_layers}",
        f";totalLayer:{layers}",
        "",
        ";START_GCODE_BEGIN",
        "G21;units mm",
        "G90;absolute positioning",
        "M17;motors on",
        "M106 S0;light off",
        "G28 Z0;home platform",
        ";START_GCODE_END",
        "",
    ]
    for k in range(layers):
        z = (k + 1) * layer_mm
        t = burn_in_s if k < burn_in_layers else exposure_s
        lines += [
            f";LAYER_START:{k}",
            f";currPos:{z:.3f}",
            f'M6054 "{k + 1}.png";show layer image',
            f"G0 Z{z + lift_mm:.3f} F{lift_speed:g};lift",
            f"G0 Z{z:.3f} F{retract_speed:g};retract",
            f"G4 P{round(wait_s * 1000)};wait before exposure",
            "M106 S255;light on",
            f"G4 P{round(t * 1000)};exposure",
            "M106 S0;light off",
            ";LAYER_END",
            "",
        ]
    top = layers * layer_mm + lift_mm
    lines += [";END_GCODE_BEGIN", "M106 S0;light off", f"G0 Z{top:.3f} F{lift_speed:g}",
              "M18;motors off", ";END_GCODE_END", ""]
    return "\n".join(lines)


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
