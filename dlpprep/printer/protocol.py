"""RepRap/Marlin host line protocol: framing, reply parsing and the resend/ack state machine.

This module knows nothing about ports or jobs: it frames lines (``N<n> <cmd>*<xor>``), reads
what the printer says through the reply table (:mod:`dlpprep.printer.replies`), and keeps the
bookkeeping that makes a noisy line lossless: a history of sent lines, a window of lines
awaiting a verdict, resend requests in every common spelling, an ``M105`` probe when an ``ok``
goes missing, and host-timed exposures. The rules follow OctoPrint's comm layer against
Marlin, Prusa, RepRapFirmware and Klipper (docs/printer-protocol.md).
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
from dlpprep.printer.replies import (
    Kind,
    classify,
    ok_line_number,
    rejected_line,
    resend_number,
    wanted_after_error,
)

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


def parse_resend(line: str) -> int | None:
    """Line number a resend request asks for, in any common form, else None.

    Accepts ``Resend: 5``, ``Resend:5``, ``Resend:N:5``, ``Resend: N5``, ``rs N5``, ``rs 5``.
    """
    return resend_number(line)


def is_ok(line: str) -> bool:
    """``ok`` in all its forms (``ok``, ``ok T:...``, ``ok N5 P15 B3``), not ``okay``-like text."""
    return classify(line) is Kind.OK


def is_busy(line: str) -> bool:
    """``busy: processing`` or ``echo:busy: ...``: the printer is alive, extend the timeout."""
    return classify(line) is Kind.BUSY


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
    probes: int = 0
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
    """One command and what the printer said to it (lines before its ``ok``, and the ok)."""

    cmd: str
    lines: list[str] = field(default_factory=list)
    ok: str = ""
    n: int | None = None  # line number it went out with (assigned when first transmitted)
    done: bool = False
    timeout_s: float = 5.0
    urgent: bool = False  # transmitted past the window (light off, stop)
    sends: int = 0
    sent_at: float = 0.0  # link clock at the last transmission
    ok_at: float | None = None  # link clock when its own ok arrived (not a probe's)
    covers: list[Reply] = field(default_factory=list)  # lines a probe's ok answers for


class PrinterReset(PrinterError):
    """The printer sent ``start`` while operational: it rebooted, so the job state is lost."""


class StopRequested(Exception):  # noqa: N818 - a request, not an error
    """A stop was requested (signal) while the link was waiting; the caller stops safely."""


PROBE = "M105"  # harmless on every firmware; answers at once (OctoPrint's timeout probe)


class MarlinLink:
    """Host side of the Marlin line protocol over a :class:`LineChannel`.

    Lines get their number when first transmitted; ``window`` lines are in flight (default 1).
    Every transmission gets one verdict: ``ok``, a resend request, or a rejection error
    (:mod:`dlpprep.printer.replies`). After a silent timeout the link probes with a numbered
    ``M105`` (firmware that checks line numbers then asks for a lost line, or answers ``ok``
    if only the ``ok`` was lost); a resend for a line the printer already has is a duplicate's
    verdict, never an error. Only a firmware error, a resend loop (``max_resends`` requests for
    the same line) or ``retries`` timeouts in a row end the link.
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
        max_resends: int = 10,
        resend_ok: bool | None = None,
        resend_grace_s: float = 0.25,
        line_checks: bool = True,
        on_line: Callable[[str], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.ch = channel
        self.window = max(1, window)
        self.timeout_s = timeout_s
        self.long_timeout_s = long_timeout_s
        self.retries = retries
        self.max_resends = max_resends
        self.resend_ok = resend_ok  # None: detect on the first resend request
        self.resend_grace_s = resend_grace_s
        self.line_checks = line_checks  # False: firmware ignores N (Klipper, RepRapFirmware)
        self.on_line = on_line
        self.clock = clock
        self.should_stop: Callable[[], bool] | None = None
        self.stop_poll_s = 0.05  # how often a wait looks at should_stop (the stop latency)
        self.stats = LinkStats()
        self.operational = False
        self.last_words: deque[str] = deque(maxlen=6)
        self._history: OrderedDict[int, Reply] = OrderedDict()
        self._pending: deque[Reply] = deque()
        self._outstanding: deque[int] = deque()
        self._next_n = 1
        self._next_send = 1
        self._deadline = 0.0
        self._tries = 0
        self._skip_ok = False  # the next line, if ok, answers a resend request (Marlin)
        self._comm_error: str | None = None
        self._stale = 0  # rejections still to come for lines sent behind a rejected one
        self._rewound_to = -1
        self._loop_line = -1
        self._loop_count = 0
        self._urgent_open = 0
        self._resetting = False
        self._z: float | None = None
        self._feed = 0.0
        self._motion_s = 0.0

    # -- public -----------------------------------------------------------------------------

    def reset_line_numbers(self) -> Reply:
        """``M110 N0``: start numbering afresh; repeated until it is acknowledged."""
        self._history.clear()
        self._outstanding.clear()
        self._pending.clear()
        self._skip_ok, self._stale = False, 0
        self._next_n = self._next_send = 0
        self._resetting = True
        try:
            return self.command("M110 N0")
        finally:
            self._resetting = False

    def detect_dialect(self, grace_s: float = 0.3) -> str:
        """Learn how the firmware answers a damaged line, before anything depends on it.

        Sends ``N<next> M105`` with a wrong checksum: Marlin-like firmware rejects it
        (``Resend:``, then ``ok`` or not: ``resend_ok``); firmware that answers ``ok`` or
        nothing does not check lines (Klipper ignores ``N`` and ``*``, RepRapFirmware drops a
        bad line silently), so a timeout there re-sends instead of probing (``line_checks``).
        """
        for _ in range(3):  # silence may be a lost line: ask again
            answer = self._damaged_line_answer(grace_s)
            if answer != "drops damaged lines":
                return answer
        self.line_checks = False
        return answer

    def _damaged_line_answer(self, grace_s: float) -> str:
        self.drain()
        body = f"N{self._next_n} {PROBE}"
        self.ch.write(f"{body}*{(checksum(body) + 1) % 256}\n".encode("ascii"))
        deadline = self.clock() + grace_s
        resend = ok = rejected = False
        after_resend: bool | None = None
        while (left := deadline - self.clock()) > 0:
            line = self.ch.readline(left)
            if line is None:
                break
            kind = classify(line)
            if resend and after_resend is None:
                after_resend = kind is Kind.OK
            if kind is Kind.RESEND:
                resend = True
            elif kind in (Kind.RESEND_ERROR, Kind.RECOVERABLE):
                rejected = True
            elif kind is Kind.OK and not (resend or rejected):
                ok = True
            elif kind is Kind.FATAL:
                raise PrinterError(f"printer reported an error: {line.strip()}")
        if resend or rejected:
            self.line_checks = True
            if resend:
                self.resend_ok = bool(after_resend)
            return "resend+ok" if self.resend_ok else "resend"
        if ok:
            self.line_checks = False
            return "executes damaged lines"
        return "drops damaged lines"

    def send(self, cmd: str, *, urgent: bool = False, timeout_s: float | None = None) -> Reply:
        """Queue ``cmd`` (``urgent``: ahead of queued lines, past the window); transmit."""
        r = Reply(cmd.strip(), urgent=urgent)
        r.timeout_s = timeout_s if timeout_s is not None else self._timeout_for(r.cmd)
        if urgent:
            self._urgent_open += 1
            self._pending.appendleft(r)
        else:
            self._pending.append(r)
        self._pump(lambda: r.n is not None)
        return r

    def wait(self, reply: Reply) -> Reply:
        """Block until ``reply``'s line is acknowledged; returns it."""
        self._pump(lambda: reply.done)
        return reply

    def command(self, cmd: str, **kw) -> Reply:
        """Send one command and wait for its ``ok`` (the usual way to talk to a printer)."""
        return self.wait(self.send(cmd, **kw))

    def drain(self) -> None:
        """Wait until every queued line is acknowledged."""
        self._pump(self._idle)

    def expose(self, on_cmd: str, seconds: float, off_cmd: str, *, slack_s: float) -> float:
        """Light on for ``seconds`` timed by the host, then off; returns the host-timed length.

        The light goes on only once every earlier line is done (the printer is idle), its
        verdict is due within ``slack_s`` (else probed), the timing starts again if the
        printer rejected it (the light never came on), and the off line goes out past the
        window at ``seconds`` after the light-on went out, or at once on a stop request.
        Raises :class:`StopRequested` after the light is off if a stop cut it short.
        """
        self.drain()
        on = self.send(on_cmd, timeout_s=slack_s)
        t_on = on.sent_at
        off: Reply | None = None
        stopped = False
        while off is None or not off.done:
            # the light is on from when the printer answered (a busy printer may take
            # its time), or from the transmission if that ok was lost; a rejected
            # light-on clears ok_at and is timed again from its next transmission
            t_on = on.ok_at if on.ok_at is not None else on.sent_at
            stopped = stopped or self._stop_requested()
            if off is None and (stopped or (on.done and self.clock() >= t_on + seconds)):
                off = self.send(off_cmd, urgent=True, timeout_s=slack_s)
            elif off is None:
                until = t_on + seconds if on.done else None
                self._pump(self._exposure_event(on), until=until, check_stop=False)
            else:
                self._pump(lambda o=off: o.done, check_stop=False)
        if stopped:
            raise StopRequested()
        return off.sent_at - t_on

    def _exposure_event(self, on: Reply) -> Callable[[], bool]:
        sends, done = on.sends, on.done
        return lambda: self._stop_requested() or on.sends != sends or on.done != done

    # -- internals --------------------------------------------------------------------------

    def _idle(self) -> bool:
        return not self._outstanding and not self._pending and self._next_send >= self._next_n

    def _timeout_for(self, cmd: str) -> float:
        """Seconds to wait for the ok of ``cmd``: its dwell and queued motion on top."""
        word = command_word(cmd)
        if word in ("G0", "G1"):
            move = self._move_s(cmd)
            self._motion_s += move
            return self.timeout_s + move
        if word in SYNC_COMMANDS:
            t, self._motion_s = self.timeout_s + self._motion_s + dwell_s(cmd), 0.0
            return t
        if word in LONG_COMMANDS:
            self._motion_s = 0.0
            return self.long_timeout_s
        return self.timeout_s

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

    def _stop_requested(self) -> bool:
        return bool(self.should_stop and self.should_stop())

    def _fill(self) -> None:
        while len(self._outstanding) < self.window + self._urgent_open:
            if self._next_send < self._next_n:
                n = self._next_send
                r = self._history.get(n)
                if r is None:
                    raise PrinterError(f"line {n} is no longer in the history; cannot resend it")
            elif self._pending:
                r = self._pending.popleft()
                n = r.n = self._next_n
                self._next_n += 1
                self._history[n] = r
                while len(self._history) > self.HISTORY:
                    self._history.popitem(last=False)
            else:
                return
            self._next_send = n + 1
            self._transmit(n, r)

    def _transmit(self, n: int, r: Reply) -> None:
        line = frame(n, r.cmd) + "\n"
        self.ch.write(line.encode("ascii", "replace"))
        r.sends += 1
        r.sent_at = self.clock()
        self.stats.sent += 1
        if r.sends > 1:
            self.stats.resends += 1
        log.debug("> %s", line.rstrip())
        self._outstanding.append(n)
        if len(self._outstanding) == 1:
            self._arm()

    def _arm(self) -> None:
        if self._outstanding:
            r = self._history.get(self._outstanding[0])
            self._deadline = self.clock() + (r.timeout_s if r else self.timeout_s)

    def _pump(
        self, done: Callable[[], bool], *, until: float | None = None, check_stop: bool = True
    ) -> None:
        while True:
            self._fill()
            if done():
                return
            if check_stop and self._stop_requested():
                raise StopRequested()
            now = self.clock()
            if until is not None and now >= until:
                return
            if not self._outstanding and until is None:
                raise RuntimeError("link has nothing in flight but the wait is not over")
            wait = max(0.0, self._deadline - now) if self._outstanding else 0.5
            if until is not None:
                wait = min(wait, until - now)
            line = self.ch.readline(min(wait, self.stop_poll_s if self.should_stop else 0.5))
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
        kind = classify(line)
        skip, self._skip_ok = self._skip_ok, False
        if kind is Kind.OK and skip:
            return  # Marlin's ok right after 'Resend:' belongs to the request, not a line
        if kind is Kind.RESEND:
            m = resend_number(line)
            if m is not None:
                self._on_resend(m)
        elif kind is Kind.OK:
            self._on_ok(line)
        elif kind is Kind.BUSY:
            # alive and working: the next sign of life is due within Marlin's keepalive
            # interval (2 s), so even a line with a short timeout waits a whole timeout_s
            self.stats.busy += 1
            self._tries = 0
            if self._outstanding:
                r = self._history.get(self._outstanding[0])
                wait = max(r.timeout_s if r else 0.0, self.timeout_s)
                self._deadline = self.clock() + wait
        elif kind is Kind.RESEND_ERROR:
            self._comm_error = line
            self.stats.errors += 1
        elif kind is Kind.RECOVERABLE:
            self.stats.errors += 1
            self._on_rejected(line)
        elif kind is Kind.FATAL:
            raise PrinterError(f"printer reported an error: {line}")
        elif kind is Kind.START:
            if self.operational:
                raise PrinterReset(
                    "the printer restarted (it sent 'start'): the job state on the printer "
                    "is lost; check the printer, then resume with --resume-from-layer"
                )
        elif kind is Kind.WAIT:
            self._on_wait()
        elif self._outstanding:
            r = self._history.get(self._outstanding[0])
            if r is not None:
                r.lines.append(line)

    def _on_rejected(self, line: str) -> None:
        """An error that replaces the ok (no resend follows): resend what the printer wants."""
        want = wanted_after_error(line)
        if want is not None:
            self._on_resend(want, implied=True)
        elif self._outstanding:
            self._ack("ok-assumed")  # OctoPrint: push on; the next line provokes a resend

    def _on_wait(self) -> None:
        """Marlin's idle ``wait`` while a line is open: that line or its ok was lost."""
        if not self._outstanding:
            return
        r = self._history.get(self._outstanding[0])
        if r is not None and self.clock() - r.sent_at > min(1.0, r.timeout_s):
            self._on_timeout()

    def _on_ok(self, line: str) -> None:
        if self._comm_error is not None:
            # an Error about the line, then ok without Resend: resend what the error implies
            err, self._comm_error = self._comm_error, None
            want = wanted_after_error(err)
            if want is not None:
                self._on_resend(want, implied=True)
                return
        self._tries = 0
        self._stale = 0
        n = ok_line_number(line)
        if n is not None and n in self._outstanding:
            while self._outstanding and self._outstanding[0] <= n:
                self._ack(line)
        elif self._outstanding:
            self._ack(line)

    def _ack(self, line: str) -> None:
        n = self._outstanding.popleft()
        r = self._history.get(n)
        if r is not None:
            if not r.done and line != "ok-assumed":
                r.ok_at = self.clock()
            for done in [r, *r.covers]:
                if not done.done:
                    done.done, done.ok = True, line
                    if done.urgent:
                        self._urgent_open -= 1
            r.covers = []
        if n == self._loop_line:
            self._loop_line, self._loop_count = -1, 0
        self._arm()

    def _on_resend(self, m: int, implied: bool = False) -> None:
        self.stats.resend_requests += 1
        err, self._comm_error = self._comm_error, None
        self._tries = 0
        got = rejected_line(err) if err else None
        if got is not None and self._outstanding and got != self._outstanding[0]:
            # the error names the line it rejected: an old duplicate still in flight, not ours
            self._ignore(implied)
            return
        if self._resetting:
            m = 0  # the printer still counts from its old numbering: M110 again
        if self._stale and m == self._rewound_to:
            # lines in flight behind the rejected one are rejected too, each with the same
            # request: they are being re-sent already
            self._stale -= 1
            self._ignore(implied)
            return
        head = self._outstanding[0] if self._outstanding else self._next_send
        if m > head or m >= self._next_send:
            # the printer has everything before m: the verdict on a duplicate we sent
            # (OctoPrint: "the printer got N-1 twice from us"), or a garbled number
            while self._outstanding and self._outstanding[0] < min(m, self._next_send):
                self._ack("ok-assumed")
            self._ignore(implied)
            return
        if m not in self._history:
            raise PrinterError(
                f"printer asked to resend line {m}, which is no longer in the history "
                f"(next line is {self._next_n}); last words: {self._words()}"
            )
        self._loop_count = self._loop_count + 1 if m == self._loop_line else 1
        self._loop_line = m
        if self._loop_count > self.max_resends:
            raise PrinterError(
                f"the printer keeps requesting line {m} ({self._loop_count} times in a row); "
                f"the connection is too noisy (check the cable and baud rate); "
                f"last words: {self._words()}"
            )
        self._stale = 0 if implied else max(0, len(self._outstanding) - 1)
        self._rewound_to = m
        for n in range(m, self._next_n):
            r = self._history.get(n)
            if r is not None:
                r.ok_at = None  # the printer lacks it: any ok we counted was not its own
            if r is not None and r.done:
                r.done = False  # we had assumed it acknowledged (timeout): it goes again
                if r.urgent:
                    self._urgent_open += 1
        self._outstanding.clear()
        self._next_send = m
        self._expect_resend_ok(implied)

    def _ignore(self, implied: bool) -> None:
        self.stats.ignored_resends += 1
        self._expect_resend_ok(implied)

    def _expect_resend_ok(self, implied: bool) -> None:
        """Marlin follows a resend request with ``ok``; swallow it, detecting the style."""
        if implied:
            return  # the error replaced the ok: none follows
        if self.resend_ok is None:
            deadline = self.clock() + self.resend_grace_s
            while self.clock() < deadline:
                line = self.ch.readline(max(0.0, deadline - self.clock()))
                if line is None:
                    break
                if is_ok(line):
                    self.resend_ok = True
                    log.debug("< %s (ok after resend)", line.strip())
                    return
                self._handle(line)
                if self.resend_ok is not None:
                    return
            if self.resend_ok is None:
                self.resend_ok = False
        elif self.resend_ok:
            self._skip_ok = True

    def _on_timeout(self) -> None:
        self.stats.timeouts += 1
        self._tries += 1
        head = self._outstanding[0]
        r = self._history[head]
        if self._tries > self.retries:
            first = r.covers[0] if r.covers else r
            raise PrinterError(
                f"no answer to line {first.n} ({first.cmd!r}) after {self.retries} retries; "
                f"last words from the printer: {self._words()}"
            )
        if r.sends > 1 or not self.line_checks or self._resetting:
            # a re-sent line (OctoPrint: "resending same line again"), or firmware that
            # cannot tell us what it lacks: send the line again
            log.info("timeout on line %d; sending it again (try %d)", head, self._tries)
            self._outstanding.clear()
            self._next_send = head
        else:
            # OctoPrint: probe; a printer that lacks the line answers the probe with a resend
            # request for it, one that had it (its ok was lost) answers ok for both
            log.info("timeout on line %d; probing with %s (try %d)", head, PROBE, self._tries)
            covers: list[Reply] = []
            for n in self._outstanding:  # everything in flight is in doubt, not just the head
                if (o := self._history.get(n)) is not None:
                    covers += [o, *o.covers]
                    o.covers = []
            self._outstanding.clear()
            self.stats.probes += 1
            self._urgent_open += 1
            self._pending.appendleft(
                Reply(PROBE, timeout_s=r.timeout_s, urgent=True, covers=covers)
            )

    def _words(self) -> str:
        return " | ".join(self.last_words) if self.last_words else "(nothing)"
