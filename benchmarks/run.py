"""dlpprep benchmarks: speed and memory against the floors and the mesh route, in one run.

    python benchmarks/run.py [--quick] [--json benchmarks/results/latest.json]

Prints a table with ratios and writes the numbers as JSON. Timed here, never in the tests.
Each end-to-end figure is `dlpprep build` run as a user runs it (a fresh process, start-up
included). Run it on an otherwise idle machine: the numbers are wall-clock.
"""

from __future__ import annotations

import argparse
import atexit
import io
import json
import multiprocessing as mp
import os
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from dlpprep.build import resolve  # noqa: E402
from dlpprep.design.lattices.gyroid import GYROID  # noqa: E402
from dlpprep.design.tpms import separable_layer  # noqa: E402
from dlpprep.export.png import DEFLATE_BACKEND, encode_gray, encode_gray_rows  # noqa: E402
from dlpprep.job import parse_job  # noqa: E402
from dlpprep.slicer import Slicer  # noqa: E402

FULL_FRAME_JOB = {
    "name": "bench-1080p",
    "printer": "generic-dlp-1080p",
    "object": {"box": {"size_mm": [94, 52, 30]}},  # near full frame: 1880 × 1040 of 1920 × 1080
    "scaffold": {"pore_um": 1400, "strut_um": 400},
    "layer_um": 50,
}


def write_job(folder: Path, job: dict, name: str) -> Path:
    import yaml

    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(job, sort_keys=False))
    return path


def timed_cli(*args: str) -> dict:
    """`dlpprep ARGS` in a fresh process: wall time (s) and peak RSS (MB) of it and its
    workers; an error if it fails."""
    code = (
        "import resource, subprocess, sys, time, json;"
        "t=time.perf_counter();"
        f"r=subprocess.run([sys.executable,'-m','dlpprep',*{list(args)!r}],"
        "capture_output=True,text=True);"
        "dt=time.perf_counter()-t;"
        "ru=resource.getrusage(resource.RUSAGE_CHILDREN);"
        "print(json.dumps({'rc':r.returncode,'s':dt,'maxrss_mb':ru.ru_maxrss/1024,"
        "'stderr':r.stderr[-2000:]}))"
    )
    env = dict(os.environ, PYTHONPATH=str(REPO))
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    )
    res = json.loads(done.stdout)
    if res["rc"] != 0:
        raise RuntimeError(res["stderr"])
    return res


def run_build(job_path: Path, out: Path, *args: str) -> dict:
    """`dlpprep build` in a fresh process (:func:`timed_cli`), with its layers per second."""
    res = timed_cli("build", str(job_path), "-o", str(out), "-q", *args)
    with zipfile.ZipFile(out) as zf:
        res["layers"] = sum(1 for n in zf.namelist() if n[:-4].isdigit())
    res["layers_per_s"] = res["layers"] / res["s"]
    return res


# ----------------------------------------------------------------------------- floors

_MASKS: list[np.ndarray] = []


def _pillow(i: int) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(_MASKS[i % len(_MASKS)]).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def _fast(i: int) -> bytes:
    return encode_gray(_MASKS[i % len(_MASKS)])


def _rows(i: int) -> bytes:
    return encode_gray_rows(_MASKS[i % len(_MASKS)])  # masks laid out as PNG rows already


def encode_floor(encoder, n: int, procs: int = 2) -> tuple[float, int]:
    """Encode the pre-rendered masks on `procs` processes and store them in a zip."""
    t = time.perf_counter()
    size = 0
    with tempfile.TemporaryFile() as f, zipfile.ZipFile(f, "w") as zf:
        ctx = mp.get_context("fork")
        with ctx.Pool(procs) as pool:
            for i, png in enumerate(pool.imap(encoder, range(n), chunksize=4)):
                zf.writestr(f"{i + 1}.png", png, compress_type=zipfile.ZIP_STORED)
                size += len(png)
    return n / (time.perf_counter() - t), size // max(n, 1)


# ----------------------------------------------------------------------------- field


def field_timings(job) -> dict:
    s = Slicer(job.setup.part)
    d = job.design
    z = job.setup.part.layer_z(100)
    a, b, c = job.setup.part.placement.layer_affine(z)
    xs = (np.arange(1920) + 0.5) * 0.05
    ys = (np.arange(1080) + 0.5) * 0.05

    def separable():
        return separable_layer(d.poly, d.period_coefficient_per_mm, a, b, c, xs, ys).value()

    def naive():
        x, y = np.meshgrid(xs, ys)
        p = [a[k] * x + b[k] * y + c[k] for k in range(3)]
        return GYROID.evaluate(*p, d.period_coefficient_per_mm)

    def best(f, n):
        f()
        times = []
        for _ in range(n):
            t = time.perf_counter()
            f()
            times.append(time.perf_counter() - t)
        return min(times) * 1000

    err = float(np.abs(separable().astype(np.float64) - naive()).max())
    img = s.layer(100)
    from PIL import Image

    def pil():
        buf = io.BytesIO()
        Image.fromarray(img).save(buf, format="PNG", compress_level=1)
        return buf.getvalue()

    return {
        "separable_ms": best(separable, 20),
        "naive_ms": best(naive, 3),
        "max_abs_difference": err,
        "layer_mask_ms": best(lambda: s.layer(100), 10),
        "png_fast_ms": best(lambda: encode_gray(img), 20),
        "png_zlib_ms": best(lambda: encode_gray(img, backend="zlib"), 20),
        "png_pillow_ms": best(pil, 10),
        "png_fast_bytes": len(encode_gray(img)),
        "png_pillow_bytes": len(pil()),
    }


# ----------------------------------------------------------------------------- mesh route


def mesh_route(n_layers: int = 100) -> dict:
    """Marching cubes of a 10 mm gyroid cube at the pixel pitch, then trimesh section + fill."""
    import trimesh
    from skimage import measure

    from dlpprep.design import design_scaffold

    d = design_scaffold("gyroid", 1400, 400)
    pitch = 0.05
    t0 = time.perf_counter()
    g = (np.arange(202) - 0.5) * pitch  # one voxel of padding each side: a closed surface
    x, y, z = np.meshgrid(g, g, g, indexing="ij", sparse=True)
    field = GYROID.evaluate(x, y, z, d.period_coefficient_per_mm) - d.level_constant
    inside = (x > 0) & (x < 10) & (y > 0) & (y < 10) & (z > 0) & (z < 10)
    field = np.where(inside, field, 1.0).astype(np.float32)
    verts, faces, _, _ = measure.marching_cubes(field, 0.0, spacing=(pitch,) * 3)
    mesh = trimesh.Trimesh(verts + g[0], faces, process=False)
    t_mesh = time.perf_counter() - t0
    t1 = time.perf_counter()
    from skimage.draw import polygon as fill_polygon

    for k in range(n_layers):
        zk = (k + 0.5) * 10 / n_layers
        sec = mesh.section(plane_origin=[0, 0, zk], plane_normal=[0, 0, 1])
        img = np.zeros((200, 200), dtype=bool)
        if sec is not None:
            for loop in sec.discrete:
                rows, cols = loop[:, 1] / pitch - 0.5, loop[:, 0] / pitch - 0.5
                rr, cc = fill_polygon(rows, cols, (200, 200))
                img[rr, cc] ^= True
    t_slice = (time.perf_counter() - t1) / n_layers * 200
    return {
        "triangles": int(len(faces)),
        "mesh_s": t_mesh,
        "slice_200_layers_s": t_slice,
        "total_s": t_mesh + t_slice,
    }


# ----------------------------------------------------------------------------- 12K, grey, checks

K12_JOB = {
    "name": "bench-12k",
    "printer": "generic-dlp-1080p",
    "printer_overrides": {
        "projector": {"resolution_px": [11520, 5120], "pixel_pitch_um": [19, 19]},
        "build": {"area_mm": [218.88, 97.28]},
    },
    "object": {"box": {"size_mm": [200, 90, 2]}},  # 10526 × 4737 px of 11520 × 5120
    "scaffold": {"pore_um": 1400, "strut_um": 400},
    "layer_um": 50,
}


def slope(
    tmp: Path, job: dict, name: str, heights_mm: tuple[float, float], *args, repeat: int = 3
) -> dict:
    """layers/s between two heights of one job (start-up cancels). The two heights are built
    in turn, ``repeat`` times (low, high, low, high, ...), so both see the same host speed
    (this machine's drifts from minute to minute; all low runs first let a drift between them
    and the high runs bend the slope); the slope from each height's fastest run, the same
    from the slowest runs, each pair's own slope, and the taller's peak RSS."""
    jobs = []
    for h in heights_mm:
        size = list(job["object"]["box"]["size_mm"][:2]) + [h]
        jobs.append(write_job(tmp, dict(job, object={"box": {"size_mm": size}}), f"{name}{h:g}"))
    tries: list[list[dict]] = [[], []]
    for _ in range(repeat):
        for which, p in enumerate(jobs):
            out = tmp / f"{p.stem}.zip"
            tries[which].append(run_build(p, out, "--jobs", "2", *args))
            out.unlink()
    lo, hi = (min(t, key=lambda r: r["s"]) for t in tries)
    n = hi["layers"] - lo["layers"]
    slowest = [max(r["s"] for r in t) for t in tries]
    return {
        "layers": [lo["layers"], hi["layers"]],
        "s": [lo["s"], hi["s"]],
        "layers_per_s": n / (hi["s"] - lo["s"]),
        "layers_per_s_slowest": n / (slowest[1] - slowest[0]),
        "pair_layers_per_s": [n / (b["s"] - a["s"]) for a, b in zip(*tries, strict=True)],
        "maxrss_mb": hi["maxrss_mb"],
        "runs_per_height": repeat,
    }


def _pairs(res: dict, fmt: str) -> str:
    """A slope's per-pair values, in run order, as 'a/b/c'."""
    return "/".join(format(v, fmt) for v in res["pair_layers_per_s"])


def render_cpu_ms(job: dict, tmp: Path, n: int) -> float:
    """Median CPU ms of one layer as a render worker makes it (mask into the frame's PNG rows,
    then deflate), in this process: CPU time depends far less on other load than wall time."""
    import statistics

    from dlpprep.export.png import encode_gray_rows

    spec, _ = parse_job(job, tmp)
    s = Slicer(resolve(spec, tmp).setup.part)
    w, h = s.setup.printer.resolution
    rows = np.zeros((h, w + 1), dtype=np.uint8)
    r0, r1, c0, c1 = s.window
    win = rows[r0:r1, 1 + c0 : 1 + c1]
    binary = s.setup.antialias == "none"
    times = []
    for i in range(n + 1):
        k = (i * 7) % s.setup.layer_count
        t = time.process_time()
        if binary:
            s.binary_into(k, win)
        else:
            win[...] = s.window_mask(k)
        encode_gray_rows(rows)
        if i:  # the first layer warms up
            times.append(time.process_time() - t)
    return statistics.median(times) * 1000


def frame_and_grey_rows(tmp: Path, quick: bool, out: dict) -> list[tuple[str, str, str]]:
    """12K frames against their encode floor; gradient AA against binary on the same job."""
    rows = []
    hk = (1.0, 2.0) if quick else (2.0, 6.0)
    k12 = slope(tmp, K12_JOB, "k12_", hk, "--no-check")
    spec, _ = parse_job(K12_JOB, tmp)
    s = Slicer(resolve(spec, tmp).setup.part)
    for k in (3, 11, 19):  # 3 masks of 59 MB, laid out as PNG rows, encoded in turn
        m = s.layer(k)
        buf = np.zeros((m.shape[0], m.shape[1] + 1), dtype=np.uint8)
        buf[:, 1:] = m
        _MASKS.append(buf)
    n = 12 if quick else 30
    floor, kb = encode_floor(_rows, n)
    _MASKS.clear()
    out["build_12k_binary"], out["floor_12k_encode_zip_layers_per_s"] = k12, floor
    rows.append(
        (
            f"build 11520×5120 binary (19 µm, 200 × 90 mm), slope {hk[0]:g}→{hk[1]:g} mm",
            f"{k12['layers_per_s']:.1f} layers/s",
            f"target ≥ 20; slowest runs {k12['layers_per_s_slowest']:.1f}; pairs "
            f"{_pairs(k12, '.1f')}; {k12['maxrss_mb']:.0f} MB peak (target < 600)",
        )
    )
    rows.append(
        (
            "  floor: deflate + zip of rendered 12K masks, 2 processes",
            f"{floor:.1f} layers/s",
            f"{kb / 1024:.0f} KB/layer; build reaches {k12['layers_per_s'] / floor:.0%}",
        )
    )
    hd = (2.0, 6.0) if quick else (4.0, 24.0)  # 400 layers apart: start-up noise is small
    binary = slope(tmp, FULL_FRAME_JOB, "bin_", hd, "--no-check")
    aa = slope(
        tmp, dict(FULL_FRAME_JOB, slicing={"antialias": "gradient"}), "aa_", hd, "--no-check"
    )
    out["build_gradient_aa_slope"], out["build_binary_slope"] = aa, binary
    rows.append(
        (
            f"build 1920×1080 anti-aliased (gradient), slope {hd[0]:g}→{hd[1]:g} mm",
            f"{aa['layers_per_s']:.0f} layers/s",
            f"target ≥ 100; slowest runs {aa['layers_per_s_slowest']:.0f}; pairs "
            f"{_pairs(aa, '.0f')}; floor: binary, same job {binary['layers_per_s']:.0f} layers/s",
        )
    )
    n = 8 if quick else 30
    cpu = {
        "12k_binary": render_cpu_ms(K12_JOB, tmp, n),
        "full_hd_gradient": render_cpu_ms(
            dict(FULL_FRAME_JOB, slicing={"antialias": "gradient"}), tmp, n
        ),
        "full_hd_binary": render_cpu_ms(FULL_FRAME_JOB, tmp, n),
    }
    out["render_cpu_ms_per_layer"] = cpu
    rows.append(
        (
            "  render + deflate CPU per layer, one process: 12K binary",
            f"{cpu['12k_binary']:.1f} ms",
            f"≤ {2000 / cpu['12k_binary']:.0f} layers/s on 2 idle cores (before zip and checks)",
        )
    )
    rows.append(
        (
            "  same, full-HD gradient AA | binary",
            f"{cpu['full_hd_gradient']:.1f} | {cpu['full_hd_binary']:.1f} ms",
            f"AA ≤ {2000 / cpu['full_hd_gradient']:.0f} layers/s on 2 idle cores",
        )
    )
    return rows


def _inflate(i: int) -> int:
    return _ARCHIVE[0].read_layer(i).shape[0]


_ARCHIVE: list = []


def decode_floor(path: Path, procs: int = 2) -> float:
    """layers/s of merely reading and inflating every layer of an archive on `procs` processes."""
    from dlpprep.inspect.readers import open_archive

    _ARCHIVE[:] = [open_archive(path)]
    n = _ARCHIVE[0].layer_count
    t = time.perf_counter()
    with mp.get_context("fork").Pool(procs) as pool:
        for _ in pool.imap(_inflate, range(n), chunksize=16):
            pass
    _ARCHIVE.clear()
    return n / (time.perf_counter() - t)


def run_inspect(path: Path, repeat: int = 3) -> dict:
    """`dlpprep inspect --json` in a fresh process, ``repeat`` times: the fastest run's wall
    time and peak RSS (of it and its workers), and every run's time."""
    runs = [timed_cli("inspect", str(path), "--json", "-q") for _ in range(repeat)]
    best = min(runs, key=lambda r: r["s"])
    return dict(best, runs_s=[r["s"] for r in runs])


def check_rows(
    tmp: Path, quick: bool, out: dict, full_zip: Path, vert_zip: Path
) -> list[tuple[str, str, str]]:
    """inspect against the decode floor; checked builds against unchecked ones, alternated."""
    rows = []
    if full_zip.exists():
        ins, floor = run_inspect(full_zip), decode_floor(full_zip)
        n = open_layers(full_zip)
        out["inspect_full_hd"] = dict(ins, layers=n, floor_layers_per_s=floor)
        rows.append(
            (
                f"inspect 1920×1080, {n} layers (start-up included, fastest of 3)",
                f"{n / ins['s']:.0f} layers/s",
                f"target ≥ 100; slowest {n / max(ins['runs_s']):.0f}; floor: reading + "
                f"inflating them {floor:.0f} layers/s",
            )
        )
    vert = REPO / "examples" / ("vertebra-L2-45.yaml")
    if quick or not vert.exists():
        return rows
    pair = {"check": [], "no": []}
    for _ in range(2):  # alternated, so a change of machine load hits both alike
        pair["check"].append(run_build(vert, tmp / "v45.zip", "--jobs", "2")["s"])
        pair["no"].append(run_build(vert, tmp / "v45n.zip", "--jobs", "2", "--no-check")["s"])
    ratio = max(c / n for c, n in zip(pair["check"], pair["no"], strict=True))
    out["vertebra45_checked_vs_unchecked"] = dict(pair, ratio_worst=ratio)
    rows.append(
        (
            "vertebra L2 at 45°: build with checks vs --no-check",
            f"{min(pair['check']):.1f} s vs {min(pair['no']):.1f} s",
            f"{ratio:.2f}× (target ≤ 3×)",
        )
    )
    if vert_zip.exists():
        ins, floor = run_inspect(vert_zip), decode_floor(vert_zip)
        out["inspect_vertebra"] = dict(ins, floor_layers_per_s=floor)
        rows.append(
            (
                f"inspect --json of the vertebra L2 archive ({open_layers(vert_zip)} layers, "
                "fastest of 3)",
                f"{ins['s']:.1f} s, {ins['maxrss_mb']:.0f} MB",
                f"target ≤ 20 s, < 400 MB; slowest {max(ins['runs_s']):.1f} s; floor: reading "
                f"+ inflating {floor:.0f} layers/s",
            )
        )
    return rows


def open_layers(path: Path) -> int:
    with zipfile.ZipFile(path) as zf:
        return sum(1 for n in zf.namelist() if n[:-4].isdigit())


def full_frame_job(quick: bool) -> dict:
    """The near-full-frame box job: 600 layers, or 120 with ``quick`` (30 mm → 6 mm tall)."""
    job = dict(FULL_FRAME_JOB)
    if quick:
        job["object"] = {"box": {"size_mm": [94, 52, 6]}}
    return job


def field_rows(job, out: dict) -> list[tuple[str, str, str]]:
    """One full-HD layer: separable vs naive field (ms), dlpprep vs Pillow PNG (ms, bytes)."""
    f = field_timings(job)
    out["field"] = f
    return [
        (
            "full-HD layer field: separable vs naive trig",
            f"{f['separable_ms']:.1f} ms vs {f['naive_ms']:.0f} ms",
            f"{f['naive_ms'] / f['separable_ms']:.0f}× faster",
        ),
        (
            "full-HD mask PNG: dlpprep vs Pillow level 1",
            f"{f['png_fast_ms']:.1f} ms vs {f['png_pillow_ms']:.1f} ms",
            f"{f['png_pillow_ms'] / f['png_fast_ms']:.1f}×, "
            f"{f['png_fast_bytes'] / f['png_pillow_bytes']:.2f}× the bytes",
        ),
    ]


def binary_rows(tmp: Path, job, quick: bool, out: dict) -> list[tuple[str, str, str]]:
    """End to end, binary masks, --jobs 2 and 1 (layers/s), against the encoding floors (Pillow
    and dlpprep PNG + zip on a sample of the same masks, 2 processes)."""
    p = write_job(tmp, full_frame_job(quick), "full")
    e2e = run_build(p, tmp / "full.zip", "--jobs", "2", "--no-check")
    out["build_binary_jobs2"] = e2e
    e2e1 = run_build(p, tmp / "full1.zip", "--jobs", "1", "--no-check")
    out["build_binary_jobs1"] = e2e1

    # floors on the same masks (a sample of the job's layers, rendered once)
    s = Slicer(job.setup.part)
    n_floor = 60 if quick else 150
    _MASKS.extend(s.layer(k) for k in range(0, 600, 600 // n_floor))
    pil_rate, pil_bytes = encode_floor(_pillow, len(_MASKS))
    fast_rate, fast_bytes = encode_floor(_fast, len(_MASKS))
    _MASKS.clear()
    out["floor_pillow_zip_layers_per_s"] = pil_rate
    out["floor_fast_zip_layers_per_s"] = fast_rate
    return [
        (
            f"build 1920×1080 binary, {e2e['layers']} layers, --jobs 2",
            f"{e2e['layers_per_s']:.0f} layers/s",
            f"{e2e['layers_per_s'] / pil_rate:.1f}× Pillow-encoding the masks",
        ),
        (
            "  same, --jobs 1",
            f"{e2e1['layers_per_s']:.0f} layers/s",
            f"jobs 2 is {e2e['layers_per_s'] / e2e1['layers_per_s']:.2f}×",
        ),
        (
            "  floor: Pillow PNG + zip, 2 processes",
            f"{pil_rate:.0f} layers/s",
            f"{pil_bytes / 1024:.0f} KB/layer",
        ),
        (
            "  floor: dlpprep PNG + zip, 2 processes",
            f"{fast_rate:.0f} layers/s",
            f"{fast_bytes / 1024:.0f} KB/layer; build reaches "
            f"{e2e['layers_per_s'] / fast_rate:.0%}",
        ),
    ]


def antialias_rows(tmp: Path, quick: bool, out: dict) -> list[tuple[str, str, str]]:
    """End to end with gradient anti-aliasing (layers/s), against the binary build."""
    job_aa = dict(full_frame_job(quick), slicing={"antialias": "gradient"})
    if not quick:
        job_aa["object"] = {"box": {"size_mm": [94, 52, 10]}}
    p = write_job(tmp, job_aa, "aa")
    aa = run_build(p, tmp / "aa.zip", "--jobs", "2", "--no-check")
    out["build_gradient_aa_jobs2"] = aa
    e2e = out["build_binary_jobs2"]
    return [
        (
            f"build 1920×1080 anti-aliased (gradient), {aa['layers']} layers",
            f"{aa['layers_per_s']:.0f} layers/s",
            f"{e2e['layers_per_s'] / aa['layers_per_s']:.1f}× slower than binary",
        )
    ]


def memory_rows(tmp: Path, quick: bool, out: dict) -> list[tuple[str, str, str]]:
    """Peak RSS (MB) of a full-HD build at 200 and 2000 layers (40 and 400 with ``quick``)."""
    lo, hi = (200, 2000) if not quick else (40, 400)
    for n in (lo, hi):
        job_m = dict(FULL_FRAME_JOB, object={"box": {"size_mm": [94, 52, n * 0.05]}})
        p = write_job(tmp, job_m, f"mem{n}")
        m = run_build(p, tmp / f"mem{n}.zip", "--jobs", "2", "--no-check")
        out[f"build_{n}_layers"] = m
        (tmp / f"mem{n}.zip").unlink()
    m_lo, m_hi = out[f"build_{lo}_layers"], out[f"build_{hi}_layers"]
    return [
        (
            f"peak RSS, {lo} → {hi} full-HD layers",
            f"{m_lo['maxrss_mb']:.0f} → {m_hi['maxrss_mb']:.0f} MB",
            f"+{m_hi['maxrss_mb'] / m_lo['maxrss_mb'] - 1:.1%}; "
            f"{m_hi['layers_per_s']:.0f} layers/s",
        )
    ]


def mesh_route_rows(tmp: Path, quick: bool, out: dict) -> list[tuple[str, str, str]]:
    """The mesh route (marching cubes + section/fill) for a 10 mm cube vs dlpprep on it (s)."""
    mr = mesh_route(40 if quick else 100)
    cube = dict(FULL_FRAME_JOB, object={"box": {"size_mm": [10, 10, 10]}})
    p = write_job(tmp, cube, "cube")
    c = run_build(p, tmp / "cube.zip", "--jobs", "2", "--no-check")
    out["mesh_route"] = mr
    out["build_cube_10mm"] = c
    return [
        (
            f"10 mm cube: mesh route (marching cubes {mr['triangles'] / 1e6:.1f} M tri + "
            "section/fill)",
            f"{mr['total_s']:.1f} s",
            f"dlpprep build {c['s']:.2f} s: {mr['total_s'] / c['s']:.0f}× faster",
        )
    ]


def vertebra_rows(tmp: Path, out: dict) -> list[tuple[str, str, str]]:
    """The vertebra example (a mesh object) on the D4K (layers/s), if the example is there."""
    vert = REPO / "examples" / "vertebra-L2.yaml"
    if not vert.exists():
        return []
    v = run_build(vert, tmp / "vertebra.zip", "--jobs", "2", "--no-check")
    out["build_vertebra_d4k"] = v
    return [
        (
            f"vertebra L2 (mesh, 40 k triangles) on D4K 2800×1660, {v['layers']} layers",
            f"{v['layers_per_s']:.0f} layers/s",
            f"{v['s']:.1f} s",
        )
    ]


def report(rows: list[tuple[str, str, str]], out: dict, json_path: str) -> None:
    """Print the table and write the numbers (without the builds' stderr) as JSON."""
    w = max(len(r[0]) for r in rows)
    print(f"{'benchmark':<{w}}  {'result':<22}  ratio / note")
    for name, res, note in rows:
        print(f"{name:<{w}}  {res:<22}  {note}")
    path = Path(json_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    for v in out.values():
        if isinstance(v, dict):
            v.pop("stderr", None)
    path.write_text(json.dumps(out, indent=1))
    print(f"\nJSON: {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer layers (a smoke run)")
    ap.add_argument("--json", default=str(REPO / "benchmarks" / "results" / "latest.json"))
    args = ap.parse_args()
    out: dict = {"cpu_count": os.cpu_count(), "deflate": DEFLATE_BACKEND}
    tmp = Path(tempfile.mkdtemp(prefix="dlpprep-bench-"))
    atexit.register(shutil.rmtree, tmp, True)  # only what this run made, also on failure

    spec, base = parse_job(FULL_FRAME_JOB, tmp)
    job = resolve(spec, tmp)
    rows = field_rows(job, out)
    rows += binary_rows(tmp, job, args.quick, out)
    rows += antialias_rows(tmp, args.quick, out)
    rows += memory_rows(tmp, args.quick, out)
    rows += mesh_route_rows(tmp, args.quick, out)
    rows += vertebra_rows(tmp, out)
    rows += frame_and_grey_rows(tmp, args.quick, out)
    rows += check_rows(tmp, args.quick, out, tmp / "full.zip", tmp / "vertebra.zip")
    report(rows, out, args.json)


if __name__ == "__main__":
    main()
