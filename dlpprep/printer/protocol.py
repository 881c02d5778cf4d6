"""RepRap/Marlin host line protocol: framing, reply parsing and the resend/ack state machine.

This module knows nothing about ports or jobs: it frames lines (``N<n> <cmd>*<xor>``), classifies
what the printer says, and keeps the bookkeeping that makes a noisy line lossless: a history of
sent lines, a window of lines awaiting ``ok``, resend requests in every common spelling, and
bounded re-provoking when an ``ok`` goes missing. The rules follow what OctoPrint and Pronterface
do against Marlin, RepRapFirmware and their ancestors.
"""

from __future__ import annotations

import logging
import re
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

from dlpprep.errors import PrinterError

log = logging.getLogger("dlpprep.printer")

# --------------------------------------------------------------------------------------- framing


def checksum(text: str) -> int:
    """XOR of all bytes of ``text`` (the Marlin/RepRap line checksum, 0..255)."""
    cs = 0
    for b in text.encode("ascii", "replace"):
        cs ^= b
    return cs


def frame(n: int, cmd: str) -> str:
    """A numbered, checksummed line without the newline: ``N<n> <cmd>*<cs>``."""
    body = f"N{n} {cmd}"
    return f"{body}*{checksum(body)}"


_FRAMED = re.compile(r"^N(-?\d+)\s*(.*?)\*(\d+)\s*$")


@dataclass(frozen=True)
class Framed:
    """A line as the printer parses it: its number, command and whether the checksum holds."""

    n: int | None
    cmd: str
    valid: bool


def parse_line(line: str) -> Framed:
    """Parse one received line the way Marlin does (printer side; used by the mock).

    Unnumbered lines are valid as they are (Marlin executes them unchecked); a numbered line
    needs a ``*checksum`` that matches everything before the last ``*``.
    """
    line = line.strip()
    if not line.startswith("N"):
        return Framed(None, line, True)
    star = line.rfind("*")
    if star < 0:
        return Framed(None, line, False)
    m = _FRAMED.match(line[: star + 1] + line[star + 1 :])
    if not m:
        return Framed(None, line, False)
    body = line[:star]
    try:
        cs = int(line[star + 1 :].strip())
    except ValueError:
        return Framed(None, line, False)
    return Framed(int(m.group(1)), m.group(2).strip(), checksum(body) == cs)


def strip_comment(line: str) -> str:
    """A G-code line without its ``;`` comment and surrounding blanks ('' for comment lines)."""
    return line.split(";", 1)[0].strip()


# ------------------------------------------------------------------------------- reply parsing

_RESEND = re.compile(r"^(?:resend|rs)\s*:?\s*(?:n\s*:?\s*)?(\d+)", re.IGNORECASE)
_LAST_LINE = re.compile(r"last\s*line\s*:?\s*(\d+)", re.IGNORECASE)


def parse_resend(line: str) -> int | None:
    """Line number a resend request asks for, in any common form, else None.

    Accepts ``Resend: 5``, ``Resend:5``, ``Resend:N:5``, ``Resend: N5``, ``rs N5``, ``rs 5``.
    """
    m = _RESEND.match(line.strip())
    return int(m.group(1)) if m else None


def is_ok(line: str) -> bool:
    """``ok`` in all its forms (``ok``, ``ok T:...``, ``ok N5 P15 B3``), not ``okay``-like text."""
    s = line.strip()
    return s == "ok" or s.startswith("ok ") or s.startswith("ok:")


def is_busy(line: str) -> bool:
    """``busy: processing`` or ``echo:busy: ...``: the printer is alive, extend the timeout."""
    s = line.strip().lower()
    return s.startswith("busy:") or s.startswith("echo:busy:") or s.startswith("echo: busy:")


def is_line_error(line: str) -> bool:
    """An ``Error:`` about checksums or line numbers: a resend follows or must be made."""
    s = line.lower()
    return s.startswith("error") and (
        "checksum" in s or "line number" in s or "last line" in s or "no line number" in s
    )


def is_line_number_error(line: str) -> bool:
    """``Error:Line Number is not Last Line Number+1``: a duplicate or skipped line, not noise."""
    s = line.lower()
    return s.startswith("error") and "line number is not" in s


def last_line(line: str) -> int | None:
    """The ``Last Line: n`` an error reports, if any."""
    m = _LAST_LINE.search(line)
    return int(m.group(1)) if m else None


# ------------------------------------------------------------------------------ long commands

# commands whose duration is unknown to the host: they get serial.long_command_timeout_s
LONG_COMMANDS = ("G28", "G29", "M109", "M190", "M303")
# commands that wait for queued moves to finish (Marlin acks moves when they are planned)
SYNC_COMMANDS = ("G4", "M400", "M6054")


def command_word(cmd: str) -> str:
    """``G0`` from ``G0 Z5 F60``; upper case, '' for an empty command."""
    parts = cmd.split(None, 1)
    return parts[0].upper() if parts else ""


def param(cmd: str, letter: str) -> float | None:
    """Numeric parameter ``letter`` of a G-code command, or None."""
    m = re.search(rf"(?:^|\s){letter}(-?\d+(?:\.\d*)?|-?\.\d+)", cmd, re.IGNORECASE)
    return float(m.group(1)) if m else None


def dwell_s(cmd: str) -> float:
    """Seconds a ``G4`` waits (``P`` in ms, ``S`` in s); 0 for other commands."""
    if command_word(cmd) != "G4":
        return 0.0
    p, s = param(cmd, "P"), param(cmd, "S")
    return (p or 0.0) / 1000.0 + (s or 0.0)


# --------------------------------------------------------------------------------- the link


class LineChannel(Protocol):
    """What the link needs from a transport: whole lines in, bytes out."""

    def write(self, data: bytes) -> None: ...

    def readline(self, timeout: float) -> str | None: ...


@dataclass
class LinkStats:
    """Counters shown in summaries: what it took to get the lines through."""

    sent: int = 0
    resends: int = 0
    resend_requests: int = 0
    timeouts: int = 0
    busy: int = 0
    errors: int = 0
    ignored_resends: int = 0

    def summary(self) -> str:
        return (
            f"{self.sent} lines, {self.resend_requests} resend requests "
            f"({self.resends} lines re-sent), {self.timeouts} timeouts, {self.busy} busy"
        )


@dataclass
class Reply:
    """What the printer said in answer to one command (lines before its ``ok``, and the ok)."""

    cmd: str
    lines: list[str] = field(default_factory=list)
    ok: str = "ok"


class PrinterReset(PrinterError):
    """The printer sent ``start`` while operational: it rebooted, so the job state is lost."""


class MarlinLink:
    """Host side of the Marlin line protocol over a :class:`LineChannel`.

    One line in flight by default (``window``); every transmission gets one verdict (``ok`` or a
    resend request), a missing verdict is re-provoked by re-sending the oldest unacknowledged
    line (the printer's line-number check turns a duplicate into a harmless resend request), and
    after ``retries`` silent timeouts the link fails with the printer's last words.
    """

    HISTORY = 1000  # lines kept for resends (Marlin asks at most a few back)

    def __init__(
        self,
        channel: LineChannel,
        *,
        window: int = 1,
        timeout_s: float = 5.0,
        long_timeout_s: float = 600.0,
        retries: int = 5,
        max_resends_per_line: int = 25,
        resend_ok: bool | None = None,
        resend_grace_s: float = 0.25,
        on_line: Callable[[str], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.ch = channel
        self.window = max(1, window)
        self.timeout_s = timeout_s
        self.long_timeout_s = long_timeout_s
        self.retries = retries
        self.max_resends_per_line = max_resends_per_line
        self.resend_ok = resend_ok  # None: detect on the first resend request
        self.resend_grace_s = resend_grace_s
        self.on_line = on_line
        self.clock = clock
        self.stats = LinkStats()
        self.operational = False
        self.last_words: deque[str] = deque(maxlen=6)
        self._history: OrderedDict[int, str] = OrderedDict()
        self._next_n = 1  # number the next new command gets
        self._next_send = 1  # next line number to transmit
        self._outstanding: deque[int] = deque()  # transmissions awaiting a verdict
        self._dups: set[int] = set()  # lines sent twice: one duplicate verdict may follow
        self._deadline = 0.0
        self._tries = 0
        self._resend_count: dict[int, int] = {}
        self._swallow_ok = 0
        self._line_error: str | None = None
        self._replies: dict[int, Reply] = {}
        self._done: set[int] = set()
        self._resetting = False
        self._timeouts: dict[int, float] = {}
        self._stale = 0  # rejections still to come for lines sent behind a rejected one
        self._rewound_to = -1
        self._z: float | None = None
        self._feed = 0.0
        self._motion_s = 0.0

    # -- public -----------------------------------------------------------------------------

    def reset_line_numbers(self) -> Reply:
        """``M110 N0``: start numbering afresh; repeated until it is acknowledged."""
        self._history.clear()
        self._outstanding.clear()
        self._dups.clear()
        self._swallow_ok = 0
        self._next_n = self._next_send = 0
        self._resetting = True
        try:
            return self.command("M110 N0")
        finally:
            self._resetting = False

    def send(self, cmd: str) -> int:
        """Queue ``cmd`` and transmit as the window allows; returns its line number."""
        cmd = cmd.strip()
        n = self._next_n
        self._next_n += 1
        self._history[n] = cmd
        self._replies[n] = Reply(cmd)
        word = command_word(cmd)
        if word in ("G0", "G1"):
            self._timeouts[n] = self.timeout_s + (move := self._move_s(cmd))
            self._motion_s += move
        elif word in SYNC_COMMANDS:
            self._timeouts[n] = self.timeout_s + self._motion_s + dwell_s(cmd)
            self._motion_s = 0.0
        elif word in LONG_COMMANDS:
            self._timeouts[n] = self.long_timeout_s
            self._motion_s = 0.0
        else:
            self._timeouts[n] = self.timeout_s
        while len(self._history) > self.HISTORY:
            old, _ = self._history.popitem(last=False)
            self._replies.pop(old, None)
            self._timeouts.pop(old, None)
            self._done.discard(old)
        self._pump(lambda: self._next_send > n)
        return n

    def wait(self, n: int) -> Reply:
        """Block until line ``n`` is acknowledged and return what the printer said to it."""
        self._pump(lambda: n in self._done or self._acked_upto() >= n)
        return self._replies.get(n, Reply(self._history.get(n, "")))

    def command(self, cmd: str) -> Reply:
        """Send one command and wait for its ``ok`` (the usual way to talk to a printer)."""
        return self.wait(self.send(cmd))

    def drain(self) -> None:
        """Wait until every queued line is acknowledged."""
        self._pump(lambda: self._next_send >= self._next_n and not self._outstanding)

    @property
    def next_line_number(self) -> int:
        return self._next_n

    # -- internals --------------------------------------------------------------------------

    def _acked_upto(self) -> int:
        first_open = self._outstanding[0] if self._outstanding else self._next_send
        return first_open - 1

    def _move_s(self, cmd: str) -> float:
        """Seconds a Z move takes at its feed (tracked from the commands sent so far)."""
        z, f = param(cmd, "Z"), param(cmd, "F")
        if f:
            self._feed = f
        if z is None:
            return 0.0
        d = abs(z - self._z) if self._z is not None else 0.0
        self._z = z
        return d / self._feed * 60.0 if self._feed else 0.0

    def _transmit(self, n: int, *, again: bool = False) -> None:
        line = frame(n, self._history[n]) + "\n"
        self.ch.write(line.encode("ascii", "replace"))
        self.stats.sent += 1
        if again:
            self.stats.resends += 1
        log.debug("> %s", line.rstrip())
        self._outstanding.append(n)
        self._arm(n)

    def _arm(self, n: int) -> None:
        self._deadline = self.clock() + self._timeouts.get(n, self.timeout_s)

    def _fill(self) -> None:
        while self._next_send < self._next_n and len(self._outstanding) < self.window:
            n = self._next_send
            if n not in self._history:
                raise PrinterError(f"line {n} is no longer in the history; cannot resend it")
            self._next_send += 1
            self._transmit(n, again=self._resend_count.get(n, 0) > 0)

    def _pump(self, done: Callable[[], bool]) -> None:
        while True:
            self._fill()
            if done():
                return
            if not self._outstanding and self._next_send >= self._next_n:
                raise RuntimeError("link has nothing in flight but the wait is not over")
            wait = max(0.0, self._deadline - self.clock())
            line = self.ch.readline(min(wait, 0.5))
            if line is None:
                if self._outstanding and self.clock() >= self._deadline:
                    self._on_timeout()
                continue
            self._handle(line)

    def _handle(self, raw: str) -> None:
        line = raw.strip()
        if not line:
            return
        log.debug("< %s", line)
        self.last_words.append(line)
        if self.on_line:
            self.on_line(line)
        low = line.lower()
        resend = parse_resend(line)
        if resend is not None:
            self._on_resend(resend)
        elif is_ok(line):
            self._on_ok(line)
        elif is_busy(line):
            self.stats.busy += 1
            if self._outstanding:
                self._arm(self._outstanding[0])
        elif low.startswith("error"):
            if is_line_error(line):
                self._line_error = line
                self.stats.errors += 1
            else:
                raise PrinterError(f"printer reported an error: {line}")
        elif low == "start":
            if self.operational:
                raise PrinterReset(
                    "the printer restarted (it sent 'start'): the job state on the printer "
                    "is lost; check the printer, then resume with --resume-from-layer"
                )
        elif low == "wait":
            # Marlin prints 'wait' when idle with an empty queue: an outstanding line was lost
            if self._outstanding and self.clock() > self._deadline - self.timeout_s + 1.0:
                self._on_timeout()
        else:
            if self._outstanding:
                r = self._replies.get(self._outstanding[0])
                if r is not None:
                    r.lines.append(line)

    def _on_ok(self, line: str) -> None:
        if self._line_error is not None:
            # an Error about the line, then ok without Resend: resend from the reported line
            err, self._line_error = self._line_error, None
            last = last_line(err)
            if last is not None:
                self._on_resend(last + 1, implied=True)
                return
        if self._swallow_ok:
            self._swallow_ok -= 1
            return
        self._tries = 0
        self._stale = 0
        if not self._outstanding:
            return  # a stray ok (e.g. of a line answered twice): nothing to acknowledge
        n = self._outstanding.popleft()
        self._dups = {d for d in self._dups if d >= n}
        self._done.add(n)
        r = self._replies.get(n)
        if r is not None:
            r.ok = line
        if self._outstanding:
            self._arm(self._outstanding[0])

    def _on_resend(self, m: int, implied: bool = False) -> None:
        self.stats.resend_requests += 1
        line_err, self._line_error = self._line_error, None
        self._tries = 0
        if self._resetting:
            m = 0  # the printer still counts from its old numbering: M110 again
        stale = (m - 1) in self._dups and (m - 1) <= self._acked_upto()
        if stale and (line_err is None or is_line_number_error(line_err)):
            # the verdict on a duplicate we sent ourselves after its ok had arrived after all:
            # the printer has m-1 and wants m, which is in flight already
            self._dups.discard(m - 1)
            self.stats.ignored_resends += 1
            self._expect_resend_ok(implied)
            return
        if self._stale and m == self._rewound_to:
            # lines that were in flight behind the rejected one are rejected too, each with
            # the same request: we are re-sending them already
            self._stale -= 1
            self.stats.ignored_resends += 1
            self._expect_resend_ok(implied)
            return
        if m > self._next_n or (m < self._next_send and m not in self._history):
            raise PrinterError(
                f"printer asked to resend line {m}, which was never sent or is too old "
                f"(next line is {self._next_n}); last words: {self._words()}"
            )
        count = self._resend_count.get(m, 0) + 1
        self._resend_count[m] = count
        if count > self.max_resends_per_line:
            raise PrinterError(
                f"line {m} was rejected {count - 1} times in a row; the connection is too noisy "
                f"(check the cable and baud rate); last words: {self._words()}"
            )
        for k in list(self._resend_count):
            if k < m:
                del self._resend_count[k]
        for n in list(self._outstanding):
            if n < m:
                self._done.add(n)
        self._stale = sum(1 for n in self._outstanding if n >= m) - 1 if not implied else 0
        self._stale = max(0, self._stale)
        self._rewound_to = m
        self._outstanding.clear()
        self._next_send = m
        self._expect_resend_ok(implied)

    def _expect_resend_ok(self, implied: bool) -> None:
        """Older firmware follows a resend request with ``ok``; swallow it, detecting the style."""
        if implied:
            return  # the ok that made us resend was consumed already
        if self.resend_ok is None:
            deadline = self.clock() + self.resend_grace_s
            while self.clock() < deadline:
                line = self.ch.readline(max(0.0, deadline - self.clock()))
                if line is None:
                    break
                if is_ok(line):
                    self.resend_ok = True
                    log.debug("< %s (ok after resend: old-style firmware)", line.strip())
                    return
                self._handle(line)
                if self.resend_ok is not None:
                    return
            if self.resend_ok is None:
                self.resend_ok = False
        elif self.resend_ok:
            self._swallow_ok += 1

    def _on_timeout(self) -> None:
        self.stats.timeouts += 1
        self._tries += 1
        head = self._outstanding[0]
        if self._tries > self.retries:
            raise PrinterError(
                f"no 'ok' for line {head} ({self._history.get(head, '?')!r}) after "
                f"{self.retries} retries; last words from the printer: {self._words()}"
            )
        log.info("timeout waiting for ok of line %d; re-sending it (try %d)", head, self._tries)
        # re-send the oldest open line: if the printer had it, its line-number check answers
        # with a resend request for the next line, which we recognise as a duplicate's verdict
        self._dups.add(head)
        self._outstanding.clear()
        self._next_send = head
        self.ch.write(b"\n")  # terminate any half line in the printer's buffer
        self._fill()

    def _words(self) -> str:
        return " | ".join(self.last_words) if self.last_words else "(nothing)"
