"""Bytes to and from the printer over any pyserial URL, with lost connections made into errors.

``serial.serial_for_url`` opens ``/dev/ttyUSB0``, ``COM3``, ``socket://host:port``, ``loop://``
and pseudo-terminals alike, so the line protocol and YMODEM never see which one it is. This
layer retries write timeouts and partial writes, buffers reads so that line reading and raw
YMODEM reading share one stream, and turns every flavour of "the cable is gone" into one
:class:`PrinterError`.
"""

from __future__ import annotations

import time
from typing import Any

import serial

from dlpprep.errors import PrinterError

try:  # pyserial's posix flush() lets termios.error (not an OSError) escape when a pty vanishes
    import termios

    _PORT_ERRORS: tuple[type[BaseException], ...] = (
        serial.SerialException,
        OSError,
        termios.error,
    )
except ImportError:  # Windows
    _PORT_ERRORS = (serial.SerialException, OSError)

PORT_TIMEOUT_S = 0.02  # pyserial's read timeout: the longest a read blocks
# the longest reply line kept (Marlin's are under 300 B, a file name in an M20 listing
# included): a longer one is cut there and the rest of it dropped up to its end, so a printer
# (or a wrong baud rate) that sends without a line end cannot grow the buffer without bound,
# and no piece of it is read as a line of its own (a piece that began "ok" would be an ok)
MAX_LINE_BYTES = 4096

LOST = (
    "connection to the printer lost ({detail}); check the cable and that the printer is on, "
    "then run the command again"
)


class SerialTransport:
    """A pyserial port with a shared read buffer: ``readline`` for G-code, ``read`` for YMODEM."""

    def __init__(self, port: Any, *, write_retries: int = 5, name: str = ""):
        self.port = port
        self.name = name or getattr(port, "port", "") or "port"
        self.write_retries = write_retries
        self._buf = bytearray()
        self._dropping = False  # the rest of a line cut at MAX_LINE_BYTES is being dropped
        self.bytes_out = 0
        self.bytes_in = 0
        self.write_retried = 0

    # -- writing -----------------------------------------------------------------------------

    def write(self, data: bytes) -> None:
        """Write all of ``data``: partial writes continue, write timeouts retry a bounded time."""
        view = memoryview(data)
        stalls = 0
        while view:
            try:
                n = self.port.write(view)
            except serial.SerialTimeoutException:
                n = 0
            except _PORT_ERRORS as e:
                raise PrinterError(LOST.format(detail=f"write failed: {e}")) from None
            n = len(view) if n is None else n
            if n <= 0:
                stalls += 1
                self.write_retried += 1
                if stalls > self.write_retries:
                    raise PrinterError(
                        f"cannot write to {self.name}: {stalls} write timeouts in a row "
                        "(is flow control blocking, or the printer not reading?)"
                    )
                continue
            if n < len(view):
                self.write_retried += 1
            stalls = 0
            self.bytes_out += n
            view = view[n:]
        try:
            self.port.flush()
        except serial.SerialTimeoutException:
            pass
        except _PORT_ERRORS as e:
            raise PrinterError(LOST.format(detail=f"flush failed: {e}")) from None

    # -- reading -----------------------------------------------------------------------------

    def _fill(self, timeout: float) -> bool:
        """Read what is available (waiting about the port's own short timeout)."""
        # the port's own timeout stays fixed (setting it reconfigures a tty); loop instead
        try:
            waiting = self.port.in_waiting
            if not waiting and timeout < PORT_TIMEOUT_S:
                # a read would block for the port's whole timeout: wait only what is asked
                # (an exposure's light-off is timed through this wait)
                time.sleep(max(0.0, timeout))
                waiting = self.port.in_waiting
                if not waiting:
                    return False
            chunk = self.port.read(max(1, waiting))
        except (*_PORT_ERRORS, TypeError) as e:
            # pyserial raises SerialException with "returned no data" when a pty or USB
            # adapter vanishes; TypeError comes from a port closed under our feet
            raise PrinterError(LOST.format(detail=str(e) or type(e).__name__)) from None
        if not chunk:
            return False
        self.bytes_in += len(chunk)
        self._buf += chunk
        return True

    def readline(self, timeout: float) -> str | None:
        """One line (without its end), or None if no full line arrived within ``timeout`` s;
        a line longer than ``MAX_LINE_BYTES`` is its first ``MAX_LINE_BYTES``, the rest of it
        dropped as it arrives."""
        deadline = time.monotonic() + timeout
        while True:
            if self._dropping:
                end = self._buf.find(b"\n")
                del self._buf[: len(self._buf) if end < 0 else end + 1]
                self._dropping = end < 0
            if not self._dropping:
                i = self._buf.find(b"\n", 0, MAX_LINE_BYTES + 1)
                if i >= 0 or len(self._buf) > MAX_LINE_BYTES:
                    cut = i if i >= 0 else MAX_LINE_BYTES
                    raw = bytes(self._buf[:cut])
                    del self._buf[: cut + 1]  # a cut line's byte past the cut is dropped too
                    self._dropping = i < 0
                    return raw.decode("ascii", "replace").rstrip("\r")
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self._fill(min(left, 0.5))

    def read(self, n: int, timeout: float) -> bytes:
        """Up to ``n`` bytes, returning early only when ``timeout`` s pass (YMODEM's reads)."""
        deadline = time.monotonic() + timeout
        while len(self._buf) < n:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            self._fill(min(left, 0.5))
        out = bytes(self._buf[:n])
        del self._buf[:n]
        return out

    def close(self) -> None:
        try:
            self.port.close()
        except (serial.SerialException, OSError):
            pass

    def __enter__(self) -> SerialTransport:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_port(
    url: str,
    *,
    baud: int = 115200,
    bytesize: int = 8,
    parity: str = "N",
    stopbits: int = 1,
    write_timeout_s: float = 2.0,
) -> SerialTransport:
    """Open ``url`` with :func:`serial.serial_for_url` and wrap it; a clear error if it fails."""
    try:
        port = serial.serial_for_url(
            url,
            baudrate=baud,
            bytesize=bytesize,
            parity=parity,
            stopbits=stopbits,
            timeout=PORT_TIMEOUT_S,
            write_timeout=write_timeout_s,
            exclusive=True if not url.startswith(("socket:", "loop:", "rfc2217:")) else None,
        )
    except (serial.SerialException, OSError, ValueError) as e:
        raise PrinterError(
            f"cannot open printer port {url!r}: {e}",
            fix="check the port name (ls /dev/ttyUSB* /dev/ttyACM*) and access (dialout group)",
        ) from None
    return SerialTransport(port, name=url)


def open_for_profile(url: str, serial_cfg: Any, baud: int | None = None) -> SerialTransport:
    """Open ``url`` with the framing of a profile's ``serial`` section; ``baud`` overrides."""
    return open_port(
        url,
        baud=baud or serial_cfg.baud,
        bytesize=serial_cfg.bytesize,
        parity=serial_cfg.parity,
        stopbits=serial_cfg.stopbits,
    )
