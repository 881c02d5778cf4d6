"""Print-through compensation: masks corrected so the predicted solid matches the design.

Under a roof (a run of solid layers j0 … j0+n−1 over designed void, j0 > 0) the light of every
roof layer reaches the void: the dose at the roof's designed underside z = j0·h is
D₀(m) = Σ_{i=m}^{n−1} E_{j0+i}·a^{i+1} when its lowest m layers are left dark, and the void
then ends at z = j0·h − Dp·ln(D₀(m)/Ec) (the dark layers cure from the light above them). For
each pixel the lowest m ∈ [0, n−1] layers of the roof are left dark, m minimising
|ln(D₀(m)/Ec)|, so the roof's underside lands within about half a layer of the design. Without
blur the model is exact per pixel column; with blur the correction is the same per column.

The transform streams: it holds 2K layers (K = the model's look-ahead, beyond which a roof's
depth no longer matters), so memory is flat in the layer count.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from functools import lru_cache

import numpy as np

from dlpprep.asprinted.dose import DoseModel
from dlpprep.asprinted.simulate import THRESHOLD


def dark_layers(doses: tuple[float, ...], a: float, ec: float) -> tuple[int, ...]:
    """m(n) for n = 1 … len(doses): roof layers to leave dark under a roof of n layers whose
    layers get ``doses`` (mJ/cm², lowest first)."""
    out = []
    for n in range(1, len(doses) + 1):
        best, best_err = 0, math.inf
        for m in range(n):
            d0 = sum(doses[i] * a ** (i + 1) for i in range(m, n))
            err = abs(math.log(d0 / ec)) if d0 > 0 else math.inf
            if err < best_err - 1e-12:
                best, best_err = m, err
        out.append(best)
    return tuple(out)


def dimmed_layers(
    doses: tuple[float, ...], a: float, ec: float
) -> tuple[tuple[int, ...], tuple[float, ...]]:
    """(m(n), g(n)) for n = 1 … len(doses): the most roof layers left dark with which the
    roof still reaches its designed underside, and the fraction g of light for the layer just
    above them that makes the dose there exactly Ec: D₀(m+1) + g·E_m·a^{m+1} = Ec.
    A roof that does not reach Ec below it even fully lit keeps m = 0, g = 1."""
    ms, gs = [], []
    for n in range(1, len(doses) + 1):
        m, g = 0, 1.0
        for mm in range(n - 1, -1, -1):
            d0 = sum(doses[i] * a ** (i + 1) for i in range(mm, n))
            if d0 >= ec:
                m, g = mm, 1.0 - (d0 - ec) / (doses[mm] * a ** (mm + 1))
                break
        ms.append(m)
        gs.append(g)
    return tuple(ms), tuple(gs)


def compensate_print_through(
    masks: Iterable[np.ndarray],
    exposures_s: list[float],
    model: DoseModel,
    dim: bool = False,
) -> Iterator[np.ndarray]:
    """The masks in order, roof layers that print-through cures anyway left dark (0); with
    ``dim`` the first lit layer of each roof is dimmed (grey levels) so that the roof ends at
    its designed underside to a fraction of a layer, thin roofs included."""
    k = model.lookahead_layers(model.dose_mj_cm2(max(exposures_s, default=0.0)))
    a = model.attenuation
    ec = model.ec_mj_cm2

    def table(doses):
        if not dim:
            return np.array((0, *dark_layers(doses, a, ec))), None
        m, g = dimmed_layers(doses, a, ec)
        return np.array((0, *m)), np.array((1.0, *g))

    tables = lru_cache(maxsize=64)(table)
    buf: list[tuple[np.ndarray, np.ndarray]] = []  # (mask, its solid)
    state = {"start": None, "below": None, "next": 0}
    for img in masks:
        buf.append((img, img >= THRESHOLD))
        if len(buf) == 2 * k:
            yield from _emit(buf, k, k, state, exposures_s, model, tables)
            del buf[:k]
    yield from _emit(buf, len(buf), k, state, exposures_s, model, tables)


def _emit(buf, count, k, state, exposures_s, model, tables) -> Iterator[np.ndarray]:
    """Corrected masks of the buffer's first ``count`` layers (the rest is their look-ahead)."""
    if not buf:
        return
    solid = [sl for _, sl in buf]
    dtype = np.uint8 if k < 255 else np.uint16
    up = np.zeros(solid[0].shape, dtype=dtype)  # solid layers from i upwards, capped at k
    ups: list[np.ndarray] = [None] * count  # type: ignore[list-item]
    for i in range(len(buf) - 1, -1, -1):
        nxt = np.add(up, 1, dtype=dtype)
        np.minimum(nxt, k, out=nxt)
        nxt *= solid[i]
        up = nxt
        if i < count:
            ups[i] = up
    for i in range(count):
        j = state["next"]
        s = solid[i]
        if state["start"] is None:
            state["start"] = np.zeros(s.shape, dtype=np.int32)
            state["below"] = np.zeros(s.shape, dtype=bool)
        start = state["start"]
        np.copyto(start, j, where=s & ~state["below"])  # a solid run begins here
        state["below"], state["next"] = s, j + 1
        # roof pixels: in a run that began over void (start > 0) less than k layers ago
        idx = np.flatnonzero(s & (start > max(0, j - k)))
        img = buf[i][0]
        if idx.size:
            st = start.ravel()[idx]
            off = j - st
            n = np.minimum(off + ups[i].ravel()[idx], k)
            lo = int(st.min())
            rows = [_row(j0, k, exposures_s, model, tables) for j0 in range(lo, j + 1)]
            m = np.stack([r[0] for r in rows])[st - lo, n]
            dark = idx[off < m]
            dim = None
            if rows[0][1] is not None:
                g = np.stack([r[1] for r in rows])[st - lo, n]
                sel = (off == m) & (g < 1.0)
                dim = (idx[sel], g[sel])
            if dark.size or (dim is not None and dim[0].size):
                img = img.copy()
                flat = img.ravel()
                flat[dark] = 0
                if dim is not None:
                    flat[dim[0]] = np.rint(flat[dim[0]] * dim[1]).astype(np.uint8)
        yield img


def _row(j0: int, k: int, exposures_s, model, tables):
    """(m, g) for n = 0 … k of a roof starting at layer j0 (padded with their last value)."""
    stop = min(j0 + k, len(exposures_s))
    doses = tuple(round(model.dose_mj_cm2(exposures_s[q]), 9) for q in range(j0, stop))
    m, g = tables(doses)
    pad = (0, k + 1 - len(m))
    return np.pad(m, pad, mode="edge"), None if g is None else np.pad(g, pad, mode="edge")


def flatten_irradiance(mask: np.ndarray, relative: np.ndarray) -> np.ndarray:
    """Grey levels that even out a measured irradiance map: mask · min(I)/I(x, y), uint8."""
    scale = relative.min() / relative
    return np.rint(mask.astype(np.float32) * scale).astype(np.uint8)


def job_model(job) -> DoseModel:
    """The dose model of a resolved build job (its resin, printer and layer)."""
    from dlpprep.asprinted.dose import irradiance_grid
    from dlpprep.errors import JobError

    if job.resin is None:
        raise JobError(
            "compensation needs the resin's working curve",
            field="resin",
            fix="name a resin profile in the job",
        )
    light, pr = job.printer.light, job.printer
    px, py = pr.projector.pixel_pitch_um
    sigma = light.blur_sigma_um or 0.0
    rx, ry = pr.resolution
    grid = irradiance_grid(light.irradiance_map, (ry, rx)) if light.irradiance_map else None
    return DoseModel(
        dp_um=job.resin.penetration_depth_um,
        ec_mj_cm2=job.resin.critical_energy_mj_cm2,
        layer_um=job.spec.layer_um,
        irradiance_mw_dm2=light.irradiance_mw_dm2,
        blur_sigma_px=(sigma / py, sigma / px),
        irradiance_map=grid,
    )


def compensated_masks(job, masks: Iterable[np.ndarray]) -> Iterator[np.ndarray]:
    """The job's masks through the corrections ``exposure.compensate`` names, in order.

    With ``irradiance`` the masks are dimmed to the weakest point of the measured map first, so
    print-through is then corrected at that (uniform) irradiance.
    """
    from dlpprep.errors import JobError

    kinds = job.spec.exposure.compensate or []
    model = job_model(job)
    exposures = [job.plan.time_s(k) for k in range(job.layer_count)]
    if "irradiance" in kinds:
        grid = model.irradiance_map
        if grid is None:
            raise JobError(
                "irradiance compensation needs a measured map",
                field="printer_overrides.light.irradiance_map",
                fix="give a CSV grid (docs/as-printed.md) or drop 'irradiance'",
            )
        masks = (flatten_irradiance(m, grid) for m in masks)
        uniform = model.irradiance_mw_dm2 * float(grid.min())
        model = DoseModel(
            model.dp_um,
            model.ec_mj_cm2,
            model.layer_um,
            uniform,
            model.z_samples,
            model.blur_sigma_px,
        )
    if "print-through" in kinds:  # dimmed where the job already prints grey levels
        dim = job.setup.antialias != "none"
        masks = compensate_print_through(masks, exposures, model, dim=dim)
    return iter(masks)  # a plain function: a missing resin or map fails before any rendering


def compensate_rendered(job, rendered: Iterable) -> Iterator:
    """Build's rendered layers (PNG bytes) decoded, corrected and encoded again, in order."""
    from collections import deque

    from dlpprep.inspect.readers import decode_layer

    pending: deque = deque()

    def masks() -> Iterator[np.ndarray]:
        for r in rendered:
            pending.append(r)
            yield decode_layer(r.png)

    corrected = compensated_masks(job, masks())
    binary = job.setup.antialias == "none" and "irradiance" not in (
        job.spec.exposure.compensate or []
    )
    return _encoded(corrected, pending, binary)


def _encoded(corrected: Iterator[np.ndarray], pending, binary: bool) -> Iterator:
    """Each corrected mask as its rendered layer's PNG, solid count and hash."""
    import hashlib
    from dataclasses import replace

    from dlpprep.export.png import encode_gray

    for img in corrected:
        r = pending.popleft()
        png = encode_gray(np.ascontiguousarray(img))
        solid = float(np.count_nonzero(img)) if binary else float(img.sum(dtype=np.uint64)) / 255.0
        yield replace(r, png=png, solid_px=solid, sha256=hashlib.sha256(png).hexdigest())
