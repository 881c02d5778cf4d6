"""Data safety: output-path guards, this run's temporaries, signals, and the memory bound.

The promise (docs/safety.md): a command writes only to a path it creates, or to a file or
folder dlpprep made before; never onto one of its own inputs, never into a folder it did not
make. Everything temporary is registered here and removed on error, exit or signal; nothing
else is ever removed.
"""

from __future__ import annotations

import atexit
import contextlib
import math
import os
import re
import signal
import stat
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Literal

import click

from dlpprep.errors import DlpprepError

# (shutil, tempfile and zipfile are imported where used: `dlpprep --help` starts faster)

FOLDER_MARKER = ".dlpprep-folder"  # in every PNG folder dlpprep writes
SIGNATURE = b"dlpprep:generated"  # embedded in the single files dlpprep writes
_SIGNATURE_SPAN = 64 * 1024  # where the signature is looked for: first and last 64 KB
# the only names a PNG folder written by dlpprep holds (a folder with anything else is refused)
_FOLDER_ENTRY = re.compile(r"(\d+\.png|preview\.png|run\.gcode|dlpprep\.json|\.dlpprep-folder)")

OutputKind = Literal["archive", "folder", "file"]


class OutputError(DlpprepError):
    """An output path that would overwrite or destroy something dlpprep did not make."""


# ------------------------------------------------------------------------------ temporaries


class Temporaries:
    """Paths this run created and has not kept: removed on error, exit or signal.

    Only the process that registered a path removes it (forked workers inherit the registry but
    never clean it up).
    """

    def __init__(self) -> None:
        self._paths: dict[Path, str] = {}
        self._pid = os.getpid()

    def add(self, path: Path, kind: Literal["file", "tree", "dir"]) -> Path:
        """Register ``path`` (a file, a folder tree this run made, or a folder removed if empty)."""
        self._paths[Path(path)] = kind
        return Path(path)

    def keep(self, path: Path) -> None:
        """The path is now a finished output: never remove it."""
        self._paths.pop(Path(path), None)

    def remove(self, path: Path) -> None:
        """Remove one registered temporary now (nothing happens for unregistered paths)."""
        kind = self._paths.pop(Path(path), None)
        if kind is not None:
            _remove(Path(path), kind)

    def cleanup(self) -> None:
        """Remove every registered temporary, newest first."""
        if os.getpid() != self._pid:
            return
        for path, kind in reversed(list(self._paths.items())):
            _remove(path, kind)
        self._paths.clear()

    def __contains__(self, path: object) -> bool:
        return isinstance(path, str | Path) and Path(path) in self._paths


def _remove(path: Path, kind: str) -> None:
    import shutil

    with contextlib.suppress(OSError):
        if kind == "file":
            path.unlink(missing_ok=True)
        elif kind == "tree":
            shutil.rmtree(path, ignore_errors=True)  # a folder this run created (registered)
        else:
            path.rmdir()  # only if still empty


TEMPORARIES = Temporaries()
atexit.register(TEMPORARIES.cleanup)


def make_temp_file(target: Path, keep_suffix: bool = False) -> tuple[int, Path]:
    """A registered temporary file beside ``target`` (``.NAME.XXXX.partial``, or with
    ``keep_suffix`` ``.NAME.XXXX.partial.EXT`` for writers that pick the format by extension)."""
    import tempfile

    suffix = ".partial" + (target.suffix if keep_suffix else "")
    with _cannot_write(target):
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix, dir=target.parent)
    return fd, TEMPORARIES.add(Path(tmp), "file")


def make_temp_dir(target: Path) -> Path:
    """A registered temporary folder beside ``target`` (``.NAME.XXXX.partial``)."""
    import tempfile

    with _cannot_write(target):
        tmp = tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".partial", dir=target.parent)
    return TEMPORARIES.add(Path(tmp), "tree")


@contextlib.contextmanager
def _cannot_write(target: Path) -> Iterator[None]:
    """An OSError while creating an output's temporary or folders as one line."""
    try:
        yield
    except OSError as e:
        raise OutputError(
            f"cannot write {target}: {e.strerror or e}",
            field="output",
            fix="choose a folder you can write to",
        ) from None


def remove_made_tree(path: Path) -> None:
    """Remove a folder tree only if this run created it (registered); otherwise refuse."""
    if Path(path) not in TEMPORARIES:
        raise RuntimeError(f"refusing to remove {path}: this run did not create it")
    TEMPORARIES.remove(Path(path))


def make_parents(path: Path) -> None:
    """Create the missing folders above ``path``; they are removed again if the run fails."""
    missing = []
    p = Path(path).parent
    while not p.exists():
        missing.append(p)
        p = p.parent
    for d in reversed(missing):
        with _cannot_write(path):
            d.mkdir()
        TEMPORARIES.add(d, "dir")


def keep_output(path: Path) -> None:
    """A finished output: it and the folders made for it stay."""
    TEMPORARIES.keep(path)
    for d in Path(path).parents:
        TEMPORARIES.keep(d)


def write_atomic(target: Path, data: bytes) -> Path:
    """Write ``data`` to a temporary beside ``target`` and rename it over ``target``."""
    target = Path(target)
    make_parents(target)
    fd, tmp = make_temp_file(target)
    try:
        with _cannot_write(target), os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
            os.chmod(tmp, 0o644)
            os.replace(tmp, target)
    finally:
        TEMPORARIES.remove(tmp)  # gone after the rename; removed if anything failed
    keep_output(target)
    return target


# ------------------------------------------------------------------------------ output guards


def claim_output(
    path: str | Path,
    kind: OutputKind,
    *,
    inputs: Iterable[str | Path | None] = (),
    field: str = "--output",
) -> Path:
    """Check before any work that writing ``path`` destroys nothing; return it absolute.

    Refused (exit 2, naming ``field`` and the path): one of ``inputs``; a folder holding an input;
    a path under an existing file or in a folder that cannot be written; a symbolic link; an
    existing file or folder that dlpprep did not write (no signature or marker).
    """
    p = Path(os.path.abspath(Path(path).expanduser()))
    _refuse_inputs(p, kind, inputs, field)
    _check_parent(p, field)
    if os.path.lexists(p):
        if p.is_symlink():
            raise OutputError(
                f"{p} is a symbolic link", field=field, fix="name the real file or a new path"
            )
        _check_existing(p, kind, field)
    return p


def _refuse_inputs(p: Path, kind: OutputKind, inputs, field: str) -> None:
    real = os.path.realpath(p)
    for i in inputs:
        if i is None:
            continue
        ri = os.path.realpath(Path(i).expanduser())
        if ri == real or _same_file(p, Path(ri)):  # hard links too
            raise OutputError(
                f"{p} is an input of this command", field=field, fix="choose another output path"
            )
        if kind == "folder" and ri.startswith(real.rstrip(os.sep) + os.sep):
            raise OutputError(
                f"{p} holds an input of this command ({i})",
                field=field,
                fix="choose another output folder",
            )


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _check_parent(p: Path, field: str) -> None:
    anc = p.parent
    while not os.path.lexists(anc):
        anc = anc.parent
    if not anc.is_dir():
        raise OutputError(
            f"{p} is under {anc}, which is a file", field=field, fix="choose another path"
        )
    if not os.access(anc, os.W_OK | os.X_OK):
        raise OutputError(
            f"cannot write in {anc} (permission denied)",
            field=field,
            fix="choose a folder you can write to",
        )
    import tempfile

    try:  # a read-only file system or /proc say yes to access(); a probe file tells the truth
        fd, probe = tempfile.mkstemp(prefix=".dlpprep-probe.", suffix=".partial", dir=anc)
        os.close(fd)
        TEMPORARIES.add(Path(probe), "file")
        TEMPORARIES.remove(Path(probe))
    except OSError as e:
        raise OutputError(
            f"cannot write in {anc}: {e.strerror or e}",
            field=field,
            fix="choose a folder you can write to",
        ) from None


def _check_existing(p: Path, kind: OutputKind, field: str) -> None:
    mode = p.stat().st_mode
    if kind == "folder":
        if not stat.S_ISDIR(mode):
            raise OutputError(
                f"{p} exists and is not a folder", field=field, fix="choose another path"
            )
        if not is_dlpprep_folder(p):
            raise OutputError(
                f"{p} is a folder dlpprep did not write (not empty, no {FOLDER_MARKER} marker, "
                "or holding other files)",
                field=field,
                fix="name a new or empty folder",
            )
        return
    if stat.S_ISDIR(mode):
        raise OutputError(f"{p} is a folder", field=field, fix="name a file")
    if not stat.S_ISREG(mode):
        raise OutputError(f"{p} is not a regular file", field=field, fix="choose another path")
    ours = is_dlpprep_archive(p) if kind == "archive" else carries_signature(p)
    if not ours:
        raise OutputError(
            f"{p} exists and was not written by dlpprep",
            field=field,
            fix="remove it yourself or choose another path",
        )


def is_dlpprep_folder(p: Path) -> bool:
    """An empty folder, or one holding dlpprep's marker and only the files dlpprep writes."""
    names = [e.name for e in os.scandir(p)]
    if not names:
        return True
    if FOLDER_MARKER not in names:
        return False
    return all(_FOLDER_ENTRY.fullmatch(n) and (p / n).is_file() for n in names)


def folder_entries(p: Path) -> list[Path]:
    """The files of a dlpprep PNG folder (checked again just before it is replaced)."""
    if not is_dlpprep_folder(p):
        raise OutputError(
            f"{p} changed while building and is no longer a folder dlpprep wrote",
            field="output.path",
            fix="name a new folder",
        )
    return [p / e.name for e in os.scandir(p)]


def is_dlpprep_archive(p: Path) -> bool:
    """A zip (ChiTuBox or SL1) that dlpprep wrote: it holds a ``dlpprep.json``."""
    import zipfile

    try:
        with zipfile.ZipFile(p) as zf:
            return "dlpprep.json" in zf.namelist()
    except (zipfile.BadZipFile, OSError, ValueError):
        return False


def carries_signature(p: Path) -> bool:
    """True when the file holds :data:`SIGNATURE` near its start or end (files dlpprep wrote)."""
    try:
        with open(p, "rb") as f:
            head = f.read(_SIGNATURE_SPAN)
            size = os.fstat(f.fileno()).st_size
            tail = b""
            if size > _SIGNATURE_SPAN:
                f.seek(max(_SIGNATURE_SPAN, size - _SIGNATURE_SPAN))
                tail = f.read()
    except OSError:
        return False
    return SIGNATURE in head or SIGNATURE in tail or is_dlpprep_archive(p)


def sign_png(data: bytes) -> bytes:
    """A PNG with a ``tEXt`` chunk ``Comment: dlpprep:generated`` after IHDR."""
    import struct
    import zlib

    if data[:8] != b"\x89PNG\r\n\x1a\n":
        return data
    end = 8 + 8 + struct.unpack(">I", data[8:12])[0] + 4  # signature, IHDR chunk
    body = b"tEXt" + b"Comment\0" + SIGNATURE
    chunk = struct.pack(">I", len(body) - 4) + body + struct.pack(">I", zlib.crc32(body))
    return data[:end] + chunk + data[end:]


def sign_text(text: str, comment: str = "<!-- {} -->") -> str:
    """Text output with the signature as a trailing comment (``{}`` is the signature)."""
    return text.rstrip("\n") + "\n" + comment.format(SIGNATURE.decode()) + "\n"


def sign_output(data: bytes, suffix: str) -> bytes:
    """``data`` of a file format with dlpprep's signature where the format has room for it
    (PNG text chunk, SVG/HTML comment, STL header, OBJ/PLY comment, GLB generator, zip
    comment); other formats unchanged (an existing such file is then never overwritten)."""
    suffix = suffix.lower()
    if suffix == ".png":
        return sign_png(data)
    if suffix in (".svg", ".html", ".htm"):
        return sign_text(data.decode("utf-8")).encode("utf-8")
    if suffix == ".obj":
        return b"# " + SIGNATURE + b"\n" + data
    if suffix == ".stl" and not data.startswith(b"solid"):
        return (SIGNATURE + b" preview").ljust(80, b" ") + data[80:]
    if suffix == ".ply" and data.startswith(b"ply\nformat "):  # comment after the format line
        end = data.index(b"\n", 4) + 1
        return data[:end] + b"comment " + SIGNATURE + b"\n" + data[end:]
    if suffix == ".glb":
        return _sign_glb(data)
    if suffix == ".3mf" and data[-22:-18] == b"PK\x05\x06" and data[-2:] == b"\0\0":
        return data[:-2] + len(SIGNATURE).to_bytes(2, "little") + SIGNATURE  # zip comment
    return data


def _sign_glb(data: bytes) -> bytes:
    """A binary glTF whose ``asset.generator`` names dlpprep (JSON chunk rewritten)."""
    import json
    import struct

    magic, version, _ = struct.unpack("<4sII", data[:12])
    n, kind = struct.unpack("<I4s", data[12:20])
    if magic != b"glTF" or kind != b"JSON":
        return data
    doc = json.loads(data[20 : 20 + n])
    doc.setdefault("asset", {})["generator"] = f"{SIGNATURE.decode()} (trimesh)"
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    rest = data[20 + n :]
    total = 12 + 8 + len(js) + len(rest)
    return (
        struct.pack("<4sII", magic, version, total) + struct.pack("<I4s", len(js), kind) + js + rest
    )


# ------------------------------------------------------------------------------ names


def safe_file_stem(name: str) -> str:
    """A job name usable as a file name: no path separators, no ``..``, no leading dot."""
    s = re.sub(r"[\x00-\x1f/\\:]+", "_", name)
    s = s.replace("..", "_").strip(" .")
    return s[:120] or "job"


# ------------------------------------------------------------------------------ signals

EXIT_CODES = {
    getattr(signal, name): code
    for name, code in (("SIGINT", 130), ("SIGTERM", 143), ("SIGHUP", 129))
    if hasattr(signal, name)  # no SIGHUP on Windows
}


class Interrupted(KeyboardInterrupt):
    """A signal ended the command (SIGINT, SIGTERM, SIGHUP); unwinding removes temporaries."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return EXIT_CODES.get(self.signum, 128 + self.signum)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name


def _raise_interrupted(signum: int, _frame) -> None:
    ignore_signals()  # a second signal must not interrupt the cleanup
    raise Interrupted(signum)


def install_signal_handlers() -> None:
    """SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` in the main thread."""
    with contextlib.suppress(ValueError):  # not the main thread: leave signals alone
        for s in EXIT_CODES:
            signal.signal(s, _raise_interrupted)


def ignore_signals() -> None:
    """Ignore SIGINT, SIGTERM and SIGHUP from now on (while cleaning up and exiting)."""
    with contextlib.suppress(ValueError):
        for s in EXIT_CODES:
            signal.signal(s, signal.SIG_IGN)


@contextlib.contextmanager
def signals_blocked() -> Iterator[None]:
    """Hold SIGINT/SIGTERM/SIGHUP while forking workers (they start with them blocked)."""
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - Windows
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, set(EXIT_CODES))
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def worker_signals() -> None:
    """In a worker: ignore SIGINT (the parent decides), die quietly on SIGTERM/SIGHUP."""
    for s in EXIT_CODES:
        signal.signal(s, signal.SIG_IGN if s == signal.SIGINT else signal.SIG_DFL)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, set(EXIT_CODES))


# ------------------------------------------------------------------------------ memory

MAX_SIDE_PX = 65535  # PNG allows more; no printer or archive header here needs it
MAX_FRAME_PX = 200_000_000  # hard cap on one layer image (a 16K × 12K projector)
MAX_LAYERS = 200_000
# bytes one rendering process holds per frame pixel (masks, float32 coordinates and fields,
# anti-aliasing and skin distance-transform temporaries): measured peak RSS growth per pixel of
# a full-HD layer was 5 (none), 14 (supersample), 24 (gradient), 111 (gradient + skin) B/px by
# benchmarks/bench_safety.py
WORK_BYTES_PER_PX = 128


def available_memory_bytes() -> int | None:
    """MemAvailable from /proc/meminfo (Linux), else physical memory, else None."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def check_frame(resolution: tuple[int, int], field: str, processes: int = 1) -> None:
    """Refuse a frame that cannot be held (per side, hard cap, or ``processes`` × working set)."""
    rx, ry = resolution
    if max(rx, ry) > MAX_SIDE_PX or rx * ry > MAX_FRAME_PX:
        raise DlpprepError(
            f"a {rx} × {ry} px frame is beyond dlpprep's limit ({MAX_SIDE_PX} px a side, "
            f"{MAX_FRAME_PX:,} px a frame)",
            field=field,
            fix="give the projector's real resolution",
        )
    need = rx * ry * WORK_BYTES_PER_PX * processes
    avail = available_memory_bytes()
    if avail is not None and need > avail:
        raise DlpprepError(
            f"rendering {rx} × {ry} px frames in {processes} process(es) needs about "
            f"{need / 2**30:.1f} GiB, this machine has {avail / 2**30:.1f} GiB available",
            field=field if processes == 1 else "--jobs",
            fix="use fewer worker processes (--jobs)" if processes > 1 else "a smaller projector",
        )


def processes_that_fit(resolution: tuple[int, int], wanted: int) -> int:
    """At most ``wanted`` rendering processes, fewer if their frames would not fit in memory."""
    per = resolution[0] * resolution[1] * WORK_BYTES_PER_PX
    avail = available_memory_bytes()
    if avail is None or per <= 0:
        return wanted
    return max(1, min(wanted, avail // per))


def check_layer_count(layers: int, field: str = "layer_um") -> None:
    """Refuse a job with more layers than any printer prints (before any allocation)."""
    if layers > MAX_LAYERS:
        raise DlpprepError(
            f"{layers:,} layers is above the limit of {MAX_LAYERS:,}",
            field=field,
            fix="use a thicker layer",
        )


# ------------------------------------------------------------------------------ CLI numbers


class FiniteFloat(click.ParamType):
    """A click float that refuses NaN and infinity, and values outside [min, max]."""

    name = "number"

    def __init__(
        self, min: float | None = None, max: float | None = None, min_open: bool = False
    ) -> None:
        self.min, self.max, self.min_open = min, max, min_open

    def convert(self, value, param, ctx) -> float:
        try:
            x = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not math.isfinite(x):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        low_bad = self.min is not None and (x <= self.min if self.min_open else x < self.min)
        if low_bad or (self.max is not None and x > self.max):
            lo = "-∞" if self.min is None else f"{self.min:g}"
            hi = "∞" if self.max is None else f"{self.max:g}"
            bracket = "(" if self.min_open else "["
            self.fail(f"{value!r} is not in {bracket}{lo}, {hi}]", param, ctx)
        return x
