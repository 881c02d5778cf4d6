"""Put an archive into the printer's storage: start command, YMODEM, then confirm from ``M20``.

Success is reported only when the printer's own listing shows the name with the right size
(or, with ``handshake=False`` for bare YMODEM receivers, when YMODEM's CRCs, block sequence and
the receiver's final ACK say so). Any failure is a :class:`PrinterError`; the receiver keeps a
partial transfer out of its listing (the mock writes ``.name.part`` and renames when complete).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from dlpprep.errors import ArchiveError, PrinterError
from dlpprep.printer.protocol import LinkStats, MarlinLink
from dlpprep.printer.transport import SerialTransport
from dlpprep.printer.ymodem import TransferStats, YmodemError, YmodemSender

log = logging.getLogger("dlpprep.printer")


@dataclass
class UploadResult:
    name: str
    size: int
    seconds: float
    ymodem: TransferStats
    link: LinkStats | None
    confirmed: bool  # the printer's listing shows name and size
    warning: str = ""

    def summary(self) -> str:
        rate = self.size / self.seconds / 1024 if self.seconds > 0 else 0.0
        how = "confirmed by the printer's listing" if self.confirmed else "YMODEM-verified"
        return (
            f"uploaded {self.name} ({self.size} bytes) in {self.seconds:.1f} s "
            f"({rate:.0f} KiB/s), {how}; {self.ymodem.blocks} blocks, "
            f"{self.ymodem.retries} retries ({self.ymodem.naks} NAKs, "
            f"{self.ymodem.timeouts} timeouts)"
        )


def parse_listing(lines: list[str]) -> dict[str, int | None] | None:
    """Files from an ``M20`` answer (``Begin file list`` … ``End file list``), None if absent."""
    files: dict[str, int | None] = {}
    inside = seen = False
    for line in lines:
        s = line.strip()
        low = s.lower()
        if low.startswith("begin file list"):
            inside = seen = True
            continue
        if low.startswith("end file list"):
            inside = False
            continue
        if inside and s:
            parts = s.split()
            size = int(parts[1]) if len(parts) > 1 and parts[1].isdigit() else None
            files[parts[0]] = size
    return files if seen else None


def list_storage(link: MarlinLink, command: str = "M20") -> dict[str, int | None] | None:
    """The printer's stored files, or None when it cannot list them (unknown command)."""
    try:
        reply = link.command(command)
    except PrinterError as e:
        if "connection" in str(e):
            raise
        return None
    return parse_listing(reply.lines)


def check_name(name: str) -> str:
    if not name or any(c in name for c in ' /\\"\x00') or name.startswith("."):
        raise ArchiveError(
            f"storage name {name!r} is not usable on the printer",
            field="--name",
            fix="use a plain file name without spaces, slashes or quotes",
        )
    return name


def upload(
    transport: SerialTransport,
    archive: Path,
    *,
    link: MarlinLink | None,
    name: str | None = None,
    start_command: str = "M28 {name}",
    list_command: str = "M20",
    progress: Callable[[int], None] | None = None,
    ack_timeout_s: float = 10.0,
) -> UploadResult:
    """Upload ``archive``; with ``link=None`` send YMODEM at once (no G-code handshake)."""
    archive = Path(archive)
    if not archive.is_file():
        raise ArchiveError(f"archive not found: {archive}", fix="check the path")
    name = check_name(name or archive.name)
    size = archive.stat().st_size
    t0 = time.monotonic()
    if link is not None:
        reply = link.command(start_command.format(name=name, size=size))
        for line in reply.lines:
            if "fail" in line.lower() or line.lower().startswith("error"):
                raise PrinterError(f"printer refused the upload: {line}")
    sender = YmodemSender(transport, progress=progress, ack_timeout_s=ack_timeout_s)
    try:
        with open(archive, "rb") as f:
            stats = sender.send(name, f, size, int(archive.stat().st_mtime))
    except YmodemError as e:
        raise PrinterError(
            f"upload of {name} failed after {sender.stats.bytes} of {size} bytes: {e}; "
            "the printer does not keep a partial file"
        ) from None
    except KeyboardInterrupt:
        sender.cancel()  # the receiver drops the partial file on CAN CAN
        raise
    except PrinterError as e:
        sender.cancel()
        raise PrinterError(
            f"upload of {name} failed after {sender.stats.bytes} of {size} bytes: {e}"
        ) from None
    seconds = time.monotonic() - t0
    if link is None:
        return UploadResult(name, size, seconds, stats, None, confirmed=False)
    files = list_storage(link, list_command)
    if files is None:
        return UploadResult(
            name,
            size,
            seconds,
            stats,
            link.stats,
            confirmed=False,
            warning="the printer cannot list its storage; success rests on YMODEM's checks",
        )
    listed = {k.lower(): v for k, v in files.items()}
    got = listed.get(name.lower(), -1)
    if got == -1:
        raise PrinterError(
            f"upload of {name} finished but the printer does not list it "
            f"(it lists: {', '.join(files) or 'nothing'})"
        )
    if got is not None and got != size:
        raise PrinterError(f"printer lists {name} with {got} bytes, sent {size}")
    return UploadResult(name, size, seconds, stats, link.stats, confirmed=got is not None)
