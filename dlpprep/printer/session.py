"""Connect to a printer: open the port, wait out its boot greeting, ``M110 N0``, ``M115``.

Shared by upload and print so both start from the same known state: line numbers reset,
firmware identified, the link marked operational (from then on an unexpected ``start`` means
the printer rebooted under us).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

from dlpprep.printer.protocol import MarlinLink
from dlpprep.printer.transport import SerialTransport, open_for_profile

log = logging.getLogger("dlpprep.printer")


@dataclass
class Session:
    transport: SerialTransport
    link: MarlinLink
    firmware: dict[str, str] = field(default_factory=dict)
    messages: list[str] = field(default_factory=list)

    def close(self) -> None:
        self.transport.close()


def parse_firmware(lines: list[str]) -> dict[str, str]:
    """``M115`` answer (``FIRMWARE_NAME:Marlin 2.1 PROTOCOL_VERSION:1.0 ...``) as a dict."""
    out: dict[str, str] = {}
    for line in lines:
        if line.startswith("Cap:"):
            k, _, v = line[4:].partition(":")
            out[f"Cap:{k}"] = v
            continue
        keys = [
            (i, k)
            for k in (
                "FIRMWARE_NAME",
                "SOURCE_CODE_URL",
                "PROTOCOL_VERSION",
                "MACHINE_TYPE",
                "EXTRUDER_COUNT",
                "UUID",
            )
            if (i := line.find(k + ":")) >= 0
        ]
        keys.sort()
        for j, (i, k) in enumerate(keys):
            stop = keys[j + 1][0] if j + 1 < len(keys) else len(line)
            out[k] = line[i + len(k) + 1 : stop].strip()
    return out


def make_link(transport: SerialTransport, serial_cfg, **kw) -> MarlinLink:
    """A :class:`MarlinLink` with the window and timeouts of a profile's ``serial`` section."""
    return MarlinLink(
        transport,
        window=serial_cfg.max_in_flight,
        timeout_s=serial_cfg.timeout_s,
        long_timeout_s=serial_cfg.long_command_timeout_s,
        **kw,
    )


def connect(url: str, serial_cfg, *, baud: int | None = None, greet_s: float = 2.0) -> Session:
    """Open ``url`` and bring the printer to an operational state; PrinterError if it fails."""
    transport = open_for_profile(url, serial_cfg, baud)
    try:
        link = make_link(transport, serial_cfg)
        messages: list[str] = []
        # boards that reset when the port opens greet with 'start'; others say nothing
        deadline = time.monotonic() + greet_s
        while time.monotonic() < deadline:
            line = transport.readline(max(0.0, deadline - time.monotonic()))
            if line is None:
                break
            if line.strip():
                messages.append(line.strip())
            if line.strip() == "start":
                # give the rest of the boot banner a moment, then talk
                while (more := transport.readline(0.2)) is not None:
                    if more.strip():
                        messages.append(more.strip())
                break
        link.reset_line_numbers()
        reply = link.command("M115")
        link.operational = True
        fw = parse_firmware(reply.lines)
        log.info("printer: %s", fw.get("FIRMWARE_NAME", "unknown firmware"))
        log.info("damaged lines: %s", link.detect_dialect())
        return Session(transport, link, fw, messages)
    except BaseException:
        transport.close()
        raise
