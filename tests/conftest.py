"""Shared test helpers: run the CLI as a user types it, write small job files."""

from __future__ import annotations

import struct
import subprocess
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"


def run_cli(
    *args: str, cwd: Path | None = None, check: bool = False
) -> subprocess.CompletedProcess:
    """Run ``dlpprep ARGS`` in a subprocess (the installed console script's module)."""
    proc = subprocess.run(
        [sys.executable, "-m", "dlpprep", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
    )
    if check and proc.returncode != 0:
        raise AssertionError(f"dlpprep {' '.join(map(str, args))} failed:\n{proc.stderr}")
    return proc


def small_printer(px: int = 200, py: int = 200, pitch_um: float = 50.0) -> dict:
    """printer_overrides that shrink a profile to a small projector for fast tests."""
    return {
        "projector": {"resolution_px": [px, py], "pixel_pitch_um": [pitch_um, pitch_um]},
        "build": {"area_mm": [px * pitch_um / 1000, py * pitch_um / 1000]},
    }


@pytest.fixture
def write_job(tmp_path: Path):
    """Write a job mapping to tmp_path/<name>.yaml and return its path."""

    def _write(job: dict, name: str = "job") -> Path:
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(job, sort_keys=False), encoding="utf-8")
        return path

    return _write


def rezip(
    src: Path,
    dst: Path,
    edit: Callable[[str, bytes], bytes],
    deflate: frozenset[str] | set[str] = frozenset(),
) -> Path:
    """Copy a zip member by member through ``edit(name, data)``; the members named in
    ``deflate`` deflated, the others stored as in src."""
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(dst, "w") as zo:
        for info in zi.infolist():
            data = edit(info.filename, zi.read(info))
            if info.filename in deflate:
                info.compress_type = zipfile.ZIP_DEFLATED
            zo.writestr(info, data)
    return dst


def flip_member_bytes(src: Path, dst: Path, member: str, at: list[int]) -> Path:
    """src copied to dst with the bytes at offsets ``at`` of ``member``'s stored (compressed)
    data inverted: its CRC, or its deflate stream, no longer holds."""
    data = bytearray(src.read_bytes())
    with zipfile.ZipFile(src) as z:
        info = z.getinfo(member)
    off = info.header_offset  # local header: 30 bytes, then the name and the extra field
    n, e = struct.unpack("<HH", data[off + 26 : off + 30])
    for k in at:
        data[off + 30 + n + e + k] ^= 0xFF
    dst.write_bytes(bytes(data))
    return dst
