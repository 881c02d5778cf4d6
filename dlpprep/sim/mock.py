"""A simulated Perfactory-style DLP printer on a real pseudo-terminal, for tests and dry runs.

It is the printer's side of everything dlpprep speaks: the Marlin line protocol (checksums, line
numbers, both resend styles), YMODEM receive into a storage folder, and the G-code of a DLP job
(``M6054`` layer images, ``G0``/``G1`` Z moves, ``G4`` waits, ``M106``/``M107`` light,
``M400``, ``M20``/``M23``/``M24``/``M27``). It records what a print would have done: Z positions,
light on/off with durations, images shown, files stored. Its clock can run fast (``time_scale``)
so a 200-layer print with 30 s exposures takes well under a second; recorded times are printer
time. Faults (:mod:`dlpprep.sim.faults`) are injected on request.

The pty is opened raw; the mock greets (``start``) only once a host has the port open, and it
notices a host that closes the port (light off, partial upload discarded), as a real printer
notices a dropped USB link.
"""

from __future__ import annotations

import contextlib
import errno
import os
import pty
import random
import select
import tempfile
import threading
import time
import tty
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from dlpprep.errors import ArchiveError
from dlpprep.export.reading import MAX_TEXT_BYTES, as_text, open_zip, read_member, text_lines
from dlpprep.printer.protocol import command_word, dwell_s, param, parse_line
from dlpprep.printer.ymodem import YmodemError, YmodemReceiver
from dlpprep.sim.faults import Every, Faults

FIRMWARE = (
    "FIRMWARE_NAME:dlpprep-mock 1.0 (Marlin-compatible) SOURCE_CODE_URL:local "
    "PROTOCOL_VERSION:1.0 MACHINE_TYPE:Perfactory-mock EXTRUDER_COUNT:0"
)


STAT_KEYS = (
    "bytes_in",
    "flipped_bits",
    "dropped_bytes",
    "lines",
    "checksum_errors",
    "line_number_errors",
    "spurious_resends",
    "busy_periods",
    "delayed_oks",
    "dropped_oks",
    "upload_naks",
    "uploads",
    "aborted_uploads",
    "connections",
)


class HostGone(Exception):
    """The host closed the port (or the simulated cable was pulled)."""


class SimClock:
    """Printer time: real time plus the time skipped by running waits ``scale`` times faster."""

    def __init__(self, scale: float = 1.0):
        self.scale = scale
        self._t0 = time.monotonic()
        self._skipped = 0.0
        self._lock = threading.Lock()

    def now(self) -> float:
        with self._lock:
            return time.monotonic() - self._t0 + self._skipped

    def real(self, seconds: float) -> float:
        """Real seconds that ``seconds`` of printer time take."""
        return seconds / self.scale if self.scale > 0 else 0.0

    def advance(self, seconds: float, real_spent: float) -> None:
        with self._lock:
            self._skipped += max(0.0, seconds - real_spent)


@dataclass
class Exposure:
    """One light-on period as the printer saw it (printer time, seconds)."""

    image: str | None
    z: float
    start: float
    duration: float


@dataclass
class Event:
    t: float
    kind: str
    data: dict[str, Any] = field(default_factory=dict)


class _Channel:
    """The printer's end of the line: the pty master, with receive faults applied."""

    def __init__(self, fd: int, printer: MockPrinter):
        self.fd = fd
        self.p = printer
        self.buf = bytearray()
        f = printer.faults
        self.flip = Every(f.flip, printer.rng)
        self.drop = Every(f.drop, printer.rng)
        self._poll = select.poll()
        self._poll.register(fd, select.POLLIN | select.POLLHUP | select.POLLERR)

    def hung_up(self) -> bool:
        """True if the host has closed its end (checked without consuming input)."""
        for _, ev in self._poll.poll(0):
            if ev & select.POLLHUP and not ev & select.POLLIN:
                return True
        return False

    def _pull(self, timeout: float) -> None:
        if self.p._stop.is_set():
            raise HostGone("mock stopped")
        events = self._poll.poll(max(0, int(timeout * 1000)))
        if not events:
            return
        ev = events[0][1]
        if not ev & select.POLLIN:
            if ev & (select.POLLHUP | select.POLLERR):
                raise HostGone("host closed the port")
            return
        try:
            data = bytearray(os.read(self.fd, 65536))
        except OSError as e:
            if e.errno in (errno.EIO, errno.EBADF):
                raise HostGone("host closed the port") from None
            raise
        if not data:
            raise HostGone("host closed the port")
        self.p.stats["bytes_in"] += len(data)
        limit = self.p.faults.disconnect_bytes
        if limit and self.p.stats["bytes_in"] >= limit:
            keep = len(data) - (self.p.stats["bytes_in"] - limit)
            self.buf += data[: max(0, keep)]
            self.p._pull_cable(f"after {limit} bytes")
        for i in self.flip.skip(len(data)):
            data[i] ^= 1 << self.p.rng.randrange(8)
            self.p.stats["flipped_bits"] += 1
        drops = self.drop.skip(len(data))
        for i in reversed(drops):
            del data[i]
            self.p.stats["dropped_bytes"] += 1
        self.buf += data

    def read(self, n: int, timeout: float) -> bytes:
        deadline = time.monotonic() + timeout
        while len(self.buf) < n:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            self._pull(left)
        out = bytes(self.buf[:n])
        del self.buf[:n]
        return out

    def readline(self, timeout: float) -> str | None:
        deadline = time.monotonic() + timeout
        while True:
            for sep in (b"\n", b"\r"):
                i = self.buf.find(sep)
                if i >= 0:
                    raw = bytes(self.buf[:i])
                    del self.buf[: i + 1]
                    return raw.decode("ascii", "replace")
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self._pull(min(left, 0.05))

    def write(self, data: bytes) -> None:
        with self.p._wlock:
            view = memoryview(data)
            while view:
                try:
                    n = os.write(self.fd, view)
                except BlockingIOError:
                    select.select([], [self.fd], [], 0.05)
                    continue
                except OSError as e:
                    raise HostGone(f"write failed: {e}") from None
                view = view[n:]


class MockPrinter:
    """A simulated DLP printer on a pty; ``port`` is the path a host opens.

    Use as a context manager (``with MockPrinter(...) as m:``) or ``start()``/``stop()``.
    ``resend_style`` is ``"no-ok"`` (current Marlin: ``Resend: n`` alone) or ``"ok"`` (older
    firmware: ``Resend: n`` then ``ok``). ``block_timeout_s`` is how long the YMODEM receiver
    waits for the rest of a damaged (short) block before it NAKs, in real seconds.
    """

    def __init__(
        self,
        storage: str | Path | None = None,
        faults: Faults | str | None = None,
        *,
        time_scale: float = 1.0,
        resend_style: str = "no-ok",
        resend_format: str = "Resend: {n}",
        busy_interval_s: float = 2.0,
        block_timeout_s: float = 0.05,
        list_files: bool = True,
        greeting: bool = True,
        lift_on_host_loss_mm: float = 0.0,
    ):
        self._tmp = None
        if storage is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="dlpprep-mock-")
            storage = self._tmp.name
        self.storage = Path(storage)
        self.storage.mkdir(parents=True, exist_ok=True)
        self.faults = faults if isinstance(faults, Faults) else Faults.parse(faults)
        self.rng = random.Random(self.faults.seed)
        self.clock = SimClock(time_scale)
        if resend_style not in ("ok", "no-ok"):
            raise ValueError("resend_style is 'ok' or 'no-ok'")
        self.resend_style = resend_style
        self.resend_format = resend_format
        self.busy_interval_s = busy_interval_s
        self.block_timeout_s = block_timeout_s
        self.list_files = list_files
        self.greeting = greeting
        self.lift_on_host_loss_mm = lift_on_host_loss_mm
        self.events: list[Event] = []
        self.exposures: list[Exposure] = []
        self.received_lines: list[str] = []
        self.stats: dict[str, int] = dict.fromkeys(STAT_KEYS, 0)
        self.z = 0.0
        self.light_on = False
        self.image: str | None = None
        self.cable_pulled = False
        self.selected: str | None = None
        self.last_n = 0
        self._light_since = 0.0
        self._stop = threading.Event()
        self._wlock = threading.Lock()
        self._state = threading.RLock()
        self._job: threading.Thread | None = None
        self._tl = threading.local()
        self._job_state = {"running": False, "paused": False, "abort": False, "pos": 0, "size": 0}
        self._ch: _Channel | None = None
        self._line_faults = {
            "resend": Every(self.faults.resend, self.rng),
            "busy": Every(self.faults.busy_every, self.rng),
            "delay": Every(self.faults.delay_every, self.rng),
            "noack": Every(self.faults.noack, self.rng),
        }
        self._master, slave = pty.openpty()
        tty.setraw(slave)
        self.port = os.ttyname(slave)
        os.close(slave)  # from now on POLLHUP on the master means "no host has the port open"
        os.set_blocking(self._master, False)
        self._thread = threading.Thread(target=self._run, name="mock-printer", daemon=True)
        self.error: BaseException | None = None

    # -- lifecycle ---------------------------------------------------------------------------

    def start(self) -> MockPrinter:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5)
        if self._job is not None:
            self._job_state["abort"] = True
            self._job.join(5)
        if not self.cable_pulled:
            with contextlib.suppress(OSError):
                os.close(self._master)
        if self._tmp is not None:
            self._tmp.cleanup()

    def __enter__(self) -> MockPrinter:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def wait_disconnected(self, timeout: float = 5.0) -> bool:
        """Wait until the current host has gone (for tests that pull the cable)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.cable_pulled or any(e.kind == "host_lost" for e in self.events[-3:]):
                return True
            time.sleep(0.01)
        return False

    # -- records -----------------------------------------------------------------------------

    def _event(self, kind: str, **data: Any) -> None:
        self.events.append(Event(self.clock.now(), kind, data))

    def files(self) -> dict[str, int]:
        """Complete files in storage (name → size), as ``M20`` lists them."""
        return {
            f.name: f.stat().st_size
            for f in sorted(self.storage.iterdir())
            if f.is_file() and not f.name.startswith(".")
        }

    def z_moves(self) -> list[float]:
        return [e.data["z"] for e in self.events if e.kind == "z"]

    def _say(self, *lines: str) -> None:
        if self._ch is not None:
            self._ch.write("".join(s + "\n" for s in lines).encode("ascii", "replace"))

    def _pull_cable(self, why: str) -> None:
        """Simulate the cable being pulled: the master closes, the host sees the port vanish."""
        self.cable_pulled = True
        self._event("cable_pulled", reason=why)
        with contextlib.suppress(OSError):
            os.close(self._master)
        raise HostGone(f"cable pulled {why}")

    # -- main loop ---------------------------------------------------------------------------

    def _run(self) -> None:
        try:
            while not self._stop.is_set() and not self.cable_pulled:
                ch = _Channel(self._master, self)
                while ch.hung_up():  # wait for a host to open the port
                    if self._stop.wait(0.01):
                        return
                self._ch = ch
                self.stats["connections"] += 1
                self._event("host_connected")
                try:
                    if self.greeting:
                        self._say("start", "echo:dlpprep mock printer ready")
                    self._serve(ch)
                except HostGone as e:
                    self._host_lost(str(e))
        except Exception as e:  # noqa: BLE001 - surfaced to tests via .error
            self.error = e
            self._safe_off("mock error")

    def _host_lost(self, why: str) -> None:
        if self._job is not None and self._job.is_alive():
            return  # a stored job runs on without the host
        self._safe_off(why)
        self._event("host_lost", reason=why)

    def _safe_off(self, why: str) -> None:
        with self._state:
            if self.light_on:
                self._light(False, reason=why)
            if self.lift_on_host_loss_mm:
                self.z += self.lift_on_host_loss_mm
                self._event("z", z=self.z, reason=why)

    def _serve(self, ch: _Channel) -> None:
        while True:
            line = ch.readline(0.2)
            if line is None:
                if ch.hung_up():
                    raise HostGone("host closed the port")
                continue
            if not line.strip():
                continue
            self._on_line(line)

    def _resend(self, n: int) -> None:
        out = [self.resend_format.format(n=n)]
        if self.resend_style == "ok":
            out.append("ok")
        self._say(*out)

    def _on_line(self, line: str) -> None:
        self.stats["lines"] += 1
        self.received_lines.append(line)
        limit = self.faults.disconnect_lines
        if limit and self.stats["lines"] >= limit:
            self._pull_cable(f"after {limit} lines")
        f = parse_line(line)
        if not f.valid:
            self.stats["checksum_errors"] += 1
            self._say(f"Error:checksum mismatch, Last Line: {self.last_n}")
            self._resend(self.last_n + 1)
            return
        word = command_word(f.cmd)
        if f.n is not None and word != "M110":
            if f.n != self.last_n + 1:
                self.stats["line_number_errors"] += 1
                self._say(f"Error:Line Number is not Last Line Number+1, Last Line: {self.last_n}")
                self._resend(self.last_n + 1)
                return
            if self._line_faults["resend"].hit():
                self.stats["spurious_resends"] += 1
                self._resend(f.n)
                return
        if f.n is not None:
            self.last_n = f.n
        # busy and delay faults strike only while the light is off: they model a slow
        # controller, not a projector that overexposes (host-timed exposure cannot prevent that)
        if not self.light_on and self._line_faults["busy"].hit():
            self.stats["busy_periods"] += 1
            self._wall_wait(self.faults.busy_s, busy=True)
        replies = self._execute(f.cmd)
        if replies is None:
            return
        if not self.light_on and self._line_faults["delay"].hit():
            self.stats["delayed_oks"] += 1
            self._wall_wait(self.faults.delay_s, busy=False)
        if self._line_faults["noack"].hit():
            self.stats["dropped_oks"] += 1
            if replies:
                self._say(*replies)
            return
        self._say(*replies, "ok")

    # -- time --------------------------------------------------------------------------------

    def _dwell(self, seconds: float, busy: bool = True) -> None:
        """Spend ``seconds`` of printer time (fast if scaled), sending busy: as Marlin does."""
        if seconds <= 0:
            return
        in_job = getattr(self._tl, "job", False)
        busy = busy and not in_job
        end = self.clock.now() + seconds
        next_busy = self.clock.now() + self.busy_interval_s
        while True:
            now = self.clock.now()
            if now >= end:
                return
            if busy and now >= next_busy:
                self._say("echo:busy: processing")
                next_busy = now + self.busy_interval_s
            step = min(end, next_busy if busy else end) - now
            real = min(self.clock.real(step), 0.05)
            t0 = time.monotonic()
            if real > 0:
                time.sleep(real)
            spent = time.monotonic() - t0
            self.clock.advance(min(step, spent * self.clock.scale), spent)
            if in_job:
                if self._job_state["abort"] or self._stop.is_set():
                    return
            elif self._ch is not None and self._ch.hung_up():
                raise HostGone("host closed the port")

    def _wall_wait(self, seconds: float, busy: bool) -> None:
        """A fault's wait, in real seconds (it exists to test the host's real timeouts)."""
        end = time.monotonic() + seconds
        interval = max(0.01, min(self.busy_interval_s, seconds / 5))
        while (left := end - time.monotonic()) > 0:
            if busy:
                self._say("echo:busy: processing")
            time.sleep(min(left, interval))
            if self._ch is not None and self._ch.hung_up():
                raise HostGone("host closed the port")

    def _light(self, on: bool, reason: str = "") -> None:
        with self._state:
            self._light_locked(on, reason)

    def _light_locked(self, on: bool, reason: str) -> None:
        now = self.clock.now()
        if on and not self.light_on:
            self.light_on = True
            self._light_since = now
            self._event("light_on", z=self.z, image=self.image)
        elif not on and self.light_on:
            self.light_on = False
            d = now - self._light_since
            self.exposures.append(Exposure(self.image, self.z, self._light_since, d))
            self._event("light_off", duration=d, reason=reason)

    # -- G-code ------------------------------------------------------------------------------

    def _execute(self, cmd: str) -> list[str] | None:
        """Run one command; the reply lines before ``ok`` (None: replied already, no ok)."""
        word = command_word(cmd)
        rest = cmd[len(word) :].strip()
        if word == "M110":
            n = param(cmd, "N")
            self.last_n = int(n) if n is not None else 0
            return []
        if word == "M115":
            return [FIRMWARE, "Cap:EEPROM:0", "Cap:SDCARD:1"]
        if word == "M105":
            return []
        if word in ("G0", "G1"):
            z = param(cmd, "Z")
            feed = param(cmd, "F")
            if z is not None:
                dist = abs(z - self.z)
                # a move takes printer time; the light must not be on while moving
                self.z = z
                self._event("z", z=z, light=self.light_on)
                self._dwell(dist / feed * 60.0 if feed else 0.0, busy=True)
            return []
        if word == "G28":
            self.z = 0.0
            self._event("z", z=0.0, home=True)
            return []
        if word == "G4":
            self._dwell(dwell_s(cmd))
            return []
        if word == "M106":
            s = param(cmd, "S")
            self._light(s is None or s > 0)
            return []
        if word == "M107":
            self._light(False)
            return []
        if word == "M6054":
            name = rest.strip().strip('"')
            found = self._has_image(name)
            self.image = name
            self._event("show", image=name, found=found)
            return [] if found else [f"echo:image {name} not in storage"]
        if word == "M20":
            if not self.list_files:
                return ['echo:Unknown command: "M20"']
            out = ["Begin file list"]
            out += [f"{n} {s}" for n, s in self.files().items()]
            return out + ["End file list"]
        if word == "M28":
            return self._receive(rest)
        if word == "M30":
            target = self._storage_path(rest)
            if target and target.exists():
                target.unlink()
                return [f"File deleted:{rest}"]
            return [f"Deletion failed, File: {rest}."]
        if word == "M23":
            target = self._storage_path(rest)
            if not target or not target.exists():
                return [f"open failed, File: {rest}."]
            self.selected = target.name
            return [f"File opened: {target.name} Size: {target.stat().st_size}", "File selected"]
        if word == "M24":
            return self._start_job()
        if word == "M25":
            self._job_state["paused"] = True
            return []
        if word == "M524":
            self._job_state["abort"] = True
            return []
        if word == "M27":
            js = self._job_state
            if js["running"]:
                return [f"SD printing byte {js['pos']}/{js['size']}"]
            return ["Not SD printing"]
        if word in ("G90", "G91", "G21", "M17", "M18", "M84", "M400", "M82", "M114", ""):
            return [f"X:0.00 Y:0.00 Z:{self.z:.3f} E:0.00"] if word == "M114" else []
        return [f'echo:Unknown command: "{cmd}"']

    def _storage_path(self, name: str) -> Path | None:
        name = name.strip().strip('"')
        if not name or "/" in name or name.startswith("."):
            return None
        return self.storage / name

    def _has_image(self, name: str) -> bool:
        candidates = [self.selected] if self.selected else []
        candidates += [n for n in self.files() if n not in candidates]
        for c in candidates:
            try:
                with zipfile.ZipFile(self.storage / c) as z:
                    if name in z.namelist():
                        return True
            except (zipfile.BadZipFile, OSError):
                continue
        return False

    # -- storage -----------------------------------------------------------------------------

    def _receive(self, arg: str) -> list[str]:
        """``M28 name``: ok, then YMODEM into ``.name.part``; renamed only when complete."""
        name = arg.split()[0] if arg.split() else ""
        target = self._storage_path(name)
        if target is None:
            return [f"open failed, File: {name}."]
        assert self._ch is not None
        self._say(f"Writing to file: {name}", "ok")
        part = self.storage / f".{name}.part"
        handle: list[BinaryIO] = []

        def sink(_n: str, _size: int | None) -> BinaryIO:
            f = open(part, "wb")  # noqa: SIM115 - closed below
            handle.append(f)
            return f

        rx = YmodemReceiver(
            self._ch, block_timeout_s=self.block_timeout_s, start_timeout_s=10.0, sink=sink
        )
        ok = False
        try:
            files = rx.receive()
            for f in handle:
                f.close()
            ok = bool(files) and files[0].size == (part.stat().st_size if part.exists() else -1)
        except YmodemError as e:
            self._event("upload_aborted", name=name, reason=str(e))
        except HostGone:
            self._event("upload_aborted", name=name, reason="host lost")
            raise
        finally:
            for f in handle:
                f.close()
            self.stats["upload_naks"] += rx.stats.naks
            if ok:
                os.replace(part, target)
                self.stats["uploads"] += 1
                self._event("file_stored", name=name, size=target.stat().st_size)
            else:
                self.stats["aborted_uploads"] += 1
                with contextlib.suppress(FileNotFoundError):
                    part.unlink()
        # YMODEM is over: back to G-code. The last 'ok' of M28 was sent before the transfer,
        # so this reply is a plain status line followed by nothing (no second ok).
        self._say(f"Done saving file: {name}" if ok else f"echo:upload of {name} failed")
        return None

    # -- stored jobs (M23/M24) ---------------------------------------------------------------

    def _start_job(self) -> list[str]:
        if not self.selected:
            return ["Error:No file selected"]  # a loud error, as the issue wants
        js = self._job_state
        if js["running"]:
            js["paused"] = False
            return []
        try:  # what was uploaded is the sender's: read it as the readers do, bounded
            with open_zip(self.storage / self.selected) as z:
                text = as_text(read_member(z, "run.gcode", MAX_TEXT_BYTES))
            gcode = text_lines(text, "run.gcode")  # a line at a time, its count checked
        except ArchiveError as e:
            return [f"Error:cannot run {self.selected}: {e}"]
        js.update(running=True, paused=False, abort=False, pos=0, size=len(text))
        self._event("job_started", name=self.selected)
        self._job = threading.Thread(target=self._run_job, args=(gcode,), daemon=True)
        self._job.start()
        return []

    def _run_job(self, lines: Iterator[str]) -> None:
        js = self._job_state
        self._tl.job = True
        try:
            for raw in lines:
                while js["paused"] and not js["abort"]:
                    time.sleep(0.01)
                if js["abort"] or self._stop.is_set():
                    break
                cmd = raw.split(";", 1)[0].strip()
                # where M27 says the job is, as Marlin counts it: characters read with the
                # line break (bytes, for the ASCII of real G-code)
                js["pos"] = min(js["pos"] + len(raw) + 1, js["size"])
                if cmd:
                    self._execute(cmd)
        except HostGone:
            pass
        finally:
            with self._state:
                if self.light_on:
                    self._light(False, reason="job ended")
            js["running"] = False
            self._event("job_aborted" if js["abort"] else "job_done", name=self.selected)
            if not js["abort"]:
                with contextlib.suppress(HostGone, OSError):
                    self._say("Done printing file")
