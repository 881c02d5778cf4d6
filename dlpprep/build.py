"""Build: resolve a job into a slice setup, render its layers (in parallel), write the archive.

Layers are rendered in worker processes and written in order by the parent, one at a time, so
memory is a few layers whatever the layer count. Nothing large crosses between processes: the
setup is inherited once, each layer comes back as its PNG bytes and a tiny top-view sample.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import multiprocessing as mp
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from dlpprep.design.architecture import Design
from dlpprep.errors import JobError
from dlpprep.export import FORMATS, ArchiveMeta, ArchiveTotals, LayerRecord, output_target
from dlpprep.export.png import encode_gray_rows, encode_rgb
from dlpprep.exposure import ExposurePlan, estimate_print_time_s, plan_for
from dlpprep.job import JobSpec
from dlpprep.limits import MIN_FEATURE_PX
from dlpprep.masks import grey_total
from dlpprep.memory import reuse_freed_memory
from dlpprep.plate import PlateSetup, plate_setup
from dlpprep.profiles import PrinterProfile, ResinProfile, load_printer, load_resin
from dlpprep.safety import (
    OutputError,
    check_frame,
    check_layer_count,
    processes_that_fit,
    signals_blocked,
    worker_signals,
)
from dlpprep.slicer import Slicer


@dataclass
class ResolvedJob:
    """A validated job with everything looked up: profile, design, shape, placement, plan."""

    spec: JobSpec
    base_dir: Path
    printer: PrinterProfile
    resin: ResinProfile | None
    design: Design | None  # the design every part shares, else None
    setup: PlateSetup
    plan: ExposurePlan
    output: Path
    format: str
    warnings: list[str] = field(default_factory=list)

    @property
    def layer_count(self) -> int:
        return self.setup.layer_count

    def info(self) -> dict[str, Any]:
        """The job's record for dlpprep.json (no clock time, no absolute paths)."""
        setup = self.setup
        plate, grade = setup.info(), setup.grade
        return {
            "job": self.spec.model_dump(mode="json"),
            "design": self.design.to_dict() if self.design else None,
            "placement": setup.placement.to_dict(),
            "pixel_window": list(setup.slicer().window),
            "antialias": setup.antialias,
            **({"plate": plate} if plate is not None else {}),
            **({"grade": grade.to_dict(self.design)} if grade is not None else {}),
        }


def resolve(
    spec: JobSpec,
    base_dir: Path,
    output: str | Path | None = None,
    fmt: str | None = None,
) -> ResolvedJob:
    """Look up profiles, solve the design, place the parts; every check before any slicing."""
    printer = load_printer(spec.printer, spec.printer_overrides or None, base_dir)
    resin = load_resin(spec.resin, base_dir=base_dir) if spec.resin else None
    setup, design = plate_setup(spec, base_dir, printer)  # every job is a plate
    e = spec.exposure
    plan = plan_for(
        printer,
        e.layer_s,
        e.burn_in.layers if e.burn_in else None,
        e.burn_in.s if e.burn_in else None,
    )
    plan, notes = setup.burn_in_plan(plan)  # a plate's pad layers are burn-in layers
    out, fmt = output_target(spec, base_dir, printer, output, fmt)
    check_layer_count(setup.layer_count)
    job = ResolvedJob(spec, base_dir, printer, resin, design, setup, plan, out, fmt)
    _refuse_subpixel_features(job)
    job.warnings += notes + _check(job)
    return job


def _refuse_subpixel_features(job: ResolvedJob) -> None:
    """A pore or strut under one pixel cannot be printed at all: an error, not a warning."""
    if job.design is None:
        return
    pitch_um = max(job.printer.projector.pixel_pitch_um)
    for what, size in (("strut", job.design.strut_um), ("pore", job.design.pore_um)):
        if not size >= pitch_um:
            raise JobError(
                f"designed {what} {size:.3g} µm is under one pixel of {pitch_um:g} µm and "
                "cannot print",
                field=f"scaffold.{what}_um",
                fix=f"at least {MIN_FEATURE_PX * pitch_um:g} µm ({MIN_FEATURE_PX} pixels)",
            )


def _check(job: ResolvedJob) -> list[str]:
    """Warnings a user should read before printing (never fatal here)."""
    out: list[str] = []
    pr, spec = job.printer, job.spec
    want = pr.suffix_for(job.format, "")
    if want and job.output.suffix.lower() != want:
        out.append(
            f"the {pr.model} lists only files ending in {want}: name the archive "
            f"'{job.output.stem}{want}' (output.path or -o)"
        )
    if spec.layer_um not in pr.build.layer_heights_um:
        out.append(
            f"layer_um {spec.layer_um:g} is not among the printer's layer heights "
            f"{[float(v) for v in pr.build.layer_heights_um]}"
        )
    if job.design is not None:
        pitch_um = max(pr.projector.pixel_pitch_um)
        for what, size in (("strut", job.design.strut_um), ("pore", job.design.pore_um)):
            px = size / pitch_um
            if px < MIN_FEATURE_PX:
                out.append(
                    f"designed {what} {size:.0f} µm is {px:.1f} pixels at {pitch_um:g} µm: under "
                    f"{MIN_FEATURE_PX} pixels it may not print (realised about "
                    f"{max(1, round(px)) * pitch_um:.0f} µm)"
                )
            if size < spec.layer_um * MIN_FEATURE_PX:
                out.append(
                    f"designed {what} {size:.0f} µm spans under {MIN_FEATURE_PX} layers of "
                    f"{spec.layer_um:g} µm"
                )
    return out


# ------------------------------------------------------------------------------ rendering

_WORKER: Slicer | None = None
_THUMB_STEP = 1
_CHECK = False
_BELOW: tuple[int, Any] | None = None  # (layer, its check state) for the next layer's islands
_FRAME: tuple | None = None  # this worker's layer buffer and window views (_frame_views)
_PARTS: Any = None  # a plate's dlpprep.inspect.parts.PartsMask, when checking
_CLASSIFY = False  # classify islands here (a bare plate: _WORKER is its part's Slicer)


@dataclass
class RenderedLayer:
    index: int
    png: bytes
    solid_px: float
    sha256: str
    top: np.ndarray  # coarse boolean sample of the layer, for the preview
    stats: Any = None  # dlpprep.inspect.analysis.LayerStats when checking


def _thumb_step(printer: PrinterProfile, max_side: int = 400) -> int:
    return max(1, math.ceil(max(printer.resolution) / max_side))


def _init_worker(setup: PlateSetup, step: int, check: bool = False, parts: Any = None) -> None:
    global _WORKER, _THUMB_STEP, _CHECK, _BELOW, _FRAME, _PARTS, _CLASSIFY
    reuse_freed_memory()
    _WORKER = setup.slicer()
    _CLASSIFY = setup.bare  # a plate's islands are classified by its prepare pass
    _THUMB_STEP = step
    _CHECK = check
    _BELOW = None
    _FRAME = None
    _PARTS = parts


def _frame_views() -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[int, int]]:
    """This worker's layer buffer as PNG rows (H, W + 1; column 0 the filter byte, 0) and two
    views of the part's window in it: indexed as the window mask (the profile's mirror
    applied by the view's strides) and as the image shows it, with its top-left (row, col).
    Allocated once: only the window is ever written, so the rest of the frame stays black."""
    global _FRAME
    pr = _WORKER.setup.printer
    w, h = pr.resolution
    if _FRAME is None or _FRAME[0].shape != (h, w + 1):
        rows = np.zeros((h, w + 1), dtype=np.uint8)
        r0, r1, c0, c1 = _WORKER.window
        ir0 = h - r1 if pr.projector.mirror_y else r0
        ic0 = w - c1 if pr.projector.mirror_x else c0
        image = rows[ir0 : ir0 + r1 - r0, 1 + ic0 : 1 + ic0 + c1 - c0]
        win = image[:, ::-1] if pr.projector.mirror_x else image
        win = win[::-1] if pr.projector.mirror_y else win
        _FRAME = (rows, win, image, (ir0, ic0))
    return _FRAME


def _init_pool_worker(setup: PlateSetup, step: int, check: bool, parts: Any) -> None:
    """A worker's start: SIGINT ignored (the parent decides), SIGTERM ends it quietly."""
    worker_signals()
    _init_worker(setup, step, check, parts)


def _render(k: int) -> RenderedLayer:
    assert _WORKER is not None
    rows, win, image, off = _frame_views()
    if _WORKER.setup.antialias == "none":
        solid = float(_WORKER.binary_into(k, win))  # every window pixel written, counted
    else:
        win[...] = _WORKER.window_mask(k)
        solid = grey_total(image) / 255.0
    png = encode_gray_rows(rows)
    top = rows[::_THUMB_STEP, 1::_THUMB_STEP] > 127
    stats = _check_layer(k, image, off) if _CHECK else None
    if stats is not None and _PARTS is not None:
        from dlpprep.inspect.analysis import part_stats

        stats.parts = part_stats(rows[:, 1:], k, _PARTS)
    return RenderedLayer(k, png, solid, hashlib.sha256(png).hexdigest(), top, stats)


def _image_view(wm: np.ndarray) -> tuple[np.ndarray, tuple[int, int]]:
    """A window mask as it sits in the (mirrored) image, and its top-left (row, col) there."""
    pr = _WORKER.setup.printer
    w, h = pr.resolution
    r0, r1, c0, c1 = _WORKER.window
    if pr.projector.mirror_x:
        wm, c0 = wm[:, ::-1], w - c1
    if pr.projector.mirror_y:
        wm, r0 = wm[::-1], h - r1
    return wm, (r0, c0)


def _window_solid(state) -> np.ndarray:
    """Layer k−1's solid on the window (window orientation) from its check state."""
    r0, r1, c0, c1 = _WORKER.window
    out = np.zeros((r1 - r0, c1 - c0), dtype=bool)
    if state is not None:
        view, (ir0, ic0) = _image_view(out)
        (a, b, c, d), crop = state
        view[a - ir0 : b - ir0, c - ic0 : d - ic0] = crop
    return out


def _check_layer(k: int, image: np.ndarray, off: tuple[int, int]):
    """Layer k's print-readiness statistics, as ``dlpprep inspect`` computes them from the
    archive (same function, on the window of the image): islands need layer k−1, kept from
    the previous call or rendered again at the start of a chunk."""
    global _BELOW
    from dlpprep.inspect.analysis import layer_stats

    w, h = _WORKER.setup.printer.resolution
    below = None
    if k > 0:
        if _BELOW is None or _BELOW[0] != k - 1:
            view, o = _image_view(_WORKER.window_mask(k - 1))
            _BELOW = (k - 1, layer_stats(view, None, offset=o, find_islands=False)[1])
        below = _BELOW[1]
    got: list = []
    st, state = layer_stats(image, below, first=k == 0, offset=off, shape=(h, w), island_pixels=got)
    if st.islands and _CLASSIFY:
        r0, r1, c0, c1 = _WORKER.window
        pr = _WORKER.setup.printer.projector
        rows, cols = got[0][0] - off[0], got[0][1] - off[1]  # image → window indices
        rows = (r1 - r0 - 1 - rows) if pr.mirror_y else rows
        cols = (c1 - c0 - 1 - cols) if pr.mirror_x else cols
        cur = _window_solid(state)
        prev = _window_solid(below)
        sizes = [n for n, _ in st.islands]
        st.classified = _classify(k, cur, prev, sizes, (rows, cols, got[0][2]))
    _BELOW = (k, state)
    return st


def _classify(k: int, cur: np.ndarray, prev: np.ndarray, sizes: list[int], pixels) -> list:
    """Classes of layer k's islands (dlpprep.islands) from the object's envelope.

    Each island (its ``pixels``: window rows, cols, labels) is classified on a box around it
    holding it alone: a whole component, so its size and first pixel are unchanged; the
    distance band is local; an envelope piece that reaches layer k−1 within the box reaches it
    in the window too, so only "overhang" (a new envelope piece) is unsure, and a layer with
    one is classified again on the box of all its solid and envelope. The classes are the
    whole window's (tests/test_checks.py compares them)."""
    from dlpprep.islands import SPECK_PX, classify_layer

    sl, s = _WORKER, _WORKER.setup
    env = env_prev = None
    if s.design is not None and max(sizes) >= SPECK_PX:  # a speck is a speck regardless
        env = sl.object_inside(s.layer_z(k), sl.xs, sl.ys)
        env_prev = sl.object_inside(s.layer_z(k - 1), sl.xs, sl.ys)
    band = 2.0 * max(sl.px, sl.py, s.layer_mm)
    pad = 2 + math.ceil(band / min(sl.px, sl.py))
    rows, cols, ids = pixels
    order = np.argsort(ids, kind="stable")
    rows, cols, ids = rows[order], cols[order], ids[order]
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    found = []
    for a, b in zip(starts, np.r_[starts[1:], ids.size], strict=True):
        found += _classify_in(k, (rows[a:b], cols[a:b]), prev, env, env_prev, pad, band)
    if all(i.kind != "overhang" for i in found):
        return sorted(found, key=lambda i: (i.row, i.col))
    # an envelope piece new within its box may reach solid below outside it: the window
    masks = (cur, prev, env, env_prev)
    rows = np.flatnonzero(np.logical_or.reduce([m.any(axis=1) for m in masks]))
    cols = np.flatnonzero(np.logical_or.reduce([m.any(axis=0) for m in masks]))
    r0, c0 = int(rows[0]), int(cols[0])
    box = (slice(r0, int(rows[-1]) + 1), slice(c0, int(cols[-1]) + 1))
    e, ep = env[box], env_prev[box]
    near = _near_wall(s.layer_z(k), cur[box] & ~prev[box], e, ep, band, (r0, c0))
    found = classify_layer(k, cur[box], prev[box], e, ep, near)
    return [replace(i, row=i.row + r0, col=i.col + c0) for i in found]


def _classify_in(k, pixels, prev, env, env_prev, pad: int, band: float) -> list:
    """One island (its window rows, cols) classified on a box around it alone."""
    from dlpprep.islands import classify_layer

    rows, cols = pixels
    h, w = prev.shape
    r0, c0 = max(0, int(rows.min()) - pad), max(0, int(cols.min()) - pad)
    r1, c1 = min(h, int(rows.max()) + pad + 1), min(w, int(cols.max()) + pad + 1)
    box = (slice(r0, r1), slice(c0, c1))
    only = np.zeros((r1 - r0, c1 - c0), dtype=bool)
    only[rows - r0, cols - c0] = True
    if env is None:
        found = classify_layer(k, only, prev[box])
    else:
        e, ep = env[box], env_prev[box]
        near = _near_wall(_WORKER.setup.layer_z(k), only, e, ep, band, (r0, c0))
        found = classify_layer(k, only, prev[box], e, ep, near)
    return [replace(i, row=i.row + r0, col=i.col + c0) for i in found]


def _near_wall(z: float, new: np.ndarray, env, env_prev, band: float, origin=(0, 0)) -> np.ndarray:
    """Pixels within ``band`` mm of the object's surface, where an island can be (its pixels
    all lie over void of the layer below: ``new``). An implicit object: its distance at those
    pixels alone. A mesh (no cheap distance): within ``band`` of its section's edge in-plane,
    or where its section changes from the layer below (a surface crossing the layer)."""
    sl, s = _WORKER, _WORKER.setup
    near = np.zeros(new.shape, dtype=bool)
    if hasattr(s.shape, "points_sdf"):
        idx = np.flatnonzero(new)
        i, j = np.divmod(idx, new.shape[1])
        d = s.shape.points_sdf(s.placement, z, sl.xs[j + origin[1]], sl.ys[i + origin[0]])
        near.ravel()[idx] = np.abs(d) <= band
        return near
    from dlpprep.slicer import sign_band

    edge = sign_band(env)
    for _ in range(max(1, round(band / min(sl.px, sl.py))) - 1):
        edge = sign_band(edge) | edge
    return edge | (env ^ env_prev)


def render_layers(
    setup: PlateSetup, jobs: int = 1, step: int = 8, check: bool = False, parts: Any = None
) -> Iterator[RenderedLayer]:
    """Layers in order, rendered by ``jobs`` processes (1: in this process); with ``check``,
    each carries its print-readiness statistics (and, with ``parts``, a plate's parts')."""
    n = setup.layer_count
    setup.prepare()  # a plate's sequential pass (prune, stubs, islands) before forking
    if jobs <= 1 or n < 4:
        _init_worker(setup, step, check, parts)
        for k in range(n):
            yield _render(k)
        return
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    with contextlib.ExitStack() as stack:  # leaving it (done, error, signal) ends the workers
        with signals_blocked():  # workers start with signals held, then ignore SIGINT
            pool = stack.enter_context(
                ctx.Pool(jobs, initializer=_init_pool_worker, initargs=(setup, step, check, parts))
            )
        chunk = max(1, min(8, n // (jobs * 8)))
        if setup.skin_mm > 0 or check:  # consecutive layers share their neighbours' work
            chunk = max(chunk, min(32, n // (jobs * 4)))
        yield from pool.imap(_render, range(n), chunksize=chunk)


def preview_png(height_map: np.ndarray, layers: int) -> bytes:
    """Top view coloured by height (dark blue at the platform → yellow at the top)."""
    h = height_map.astype(np.float32)
    solid = h >= 0
    t = np.where(solid, (h + 1) / max(1, layers), 0.0)
    rgb = np.zeros((*h.shape, 3), dtype=np.float32)
    rgb[..., 0] = 40 + 215 * t
    rgb[..., 1] = 50 + 170 * t
    rgb[..., 2] = 140 - 100 * t
    rgb[~solid] = (24, 24, 28)
    return encode_rgb(rgb.astype(np.uint8))


def compensated(job: ResolvedJob, layers: Iterator[RenderedLayer]) -> Iterator[RenderedLayer]:
    """Rendered layers through the mask corrections of ``exposure.compensate`` (dose model,
    docs/as-printed.md), a streaming transform with bounded look-ahead; unchanged when off."""
    if not job.spec.exposure.compensate:
        return layers
    from dlpprep.asprinted.compensate import compensate_rendered

    return compensate_rendered(job, layers)


@dataclass
class BuildResult:
    path: Path
    layers: int
    bytes: int
    seconds: float
    volume_mm3: float
    print_time_s: float
    records: list[LayerRecord]
    stats: list[Any] | None = None  # per-layer check statistics when built with checks


def build(
    job: ResolvedJob,
    jobs: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    check: bool = False,
) -> BuildResult:
    """Render every layer and write the archive atomically; returns what was written. With
    ``check`` the workers also compute each layer's print-readiness statistics
    (:attr:`BuildResult.stats`, for :mod:`dlpprep.inspect.checks`)."""
    t0 = time.perf_counter()
    setup, pr = job.setup, job.printer
    n = setup.layer_count
    asked = jobs or job.spec.slicing.jobs
    jobs = asked or processes_that_fit(pr.resolution, os.cpu_count() or 1)
    meta = ArchiveMeta(
        name=job.spec.name,
        printer=pr,
        layer_mm=setup.layer_mm,
        layer_count=n,
        plan=job.plan,
        resin_name=job.resin.name if job.resin else None,
        info=job.info(),
        resin_density_g_ml=job.resin.density_g_ml if job.resin else None,
    )
    check_frame(pr.resolution, "--jobs", processes=min(jobs, max(1, n)))  # before allocating
    writer = FORMATS[job.format].writer(job.output, meta)
    layers: Iterator[RenderedLayer] | None = None  # the workers, once started
    try:
        parts = None
        if check and not setup.bare:  # a plate: its parts apart from pad and pillars
            from dlpprep.inspect.parts import PartsMask

            doc = {**meta.info, "printer": pr.model_dump(mode="json")}
            parts = PartsMask.from_doc(doc, setup.layer_mm)
        layers = render_layers(setup, jobs, _thumb_step(pr), check, parts)
        records, stats, height_map = _write_layers(job, writer, compensated(job, layers), progress)
        px, py = pr.pixel_pitch_mm
        volume = sum(r.solid_px for r in records) * px * py * setup.layer_mm
        totals = ArchiveTotals(
            volume_mm3=volume,
            print_time_s=estimate_print_time_s(pr, job.plan, n),
            preview_png=preview_png(height_map, n),
            records=records,
        )
        path = writer.finish(totals)
    except BaseException as e:
        if layers is not None:
            layers.close()  # stop the workers before the temporary goes
        writer.abort()
        if isinstance(e, OSError):  # disk full, folder removed, quota: one line, no traceback
            raise OutputError(
                f"writing {job.output} failed: {e.strerror or e}",
                field="output.path",
                fix="free space or choose another folder",
            ) from None
        raise
    finally:
        if layers is not None:
            layers.close()
    size = path.stat().st_size if path.is_file() else sum(f.stat().st_size for f in path.iterdir())
    seconds = time.perf_counter() - t0
    return BuildResult(
        path, n, size, seconds, volume, totals.print_time_s, records, stats if check else None
    )


def _write_layers(
    job: ResolvedJob, writer: Any, layers: Iterator[RenderedLayer], progress
) -> tuple[list[LayerRecord], list[Any], np.ndarray]:
    """Each rendered layer into the archive, in order: the layer records, the workers' check
    statistics and the top view's height map (index of the highest solid layer, −1 none)."""
    setup = job.setup
    records: list[LayerRecord] = []
    stats: list[Any] = []
    height_map: np.ndarray | None = None
    for r in layers:
        writer.add_layer(r.index, r.png)
        stats.append(r.stats)
        z, t = setup.layer_z(r.index), job.plan.time_s(r.index)
        records.append(LayerRecord(r.index, z, t, r.solid_px, r.sha256))
        if height_map is None:
            height_map = np.full(r.top.shape, -1, dtype=np.int32)
        height_map[r.top] = r.index
        if progress:
            progress(r.index + 1, setup.layer_count)
    return records, stats, height_map
