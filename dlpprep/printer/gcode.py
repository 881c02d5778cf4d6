"""Read a job archive's ``run.gcode`` into start, per-layer and end command lists.

The printer driver streams archives, not designs (docs/architecture.md), so this is the only
place that knows the ChiTuBox-style layout: ``;key:value`` header,
``;START_GCODE_BEGIN … ;START_GCODE_END``, then per layer ``;LAYER_START:k`` … ``;LAYER_END``,
then ``;END_GCODE_BEGIN … ;END_GCODE_END``.
Keeping the layers apart is what lets the runner wait per layer and resume from layer K.
"""

from __future__ import annotations

import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from dlpprep.errors import ArchiveError
from dlpprep.printer.protocol import command_word, dwell_s, param, strip_comment

_HEADER = re.compile(r"^;([A-Za-z_][\w]*):(.*)$")


@dataclass
class Layer:
    """One layer's commands; ``number`` is 1-based (the image is ``<number>.png``)."""

    number: int
    z: float | None = None
    image: str | None = None
    exposure_s: float = 0.0
    commands: list[str] = field(default_factory=list)


@dataclass
class GcodeJob:
    header: dict[str, str]
    start: list[str]
    layers: list[Layer]
    end: list[str]

    @property
    def total_exposure_s(self) -> float:
        return sum(layer.exposure_s for layer in self.layers)

    def estimated_s(self) -> float:
        """Rough duration: waits plus moves (what the progress bar's ETA starts from)."""
        total, z = 0.0, 0.0
        for cmd in self.start + [c for layer in self.layers for c in layer.commands] + self.end:
            total += dwell_s(cmd)
            if command_word(cmd) in ("G0", "G1"):
                nz, f = param(cmd, "Z"), param(cmd, "F")
                if nz is not None:
                    if f:
                        total += abs(nz - z) / f * 60.0
                    z = nz
        return total


def parse_gcode(text: str) -> GcodeJob:
    """Split ``run.gcode`` text into its sections (comments stripped from commands)."""
    header: dict[str, str] = {}
    start: list[str] = []
    end: list[str] = []
    layers: list[Layer] = []
    section = "header"
    layer: Layer | None = None
    light_on = False
    for raw in text.splitlines():
        line = raw.strip()
        if section == "header":
            m = _HEADER.match(line)
            if m and not line.startswith((";START_GCODE", ";LAYER_START")):
                header[m.group(1)] = m.group(2).strip()
                continue
            section = "body"
        if line.startswith(";START_GCODE_BEGIN"):
            section = "start"
            continue
        if line.startswith(";START_GCODE_END"):
            section = "body"
            continue
        if line.startswith(";LAYER_START"):
            layer = Layer(number=len(layers) + 1)
            layers.append(layer)
            section = "layer"
            light_on = False
            continue
        if line.startswith(";LAYER_END"):
            section = "body"
            layer = None
            continue
        if line.startswith(";END_GCODE_BEGIN"):
            section = "end"
            continue
        if line.startswith(";END_GCODE_END"):
            section = "body"
            continue
        if section == "layer" and layer is not None and line.lower().startswith(";currpos:"):
            try:
                layer.z = float(line.split(":", 1)[1])
            except ValueError:
                pass
            continue
        cmd = strip_comment(line)
        if not cmd:
            continue
        if section == "layer" and layer is not None:
            word = command_word(cmd)
            if word == "M6054":
                layer.image = cmd.split(None, 1)[1].strip().strip('"') if " " in cmd else None
            elif word == "M106":
                s = param(cmd, "S")
                light_on = s is None or s > 0
            elif word == "M107":
                light_on = False
            elif word == "G4" and light_on:
                layer.exposure_s += dwell_s(cmd)
            elif word in ("G0", "G1") and layer.z is None:
                pass
            layer.commands.append(cmd)
        elif section == "start":
            start.append(cmd)
        elif section == "end" or layers:
            end.append(cmd)
        else:
            start.append(cmd)
    if not layers:
        raise ArchiveError("run.gcode has no ;LAYER_START sections: not a layer job")
    return GcodeJob(header, start, layers, end)


def read_archive(path: str | Path) -> GcodeJob:
    """The G-code job inside a ChiTuBox-style zip; a clear error for anything else."""
    p = Path(path)
    if not p.is_file():
        raise ArchiveError(f"archive not found: {p}", fix="check the path")
    try:
        with zipfile.ZipFile(p) as z:
            try:
                text = z.read("run.gcode").decode("utf-8", "replace")
            except KeyError:
                raise ArchiveError(
                    f"{p.name} has no run.gcode",
                    fix="print needs a ChiTuBox-style zip (dlpprep build --format zip)",
                ) from None
    except zipfile.BadZipFile:
        raise ArchiveError(f"{p.name} is not a zip archive") from None
    return parse_gcode(text)
