"""Line framing, reply parsing and the host link's resend/timeout rules (no ports involved)."""

from __future__ import annotations

import pytest
import serial
from hypothesis import given
from hypothesis import strategies as st

from dlpprep.errors import PrinterError
from dlpprep.printer.protocol import (
    MarlinLink,
    PrinterReset,
    checksum,
    frame,
    is_busy,
    is_ok,
    parse_line,
    parse_resend,
)
from dlpprep.printer.transport import SerialTransport

gcode_text = (
    st.text(
        alphabet=st.characters(min_codepoint=32, max_codepoint=126, blacklist_characters="*;"),
        min_size=1,
        max_size=60,
    )
    .map(str.strip)
    .filter(bool)
)


def test_checksum_known_values():
    # values as Marlin and Pronterface compute them
    assert checksum("N0 M110 N0") == 125
    assert frame(1, "M115") == "N1 M115*39"


@given(st.integers(0, 10**7), gcode_text)
def test_frame_roundtrip(n, cmd):
    f = parse_line(frame(n, cmd))
    assert f.valid and f.n == n and f.cmd == cmd


@given(st.integers(0, 10**6), gcode_text, st.data())
def test_any_single_bit_flip_is_detected(n, cmd, data):
    line = bytearray(frame(n, cmd).encode())
    i = data.draw(st.integers(0, len(line) - 1))
    bit = data.draw(st.integers(0, 6))  # stays 7-bit ASCII, as on a real line
    line[i] ^= 1 << bit
    f = parse_line(line.decode("ascii"))
    # a flipped bit either breaks the frame or the checksum; it never passes as the same line
    assert not (f.valid and f.n == n and f.cmd == cmd)
    if f.valid:
        # the only way a flip passes is by moving the split of an unnumbered line; never a
        # different numbered command with a matching checksum
        assert f.n is None or (f.n, f.cmd) != (n, cmd)


@pytest.mark.parametrize(
    "line, n",
    [
        ("Resend: 5", 5),
        ("Resend:5", 5),
        ("Resend:N:5", 5),
        ("Resend: N5", 5),
        ("rs N5", 5),
        ("rs 5", 5),
        ("RESEND: 12", 12),
        ("ok", None),
        ("echo:busy: processing", None),
    ],
)
def test_parse_resend_forms(line, n):
    assert parse_resend(line) == n


@given(st.integers(0, 10**6), st.sampled_from(["Resend: {}", "Resend:N:{}", "rs N{}", "rs {}"]))
def test_parse_resend_property(n, fmt):
    assert parse_resend(fmt.format(n)) == n


def test_reply_classes():
    assert is_ok("ok") and is_ok("ok T:20.0 /0.0") and is_ok("ok N5 P15 B3")
    assert not is_ok("okay") and not is_ok("echo:ok")
    assert is_busy("busy: processing") and is_busy("echo:busy: processing")


class ScriptedPrinter:
    """A fake line channel: a function maps each received line to the reply lines."""

    def __init__(self, respond):
        self.respond = respond
        self.sent: list[str] = []
        self.pending: list[str] = []

    def write(self, data: bytes) -> None:
        for line in data.decode().splitlines():
            if line:
                self.sent.append(line)
                self.pending += self.respond(line, self)

    def readline(self, timeout: float):
        return self.pending.pop(0) if self.pending else None


class Marlin:
    """Enough of Marlin's line checks to drive the link, with scripted misbehaviour."""

    def __init__(self, style="no-ok", reject=(), drop_ok=(), errors=()):
        self.last = 0
        self.style = style
        self.reject = set(reject)  # line numbers to reject once (spurious resend)
        self.drop_ok = set(drop_ok)  # line numbers whose ok is lost once
        self.errors = dict(errors)  # line number -> error text
        self.executed: list[str] = []

    def __call__(self, line, ch):
        f = parse_line(line)
        resend = [f"Resend: {self.last + 1}"] + (["ok"] if self.style == "ok" else [])
        if not f.valid:
            return [f"Error:checksum mismatch, Last Line: {self.last}"] + resend
        if f.cmd.startswith("M110"):
            self.last = f.n
            return ["ok"]
        if f.n != self.last + 1:
            return [f"Error:Line Number is not Last Line Number+1, Last Line: {self.last}"] + resend
        if f.n in self.reject:
            self.reject.discard(f.n)
            return resend
        self.last = f.n
        if f.n in self.errors:
            return [self.errors[f.n]]
        self.executed.append(f.cmd)
        if f.n in self.drop_ok:
            self.drop_ok.discard(f.n)
            return []
        return ["ok"]


def make_link(printer, **kw):
    ch = ScriptedPrinter(printer)
    kw.setdefault("timeout_s", 0.01)
    kw.setdefault("resend_grace_s", 0.0)
    link = MarlinLink(ch, **kw)
    link.reset_line_numbers()
    link.operational = True
    return link, ch


CMDS = [f"G1 Z{i / 10:.1f} F60" for i in range(1, 40)]


@pytest.mark.parametrize("style", ["no-ok", "ok"])
def test_resends_deliver_every_line_once_in_order(style):
    m = Marlin(style, reject={3, 7, 8, 20})
    link, _ = make_link(m, resend_ok=(style == "ok"))
    for c in CMDS:
        link.send(c)
    link.drain()
    assert m.executed == CMDS
    assert link.stats.resend_requests == 4


@pytest.mark.parametrize("style", ["no-ok", "ok"])
def test_resend_style_is_detected(style):
    m = Marlin(style, reject={2, 5, 9})
    ch = ScriptedPrinter(m)
    link = MarlinLink(ch, timeout_s=0.01, resend_grace_s=0.05)
    link.reset_line_numbers()
    for c in CMDS:
        link.send(c)
    link.drain()
    assert m.executed == CMDS
    assert link.resend_ok is (style == "ok")


def test_lost_ok_is_reprovoked_without_executing_twice():
    m = Marlin(drop_ok={4, 10, 11})
    link, _ = make_link(m)
    for c in CMDS:
        link.send(c)
    link.drain()
    # each lost ok costs one timeout and one M105 probe, never a second execution
    assert [c for c in m.executed if c != "M105"] == CMDS
    assert link.stats.timeouts == 3 and m.executed.count("M105") == 3


def test_window_of_four_still_in_order():
    m = Marlin(reject={5, 6, 17})
    link, _ = make_link(m, window=4)
    for c in CMDS:
        link.send(c)
    link.drain()
    assert m.executed == CMDS


def test_silent_printer_fails_with_last_words():
    def respond(line, ch):
        return ["ok"] if "M110" in line else (["echo:heater decoupled?"] if "M115" in line else [])

    link, _ = make_link(respond, retries=2)
    with pytest.raises(PrinterError) as e:
        link.command("M115")
    assert "after 2 retries" in str(e.value) and "heater decoupled" in str(e.value)


def test_printer_error_fails_loudly():
    m = Marlin(errors={2: "Error:Printer halted. kill() called!"})
    link, _ = make_link(m)
    link.command("G28")
    with pytest.raises(PrinterError, match="kill"):
        link.command("G1 Z1")


def test_checksum_error_without_resend_line_still_resends():
    state = {"first": True}

    def respond(line, ch):
        f = parse_line(line)
        if "M110" in line:
            return ["ok"]
        if f.n == 1 and state["first"]:
            state["first"] = False
            return ["Error:checksum mismatch, Last Line: 0", "ok"]  # no Resend line at all
        return ["ok"]

    link, ch = make_link(respond)
    link.command("G1 Z1")
    assert [s for s in ch.sent if s.startswith("N1 ")] == [frame(1, "G1 Z1")] * 2


def test_unexpected_start_means_reset():
    def respond(line, ch):
        return ["ok"] if "M110" in line else ["start"]

    link, _ = make_link(respond)
    with pytest.raises(PrinterReset, match="restarted"):
        link.command("G1 Z1")


def test_busy_extends_the_timeout():
    t = {"now": 0.0}
    replies: list[str] = []

    class Ch:
        def write(self, data):
            if b"M110" in data:
                replies.append("ok")
            elif b"G28" in data:
                replies.extend(["busy: processing"] * 5 + ["ok"])

        def readline(self, timeout):
            t["now"] += 0.4  # each line arrives 0.4 s after the last: longer than the timeout
            return replies.pop(0) if replies else None

    link = MarlinLink(Ch(), timeout_s=0.5, long_timeout_s=0.5, retries=0, clock=lambda: t["now"])
    link.reset_line_numbers()
    link.command("G28")  # 2.4 s in total, fine because every busy: re-arms the timeout
    assert link.stats.busy == 5 and link.stats.timeouts == 0


class StubbornPort:
    """A pyserial-like port that writes a few bytes at a time and sometimes times out."""

    def __init__(self):
        self.out = bytearray()
        self.calls = 0

    def write(self, data):
        self.calls += 1
        if self.calls % 3 == 0:
            raise serial.SerialTimeoutException("Write timeout")
        n = min(3, len(data))
        self.out += bytes(data[:n])
        return n

    def flush(self):
        pass


def test_partial_writes_and_write_timeouts_are_retried():
    port = StubbornPort()
    t = SerialTransport(port)
    t.write(b"N1 G1 Z1*99\n")
    assert bytes(port.out) == b"N1 G1 Z1*99\n"
    assert t.write_retried > 0


def test_write_that_never_progresses_fails():
    class Dead:
        def write(self, data):
            raise serial.SerialTimeoutException("Write timeout")

        def flush(self):
            pass

    with pytest.raises(PrinterError, match="write timeouts"):
        SerialTransport(Dead(), write_retries=3).write(b"x\n")


def test_duplicate_verdict_in_octoprint_words_is_not_fatal():
    """A re-sent line the printer already had: 'expected line 3 got 2' + 'Resend:3' + ok."""
    state = {"last": 0, "dropped": False, "executed": []}

    def respond(line, ch):
        f = parse_line(line)
        if "M110" in f.cmd:
            state["last"] = f.n
            return ["ok"]
        if f.n != state["last"] + 1:
            return [f"Error: expected line {state['last'] + 1} got {f.n}", "Resend:3", "ok"]
        state["last"] = f.n
        state["executed"].append(f.cmd)
        if f.n == 2 and not state["dropped"]:
            state["dropped"] = True
            return []  # executed, but the ok is lost
        return ["ok"]

    link, ch = make_link(respond, resend_ok=True, line_checks=False)  # re-send, not probe
    for c in CMDS[:5]:
        link.send(c)
    link.drain()
    assert state["executed"] == CMDS[:5]  # line 2 went twice but ran once
    assert [s for s in ch.sent if s.startswith("N2 ")] == [frame(2, CMDS[1])] * 2
    assert link.stats.ignored_resends == 1 and link.stats.timeouts == 1


def test_no_line_number_error_resends_at_once_without_a_timeout():
    """Marlin 1.x: 'Error:No Line Number with checksum, Last Line: 1', no ok, no Resend."""
    state = {"first": True}

    def respond(line, ch):
        f = parse_line(line)
        if f.n == 2 and state["first"]:
            state["first"] = False
            return ["Error:No Line Number with checksum, Last Line: 1"]
        return ["ok"]

    link, ch = make_link(respond, resend_ok=True)
    for c in CMDS[:4]:
        link.send(c)
    link.drain()
    assert [s for s in ch.sent if s.startswith("N2 ")] == [frame(2, CMDS[1])] * 2
    assert link.stats.timeouts == 0 and link.stats.errors == 1


class _Chunks:
    """A port whose reads give ``data`` in the given chunk sizes (what a tty delivers)."""

    def __init__(self, data: bytes, sizes: list[int]):
        self.data, self.sizes = data, sizes or [1]

    @property
    def in_waiting(self) -> int:
        return min(len(self.data), self.sizes[0])

    def read(self, n: int) -> bytes:
        out, self.data = self.data[:n], self.data[n:]
        self.sizes = self.sizes[1:] or self.sizes
        return out


@given(
    st.lists(st.binary(max_size=30).map(lambda b: b.replace(b"\n", b"")), max_size=8),
    st.lists(st.integers(1, 13), max_size=20),
)
def test_readline_gives_each_line_cut_to_the_limit_however_it_arrives(lines, sizes):
    """Every line comes back once, in order, cut to MAX_LINE_BYTES (here 8), its rest
    dropped, whatever the sizes the bytes arrive in; then no line (None)."""
    from unittest import mock

    from dlpprep.printer import transport

    with mock.patch.object(transport, "MAX_LINE_BYTES", 8):
        t = SerialTransport(_Chunks(b"".join(x + b"\n" for x in lines), sizes))
        got = [t.readline(0.05) for _ in lines] + [t.readline(0.001)]  # then none waits
    want = [x[:8].decode("ascii", "replace").rstrip("\r") for x in lines]
    assert got == [*want, None]
