"""The reply table (dlpprep.printer.replies): one case per rule, with the firmware's own string.

Each string is as the named source prints it (format arguments filled in); the link's
behaviour per kind is tested in test_printer_protocol.py and the fuzzer.
"""

from __future__ import annotations

import pytest

from dlpprep.printer.replies import (
    RULES,
    Kind,
    classify,
    ok_line_number,
    rejected_line,
    resend_number,
    rule_for,
    wanted_after_error,
)

# (exact line, kind, where it comes from)
CASES = [
    ("ok", Kind.OK, "Marlin/src/gcode/queue.cpp ok_to_send: STR_OK"),
    ("ok N23 P15 B3", Kind.OK, "Marlin queue.cpp ok_to_send with ADVANCED_OK"),
    ("ok T:21.3 /0.0 B:20.9 /0.0", Kind.OK, "Marlin M105 answer (ok with fields)"),
    (
        "Error:No thermistors - no temperature",
        Kind.OK,
        "Marlin 2.0.x gcode/temp/M105.cpp, no temperature sensor: M105's only answer",
    ),
    ("ok T:0", Kind.OK, "Marlin 2.1 gcode/temp/M105.cpp without a temperature sensor"),
    ("Resend: 23", Kind.RESEND, "Marlin queue.cpp flush_and_request_resend: STR_RESEND"),
    ("Resend:23", Kind.RESEND, "OctoPrint virtual_printer/virtual.py _triggerResend"),
    ("rs 23", Kind.RESEND, "RepRapFirmware src/GCodes/GCodes.cpp HandleReply, Marlin mode"),
    (
        "Error:No Line Number with checksum, Last Line: 21",
        Kind.RECOVERABLE,
        "Marlin 1.x Marlin_main.cpp MSG_ERR_NO_LINENUMBER_WITH_CHECKSUM (no resend follows)",
    ),
    (
        "Error: No Line Number with checksum, Last Line: 21",
        Kind.RECOVERABLE,
        "OctoPrint virtual_printer/virtual.py 'lineno_missing'",
    ),
    (
        "Error:Line Number is not Last Line Number+1, Last Line: 22",
        Kind.RESEND_ERROR,
        "Marlin/src/core/language.h STR_ERR_LINE_NO",
    ),
    (
        "Error:checksum mismatch, Last Line: 22",
        Kind.RESEND_ERROR,
        "Marlin/src/core/language.h STR_ERR_CHECKSUM_MISMATCH",
    ),
    (
        "Error:No Checksum with line number, Last Line: 22",
        Kind.RESEND_ERROR,
        "Marlin/src/core/language.h STR_ERR_NO_CHECKSUM",
    ),
    (
        "Error: expected line 23 got 22",
        Kind.RESEND_ERROR,
        "OctoPrint virtual_printer/virtual.py 'lineno_mismatch'",
    ),
    ("Error: Checksum mismatch", Kind.RESEND_ERROR, "OctoPrint virtual.py 'checksum_mismatch'"),
    ("busy: processing", Kind.BUSY, "Marlin language.h STR_BUSY_PROCESSING (host_keepalive)"),
    ("echo:busy: processing", Kind.BUSY, "Marlin host_keepalive with SERIAL_ECHO_START"),
    ("busy:processing", Kind.BUSY, "OctoPrint virtual.py busy loop"),
    ("wait", Kind.WAIT, "Marlin language.h STR_WAIT (queue.cpp, NO_TIMEOUTS)"),
    ("start", Kind.START, "Marlin/src/MarlinCore.cpp setup()"),
    (
        'echo:Unknown command: "M6054 "1.png""',
        Kind.UNKNOWN_COMMAND,
        "Marlin language.h STR_UNKNOWN_COMMAND",
    ),
    ('// Unknown command:"M6054"', Kind.UNKNOWN_COMMAND, "Klipper klippy/gcode.py cmd_default"),
    (
        "Error:Printer halted. kill() called!",
        Kind.FATAL,
        "Marlin/src/core/language.h STR_ERR_KILLED",
    ),
    (
        "Error:Printer stopped due to errors. Fix the error and use M999 to restart. "
        "(Temperature is reset. Set it after restarting)",
        Kind.FATAL,
        "Marlin/src/core/language.h STR_ERR_STOPPED",
    ),
    ("!! Move out of range: 0.000 0.000 300.000 [0.000]", Kind.FATAL, "Klipper gcode.py !!"),
    ("fatal: Heater decoupled", Kind.FATAL, "OctoPrint serial_comm.py 'fatal:' (Repetier)"),
    ("echo:dlpprep mock printer ready", Kind.INFO, "any echo: line"),
    ("// Klipper state: Ready", Kind.INFO, "Klipper gcode.py respond_info"),
    ("FIRMWARE_NAME:Marlin 2.1.2 PROTOCOL_VERSION:1.0", Kind.INFO, "Marlin M115"),
]


@pytest.mark.parametrize("line, kind, source", CASES, ids=[c[0][:40] for c in CASES])
def test_each_reply_form(line, kind, source):
    assert classify(line) is kind, source


def test_every_rule_has_a_case_and_a_source():
    hit = {id(rule_for(line)) for line, kind, _ in CASES if kind is not Kind.INFO}
    assert hit == {id(r) for r in RULES}
    assert all(r.source for r in RULES)


def test_numbers_the_link_reads():
    assert [resend_number(x) for x in ("Resend: 23", "Resend:N:23", "rs N23", "rs 23")] == [23] * 4
    assert wanted_after_error("Error:No Line Number with checksum, Last Line: 21") == 22
    assert wanted_after_error("Error: expected line 23 got 22") == 23
    assert rejected_line("Error: expected line 23 got 22") == 22
    assert rejected_line("Error:checksum mismatch, Last Line: 22") is None
    assert ok_line_number("ok N23 P15 B3") == 23 and ok_line_number("ok") is None
