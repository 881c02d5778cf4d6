"""Run a print: stream the layers over the line protocol, or start a stored job and follow it.

The runner owns what a print means (layers, waiting for each to finish, resuming, stopping
safely); the link owns getting lines through. Whatever ends a print early (Ctrl-C, a printer
error, a lost link) passes through :meth:`PrintRunner.safe_stop`: light off (``M106 S0``), then
lift the platform by the profile's lift distance, before the error is reported.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from dlpprep.errors import DlpprepError, PrinterError
from dlpprep.printer.gcode import GcodeJob, Layer
from dlpprep.printer.protocol import MarlinLink, StopRequested, command_word, dwell_s, param

log = logging.getLogger("dlpprep.printer")


@dataclass
class PrintResult:
    layers_done: int
    layers_total: int
    seconds: float
    completed: bool


class PrintStopped(PrinterError):
    """The print was stopped on request (a signal); the message says what was made safe."""

    def __init__(self, message: str, signal_name: str):
        super().__init__(message)
        self.signal_name = signal_name


MAX_DWELL_MS = 500  # other light-on waits are cut into pieces this long (the stop latency)
ACK_SLACK_S = 0.03  # how late an ok may be, while the light is on, before the link probes


def is_light_on(cmd: str) -> bool:
    """``M106`` with ``S`` > 0 (or no ``S``): the projector goes on."""
    if command_word(cmd) != "M106":
        return False
    s = param(cmd, "S")
    return s is None or s > 0


def is_light_off(cmd: str) -> bool:
    """``M106 S0`` or ``M107``: the projector goes off."""
    return command_word(cmd) == "M107" or (command_word(cmd) == "M106" and not is_light_on(cmd))


def dwell_chunks(cmd: str, max_ms: int = MAX_DWELL_MS) -> list[str]:
    """``G4 P<ms>`` split into waits of at most ``max_ms`` (same total, whole milliseconds)."""
    total = round(dwell_s(cmd) * 1000)
    if total <= max_ms:
        return [cmd]
    pieces = [max_ms] * (total // max_ms) + ([total % max_ms] if total % max_ms else [])
    return [f"G4 P{p}" for p in pieces]


class PrintRunner:
    """Stream ``job`` through ``link`` one layer at a time, each closed by ``M400`` + ``ok``.

    A layer's ``M106 S255`` / ``G4`` … / ``M106 S0`` runs as a host-timed exposure
    (:meth:`MarlinLink.expose`): the off line goes out at the planned time, or within the
    link's 50 ms poll of :meth:`request_stop` (called from a signal handler), so a stop never
    waits out an exposure. Any other light-on wait goes out in pieces of at most 0.5 s.
    """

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
        self._stop = threading.Event()
        self.stop_signal = ""

    def request_stop(self, signal_name: str = "SIGINT") -> None:
        """Ask the print to stop safely (safe to call from a signal handler)."""
        self.stop_signal = self.stop_signal or signal_name
        self._stop.set()

    def _send(self, cmd: str) -> None:
        if command_word(cmd) in ("G0", "G1"):
            z = param(cmd, "Z")
            if z is not None:
                self.z = z
        self.link.send(cmd)

    def _run_layer(self, layer: Layer) -> None:
        cmds = layer.commands
        i = 0
        while i < len(cmds):
            cmd = cmds[i]
            if not is_light_on(cmd):
                self._send(cmd)
                i += 1
                continue
            j = i + 1
            while j < len(cmds) and command_word(cmds[j]) == "G4":
                j += 1
            if j < len(cmds) and is_light_off(cmds[j]):
                planned = sum(dwell_s(c) for c in cmds[i + 1 : j])
                self.link.expose(cmd, planned, cmds[j], slack_s=ACK_SLACK_S)
                i = j + 1
                continue
            # light on with something else before the off: printer-timed, in short pieces
            self.link.send(cmd, timeout_s=ACK_SLACK_S)
            for wait in cmds[i + 1 : j]:
                for piece in dwell_chunks(wait):
                    self.link.send(piece, timeout_s=dwell_s(piece) + ACK_SLACK_S)
            i = j

    def run(self, resume_from_layer: int = 1) -> PrintResult:
        """Print layers ``resume_from_layer`` (1-based) to the last; safe stop on any failure."""
        total = len(self.job.layers)
        check_resume(resume_from_layer, total)
        t0 = time.monotonic()
        self.layers_done = resume_from_layer - 1
        self.link.should_stop = self._stop.is_set
        try:
            for cmd in self.job.start:
                if resume_from_layer > 1 and command_word(cmd) == "G28":
                    continue  # never home into a part that is already on the platform
                self._send(cmd)
            self.link.drain()
            for layer in self.job.layers[resume_from_layer - 1 :]:
                self._run_layer(layer)
                self.link.command("M400")  # the layer is finished when this is acknowledged
                self.layers_done = layer.number
                if self.on_layer:
                    self.on_layer(layer)
            for cmd in self.job.end:
                self._send(cmd)
            self.link.command("M400")
        except StopRequested:
            self.stop_report = self.safe_stop()
            k = self.layers_done + 1
            raise PrintStopped(
                f"print stopped by {self.stop_signal} during layer {min(k, total)}/{total}: "
                f"{self.stop_report}; continue with --resume-from-layer {min(k, total)}",
                self.stop_signal,
            ) from None
        except (Exception, KeyboardInterrupt) as e:
            self.stop_report = self.safe_stop()
            if isinstance(e, PrinterError) and self.stop_report:
                raise PrinterError(f"{e}; {self.stop_report}") from None
            raise
        finally:
            self.link.should_stop = None
        return PrintResult(self.layers_done, total, time.monotonic() - t0, True)

    def safe_stop(self) -> str:
        """Light off (past the queue) and lift, best effort; says what was done."""
        self.link.should_stop = None
        try:
            self.link.command("M106 S0", urgent=True)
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


def check_resume(layer: int, total: int) -> None:
    """``--resume-from-layer`` must name a layer of the archive (1-based, ``k.png``)."""
    if not 1 <= layer <= total:
        raise DlpprepError(
            f"layer {layer} does not exist (the archive has layers 1..{total}, "
            f"images 1.png..{total}.png)",
            field="--resume-from-layer",
            fix=f"use a layer from 1 to {total}",
        )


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
