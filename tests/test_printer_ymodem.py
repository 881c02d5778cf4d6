"""YMODEM: CRC and framing, sender against our receiver over a lossy pipe, and against lrzsz."""

from __future__ import annotations

import hashlib
import io
import os
import random
import shutil
import subprocess
import threading
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dlpprep.printer.transport import open_port
from dlpprep.printer.ymodem import (
    ACK,
    YmodemError,
    YmodemReceiver,
    YmodemSender,
    crc16,
    header_payload,
    make_block,
    parse_header,
    send_file,
)


def test_crc16_xmodem_check_value():
    assert crc16(b"123456789") == 0x31C3
    assert crc16(b"") == 0


@given(st.binary(min_size=1, max_size=1024), st.integers(1, 255))
def test_block_layout(payload, seq):
    b = make_block(seq, payload)
    size = 128 if len(payload) <= 128 else 1024
    assert len(b) == 3 + size + 2
    assert b[1] == seq and b[2] == 255 - seq
    data = b[3:-2]
    assert data[: len(payload)] == payload and crc16(data) == int.from_bytes(b[-2:], "big")


@given(
    st.text(alphabet="abcdefghijklmnopqrstuvwxyz0123456789._-", min_size=1, max_size=60),
    st.integers(0, 2**40),
)
def test_header_roundtrip(name, size):
    assert parse_header(header_payload(name, size) + b"\0" * 10) == (name, size)


class Pipe:
    """Two in-memory byte streams; the printer's direction can drop and flip bytes."""

    def __init__(self, rng: random.Random | None = None, flip: float = 0.0, drop: float = 0.0):
        self.bufs = [bytearray(), bytearray()]
        self.cv = threading.Condition()
        self.rng, self.flip, self.drop = rng, flip, drop

    def end(self, i: int):
        pipe = self

        class End:
            def write(self, data: bytes) -> None:
                data = bytearray(data)
                if i == 0 and pipe.rng:  # host -> printer is the noisy direction
                    out = bytearray()
                    for b in data:
                        r = pipe.rng.random()
                        if r < pipe.drop:
                            continue
                        if r < pipe.drop + pipe.flip:
                            b ^= 1 << pipe.rng.randrange(8)
                        out.append(b)
                    data = out
                with pipe.cv:
                    pipe.bufs[1 - i] += data
                    pipe.cv.notify_all()

            def read(self, n: int, timeout: float) -> bytes:
                deadline = time.monotonic() + timeout
                with pipe.cv:
                    buf = pipe.bufs[i]
                    while len(buf) < n and (left := deadline - time.monotonic()) > 0:
                        pipe.cv.wait(left)
                    out = bytes(buf[:n])
                    del buf[:n]
                    return out

        return End()


def run_pair(data: bytes, pipe: Pipe, **rx_kw):
    host, printer = pipe.end(0), pipe.end(1)
    result: dict = {}

    def rx():
        try:
            result["files"] = YmodemReceiver(printer, **rx_kw).receive()
        except YmodemError as e:
            result["error"] = e

    t = threading.Thread(target=rx)
    t.start()
    stats = YmodemSender(host, ack_timeout_s=2.0).send("job.zip", io.BytesIO(data), len(data))
    t.join(10)
    return stats, result


@settings(max_examples=20, deadline=None)
@given(st.binary(min_size=0, max_size=5000))
def test_clean_transfer_is_exact(data):
    stats, result = run_pair(data, Pipe())
    (f,) = result["files"]
    assert (f.name, f.size, f.data) == ("job.zip", len(data), data)
    assert stats.retries == 0


@settings(max_examples=4, deadline=None)
@given(st.integers(0, 2**32))
def test_noisy_transfer_is_exact_and_counts_retries(seed):
    data = random.Random(seed).randbytes(20_000)
    pipe = Pipe(random.Random(seed), flip=1 / 3000, drop=1 / 6000)
    stats, result = run_pair(data, pipe, block_timeout_s=0.02)
    (f,) = result["files"]
    assert f.data == data
    assert stats.retries == stats.naks + stats.timeouts


def test_receiver_cancel_is_reported():
    class Cancelling:
        reads = 0

        def write(self, data):
            pass

        def read(self, n, timeout):
            self.reads += 1
            return b"C" if self.reads == 1 else b"\x18"

    with pytest.raises(YmodemError, match="cancelled"):
        YmodemSender(Cancelling(), ack_timeout_s=0.1).send("a", io.BytesIO(b"x"), 1)


def test_dropped_ack_does_not_duplicate_a_block():
    data = os.urandom(5000)
    pipe = Pipe()
    host, printer = pipe.end(0), pipe.end(1)
    acks = {"n": 0}
    orig_write = printer.write

    def lossy_write(b: bytes) -> None:
        if b == bytes([ACK]):
            acks["n"] += 1
            if acks["n"] == 2:  # the first data block's ACK is lost: the sender repeats it
                return
        orig_write(b)

    printer.write = lossy_write
    out = {}
    t = threading.Thread(target=lambda: out.setdefault("f", YmodemReceiver(printer).receive()))
    t.start()
    stats = YmodemSender(host, ack_timeout_s=0.3).send("a.bin", io.BytesIO(data), len(data))
    t.join(10)
    assert out["f"][0].data == data
    assert stats.timeouts == 1


RB = shutil.which("rb")
SOCAT = shutil.which("socat")


@pytest.mark.skipif(
    not (RB and SOCAT), reason="needs lrzsz 'rb' and socat (apt-get install lrzsz socat)"
)
def test_5mb_upload_to_lrzsz_rb_is_byte_identical(tmp_path: Path):
    src = tmp_path / "job5m.zip"
    src.write_bytes(random.Random(5).randbytes(5 * 1024 * 1024))
    rx = tmp_path / "rx"
    rx.mkdir()
    link = tmp_path / "rbpty"
    # rb wants a relative output path (its cwd); a plain pty pair loses the last ACK, socat not
    proc = subprocess.Popen(
        ["socat", f"pty,raw,echo=0,link={link}", "EXEC:rb --ymodem -y -q --delay-startup 1"],
        cwd=rx,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 10
        while not link.exists():
            assert time.monotonic() < deadline, "socat did not create the pty"
            time.sleep(0.01)
        t0 = time.monotonic()
        with open_port(str(link)) as port:
            stats = send_file(port, src)
        elapsed = time.monotonic() - t0
        assert proc.wait(10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    got = (rx / src.name).read_bytes()
    assert hashlib.sha256(got).hexdigest() == hashlib.sha256(src.read_bytes()).hexdigest()
    assert stats.bytes == src.stat().st_size
    print(f"5 MiB to rb: {elapsed:.1f} s, {stats.blocks} blocks, {stats.retries} retries")
