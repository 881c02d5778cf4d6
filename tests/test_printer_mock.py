"""Upload and print against the mock printer on a real pty, with faults injected."""

from __future__ import annotations

import hashlib
import threading
import time
from pathlib import Path

import pytest

from dlpprep.errors import PrinterError
from dlpprep.printer.gcode import read_archive
from dlpprep.printer.job import PrintRunner, PrintStopped, run_stored
from dlpprep.printer.session import connect
from dlpprep.printer.upload import upload
from dlpprep.profiles import load_printer
from dlpprep.sim.mock import MockPrinter
from dlpprep.sim.synthetic import write_archive

FAST = {"serial": {"timeout_s": 0.3}}


@pytest.fixture(scope="module")
def archives(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("archives")
    return {
        # host-timed exposures take real time even on the fast mock: keep them short
        "job200": write_archive(d / "job200.zip", 200, exposure_s=0.02, burn_in_s=0.04),
        "big": write_archive(d / "big.zip", 10, pad_to=5 * 1024 * 1024),
    }


def serial_cfg():
    return load_printer("generic-dlp-1080p", FAST).serial


def sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_5mb_upload_through_flipped_bits_and_dropped_bytes(archives, tmp_path):
    src = archives["big"]
    with MockPrinter(tmp_path, "flip=10k,drop=50k,seed=11", block_timeout_s=0.02) as m:
        s = connect(m.port, serial_cfg())
        try:
            res = upload(s.transport, src, link=s.link)
        finally:
            s.close()
        assert m.files() == {src.name: src.stat().st_size}
        assert sha(tmp_path / src.name) == sha(src)
        # every injected fault cost (at least) one retransmission, and the summary says so
        faults = m.stats["flipped_bits"] + m.stats["dropped_bytes"]
        assert m.stats["dropped_bytes"] >= 50 and m.stats["flipped_bits"] >= 250
        assert res.ymodem.retries >= faults * 0.9
        assert res.confirmed and f"{res.ymodem.retries} retries" in res.summary()
        print(res.summary(), m.stats)


def check_layers(m: MockPrinter, job, first: int = 1) -> None:
    layers = job.layers[first - 1 :]
    ex = m.exposures
    assert [e.image for e in ex] == [layer.image for layer in layers]  # each exactly once
    for e, layer in zip(ex, layers, strict=True):
        assert e.z == pytest.approx(layer.z, abs=1e-6)
        # host-timed: light-on to light-off as the printer saw them, within 2 % plus the
        # slack of one lost light line (30 ms) and a pty round trip on a loaded machine;
        # test_exposure_accuracy_at_real_speed checks 2 % alone
        assert abs(e.duration - layer.exposure_s) < layer.exposure_s * 0.02 + 0.045
    assert not m.light_on
    assert not any(ev.data.get("light") for ev in m.events if ev.kind == "z")  # no move lit


@pytest.mark.parametrize("style", ["no-ok", "ok"])
def test_200_layers_with_spurious_resends_and_busy(archives, tmp_path, style):
    job = read_archive(archives["job200"])
    # busy periods (real seconds) longer than the 0.6 s timeout: only busy: keeps them alive.
    # The mock says busy: every 0.2 s of one (a fifth of it), so a host stalled for up to
    # 0.4 s still sees one in time (a 0.3 s timeout with 0.1 s between left 0.2 s: one run
    # in a loaded fresh venv timed out once)
    faults = "resend=40,busy=400:1.0,seed=3"
    cfg = load_printer("generic-dlp-1080p", {"serial": {"timeout_s": 0.6}}).serial
    with MockPrinter(tmp_path, faults, time_scale=1e5, resend_style=style) as m:
        s = connect(m.port, cfg)
        try:
            res = PrintRunner(s.link, job).run()
        finally:
            s.close()
        assert res.completed and res.layers_done == 200
        assert m.stats["spurious_resends"] >= 30 and m.stats["busy_periods"] >= 2
        assert s.link.stats.timeouts == 0  # busy: extended the timeout every time
        assert m.stats["lines"] > s.link.stats.sent - 5
        check_layers(m, job)
        assert m.error is None


def test_lost_oks_and_delays_are_recovered(archives, tmp_path):
    job = read_archive(archives["job200"])
    job.layers = job.layers[:15]
    # noack costs one host timeout each; keep exposures short in real time with a fast clock
    with MockPrinter(tmp_path, "noack=25,delay=30:0.1,seed=5", time_scale=1e5) as m:
        s = connect(
            m.port, load_printer("generic-dlp-1080p", {"serial": {"timeout_s": 0.2}}).serial
        )
        try:
            PrintRunner(s.link, job).run()
        finally:
            s.close()
        assert m.stats["dropped_oks"] >= 3
        # one probe answers for every line in doubt; lost oks inside an exposure cost nothing
        # there (the next 0.4 s piece is already queued), so at most one timeout per lost ok
        assert 1 <= s.link.stats.timeouts <= m.stats["dropped_oks"]
        check_layers(m, job)


def test_pulled_cable_mid_upload(archives, tmp_path):
    src = archives["big"]
    with MockPrinter(tmp_path, "disconnect-bytes=2M") as m:
        s = connect(m.port, serial_cfg())
        with pytest.raises(PrinterError, match="connection to the printer lost") as e:
            upload(s.transport, src, link=s.link)
        s.close()
        assert "upload of big.zip failed after" in str(e.value)
        assert m.wait_disconnected()
        assert m.files() == {}  # no file that looks complete, and no partial file either
        assert not list(tmp_path.iterdir())
        assert any(ev.kind == "upload_aborted" for ev in m.events)


def test_pulled_cable_mid_print_turns_light_off(archives, tmp_path):
    job = read_archive(archives["job200"])
    with MockPrinter(tmp_path, "disconnect-lines=600", time_scale=1e5) as m:
        s = connect(m.port, serial_cfg())
        runner = PrintRunner(s.link, job)
        with pytest.raises(PrinterError, match="connection to the printer lost") as e:
            runner.run()
        s.close()
        assert "could not turn the light off" in str(e.value)  # the host says so honestly
        assert m.wait_disconnected()
        assert not m.light_on
        # 7 lines a layer (6 + the M400 that ends it) after the start: cable near layer 85
        assert 60 < runner.layers_done < 100


def test_host_loss_with_light_on_switches_it_off(archives, tmp_path):
    """The host vanishes during an exposure: the printer itself turns the light off."""
    with MockPrinter(tmp_path, time_scale=1.0) as m:
        s = connect(m.port, serial_cfg())
        s.link.command("M106 S255")
        s.link.send("G4 P60000")  # a minute's exposure, then the cable goes
        s.close()
        assert m.wait_disconnected()
        assert not m.light_on
        assert m.exposures[-1].duration < 5


def test_error_mid_print_turns_light_off_and_lifts(archives, tmp_path):
    job = read_archive(archives["job200"])
    with MockPrinter(tmp_path, time_scale=1e5) as m:
        s = connect(m.port, serial_cfg())
        orig = m._execute

        def failing(cmd):
            if cmd == "M106 S255" and len(m.exposures) == 3:
                m._light(True)
                return ["Error:Projector lamp failure"]  # an error that is not about lines
            return orig(cmd)

        m._execute = failing
        runner = PrintRunner(s.link, job, lift_mm=5.0)
        with pytest.raises(PrinterError, match="lamp failure") as e:
            runner.run()
        s.close()
        assert "light turned off and platform lifted" in str(e.value)
        assert not m.light_on
        assert m.z == pytest.approx(job.layers[3].z + 5.0)


def test_resume_from_layer(archives, tmp_path):
    job = read_archive(archives["job200"])
    job.layers = job.layers[:30]
    with MockPrinter(tmp_path, time_scale=1e5) as m:
        s = connect(m.port, serial_cfg())
        PrintRunner(s.link, job).run(resume_from_layer=21)
        s.close()
        check_layers(m, job, first=21)
        assert not any(e.data.get("home") for e in m.events)  # no homing into the part


def test_stored_job_runs_and_is_followed(archives, tmp_path):
    src = archives["job200"]
    with MockPrinter(tmp_path, time_scale=1e5) as m:
        s = connect(m.port, serial_cfg())
        upload(s.transport, src, link=s.link)
        seen = []
        res = run_stored(s.link, src.name, poll_s=0.05, on_progress=lambda a, b: seen.append(a))
        s.close()
        assert res.completed and seen
        assert len(m.exposures) == 200 and not m.light_on


@pytest.mark.parametrize("faults", ["", "resend=3,seed=4"])
def test_exposure_accuracy_at_real_speed(tmp_path, faults):
    """A printer whose G4 and moves take real time: each exposure within 2 % at its end."""
    arc = write_archive(
        tmp_path / "acc.zip", 2, exposure_s=2.0, burn_in_layers=0, lift_mm=0.5,
        lift_speed=600.0, retract_speed=600.0, wait_s=0.1,
    )  # fmt: skip
    job = read_archive(arc)
    with MockPrinter(tmp_path / "store", faults, time_scale=1.0) as m:
        s = connect(m.port, serial_cfg())
        try:
            PrintRunner(s.link, job).run()
        finally:
            s.close()
        assert [e.image for e in m.exposures] == ["1.png", "2.png"]
        for e in m.exposures:
            assert abs(e.duration - 2.0) < 0.04, e  # 2 % of 2 s, measured by the printer
        if faults:
            assert m.stats["spurious_resends"] >= 3


def test_stop_during_printer_timed_light_waits_out_one_piece_at_most(tmp_path):
    """Light on with an image change inside: the printer times it, its G4 really waiting."""
    arc = write_archive(
        tmp_path / "pt.zip", 1, exposure_s=4.0, burn_in_layers=0, lift_mm=0.5,
        lift_speed=600.0, retract_speed=600.0, wait_s=0.1,
    )  # fmt: skip
    job = read_archive(arc)
    layer = job.layers[0]
    i = layer.commands.index("M106 S255")
    layer.commands[i + 1 : i + 2] = ["G4 P2000", 'M6054 "1.png"', "G4 P2000"]
    with MockPrinter(tmp_path / "store", time_scale=1.0) as m:
        s = connect(m.port, serial_cfg())
        runner = PrintRunner(s.link, job)
        asked: list[float] = []

        def stop_later() -> None:
            while not m.light_on:
                time.sleep(0.005)
            time.sleep(1.0)
            asked.append(m.clock.now())
            runner.request_stop("SIGTERM")

        t = threading.Thread(target=stop_later, daemon=True)
        t.start()
        try:
            with pytest.raises(PrintStopped, match="stopped by SIGTERM during layer 1/1"):
                runner.run()
        finally:
            s.close()
        off = [e for e in m.events if e.kind == "light_off"]
        latency = off[0].t - asked[0]
        assert 0 <= latency <= 0.5 + 0.1, latency  # the 0.5 s piece under way, plus a line


def test_a_reply_line_without_end_is_cut_and_its_rest_dropped_on_a_real_pty():
    """A printer (or a wrong baud rate) sending 1 MB with no line end, then ``ok``: the host
    reads it as one line of its first MAX_LINE_BYTES and drops the rest as it arrives (no
    piece of it read as a line of its own, the buffer not growing with the stream); the
    ``ok`` after it is read whole."""
    import os
    import tty

    import serial

    from dlpprep.printer.transport import MAX_LINE_BYTES, SerialTransport

    master, slave = os.openpty()
    tty.setraw(slave)
    noise = bytes(range(32, 127)) * (1_000_000 // 95)

    def printer() -> None:
        view = memoryview(noise + b"\r\nok\n")
        while view:
            view = view[os.write(master, view[:4096]) :]

    writer = threading.Thread(target=printer, daemon=True)
    t = SerialTransport(serial.serial_for_url(os.ttyname(slave), timeout=0.02))
    try:
        writer.start()
        lines, most = [], 0
        while not lines or lines[-1] != "ok":
            line = t.readline(5.0)
            assert line is not None, f"no line after {len(lines)} pieces"
            lines.append(line)
            most = max(most, len(t._buf))
        writer.join(5.0)
    finally:
        t.close()
        os.close(master)
        os.close(slave)
    assert lines == [noise[:MAX_LINE_BYTES].decode(), "ok"]
    assert most < 2 * MAX_LINE_BYTES + 65536  # bounded by a line and one read, not the stream
