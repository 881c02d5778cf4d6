"""Vertebra (mesh object) benchmark: layers/s of `dlpprep build`, and the issue-3 accuracy checks.

    python benchmarks/bench_mesh.py [--job examples/vertebra-L2.yaml] [--check-layers 40]
                                    [--json benchmarks/results/mesh.json]

1. `dlpprep build JOB -q` in a fresh process (as a user runs it); layers/s from its own report
   (slicing and writing, without start-up and the post-build checks);
2. solid volume over all layers vs mesh volume × the design's solid fraction;
3. on evenly spaced layers: solid pixels more than one pixel outside trimesh's own section
   polygons (shapely, buffered by one pixel) — must be 0.
Run it on an otherwise idle machine: the speed is wall-clock.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--job", default=str(REPO / "examples" / "vertebra-L2.yaml"))
    ap.add_argument("--check-layers", type=int, default=40)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()

    import shapely
    import trimesh

    from dlpprep.build import resolve
    from dlpprep.job import load_job
    from dlpprep.slicer import Slicer

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.zip"
        t0 = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-m", "dlpprep", "build", a.job, "-q", "-o", str(out)],
            capture_output=True,
            text=True,
            check=True,
        )
        wall = time.perf_counter() - t0
    m = re.search(r"(\d+) layers, ([\d.]+) s, (\d+) layers/s", proc.stderr.replace("\n", " "))
    vol = float(re.search(r"solid volume ([\d.]+) mm³", proc.stderr).group(1))
    layers, secs = int(m.group(1)), float(m.group(2))

    spec, base = load_job(a.job)
    job = resolve(spec, base)
    setup = job.setup.part
    want = setup.shape.volume_mm3 * (1 - job.design.porosity)
    s = Slicer(setup)
    pl = setup.placement
    shape = setup.shape
    posed = trimesh.Trimesh(
        shape.vertices @ pl.rotation.T + pl.translation, shape.faces, process=False
    )
    p = max(s.px, s.py)
    outside = checked = 0
    for k in np.linspace(0, layers - 1, a.check_layers).round().astype(int):
        z = setup.layer_z(int(k))
        solid = s.window_mask(int(k)) > 0
        sec = posed.section(plane_origin=[0, 0, z], plane_normal=[0, 0, 1])
        rr, cc = np.nonzero(solid)
        if sec is None:
            outside += len(rr)
            continue
        planar, _ = sec.to_2D(to_2D=np.eye(4))
        region = shapely.union_all(list(planar.polygons_full)).buffer(p * 1.0001)
        outside += int(np.count_nonzero(~shapely.contains_xy(region, s.xs[cc], s.ys[rr])))
        checked += len(rr)
    res = {
        "job": a.job,
        "triangles": shape.triangle_count,
        "window_px": [s.r1 - s.r0, s.c1 - s.c0],
        "layers": layers,
        "slice_write_s": secs,
        "layers_per_s": layers / secs,
        "wall_s_with_startup_and_checks": wall,
        "volume_mm3": vol,
        "expected_volume_mm3": want,
        "volume_error": vol / want - 1,
        "outside_check_layers": a.check_layers,
        "solid_pixels_checked": checked,
        "solid_pixels_over_one_px_outside": outside,
    }
    for k, v in res.items():
        print(f"{k:34s} {v:.4g}" if isinstance(v, float) else f"{k:34s} {v}")
    print(
        f"target ≥ 30 layers/s: {'met' if res['layers_per_s'] >= 30 else 'NOT met'}; "
        f"volume within 2 %: {'yes' if abs(res['volume_error']) < 0.02 else 'NO'}; "
        f"outside pixels: {'none' if outside == 0 else outside}"
    )
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
