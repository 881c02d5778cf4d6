"""Run a print: stream the layers over the line protocol, or start a stored job and follow it.

The runner owns what a print means (layers, waiting for each to finish, resuming, stopping
safely); the link owns getting lines through. Whatever ends a print early (Ctrl-C, a printer
error, a lost link) passes through :meth:`PrintRunner.safe_stop`: light off (``M106 S0``), then
lift the platform by the profile's lift distance, before the error is reported.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

from dlpprep.errors import DlpprepError, PrinterError
from dlpprep.printer.gcode import GcodeJob, Layer
from dlpprep.printer.protocol import MarlinLink, command_word, param

log = logging.getLogger("dlpprep.printer")


@dataclass
class PrintResult:
    layers_done: int
    layers_total: int
    seconds: float
    completed: bool


class PrintRunner:
    """Stream ``job`` through ``link`` one layer at a time, each closed by ``M400`` + ``ok``."""

    def __init__(
        self,
        link: MarlinLink,
        job: GcodeJob,
        *,
        lift_mm: float = 5.0,
        lift_speed_mm_min: float = 60.0,
        max_z_mm: float | None = None,
        on_layer: Callable[[Layer], None] | None = None,
    ):
        self.link = link
        self.job = job
        self.lift_mm = lift_mm
        self.lift_speed = lift_speed_mm_min
        self.max_z = max_z_mm
        self.on_layer = on_layer
        self.z: float | None = None
        self.layers_done = 0
        self.stop_report = ""

    def _send(self, cmd: str) -> None:
        if command_word(cmd) in ("G0", "G1"):
            z = param(cmd, "Z")
            if z is not None:
                self.z = z
        self.link.send(cmd)

    def run(self, resume_from_layer: int = 1) -> PrintResult:
        """Print layers ``resume_from_layer`` (1-based) to the last; safe stop on any failure."""
        total = len(self.job.layers)
        if not 1 <= resume_from_layer <= total:
            raise DlpprepError(
                f"layer {resume_from_layer} does not exist (the job has 1..{total})",
                field="--resume-from-layer",
            )
        t0 = time.monotonic()
        self.layers_done = resume_from_layer - 1
        try:
            for cmd in self.job.start:
                if resume_from_layer > 1 and command_word(cmd) == "G28":
                    continue  # never home into a part that is already on the platform
                self._send(cmd)
            self.link.drain()
            for layer in self.job.layers[resume_from_layer - 1 :]:
                for cmd in layer.commands:
                    self._send(cmd)
                self.link.command("M400")  # the layer is finished when this is acknowledged
                self.layers_done = layer.number
                if self.on_layer:
                    self.on_layer(layer)
            for cmd in self.job.end:
                self._send(cmd)
            self.link.command("M400")
        except (Exception, KeyboardInterrupt) as e:
            self.stop_report = self.safe_stop()
            if isinstance(e, PrinterError) and self.stop_report:
                raise PrinterError(f"{e}; {self.stop_report}") from None
            raise
        return PrintResult(self.layers_done, total, time.monotonic() - t0, True)

    def safe_stop(self) -> str:
        """Light off and lift, best effort; says what was done (or could not be)."""
        try:
            self.link.command("M106 S0")
        except (PrinterError, OSError) as e:
            log.info("could not turn the light off: %s", e)
            return (
                "could not turn the light off (the link is gone): switch the printer's light "
                "off at the printer"
            )
        if self.z is None:
            return "light turned off"
        top = self.z + self.lift_mm
        if self.max_z is not None:
            top = min(top, self.max_z)
        try:
            self.link.command("G90")
            self.link.command(f"G0 Z{top:.3f} F{self.lift_speed:g}")
        except (PrinterError, OSError):
            return "light turned off; lifting the platform failed"
        return f"light turned off and platform lifted to Z{top:.3f}"


_PROGRESS = ("sd printing byte", "printing byte")


def run_stored(
    link: MarlinLink,
    name: str,
    *,
    poll_s: float = 2.0,
    on_progress: Callable[[int, int], None] | None = None,
    sleep: Callable[[float], None] = time.sleep,
) -> PrintResult:
    """``M23 name`` + ``M24``, then follow ``M27`` until the printer says it is done."""
    t0 = time.monotonic()
    reply = link.command(f"M23 {name}")
    if any("fail" in line.lower() for line in reply.lines):
        raise PrinterError(f"printer cannot open {name}: {' '.join(reply.lines)}")
    link.command("M24")
    pos = size = 0
    try:
        while True:
            lines = link.command("M27").lines
            text = " ".join(lines).lower()
            if "done printing" in text or "not sd printing" in text:
                break
            for line in lines:
                low = line.lower()
                if any(low.startswith(p) for p in _PROGRESS):
                    a, _, b = low.rsplit(" ", 1)[-1].partition("/")
                    if a.isdigit() and b.isdigit():
                        pos, size = int(a), int(b)
                        if on_progress:
                            on_progress(pos, size)
            sleep(poll_s)
    except (Exception, KeyboardInterrupt):
        try:
            link.command("M524")  # abort the stored print
            link.command("M106 S0")
        except (PrinterError, OSError):
            pass
        raise
    return PrintResult(pos, size, time.monotonic() - t0, True)
