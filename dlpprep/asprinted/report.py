"""The simulate HTML report: design vs prediction cross-sections and per-layer added/removed."""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import numpy as np

from dlpprep.asprinted.archive import Simulation
from dlpprep.inspect.report import _plt, _png


def section_rgb(design: np.ndarray, predicted: np.ndarray, samples: int) -> np.ndarray:
    """(rows = samples bottom-up, cols) → RGB, z upwards: grey both, red added, blue removed."""
    d = design.astype(bool)
    p = predicted.astype(bool)
    rgb = np.full((*d.shape, 3), 24, dtype=np.uint8)
    rgb[d & p] = (200, 200, 200)
    rgb[p & ~d] = (230, 60, 50)
    rgb[d & ~p] = (60, 110, 230)
    return rgb[::-1]


def sections_png(sim: Simulation) -> bytes:
    plt = _plt()
    n = sim.model.z_samples
    px, py = (v / 1000.0 for v in sim.archive.pixel_pitch_um)
    dz = sim.archive.layer_height_mm / n
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    for ax, (key, pitch, label) in zip(
        axes, (("xz", px, "x (mm)"), ("yz", py, "y (mm)")), strict=True
    ):
        d, p = sim.sections[key]
        img = section_rgb(d, p, n)
        ax.imshow(
            img,
            extent=(0, img.shape[1] * pitch, 0, img.shape[0] * dz),
            aspect="equal",
            interpolation="nearest",
        )
        ax.set_xlabel(label)
        ax.set_ylabel("z (mm)")
        ax.set_title(f"{key[0]}–z section (grey: both, red: added, blue: removed)")
    return _png(fig)


def layers_png(sim: Simulation) -> bytes:
    plt = _plt()
    a = sim.archive
    h = a.layer_height_mm
    z = (np.arange(a.layer_count) + 0.5) * h
    vox = sim.design.pixel_area_mm2 * h
    fig, ax = plt.subplots(figsize=(10, 3.5))
    ax.plot(z, np.array(sim.added_px) * vox, color="#e63c32", label="added (cured, not designed)")
    ax.plot(
        z, np.array(sim.removed_px) * vox, color="#3c6ee6", label="removed (designed, not cured)"
    )
    ax.set_xlabel("z (mm)")
    ax.set_ylabel("volume per layer (mm³)")
    ax.legend()
    return _png(fig)


def write_report(sim: Simulation, path: Path) -> None:
    """A self-contained HTML page (figures inline as base64 PNG)."""
    d = sim.to_dict()
    summary = {k: d[k] for k in ("cure_depth_um", "print_through_um", "solid_added_fraction")}
    summary["solid_removed_fraction"] = d["solid_removed_fraction"]
    rows = "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(json.dumps(v))}</td></tr>"
        for k, v in {**summary, **d["as_printed"], "designed": d["designed"]}.items()
    )

    def img(data: bytes) -> str:
        return f'<img src="data:image/png;base64,{base64.b64encode(data).decode()}">'

    page = (
        "<!doctype html><meta charset='utf-8'><title>dlpprep simulate</title>"
        f"<h1>As printed: {html.escape(str(sim.archive.path.name))}</h1>"
        f"<p>Model: {html.escape(json.dumps(d['model']))}</p>"
        f"<table>{rows}</table><h2>Cross-sections through the middle of the part</h2>"
        "<p>x–z section (left) and y–z section (right) through the middle of the part; grey: "
        "designed and cured, red: cured but not designed, blue: designed but not cured.</p>"
        f"{img(sections_png(sim))}<h2>Per layer</h2><p>Volume added and removed per layer.</p>"
        f"{img(layers_png(sim))}"
    )
    from dlpprep.export.common import AtomicFile
    from dlpprep.safety import sign_output

    f = AtomicFile(Path(path))
    try:
        f.file.write(sign_output(page.encode("utf-8"), ".html"))
        f.commit()
    except BaseException:
        f.abort()
        raise
