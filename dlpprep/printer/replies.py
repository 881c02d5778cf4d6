"""What a printer's line means to the host: one table of firmware reply forms, with their sources.

Each :class:`Rule` names a pattern (case-insensitive, matched against the stripped line), the
kind of reply it is, and where the string comes from (firmware source file or host rule). The
first matching rule wins, so the specific forms come before the general ``Error:`` / ``!!``.
The rules for ``Error:`` lines follow OctoPrint's comm layer
(``src/octoprint/plugins/serial_connector/serial_comm.py``, ``_handle_errors``): errors that
announce a resend and errors that replace the ``ok`` are communication noise, never fatal;
only other errors stop a print. docs/printer-protocol.md shows the table for users.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import Enum


class Kind(Enum):
    """What the host does with a reply line."""

    OK = "ok"  # the oldest unacknowledged line was taken (``ok N<n>`` names it)
    RESEND = "resend"  # re-send from the line number given
    RESEND_ERROR = "resend-error"  # a line was rejected; the resend request follows
    RECOVERABLE = "recoverable"  # a line was rejected; no resend and no ok follow
    BUSY = "busy"  # the printer is working: the timeout starts again
    WAIT = "wait"  # the printer is idle with an empty queue
    START = "start"  # the printer (re)booted
    UNKNOWN_COMMAND = "unknown-command"  # the command was ignored (an ok follows)
    FATAL = "fatal"  # a firmware error: the print must stop
    INFO = "info"  # anything else: part of the answer to the current command


@dataclass(frozen=True)
class Rule:
    pattern: re.Pattern[str]
    kind: Kind
    source: str


def _rule(pattern: str, kind: Kind, source: str) -> Rule:
    return Rule(re.compile(pattern, re.IGNORECASE), kind, source)


MARLIN_LANG = "Marlin/src/core/language.h"
MARLIN_QUEUE = "Marlin/src/gcode/queue.cpp"
OCTOPRINT = "OctoPrint src/octoprint/plugins/serial_connector/serial_comm.py"

RULES: tuple[Rule, ...] = (
    _rule(
        r"^ok\b",
        Kind.OK,
        f"{MARLIN_QUEUE} ok_to_send (STR_OK; ADVANCED_OK adds N<line> P<planner> B<buffer>); "
        "Klipper klippy/gcode.py GCodeCommand.ack",
    ),
    _rule(
        r"^(?:resend|rs)\b",
        Kind.RESEND,
        f"{MARLIN_QUEUE} flush_and_request_resend (STR_RESEND 'Resend: '); "
        "RepRapFirmware src/GCodes/GCodes.cpp HandleReply ('rs ' in Marlin mode); "
        f"{OCTOPRINT} (lines starting 'resend' or 'rs')",
    ),
    _rule(
        r"no line number with checksum|missing linenumber",
        Kind.RECOVERABLE,
        "Marlin 1.x Marlin_main.cpp gcode_line_error(MSG_ERR_NO_LINENUMBER_WITH_CHECKSUM, "
        f"false) (no resend); Prusa-Firmware (same); {OCTOPRINT} "
        "_recoverable_communication_errors",
    ),
    _rule(
        r"^error:?.*(?:line ?number|checksum|format error|expected line)",
        Kind.RESEND_ERROR,
        f"{MARLIN_LANG} STR_ERR_LINE_NO, STR_ERR_CHECKSUM_MISMATCH, STR_ERR_NO_CHECKSUM; "
        "OctoPrint virtual_printer/virtual.py 'expected line {} got {}'; "
        f"{OCTOPRINT} _resend_request_communication_errors",
    ),
    _rule(
        r"^(?:echo:\s*)?busy[: ]",
        Kind.BUSY,
        f"{MARLIN_LANG} STR_BUSY_PROCESSING (Marlin/src/gcode/gcode.cpp host_keepalive); "
        f"{OCTOPRINT} busy protocol",
    ),
    _rule(r"^wait$", Kind.WAIT, f"{MARLIN_LANG} STR_WAIT ({MARLIN_QUEUE}, NO_TIMEOUTS)"),
    _rule(r"^start$", Kind.START, "Marlin/src/MarlinCore.cpp setup() (SERIAL_ECHOLNPGM 'start')"),
    _rule(
        r"unknown command",
        Kind.UNKNOWN_COMMAND,
        f"{MARLIN_LANG} STR_UNKNOWN_COMMAND ('echo:Unknown command: \"'); Klipper "
        f"klippy/gcode.py cmd_default ('// Unknown command:\"'); {OCTOPRINT} ignores them",
    ),
    _rule(
        r"^error:\s*no thermistors",
        Kind.OK,
        "Marlin 2.0.x src/gcode/temp/M105.cpp without HAS_TEMP_SENSOR: "
        "SERIAL_ERROR_MSG(MSG_ERR_NO_THERMISTORS) is M105's whole answer (M105 says its own "
        "ok; later versions print 'ok T:0' instead): the probe's answer, never fatal",
    ),
    _rule(
        r"^(?:error|fatal):|^!!",
        Kind.FATAL,
        f"{MARLIN_LANG} STR_ERR_KILLED 'Printer halted. kill() called!', STR_ERR_STOPPED; "
        f"Klipper klippy/gcode.py _respond_error ('!! '); {OCTOPRINT} 'fatal:' (Repetier)",
    ),
)

_RESEND_N = re.compile(r"^(?:resend|rs)\b\s*:?\s*(?:n\s*:?\s*)?(\d+)", re.IGNORECASE)
_LAST_LINE = re.compile(r"last\s*line\s*:?\s*(\d+)", re.IGNORECASE)
_EXPECTED = re.compile(r"expected\s+line\s*:?\s*(\d+)", re.IGNORECASE)
_GOT = re.compile(r"expected\s+line\s*:?\s*\d+\s+got\s+(\d+)", re.IGNORECASE)
_OK_N = re.compile(r"^ok\s+N:?(\d+)\b", re.IGNORECASE)


def classify(line: str) -> Kind:
    """The :class:`Kind` of one printer line (first matching rule of :data:`RULES`)."""
    s = line.strip()
    for rule in RULES:
        if rule.pattern.search(s):
            return rule.kind
    return Kind.INFO


def rule_for(line: str) -> Rule | None:
    """The rule that classifies ``line`` (None: plain information)."""
    s = line.strip()
    return next((r for r in RULES if r.pattern.search(s)), None)


def resend_number(line: str) -> int | None:
    """Line number a resend request asks for (``Resend: 5``, ``Resend:N:5``, ``rs N5``)."""
    m = _RESEND_N.match(line.strip())
    return int(m.group(1)) if m else None


def wanted_after_error(line: str) -> int | None:
    """The line a rejection error implies the printer wants next (``Last Line: n`` → n+1)."""
    m = _LAST_LINE.search(line)
    if m:
        return int(m.group(1)) + 1
    m = _EXPECTED.search(line)
    return int(m.group(1)) if m else None


def ok_line_number(line: str) -> int | None:
    """The line number an ADVANCED_OK ``ok N5 P15 B3`` acknowledges, if it says."""
    m = _OK_N.match(line.strip())
    return int(m.group(1)) if m else None


def rejected_line(line: str) -> int | None:
    """The line number a rejection names as received (``expected line 23 got 22`` → 22)."""
    m = _GOT.search(line)
    return int(m.group(1)) if m else None
