"""Speed and memory of the as-printed simulation on full-HD layers (target ≥ 20 layers/s at
4 z-samples, memory flat in the layer count).

    python benchmarks/bench_simulate.py [--layers 600] [--z-samples 4]

Builds a near-full-frame gyroid box on the 1920 × 1080 reference printer (the benchmark job of
benchmarks/run.py), then times, each in a fresh process with its peak RSS:
- ``predict``: read + decode + dose model + cure test of every layer (the streaming core);
- ``dlpprep simulate --no-features``: the command as a user runs it (inspect's pass included).
Both are repeated on a stack a quarter as tall, so that flat memory shows as equal RSS.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from benchmarks.run import FULL_FRAME_JOB, write_job  # noqa: E402

CORE = """
import json, resource, sys, time
sys.path.insert(0, {repo!r})
import numpy as np
from dlpprep.inspect import open_archive
from dlpprep.asprinted.archive import model_for
from dlpprep.asprinted.simulate import predict, window_of
a = open_archive({path!r})
m = model_for(a, None, None, {n})
t = time.perf_counter()
w = a.resolution_px
cured = 0
for p in predict(a.iter_layers(), a.layer_exposure_s, m, (0, w[1], 0, w[0])):
    cured += int(np.count_nonzero(p.cured))
dt = time.perf_counter() - t
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({{"seconds": dt, "layers": a.layer_count, "peak_rss_mb": rss, "cured": cured}}))
"""


def build(folder: Path, height_mm: float) -> Path:
    job = {
        **FULL_FRAME_JOB,
        "resin": "ppf-def",
        "object": {"box": {"size_mm": [94, 52, height_mm]}},
    }
    path = write_job(folder, job, f"bench-{height_mm:g}")
    out = folder / f"bench-{height_mm:g}.zip"
    subprocess.run(
        [sys.executable, "-m", "dlpprep", "build", str(path), "-o", str(out), "-q", "--no-check"],
        check=True,
        cwd=REPO,
    )
    return out


def core(archive: Path, n: int) -> dict:
    code = CORE.format(repo=str(REPO), path=str(archive), n=n)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(r.stdout)


def command(archive: Path, n: int) -> dict:
    code = (
        "import resource, subprocess, sys, time, json;"
        "t=time.perf_counter();"
        f"subprocess.run([sys.executable,'-m','dlpprep','simulate',{str(archive)!r},"
        f"'--no-features','-q','--z-samples','{n}'],check=True,capture_output=True,cwd={str(REPO)!r});"
        "dt=time.perf_counter()-t;"
        "ru=resource.getrusage(resource.RUSAGE_CHILDREN);"
        "print(json.dumps({'seconds':dt,'peak_rss_mb':ru.ru_maxrss/1024}))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(r.stdout)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--layers", type=int, default=600)
    ap.add_argument("--z-samples", type=int, default=4)
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for layers in (args.layers // 4, args.layers):
            arc = build(Path(tmp), layers * 0.05)
            t0 = time.perf_counter()
            c = core(arc, args.z_samples)
            e = command(arc, args.z_samples)
            rows.append((layers, c, e, time.perf_counter() - t0))
    print(
        f"{'layers':>7} {'core layers/s':>14} {'core RSS MB':>12} {'command s':>10} "
        f"{'command layers/s':>17} {'command RSS MB':>15}"
    )
    for layers, c, e, _ in rows:
        print(
            f"{layers:7d} {layers / c['seconds']:14.1f} {c['peak_rss_mb']:12.0f} "
            f"{e['seconds']:10.2f} {layers / e['seconds']:17.1f} {e['peak_rss_mb']:15.0f}"
        )


if __name__ == "__main__":
    main()
