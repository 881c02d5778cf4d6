"""``dlpprep upload``, ``print`` and ``mock-printer`` as a user types them (subprocesses)."""

from __future__ import annotations

import signal
import struct
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from dlpprep.export.reading import MAX_GCODE_LINES
from dlpprep.sim.mock import MockPrinter
from dlpprep.sim.synthetic import write_archive
from tests.conftest import flip_member_bytes, rezip

DLPPREP = [sys.executable, "-m", "dlpprep"]


def run(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([*DLPPREP, *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def job(tmp_path_factory) -> Path:
    # exposures are timed by the host in real time: short ones keep the tests fast
    return write_archive(
        tmp_path_factory.mktemp("cli") / "job60.zip", 60, exposure_s=0.02, burn_in_s=0.04
    )


def test_upload_then_print(job, tmp_path):
    with MockPrinter(tmp_path, "flip=5k,resend=30,seed=9", time_scale=1e5) as m:
        up = run("upload", str(job), "--port", m.port)
        assert up.returncode == 0, up.stderr
        assert "confirmed by the printer's listing" in up.stdout and "retries" in up.stdout
        assert m.files() == {job.name: job.stat().st_size}
        pr = run("print", str(job), "--port", m.port, "--timeout", "0.5")
        assert pr.returncode == 0, pr.stderr
        assert "printed 60 layers" in pr.stdout and "resend requests" in pr.stdout
        assert "warning" not in pr.stderr  # the archive is in storage
        assert [e.image for e in m.exposures] == [f"{k}.png" for k in range(1, 61)]
        assert not m.light_on


def test_print_warns_when_storage_cannot_be_listed(job, tmp_path):
    with MockPrinter(tmp_path, time_scale=1e5, list_files=False) as m:
        pr = run("print", str(job), "--port", m.port, "--resume-from-layer", "55")
        assert pr.returncode == 0, pr.stderr
        assert "warning: the printer cannot list its storage" in pr.stderr
        assert "printed 6 layers (55..60 of 60)" in pr.stdout


def test_pulled_cable_mid_print_exits_1_with_one_line(job, tmp_path):
    with MockPrinter(tmp_path, "disconnect-lines=200", time_scale=1e5) as m:
        pr = run("print", str(job), "--port", m.port, "--allow-missing-images")
        assert pr.returncode == 1
        last = pr.stderr.strip().splitlines()[-1]
        assert last.startswith("error: print stopped during layer")
        assert "connection to the printer lost" in last and "--resume-from-layer" in last
        assert m.wait_disconnected() and not m.light_on


def test_pulled_cable_mid_upload_exits_1(tmp_path):
    big = write_archive(tmp_path / "big.zip", 5, pad_to=600_000)
    store = tmp_path / "store"
    with MockPrinter(store, "disconnect-bytes=300k") as m:
        up = run("upload", str(big), "--port", m.port)
        assert up.returncode == 1
        assert "error: upload of big.zip failed" in up.stderr
        assert m.wait_disconnected()
        assert m.files() == {}


def test_killed_host_mid_print_leaves_light_off(short_job, tmp_path):
    with MockPrinter(tmp_path, time_scale=1.0) as m:
        p = subprocess.Popen(
            [*DLPPREP, "print", str(short_job), "--port", m.port, "--allow-missing-images"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            for _ in range(3000):
                if m.light_on:
                    break
                p.poll()
                assert p.returncode is None
                time.sleep(0.01)
            assert m.light_on
            p.kill()  # no chance to clean up: the printer must notice the port closing
            p.wait(10)
        finally:
            if p.poll() is None:
                p.kill()
        assert m.wait_disconnected()
        assert not m.light_on
        assert m.events[-1].kind == "host_lost"


def test_bad_inputs_exit_2(tmp_path):
    r = run("upload", str(tmp_path / "missing.zip"), "--port", "loop://")
    assert r.returncode == 2 and "error: archive not found" in r.stderr
    r = run("mock-printer", "--faults", "flop=3")
    assert r.returncode == 2 and "unknown fault item 'flop=3'" in r.stderr
    r = run("print", str(tmp_path / "x.zip"), "--port", "/dev/does-not-exist")
    assert r.returncode == 2


def _damaged_gcode(src: Path, dst: Path) -> Path:
    """src with run.gcode deflated and bytes inside its stream flipped (it no longer decodes)."""
    rezip(src, dst, lambda _name, data: data, deflate={"run.gcode"})
    return flip_member_bytes(dst, dst, "run.gcode", list(range(8, 24)))


def _declared_size(src: Path, dst: Path, member: str, size: int) -> Path:
    """src with ``member``'s uncompressed size in the central directory set to ``size`` (what a
    zip bomb's header says), its data untouched."""
    data = bytearray(src.read_bytes())
    pos = data.find(b"PK\x01\x02")  # the central directory's entries, in turn
    while pos != -1:
        n = struct.unpack("<H", data[pos + 28 : pos + 30])[0]
        if data[pos + 46 : pos + 46 + n].decode() == member:
            data[pos + 24 : pos + 28] = struct.pack("<I", size)
            break
        pos = data.find(b"PK\x01\x02", pos + 46 + n)
    assert pos != -1
    dst.write_bytes(bytes(data))
    return dst


def test_print_refuses_damaged_or_oversized_gcode_before_opening_the_port(job, tmp_path):
    """A run.gcode whose stream is damaged, or whose header declares more than the readers'
    text limit (a zip bomb's), is one error line, exit 2, before any port is opened (the port
    does not exist: reaching it would be exit 1)."""
    bad = _damaged_gcode(job, tmp_path / "damaged.zip")
    r = run("print", str(bad), "--port", "/dev/does-not-exist")
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert r.stderr.startswith("error: damaged.zip: member run.gcode is damaged"), r.stderr
    big = _declared_size(job, tmp_path / "bomb.zip", "run.gcode", 3 << 30)
    t = time.perf_counter()
    r = run("print", str(big), "--port", "/dev/does-not-exist")
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip() == (
        "error: bomb.zip: run.gcode declares 3,221,225,472 bytes, above the limit of 268,435,456"
    )
    assert time.perf_counter() - t < 30  # refused from the header, not after inflating it


def _many_lines(src: Path, dst: Path) -> Path:
    """src with MAX_GCODE_LINES more lines of "G1" at the end of its run.gcode, deflated."""
    more = b"G1\n" * MAX_GCODE_LINES
    return rezip(src, dst, lambda n, data: data + more if n == "run.gcode" else data, {"run.gcode"})


def test_print_and_inspect_refuse_a_run_gcode_of_too_many_lines_before_parsing_it(job, tmp_path):
    """A run.gcode within the byte limit but of millions of short lines (12 MB of "G1", a zip
    of a few hundred KB: parsed, each line would be a string of its own) is one error line
    naming its line count, exit 2, before the port is opened and before it is parsed."""
    bad = _many_lines(job, tmp_path / "lines.zip")
    n = len(zipfile.ZipFile(bad).read("run.gcode").splitlines())
    want = f"error: lines.zip: run.gcode has {n:,} lines, above the limit of {MAX_GCODE_LINES:,}"
    for args in (("print", str(bad), "--port", "/dev/does-not-exist"), ("inspect", str(bad))):
        r = run(*args)
        assert r.returncode == 2, r.stderr
        assert r.stderr.startswith(want), r.stderr
        assert "re-export it from its slicer" in r.stderr and "Traceback" not in r.stderr


def test_stored_job_the_printer_cannot_read_is_its_error_line(job, tmp_path):
    """A stored archive whose run.gcode does not decode: the (mock) printer answers M24 with an
    error line, which ``print --from-storage`` reports as its one error line (exit 1); the
    light stays off. So is one of more lines than the readers' limit."""
    _damaged_gcode(job, tmp_path / job.name)
    _many_lines(job, tmp_path / "lines.zip")
    with MockPrinter(tmp_path, time_scale=1e5) as m:
        for name, why in (
            (job.name, f"{job.name}: member run.gcode is damaged"),
            ("lines.zip", "run.gcode has 4,"),
        ):
            pr = run("print", str(job), "--port", m.port, "--from-storage", name, "--timeout", "2")
            assert pr.returncode == 1, pr.stderr
            last = pr.stderr.strip().splitlines()[-1]
            want = f"error: printer reported an error: Error:cannot run {name}: "
            assert last.startswith(want + why), pr.stderr
            assert m.exposures == [] and not m.light_on


def test_unopenable_port_exits_1(job):
    r = run("upload", str(job), "--port", "/dev/does-not-exist")
    assert r.returncode == 1 and "cannot open printer port" in r.stderr


def test_mock_printer_command_prints_its_port(tmp_path):
    p = subprocess.Popen(
        [*DLPPREP, "mock-printer", "--storage", str(tmp_path), "--log", str(tmp_path / "log.json")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        port = p.stdout.readline().strip()
        assert port.startswith("/dev/")
        from dlpprep.printer.session import connect
        from dlpprep.profiles import load_printer

        s = connect(port, load_printer("generic-dlp-1080p").serial)
        assert s.firmware["FIRMWARE_NAME"].startswith("dlpprep-mock")
        s.link.command("M106 S255")
        s.link.command("M106 S0")
        s.close()
    finally:
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=10)
    assert p.returncode == 0, err
    assert "1 exposures" in err and (tmp_path / "log.json").exists()


def test_bad_fault_seed_exits_2_with_one_line():
    r = run("mock-printer", "--faults", "seed=abc")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip() == "error: --faults seed: 'abc' is not an integer (e.g. seed=7)"


def test_print_refuses_an_archive_missing_from_storage(job, tmp_path):
    with MockPrinter(tmp_path, time_scale=1e5) as m:
        pr = run("print", str(job), "--port", m.port)
        assert pr.returncode == 2, pr.stderr
        msg = pr.stderr.strip()
        assert "\n" not in msg and "job60.zip is not in the printer's storage" in msg
        assert f"dlpprep upload {job} --port {m.port}" in msg and "--allow-missing-images" in msg
        assert m.exposures == []  # nothing was printed
        pr = run("print", str(job), "--port", m.port, "--allow-missing-images", "--timeout", "1")
        assert pr.returncode == 0, pr.stderr
        assert "warning: job60.zip is not in the printer's storage" in pr.stderr


def test_resume_layer_is_checked_before_connecting(job):
    # the port does not exist: exit 2 naming the option proves nothing was opened
    r = run("print", str(job), "--port", "/dev/does-not-exist", "--resume-from-layer", "250")
    assert r.returncode == 2
    assert r.stderr.strip() == (
        "error: --resume-from-layer: layer 250 does not exist (the archive has layers 1..60, "
        "images 1.png..60.png) (use a layer from 1 to 60)"
    )


@pytest.fixture(scope="module")
def short_job(tmp_path_factory) -> Path:
    """Two layers of 4 s light, fast moves: a print that really takes its time on the mock."""
    return write_archive(
        tmp_path_factory.mktemp("stop") / "stop4s.zip",
        2,
        exposure_s=4.0,
        burn_in_layers=0,
        lift_mm=1.0,
        lift_speed=600.0,
        retract_speed=600.0,
        wait_s=0.2,
    )


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_signal_during_exposure_turns_light_off_within_1_5_s(short_job, tmp_path, sig):
    """1 s into a 4 s exposure on a printer whose G4 really waits: light off at the printer."""
    with MockPrinter(tmp_path, time_scale=1.0) as m:
        p = subprocess.Popen(
            [*DLPPREP, "print", str(short_job), "--port", m.port, "--allow-missing-images"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            deadline = time.monotonic() + 30
            while not m.light_on and time.monotonic() < deadline and p.poll() is None:
                time.sleep(0.005)
            assert m.light_on, p.stderr.read() if p.poll() is not None else "no exposure"
            time.sleep(1.0)
            t_signal = m.clock.now()  # printer time (real seconds at scale 1)
            p.send_signal(sig)
            out, err = p.communicate(timeout=20)
        finally:
            if p.poll() is None:
                p.kill()
        off = [e for e in m.events if e.kind == "light_off"]
        assert len(off) == 1 and not m.light_on
        latency = off[0].t - t_signal
        assert 0 <= latency < 1.5, latency
        assert p.returncode == 128 + sig, err
        lines = err.strip().splitlines()
        name = signal.Signals(sig).name
        assert lines[-1] == (
            f"error: print stopped by {name} during layer 1/2: light turned off and platform "
            "lifted to Z5.050; continue with --resume-from-layer 1"
        )
        assert m.z_moves()[-1] == pytest.approx(5.05)  # layer z + the profile's 5 mm lift
        print(f"{name}: light off {latency:.3f} s after the signal")


def test_sigterm_during_upload_cancels_with_one_line(tmp_path):
    big = write_archive(tmp_path / "big.zip", 5, pad_to=3_000_000)
    with MockPrinter(tmp_path / "store") as m:
        p = subprocess.Popen(
            [*DLPPREP, "upload", str(big), "--port", m.port],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            deadline = time.monotonic() + 30
            while m.stats["bytes_in"] < 200_000 and time.monotonic() < deadline:
                time.sleep(0.01)
            assert m.stats["bytes_in"] >= 200_000, "the upload did not start"
            p.send_signal(signal.SIGTERM)
            _, err = p.communicate(timeout=20)
        finally:
            if p.poll() is None:
                p.kill()
        assert p.returncode == 128 + signal.SIGTERM, err
        assert err.strip().splitlines()[-1] == (
            "error: upload stopped by SIGTERM; the printer keeps no partial file "
            "(run the upload again)"
        )
        deadline = time.monotonic() + 5
        while m.stats["aborted_uploads"] == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert m.files() == {} and m.stats["aborted_uploads"] == 1
