"""The supported plate's cost, phase by phase: resolve, the sequential plate pass (prune, stub
tips, islands) and the render of one layer, in this process; then optionally the whole build.

    python benchmarks/bench_plate.py [examples/vertebra-L2.yaml] [--every 10] [--build]

Timed here, never in the tests. Run it on an otherwise idle machine: the numbers are wall-clock.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from dlpprep.build import _init_worker, _render, resolve  # noqa: E402
from dlpprep.islands import SPECK_PX  # noqa: E402
from dlpprep.job import load_job  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("job", nargs="?", default=str(REPO / "examples" / "vertebra-L2.yaml"))
    ap.add_argument("--every", type=int, default=10, help="render every n-th layer")
    ap.add_argument("--build", action="store_true", help="also time `dlpprep build` (defaults)")
    a = ap.parse_args()
    t0 = time.perf_counter()
    spec, base = load_job(a.job)
    job = resolve(spec, base, Path(tempfile.gettempdir()) / "bench-plate.zip")
    t1 = time.perf_counter()
    setup = job.setup
    setup.prepare()
    t2 = time.perf_counter()
    n = setup.layer_count
    _init_worker(setup, 8)
    picked = range(0, n, max(1, a.every))
    for k in picked:
        _render(k)
    t3 = time.perf_counter()
    st = setup.stats
    print(f"{Path(a.job).name}: {n} layers, window {setup.slicer().window}")
    print(f"resolve            {t1 - t0:7.2f} s")
    print(f"plate pass         {t2 - t1:7.2f} s  ({(t2 - t1) / n * 1e3:.1f} ms/layer)")
    print(f"render (1 process) {(t3 - t2) / len(picked) * 1e3:7.1f} ms/layer")
    print(
        f"pillars {sum(p['supports'] for p in st['parts'])} "
        f"(stubs {sum(p['stub_supports'] for p in st['parts'])}), "
        f"pruned {st['pruned_mm3']:.3f} mm³, islands ≥ 3 px "
        f"{sum(1 for i in setup.islands if i.pixels >= SPECK_PX)}"
    )
    if a.build:
        with tempfile.TemporaryDirectory() as d:
            t = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "dlpprep", "build", a.job, "-o", f"{d}/b.zip", "-q"],
                check=True,
                cwd=REPO,
                env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
            )
            print(f"dlpprep build      {time.perf_counter() - t:7.2f} s (end to end)")


if __name__ == "__main__":
    main()
