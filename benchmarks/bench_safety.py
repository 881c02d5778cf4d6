"""The numbers behind dlpprep.safety's bounds: working memory per frame pixel, bounded inflate.

    python benchmarks/bench_safety.py

1. Peak RSS growth of one rendering process per full-HD frame pixel, for each anti-aliasing
   mode and with a skin (the basis of ``safety.WORK_BYTES_PER_PX``), each in a fresh process;
2. a 1000 × 1000 px PNG whose stream inflates to 200 MB: memory and time of inspect's decoder
   (refused) against an unbounded inflate, each in a fresh process;
3. parsing run.gcode (the one parser, ``export.chitubox.parse_run_gcode``): dlpprep's own
   G-code repeated to 32 MB, short ``G1`` lines just under the line limit and past it; peak RSS
   growth and time, each in a fresh process.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

_RENDER = """
import resource, sys
from pathlib import Path
from dlpprep.build import resolve
from dlpprep.memory import reuse_freed_memory
from dlpprep.export.png import encode_gray
from dlpprep.job import parse_job
aa, skin = sys.argv[1], float(sys.argv[2])
job = {"name": "m", "printer": "generic-dlp-1080p", "object": {"box": {"size_mm": [90, 50, 2]}},
       "scaffold": {"pore_um": 700, "strut_um": 300, "skin_um": skin}, "layer_um": 50,
       "slicing": {"antialias": aa}}
spec, base = parse_job(job, Path("."))
j = resolve(spec, base, Path("unused.zip"))
reuse_freed_memory()
s = j.setup.slicer()
r0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
for k in range(0, j.layer_count, 4):
    encode_gray(s.layer(k))
r1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(f"{(r1 - r0) / (1920 * 1080):.1f}")
"""

_BOMB = """
import resource, struct, sys, time, zlib
def chunk(k, d):
    return struct.pack(">I", len(d)) + k + d + struct.pack(">I", zlib.crc32(k + d))
idat = zlib.compress(bytes(200_000_000), 9)
png = (b"\\x89PNG\\r\\n\\x1a\\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 1000, 1000, 8, 0, 0, 0, 0))
       + chunk(b"IDAT", idat) + chunk(b"IEND", b""))
del idat
import numpy, PIL.Image
from dlpprep.inspect import readers
r0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t = time.perf_counter()
if sys.argv[1] == "unbounded":  # what the reader did before: one inflate, no cap (ISA-L)
    try:
        from isal.isal_zlib import decompress
    except ImportError:
        decompress = zlib.decompress
    decompress(png[41:-16])
else:
    try:
        readers.decode_layer(png, "bomb.png", (1000, 1000))
    except Exception:
        pass
dt = time.perf_counter() - t
print(f"{len(png) / 1e3:.0f} KB PNG: {(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - r0) / 1024:.1f} MB, {dt * 1000:.1f} ms")
"""  # noqa: E501


_GCODE = """
import resource, sys, time
from dlpprep.errors import ArchiveError
from dlpprep.export.chitubox import parse_run_gcode
from dlpprep.export.reading import MAX_GCODE_LINES
from dlpprep.sim.synthetic import job_gcode
kind = sys.argv[1]
if kind == "real":
    one = job_gcode(1000, exposure_s=8.0, burn_in_layers=3, burn_in_s=30.0)
    text = one * (32 * 2**20 // len(one))
else:
    n = MAX_GCODE_LINES - 10 if kind == "under" else 2 * MAX_GCODE_LINES
    text = ";LAYER_START:0\\n" + "G1\\n" * n
r0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t = time.perf_counter()
try:
    what = f"{len(parse_run_gcode(text).layers):,} layers"
except ArchiveError:
    what = "refused"
dt = time.perf_counter() - t
grow = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - r0) / 1024
lines = text.count(chr(10))
print(f"{len(text) / 2**20:.0f} MB, {lines:,} lines: {what}, {grow:.0f} MB, {dt:.2f} s")
"""


def _run(code: str, *args: str) -> str:
    env = {"PYTHONPATH": str(REPO)}
    out = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, env=env, check=True
    )
    return out.stdout.strip()


def main() -> None:
    print("rendering working set, peak RSS growth per full-HD frame pixel:")
    for aa, skin in (("none", "0"), ("supersample", "0"), ("gradient", "0"), ("gradient", "200")):
        print(f"  {aa:12s} skin {skin:>3s} µm: {_run(_RENDER, aa, skin)} B/px")
    print("decompression bomb (stream inflating to 200 MB):")
    for how in ("unbounded", "decode_layer"):
        print(f"  {how:12s}: {_run(_BOMB, how)}")
    print("run.gcode parse, peak RSS growth and time:")
    for kind in ("real", "under", "over"):
        print(f"  {kind:5s}: {_run(_GCODE, kind)}")


if __name__ == "__main__":
    main()
