"""A job archive's ``run.gcode`` as the printer runs it: start, per-layer and end commands.

The printer driver streams archives, not designs (docs/architecture.md). The layout
(``;key:value`` header, ``;START_GCODE_BEGIN … ;START_GCODE_END``, per layer
``;LAYER_START:k`` … ``;LAYER_END``, ``;END_GCODE_BEGIN … ;END_GCODE_END``) is known only to
the ChiTuBox format module, whose parser (:func:`dlpprep.export.chitubox.parse_run_gcode`) this
uses. Keeping the layers apart is what lets the runner wait per layer and resume from layer K.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from dlpprep.errors import ArchiveError
from dlpprep.export.chitubox import GcodeLayer, parse_run_gcode
from dlpprep.export.reading import MAX_TEXT_BYTES, as_text, open_zip, read_member
from dlpprep.printer.protocol import command_word, dwell_s, param

Layer = GcodeLayer  # one layer's commands; ``number`` is 1-based (the image is ``<number>.png``)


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
        """Rough duration (s): waits plus moves (what the progress bar's ETA starts from)."""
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


def parse_gcode(text: str, name: str = "run.gcode") -> GcodeJob:
    """``run.gcode`` text as the printer runs it (comments stripped from commands); only a job
    of ``;LAYER_START`` sections is one. ``name``: the file's, for errors."""
    g = parse_run_gcode(text, name)
    if not g.sectioned:
        raise ArchiveError("run.gcode has no ;LAYER_START sections: not a layer job")
    return GcodeJob(g.header, g.start, g.layers, g.end)


def read_archive(path: str | Path) -> GcodeJob:
    """The G-code job inside a ChiTuBox-style zip; a clear one-line error for anything else
    (not a zip, no run.gcode, a damaged member, a run.gcode above the readers' text limit,
    declared or inflated), before anything is sent."""
    p = Path(path)
    if not p.is_file():
        raise ArchiveError(f"archive not found: {p}", fix="check the path")
    with open_zip(p) as z:
        if "run.gcode" not in z.namelist():
            raise ArchiveError(
                f"{p.name} has no run.gcode",
                fix="print needs a ChiTuBox-style zip (dlpprep build --format zip)",
            )
        text = as_text(read_member(z, "run.gcode", MAX_TEXT_BYTES))
    return parse_gcode(text, f"{p.name}: run.gcode")
