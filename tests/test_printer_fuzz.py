"""Seeded fault-model fuzzing of the link against an in-process printer on a virtual clock.

The printer (:mod:`dlpprep.sim.linesim`) answers in Marlin's, Marlin 1.x/Prusa's, OctoPrint's
virtual printer's and ADVANCED_OK's words; the faults are only recoverable ones, so every run
must expose every layer exactly once, in order, within 2 % of its planned time, and finish.
"""

from __future__ import annotations

import random

import pytest
from hypothesis import given
from hypothesis import strategies as st

from dlpprep.printer.gcode import parse_gcode
from dlpprep.printer.job import PrintRunner, dwell_chunks
from dlpprep.printer.protocol import MarlinLink, dwell_s
from dlpprep.sim.linesim import DIALECTS, FaultModel, VirtualPrinter
from dlpprep.sim.synthetic import job_gcode

JOB = parse_gcode(job_gcode(50, exposure_s=5.0, burn_in_layers=1, burn_in_s=10.0, wait_s=0.5))


def print_once(printer: VirtualPrinter, job=JOB, window: int = 1) -> MarlinLink:
    link = MarlinLink(
        printer, window=window, timeout_s=1.0, resend_grace_s=0.05, clock=printer.clock
    )
    link.stop_poll_s = 0.5  # nothing asks to stop here; fewer idle polls of the virtual clock
    faults, printer.faults = printer.faults, FaultModel()  # the handshake on a clean line
    link.reset_line_numbers()
    link.operational = True
    style = "resend+ok" if DIALECTS[printer.dialect]["resend_ok"] else "resend"
    assert link.detect_dialect() == style and link.line_checks
    printer.faults = faults
    PrintRunner(link, job).run()
    return link


def check(printer: VirtualPrinter, job=JOB) -> None:
    images = [e.image for e in printer.exposures]
    assert images == [layer.image for layer in job.layers]  # each exactly once, in order
    for e, layer in zip(printer.exposures, job.layers, strict=True):
        assert abs(e.duration - layer.exposure_s) <= 0.02 * layer.exposure_s, (layer, e)
    assert printer.light_since is None


@pytest.mark.parametrize("seed", range(0, 1000, 100))
def test_fuzz_block(seed):
    """1000 seeded runs in 10 blocks: random fault mixes over every dialect."""
    seen = {"resend_requests": 0, "timeouts": 0, "errors": 0, "busy": 0, "ignored_resends": 0}
    worst = 0.0
    for s in range(seed, seed + 100):
        rng = random.Random(s)
        p = VirtualPrinter(
            dialect=rng.choice(sorted(DIALECTS)), faults=FaultModel.random(rng), seed=s
        )
        try:
            link = print_once(p)
            check(p)
        except Exception as e:  # name the seed: the run is reproducible from it
            raise AssertionError(f"seed {s} ({p.dialect}, {p.faults}): {e}") from e
        for k in seen:
            seen[k] += getattr(link.stats, k)
        worst = max(worst, *(abs(e.duration / 5.0 - 1) for e in p.exposures[1:]))
    assert all(seen.values()), seen  # the faults did strike, of every kind the link counts
    print(f"seeds {seed}..{seed + 99}: {seen}, worst exposure error {worst:.2%}")


@pytest.mark.parametrize("window", [2, 4])
def test_fuzz_with_lines_in_flight(window):
    """serial.max_in_flight > 1: 100 more seeded runs each, the same promises."""
    for s in range(5000, 5100):
        rng = random.Random(s)
        p = VirtualPrinter(
            dialect=rng.choice(sorted(DIALECTS)), faults=FaultModel.random(rng), seed=s
        )
        try:
            print_once(p, window=window)
            check(p)
        except Exception as e:
            raise AssertionError(f"seed {s} window {window} ({p.dialect}, {p.faults}): {e}") from e


def test_issue_transcript_missing_line_number_at_light_off_then_timeouts():
    """OctoPrint's virtual printer: 'No Line Number with checksum' (no ok, no resend) on the
    light-off line of layer 1, then lost oks; the old host took the duplicate's verdict
    ('expected line 23 got 22' + 'Resend: 23') as fatal. Now the print completes."""

    class Transcript(VirtualPrinter):
        def _arrive(self, raw, t):
            cmd = raw.split(" ", 1)[-1]
            self._lit = self._lit or cmd.startswith("M106 S255*")
            if self._once and self._lit and cmd.startswith("M106 S0*"):  # layer 1's light-off
                self._once = False
                raw = cmd  # its N is lost: 'No Line Number with checksum', no ok, no resend
                self._lose_oks = 2
            super()._arrive(raw, t)

        def _say(self, t, *lines):
            self.said = getattr(self, "said", []) + list(lines)
            for line in lines:
                if line == "ok" and self._lose_oks and not self._once:
                    self._lose_oks -= 1  # the next oks vanish: the host times out twice
                    continue
                super()._say(t, line)

    p = Transcript(dialect="octoprint-virtual")
    p._once, p._lit, p._lose_oks = True, False, 0
    job = parse_gcode(job_gcode(6, exposure_s=2.0, burn_in_layers=1, burn_in_s=4.0))
    link = print_once(p, job)
    check(p, job)
    assert not p._once and p._lose_oks == 0  # the error and both lost oks happened
    assert any(w.startswith("Error: No Line Number with checksum") for w in p.said)
    assert link.stats.errors >= 1 and link.stats.timeouts >= 2
    assert [c for c in p.executed if c.startswith("M106 S0")].count("M106 S0") >= 6


@pytest.mark.parametrize("dialect", sorted(DIALECTS))
def test_each_dialect_clean_and_noisy(dialect):
    p = VirtualPrinter(dialect=dialect, faults=FaultModel(garble=0.05, lost_ok=0.02), seed=7)
    link = print_once(p)
    check(p)
    assert link.stats.resend_requests > 0 and link.stats.timeouts > 0


@given(st.integers(0, 600_000))
def test_dwell_chunks_keep_the_total(ms):
    pieces = dwell_chunks(f"G4 P{ms}")
    total = round(sum(dwell_s(p) for p in pieces) * 1000)
    assert total == ms and all(dwell_s(p) <= 0.5 for p in pieces)


def test_light_on_with_other_commands_is_printer_timed_in_pieces():
    job = parse_gcode(job_gcode(2, exposure_s=1.0, burn_in_layers=0))
    for layer in job.layers:  # an image change while the light is on: not a plain exposure
        i = layer.commands.index("M106 S255")
        layer.commands[i + 1 : i + 2] = ["G4 P1200", f'M6054 "{layer.image}"', "G4 P300"]
    p = VirtualPrinter()
    print_once(p, job)
    assert p.executed.count("G4 P500") == 4 and p.executed.count("G4 P200") == 2
    for e in p.exposures:  # printer-timed: the waits plus a line time per piece
        assert 1.5 <= e.duration < 1.5 * 1.02
