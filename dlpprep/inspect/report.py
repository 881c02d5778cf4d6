"""Preview montage and the self-contained HTML report (matplotlib figures as base64 PNG)."""

from __future__ import annotations

import base64
import html
import io
import math

import numpy as np

from dlpprep.inspect.analysis import Analysis


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    _plt().close(fig)
    return buf.getvalue()


def montage_tiles(res: Analysis, side: int = 300) -> list[tuple[int, np.ndarray]]:
    """The montage layers read again (random access), cropped to the part, ≤ ``side`` px."""
    from dlpprep.inspect.geometry import block_mean

    tiles = []
    for k in res.montage_layers:
        img = res.archive.read_layer(k)
        if res.bbox is not None:
            r0, r1, c0, c1 = res.bbox
            pad = max(2, (r1 - r0 + c1 - c0) // 80)
            img = img[max(0, r0 - pad) : r1 + pad, max(0, c0 - pad) : c1 + pad]
        f = max(1, math.ceil(max(img.shape) / side))
        tiles.append((k, block_mean(img, f).astype(np.uint8)))
    return tiles


def montage_png(res: Analysis) -> bytes:
    """Evenly spaced layers, cropped to the part, with their index and height."""
    plt = _plt()
    tiles = montage_tiles(res)
    n = max(1, len(tiles))
    cols = min(4, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.0 * cols, 3.0 * rows), squeeze=False)
    h = res.archive.layer_height_mm
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (k, img) in zip(axes.ravel(), tiles, strict=False):
        ax.imshow(img, cmap="gray", vmin=0, vmax=255, interpolation="nearest")
        island = any(i.layer == k for i in res.islands)
        ax.set_title(
            f"layer {k + 1}  z {(k + 0.5) * h:.2f} mm" + ("  (island)" if island else ""),
            fontsize=9,
            color="#b00" if island else "black",
        )
    fig.suptitle(f"{res.archive.path.name}: {res.archive.layer_count} layers", fontsize=11)
    return _png(fig)


def area_png(res: Analysis) -> bytes:
    plt = _plt()
    a = res.archive
    z = (np.arange(a.layer_count) + 0.5) * a.layer_height_mm
    area = np.array(res.solid_px) * res.pixel_area_mm2
    env = np.array(res.envelope_px) * res.pixel_area_mm2
    fig, ax = plt.subplots(figsize=(9, 3.6))
    ax.plot(z, area, color="#1f5fa8", label="solid area")
    ax.plot(z, env, color="#999", ls="--", label="envelope area")
    ax.set_xlabel("z (mm, layer mid-plane)")
    ax.set_ylabel("area (mm²)")
    if res.islands:
        ks = sorted({i.layer for i in res.islands})
        ax.plot(z[ks], area[ks], "v", color="#c00", label="islands")
    ax2 = ax.twinx()
    por = np.array([np.nan if p is None else p for p in res.layer_porosity])
    ax2.plot(z, por, color="#e08a00", lw=1, label="porosity")
    ax2.set_ylabel("porosity in envelope")
    ax2.set_ylim(0, 1)
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="center right", fontsize=8)
    ax.set_title("solid area per layer")
    ax.grid(alpha=0.3)
    return _png(fig)


def exposure_png(res: Analysis) -> bytes:
    plt = _plt()
    a = res.archive
    k = np.arange(a.layer_count)
    fig, ax = plt.subplots(figsize=(9, 3.2))
    ax.step(k, a.layer_exposure_s, where="mid", color="#6a3d9a", label="exposure")
    ax.set_xlabel("layer")
    ax.set_ylabel("exposure (s)")
    ax.set_ylim(0, max(a.layer_exposure_s) * 1.15 if a.layer_exposure_s else 1)
    ax.grid(alpha=0.3)
    ax.set_title("exposure plan" + (" and cure depth" if res.exposure else ""))
    if res.exposure is not None:
        ex = res.exposure
        ax2 = ax.twinx()
        cd = ex.cure_depth_per_layer(a.layer_exposure_s)
        ax2.plot(k, cd, color="#2a9d3a", label="cure depth (Jacobs)")
        ax2.axhline(ex.layer_um, color="#444", ls=":", label="layer")
        ax2.axhline(
            ex.layer_um * (1 + ex.overcure_margin),
            color="#c00",
            ls="--",
            label="layer + overcure margin",
        )
        ax2.set_ylabel("µm")
        ax2.set_ylim(0, max(max(cd), ex.layer_um * 2) * 1.15)
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = ax2.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, loc="center right", fontsize=8)
    return _png(fig)


def _img(data: bytes, alt: str) -> str:
    return (
        f'<img alt="{html.escape(alt)}" src="data:image/png;base64,'
        f'{base64.b64encode(data).decode()}">'
    )


def _fmt(v, digits: int = 4) -> str:
    """A table value: – for None, ``digits`` significant digits for a float, else escaped."""
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return html.escape(str(v))


def _archive_rows(res: Analysis) -> list[tuple[str, str]]:
    """Summary rows from the archive and the stack: format, layers, image, exposure, volumes,
    porosity (designed value alongside), bounding box (mm)."""
    a = res.archive
    rows = [
        ("format", f"{a.format} ({a.machine or 'unknown printer'})"),
        (
            "layers",
            f"{a.layer_count} × {a.layer_height_mm * 1000:g} µm = {res.height_mm:.3f} mm"
            + (f" (machine Z {a.machine_z_mm:g} mm)" if a.machine_z_mm else ""),
        ),
        (
            "image",
            f"{a.resolution_px[0]} × {a.resolution_px[1]} px, pixel "
            f"{a.pixel_pitch_um[0]:.4g} × {a.pixel_pitch_um[1]:.4g} µm",
        ),
        (
            "exposure",
            f"{a.exposure_s:g} s; first {a.bottom_layer_count} layers "
            f"{a.bottom_exposure_s:g} s"
            + (f", fade over {a.fade_layers}" if a.fade_layers else ""),
        ),
        ("solid volume", f"{res.solid_volume_mm3:.2f} mm³ = {res.solid_volume_mm3 / 1000:.4f} ml"),
        ("envelope", f"{res.envelope_volume_mm3:.2f} mm³ (3-D convex hull of the solid)"),
        (
            "porosity",
            _fmt(res.porosity)
            + (f" (designed {res.designed['porosity']:.4f})" if "porosity" in res.designed else ""),
        ),
    ]
    b = res.bbox_mm()
    if b:
        rows.append(
            (
                "bounding box",
                " × ".join(f"{v:.3f}" for v in b["size_mm"])
                + " mm at "
                + ", ".join(f"{v:.3f}" for v in b["min_mm"])
                + " mm",
            )
        )
    return rows


def _measured_rows(res: Analysis) -> list[tuple[str, str]]:
    """Summary rows of the measurements: realised strut and pore (µm, px; designed alongside)
    and the cure depth of each exposure (µm)."""
    rows = []
    f = res.features
    if f is not None:
        for what in ("strut", "pore"):
            um, px = getattr(f, f"{what}_um"), getattr(f, f"{what}_px")
            lb = getattr(f, f"{what}_lower_bound")
            des = res.designed.get(f"{what}_um")
            if um is None:
                continue
            rows.append(
                (
                    f"realised {what}",
                    ("≥ " if lb else "")
                    + f"{um:.0f} µm ({px:.1f} px)"
                    + (f", designed {des:.0f} µm [111]" if des else ""),
                )
            )
    if res.exposure is not None:
        for r in res.exposure.rows:
            rows.append(
                (
                    f"cure depth, {r.what}",
                    f"{r.cure_depth_um:.0f} µm at {r.seconds:g} s "
                    f"({r.dose_mj_cm2:.1f} mJ/cm², {r.layers} layers; needs "
                    f"{r.required_um:.0f} µm)",
                )
            )
    return rows


def _issues_html(res: Analysis) -> str:
    """The issues as a red list, or a green line when there are none."""
    e = html.escape
    if res.issues:
        return "<ul class=bad>" + "".join(f"<li>{e(i)}</li>" for i in res.issues) + "</ul>"
    return "<p class=good>No issues found.</p>"


def _islands_html(res: Analysis, limit: int = 50) -> str:
    """The first ``limit`` islands as a table (layer 1-based, pixels, centroid px); "" if none."""
    if not res.islands:
        return ""
    items = "".join(
        f"<tr><td>{i.layer + 1}</td><td>{i.pixels}</td><td>{i.centroid_px[0]:.1f}, "
        f"{i.centroid_px[1]:.1f}</td></tr>"
        for i in res.islands[:limit]
    )
    more = f"<p>… and {len(res.islands) - limit} more</p>" if len(res.islands) > limit else ""
    return (
        "<h2>Islands</h2><table class=list><tr><th>layer</th><th>pixels</th>"
        f"<th>centroid x, y (px)</th></tr>{items}</table>{more}"
    )


def report_html(res: Analysis) -> str:
    """The self-contained HTML report of an analysis: summary table, issues, figures (layer
    montage, solid area and exposure per layer) and islands."""
    e = html.escape
    name = e(res.archive.path.name)
    rows = _archive_rows(res) + _measured_rows(res)
    table = "\n".join(
        f"<tr><th>{e(k)}</th><td>{e(v) if isinstance(v, str) else v}</td></tr>" for k, v in rows
    )
    issues = _issues_html(res)
    montage = _img(montage_png(res), "layer montage")
    area = _img(area_png(res), "solid area per layer")
    exposure = _img(exposure_png(res), "exposure plan")
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<title>dlpprep inspect: {name}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1000px; color: #222; }}
h1 {{ font-size: 1.5em; }} h2 {{ font-size: 1.2em; margin-top: 1.6em; }}
table {{ border-collapse: collapse; }}
th, td {{ text-align: left; padding: 3px 12px 3px 0; vertical-align: top; }}
th {{ color: #555; font-weight: 600; }}
table.list td, table.list th {{ border-bottom: 1px solid #ddd; }}
.bad li {{ color: #a00; margin: 4px 0; }} .good {{ color: #070; }}
img {{ max-width: 100%; display: block; margin: 8px 0; }}
</style></head><body>
<h1>Print-readiness: {name}</h1>
<h2>Summary</h2>
<table>{table}</table>
<h2>Issues</h2>
{issues}
<h2>Layers</h2>
{montage}
<h2>Solid area per layer</h2>
{area}
<h2>Exposure plan</h2>
{exposure}
{_islands_html(res)}
<p style="color:#888;font-size:0.85em">dlpprep inspect; definitions in docs/inspect.md.</p>
</body></html>
"""
