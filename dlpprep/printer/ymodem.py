"""YMODEM batch transfer (1 KiB blocks, CRC-16): the sender dlpprep uses, the receiver of the mock.

Written here because no maintained PyPI package does YMODEM against a real peer (``xmodem`` has
XMODEM-1K but no batch header). The framing is Chuck Forsberg's YMODEM as lrzsz implements it:
block 0 carries ``name NUL size mtime mode`` (decimal size, octal mtime/mode), data blocks are
``STX seq ~seq 1024 bytes CRC16`` (``SOH`` for a 128-byte tail), the file ends with ``EOT`` that is
NAKed once then ACKed, and an empty block 0 ends the batch. CRC is CRC-16/XMODEM (poly 0x1021,
init 0), i.e. :func:`binascii.crc_hqx` with 0.
"""

from __future__ import annotations

import binascii
import io
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Protocol

log = logging.getLogger("dlpprep.printer")

SOH, STX, EOT, ACK, NAK, CAN, CRC_C, SUB = 0x01, 0x02, 0x04, 0x06, 0x15, 0x18, 0x43, 0x1A


class ByteChannel(Protocol):
    """Raw bytes both ways: ``read`` returns early (possibly empty) only on timeout."""

    def write(self, data: bytes) -> None: ...

    def read(self, n: int, timeout: float) -> bytes: ...


class YmodemError(Exception):
    """The transfer failed (peer cancelled, too many errors, timed out)."""


def crc16(data: bytes) -> int:
    """CRC-16/XMODEM of ``data`` (check value for b'123456789' is 0x31C3)."""
    return binascii.crc_hqx(data, 0)


def make_block(seq: int, payload: bytes) -> bytes:
    """One YMODEM block: header, sequence byte and complement, payload padded, CRC big-endian."""
    size = 128 if len(payload) <= 128 else 1024
    if len(payload) > 1024:
        raise ValueError("a block holds at most 1024 bytes")
    pad = b"\x00" if seq == 0 else bytes([SUB])  # header blocks pad with NUL, data with ^Z
    data = payload + pad * (size - len(payload))
    s = seq & 0xFF
    return bytes([SOH if size == 128 else STX, s, 0xFF - s]) + data + crc16(data).to_bytes(2, "big")


def header_payload(name: str, size: int, mtime: int = 0, mode: int = 0o100644) -> bytes:
    """Block-0 contents for one file (empty name: the end-of-batch block)."""
    if not name:
        return b""
    base = os.path.basename(name).encode("utf-8")
    if b"\x00" in base or b" " in base:
        raise ValueError(f"file name {name!r} cannot travel in a YMODEM header (spaces or NUL)")
    info = f"{size} {mtime:o} {mode:o}".encode("ascii")
    payload = base + b"\x00" + info + b"\x00"
    if len(payload) > 1024:
        raise ValueError("file name too long for a YMODEM header")
    return payload


def parse_header(data: bytes) -> tuple[str, int | None]:
    """Name and size from block-0 data ('' for the end-of-batch block)."""
    name, _, rest = data.partition(b"\x00")
    if not name:
        return "", None
    fields = rest.split(b"\x00", 1)[0].split()
    size = int(fields[0]) if fields and fields[0].isdigit() else None
    return name.decode("utf-8", "replace"), size


@dataclass
class TransferStats:
    """What it took: blocks, retransmissions and the reasons, bytes of payload delivered."""

    blocks: int = 0
    retries: int = 0
    naks: int = 0
    timeouts: int = 0
    bytes: int = 0


# ------------------------------------------------------------------------------------- sender


class YmodemSender:
    """Send one file (then end the batch), retrying each block up to ``retries`` times."""

    def __init__(
        self,
        ch: ByteChannel,
        *,
        retries: int = 16,
        ack_timeout_s: float = 10.0,
        start_timeout_s: float = 60.0,
        progress: Callable[[int], None] | None = None,
    ):
        self.ch = ch
        self.retries = retries
        self.ack_timeout_s = ack_timeout_s
        self.start_timeout_s = start_timeout_s
        self.progress = progress
        self.stats = TransferStats()

    def _wait_for(self, wanted: set[int], timeout: float) -> int | None:
        """Next control byte among ``wanted`` (or NAK/CAN); None on timeout; line noise skipped."""
        deadline = time.monotonic() + timeout
        cans = 0
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            b = self.ch.read(1, left)
            if not b:
                return None
            c = b[0]
            if c == CAN:
                cans += 1
                if cans >= 2:
                    raise YmodemError("the receiver cancelled the transfer")
                continue
            cans = 0
            if c in wanted or c == NAK:
                return c

    def _send_block(self, block: bytes, *, after_ack: int | None = None) -> None:
        """Send ``block`` until ACKed; with ``after_ack`` also wait for that byte (``C``)."""
        for attempt in range(self.retries + 1):
            if attempt:
                self.stats.retries += 1
            self.ch.write(block)
            r = self._wait_for({ACK}, self.ack_timeout_s)
            if r == ACK:
                self.stats.blocks += 1
                if after_ack is not None:
                    r2 = self._wait_for({after_ack}, self.ack_timeout_s)
                    if r2 is None:
                        raise YmodemError("receiver acknowledged the header but did not start")
                return
            if r is None:
                self.stats.timeouts += 1
                log.info(
                    "YMODEM block %d: no answer in %.0f s, sending again",
                    block[1],
                    self.ack_timeout_s,
                )
            else:
                self.stats.naks += 1
        self.cancel()
        raise YmodemError(f"block {block[1]} not acknowledged after {self.retries} retries")

    def cancel(self) -> None:
        """Tell the receiver to give up (CAN CAN ..., then backspaces as lrzsz does)."""
        try:
            self.ch.write(bytes([CAN] * 8) + b"\x08" * 8)
        except Exception:  # noqa: BLE001 - the link may already be gone; cancelling is best effort
            pass

    def send(self, name: str, stream: BinaryIO, size: int, mtime: int = 0) -> TransferStats:
        """Transfer ``size`` bytes of ``stream`` as ``name``; raises :class:`YmodemError`."""
        r = self._wait_for({CRC_C}, self.start_timeout_s)
        if r != CRC_C:
            raise YmodemError(
                "receiver did not start YMODEM (no 'C' received)"
                if r is None
                else "receiver asked for checksum mode; only CRC-16 is supported"
            )
        self._send_block(make_block(0, header_payload(name, size, mtime)), after_ack=CRC_C)
        seq, sent = 1, 0
        while sent < size:
            chunk = stream.read(min(1024, size - sent))
            if not chunk:
                self.cancel()
                raise YmodemError(f"file ended after {sent} of {size} bytes")
            self._send_block(make_block(seq, chunk))
            sent += len(chunk)
            self.stats.bytes = sent
            seq += 1
            if self.progress:
                self.progress(len(chunk))
        # EOT: lrzsz NAKs the first one and ACKs the second
        for attempt in range(self.retries + 1):
            self.ch.write(bytes([EOT]))
            r = self._wait_for({ACK}, self.ack_timeout_s)
            if r == ACK:
                break
            if attempt and r is None:
                self.stats.timeouts += 1
        else:
            raise YmodemError("end of file (EOT) never acknowledged")
        r = self._wait_for({CRC_C}, self.ack_timeout_s)
        if r == CRC_C:
            self._send_block(make_block(0, b""))
        return self.stats


def send_file(ch: ByteChannel, path: Path, name: str | None = None, **kw) -> TransferStats:
    """Convenience: YMODEM-send the file at ``path`` (as ``name``)."""
    st = path.stat()
    with open(path, "rb") as f:
        return YmodemSender(ch, **kw).send(name or path.name, f, st.st_size, int(st.st_mtime))


# ----------------------------------------------------------------------------------- receiver


@dataclass
class Received:
    """One file a receiver got completely (``data`` is exactly ``size`` bytes)."""

    name: str
    size: int
    data: bytes


class YmodemReceiver:
    """Receive a YMODEM batch; a file counts only once its EOT is acknowledged and sizes agree.

    ``block_timeout_s`` bounds the wait for the rest of a block (a dropped byte makes a block
    short: it is NAKed after this much silence); ``start_timeout_s`` bounds the whole wait for
    the sender to begin; ``sink(name, size)`` returns the file object to write into.
    """

    def __init__(
        self,
        ch: ByteChannel,
        *,
        block_timeout_s: float = 1.0,
        start_timeout_s: float = 30.0,
        retries: int = 16,
        sink: Callable[[str, int | None], BinaryIO] | None = None,
    ):
        self.ch = ch
        self.block_timeout_s = block_timeout_s
        self.start_timeout_s = start_timeout_s
        self.retries = retries
        self.sink = sink
        self.stats = TransferStats()

    def _purge(self, quiet_s: float | None = None) -> None:
        """Drop input until the line is quiet for ``quiet_s`` (the rest of a broken block)."""
        quiet = self.block_timeout_s if quiet_s is None else quiet_s
        while self.ch.read(4096, quiet):
            pass

    def _read_block(self, first: int) -> tuple[int, bytes] | None:
        size = 128 if first == SOH else 1024
        rest = self.ch.read(size + 4, self.block_timeout_s)
        if len(rest) < size + 4:
            return None
        seq, cseq, data, crc = rest[0], rest[1], rest[2 : 2 + size], rest[2 + size :]
        if seq + cseq != 0xFF or crc16(data) != int.from_bytes(crc, "big"):
            return None
        return seq, data

    def _nak(self) -> None:
        self.stats.naks += 1
        self.stats.retries += 1
        self.ch.write(bytes([NAK]))

    def _cancel(self, why: str) -> None:
        self.ch.write(bytes([CAN] * 5))
        raise YmodemError(why)

    def receive(self) -> list[Received]:
        """Receive until the end-of-batch block; raises :class:`YmodemError` on failure."""
        files: list[Received] = []
        while True:
            # ask for block 0 with 'C' until the sender answers
            deadline = time.monotonic() + self.start_timeout_s
            first = None
            while first is None:
                if time.monotonic() > deadline:
                    raise YmodemError("sender never started")
                self.ch.write(bytes([CRC_C]))
                b = self.ch.read(1, min(1.0, self.block_timeout_s * 10))
                if b and b[0] in (SOH, STX):
                    first = b[0]
                elif b and b[0] == CAN:
                    raise YmodemError("sender cancelled")
                elif b and b[0] == EOT:
                    self.ch.write(bytes([ACK]))  # a repeated EOT of the previous file
            blk = self._read_block(first)
            if blk is None or blk[0] != 0:
                self._purge()
                continue  # resend 'C' (and so ask for block 0 again)
            name, size = parse_header(blk[1])
            self.ch.write(bytes([ACK]))
            if not name:
                return files
            got = self._receive_file(name, size)
            files.append(got)

    def _receive_file(self, name: str, size: int | None) -> Received:
        out: BinaryIO = self.sink(name, size) if self.sink else io.BytesIO()
        written = 0
        expected = 1
        errors = 0
        eots = 0
        self.ch.write(bytes([CRC_C]))
        while True:
            b = self.ch.read(1, self.block_timeout_s * 10)
            if not b:
                errors += 1
                self.stats.timeouts += 1
                if errors > self.retries:
                    self._cancel("sender went silent")
                self._nak()
                continue
            c = b[0]
            if c == EOT:
                eots += 1
                if eots == 1:
                    self.ch.write(bytes([NAK]))
                    continue
                break
            if c == CAN:
                nxt = self.ch.read(1, self.block_timeout_s)
                if nxt and nxt[0] == CAN:
                    raise YmodemError("sender cancelled the transfer")
                continue
            if c not in (SOH, STX):
                self._purge()
                errors += 1
                if errors > self.retries * 4:
                    self._cancel("too much line noise")
                self._nak()
                continue
            eots = 0
            blk = self._read_block(c)
            if blk is None:
                # a whole block with a bad CRC leaves a quiet line; a short one waited already
                self._purge(self.block_timeout_s / 5)
                errors += 1
                if errors > self.retries * 4:
                    self._cancel("too many damaged blocks")
                self._nak()
                continue
            seq, data = blk
            if seq == (expected - 1) & 0xFF:
                # our ACK was lost and the sender repeats a block (block 0 also wants its 'C')
                self.ch.write(bytes([ACK, CRC_C]) if expected == 1 else bytes([ACK]))
                continue
            if seq != expected & 0xFF:
                self._cancel(f"block {seq} out of sequence (expected {expected & 0xFF})")
            if size is not None:
                data = data[: max(0, size - written)]
            out.write(data)
            written += len(data)
            self.stats.blocks += 1
            self.stats.bytes = written
            errors = 0
            expected += 1
            self.ch.write(bytes([ACK]))
        if size is not None and written != size:
            self.ch.write(bytes([CAN] * 5))
            raise YmodemError(f"{name}: got {written} of {size} bytes")
        self.ch.write(bytes([ACK]))
        data = out.getvalue() if isinstance(out, io.BytesIO) else b""
        return Received(name, written if size is None else size, data)
