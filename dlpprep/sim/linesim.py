"""An in-process printer on a virtual clock, with a seeded fault model, for fuzzing the link.

:class:`VirtualPrinter` is the host's :class:`~dlpprep.printer.protocol.LineChannel`: lines
the host writes arrive after their transmission time (115200 baud, 10 bits a byte), are
executed one after another (``G4`` and moves take their time, light on/off is recorded), and
the replies come back in each firmware's own words (:data:`DIALECTS`). ``readline`` advances
the virtual clock instead of sleeping, so a 50-layer print takes milliseconds of real time and
the pty mock (:mod:`dlpprep.sim.mock`) stays the test of the real serial stack.
"""

from __future__ import annotations

import random
from collections import deque
from dataclasses import dataclass, field

from dlpprep.printer.protocol import command_word, dwell_s, param, parse_line

BYTE_S = 10 / 115200  # one byte at 115200 baud, 8N1

# reply strings per firmware: checksum error, line-number error, missing-N error (None: the
# firmware resends instead), resend request, whether an ok follows a resend, the ok itself
DIALECTS: dict[str, dict] = {
    "marlin2": {  # Marlin/src/core/language.h, Marlin/src/gcode/queue.cpp
        "checksum": "Error:checksum mismatch, Last Line: {last}",
        "lineno": "Error:Line Number is not Last Line Number+1, Last Line: {last}",
        "no_n": None,
        "resend": "Resend: {n}",
        "resend_ok": True,
        "ok": "ok",
    },
    "marlin1": {  # Marlin 1.x / Prusa-Firmware: gcode_line_error(..., false) without resend
        "checksum": "Error:checksum mismatch, Last Line: {last}",
        "lineno": "Error:Line Number is not Last Line Number+1, Last Line: {last}",
        "no_n": "Error:No Line Number with checksum, Last Line: {last}",
        "resend": "Resend:{n}",
        "resend_ok": True,
        "ok": "ok",
    },
    "octoprint-virtual": {  # OctoPrint virtual_printer/virtual.py _triggerResend
        "checksum": "Error: Checksum mismatch",
        "lineno": "Error: expected line {want} got {got}",
        "no_n": "Error: No Line Number with checksum, Last Line: {last}",
        "resend": "Resend:{n}",
        "resend_ok": True,
        "ok": "ok",
    },
    "advanced-ok": {  # Marlin with ADVANCED_OK: ok N<line> P<planner> B<buffer>
        "checksum": "Error:checksum mismatch, Last Line: {last}",
        "lineno": "Error:Line Number is not Last Line Number+1, Last Line: {last}",
        "no_n": None,
        "resend": "rs N{n}",
        "resend_ok": False,
        "ok": "ok N{n} P15 B3",
    },
}
# a DLP board without thermistors answers M105 with an error (Marlin 2.0.x M105.cpp)
DIALECTS["marlin2.0-no-sensor"] = {
    **DIALECTS["marlin2"],
    "m105": "Error:No thermistors - no temperature",
}


@dataclass
class FaultModel:
    """Probabilities per line: host→printer damage, printer→host losses, printer whims."""

    garble: float = 0.0  # a byte of the line changes: the checksum fails
    lose: float = 0.0  # the line never arrives
    strip_n: float = 0.0  # the ``N<n> `` prefix is lost: the missing-line-number error
    lost_ok: float = 0.0  # the ok never reaches the host
    spurious: float = 0.0  # a good line is rejected with a resend request for it
    stale: float = 0.0  # after an ok, an extra resend request for the line just taken
    busy: float = 0.0  # ``echo:busy: processing`` before the ok

    @classmethod
    def random(cls, rng: random.Random, scale: float = 0.02) -> FaultModel:
        """A random mix: each fault on or off, each rate up to ``scale``."""
        return cls(**{k: rng.choice([0.0, rng.uniform(0, scale)]) for k in cls.__annotations__})


@dataclass
class Exposure:
    image: str | None
    start: float
    duration: float


@dataclass
class VirtualPrinter:
    """A Marlin-like printer answering on a virtual clock (see module docstring)."""

    dialect: str = "marlin2"
    faults: FaultModel = field(default_factory=FaultModel)
    seed: int = 0
    now: float = 0.0
    wait_interval_s: float = 1.0  # Marlin NO_TIMEOUTS: 'wait' when idle this long

    def __post_init__(self) -> None:
        self.rng = random.Random(self.seed)
        self.words = DIALECTS[self.dialect]
        self.last_n = 0
        self.free_at = 0.0
        self.outbox: deque[tuple[float, str]] = deque()
        self.light_since: float | None = None
        self.image: str | None = None
        self.exposures: list[Exposure] = []
        self.executed: list[str] = []
        self._last_wait = 0.0

    # -- the host's side (LineChannel) -------------------------------------------------------

    def clock(self) -> float:
        return self.now

    def write(self, data: bytes) -> None:
        for raw in data.decode("ascii", "replace").split("\n"):
            if raw:
                self._arrive(raw, self.now + (len(raw) + 1) * BYTE_S)

    def readline(self, timeout: float) -> str | None:
        horizon = self.now + max(0.0, timeout)
        if not self.outbox and self.free_at <= horizon:
            t = max(self.free_at, self._last_wait) + self.wait_interval_s
            if t <= horizon:
                self._last_wait = t
                self.outbox.append((t, "wait"))
        if self.outbox and self.outbox[0][0] <= horizon:
            t, line = self.outbox.popleft()
            self.now = max(self.now, t)
            return line
        self.now = horizon
        return None

    # -- the printer's side -----------------------------------------------------------------

    def _say(self, t: float, *lines: str) -> None:
        for line in lines:
            self.outbox.append((t + (len(line) + 1) * BYTE_S, line))

    def _resend(self, t: float, n: int) -> None:
        w = self.words
        self._say(t, w["resend"].format(n=n), *(["ok"] if w["resend_ok"] else []))

    def _arrive(self, raw: str, t: float) -> None:
        f = self.faults
        if self.rng.random() < f.lose:
            return
        if self.rng.random() < f.strip_n and raw.startswith("N") and " " in raw:
            raw = raw.split(" ", 1)[1]
        elif self.rng.random() < f.garble:
            i = self.rng.randrange(len(raw))
            raw = raw[:i] + chr((ord(raw[i]) ^ (1 << self.rng.randrange(6))) or 65) + raw[i + 1 :]
        start = max(t, self.free_at)
        self.free_at = start
        self._line(raw, start)

    def _line(self, raw: str, t: float) -> None:
        w = self.words
        fr = parse_line(raw)
        if fr.n is None and "*" in raw:  # a checksum without a line number
            if w["no_n"]:
                self._say(t, w["no_n"].format(last=self.last_n))
            else:
                self._say(t, w["checksum"].format(last=self.last_n))
                self._resend(t, self.last_n + 1)
            return
        if not fr.valid:
            self._say(t, w["checksum"].format(last=self.last_n))
            self._resend(t, self.last_n + 1)
            return
        if command_word(fr.cmd) == "M110":
            self.last_n = int(param(fr.cmd, "N") or 0)
            self._say(t, "ok")
            return
        if fr.n is not None and fr.n != self.last_n + 1:
            text = w["lineno"].format(last=self.last_n, want=self.last_n + 1, got=fr.n)
            self._say(t, text)
            self._resend(t, self.last_n + 1)
            return
        if self.rng.random() < self.faults.spurious:
            self._resend(t, fr.n)
            return
        self.last_n = fr.n if fr.n is not None else self.last_n
        end = self._execute(fr.cmd, t)
        self.free_at = end
        if self.rng.random() < self.faults.busy:
            self._say(t, "echo:busy: processing")
        if self.rng.random() >= self.faults.lost_ok:
            m105 = w.get("m105") if command_word(fr.cmd) == "M105" else None
            self._say(end, m105 or w["ok"].format(n=fr.n))
        if self.rng.random() < self.faults.stale:
            self._resend(end, self.last_n)

    def _execute(self, cmd: str, t: float) -> float:
        """Run ``cmd`` starting at ``t``; returns when it is finished."""
        self.executed.append(cmd)
        word = command_word(cmd)
        if word == "G4":
            return t + dwell_s(cmd)
        if word in ("G0", "G1") and param(cmd, "Z") is not None:
            if self.light_since is not None:
                raise AssertionError(f"moved with the light on: {cmd}")
            return t + 0.05
        if word == "M6054":
            self.image = cmd.split(None, 1)[1].strip('"') if " " in cmd else None
        elif word in ("M106", "M107"):
            s = param(cmd, "S")
            on = word == "M106" and (s is None or s > 0)
            if on and self.light_since is None:
                self.light_since = t
            elif not on and self.light_since is not None:
                self.exposures.append(Exposure(self.image, self.light_since, t - self.light_since))
                self.light_since = None
        return t
