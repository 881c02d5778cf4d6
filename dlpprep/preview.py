"""``dlpprep preview``: a triangle mesh of the designed part, for looking at in CAD.

The slicer never builds this mesh; the preview is for eyes only. It samples the same design the
slicer does — the object intersected with the lattice (and the skin) — on a cubic grid of
``--voxel-um`` in build coordinates (the part as it stands on the platform), then runs marching
cubes (scikit-image) over slabs of slices so memory stays bounded. The field is
``max(Φ_object, min((g − C)/N, Φ_skin))`` with Φ in mm (Φ_object exact for implicit objects,
the in-plane distance transform for meshes), so vertices fall within about a voxel of the
surface the slicer sees.

The triangle count is estimated first by counting sign changes on the grid edges of a sample of
slice pairs (a closed triangulated surface has about twice as many triangles as vertices, one
vertex per crossed edge); above ``--max-triangles`` the command refuses unless ``--force``.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import click
import numpy as np

from dlpprep.errors import DlpprepError, JobError
from dlpprep.safety import FiniteFloat, sign_output, write_atomic

DEFAULT_MAX_TRIANGLES = 4_000_000  # about 200 MB of binary STL
FORMATS = {".stl": "stl", ".glb": "glb", ".3mf": "3mf", ".ply": "ply", ".obj": "obj"}


class PreviewGrid:
    """The designed part's field on a cubic grid covering the placed part plus one voxel."""

    def __init__(self, setup, voxel_mm: float):
        from dlpprep.slicer import Slicer

        self.setup, self.v = setup, float(voxel_mm)
        pl = setup.placement
        lo, hi = pl.lo, pl.hi
        n = np.ceil((hi - lo) / self.v).astype(int)
        self.xs = lo[0] + (np.arange(-1, n[0] + 1) + 0.5) * self.v
        self.ys = lo[1] + (np.arange(-1, n[1] + 1) + 0.5) * self.v
        self.zs = lo[2] + (np.arange(-1, n[2] + 1) + 0.5) * self.v
        self.slicer = Slicer(setup)
        self._skin = None
        if setup.skin_mm > 0 and setup.design is not None:
            from dlpprep.design.skin import SkinField

            self._skin = SkinField(
                lambda j: self.slicer.object_inside(self.zs[j], self.xs, self.ys),
                len(self.zs),
                self.v,
                self.v,
                self.v,
                setup.skin_mm,
                setup.skin_faces,
            )

    @property
    def shape(self) -> tuple[int, int, int]:
        return len(self.zs), len(self.ys), len(self.xs)

    def slice(self, k: int) -> np.ndarray:
        """Φ (mm, < 0 solid) on slice k, float32 (len(ys), len(xs))."""
        s, z = self.setup, float(self.zs[k])
        hw = (len(self.ys), len(self.xs))
        obj = np.broadcast_to(s.shape.layer_sdf(s.placement, z, self.xs, self.ys), hw)
        obj = obj.astype(np.float32)
        if s.design is None:
            return obj
        lat = self.slicer.lattice_value(z, self.xs, self.ys) / np.float32(
            s.design.period_coefficient_per_mm
        )
        if self._skin is not None:
            res = self._skin.squared_distance(k, cap_mm=self._skin.limit + 2 * self.v)
            if res is not None:
                _, best = res
                lat = np.minimum(lat, np.sqrt(best) - np.float32(self._skin.limit))
        return np.maximum(obj, lat).astype(np.float32)

    def estimate_triangles(self, samples: int = 24) -> int:
        """Expected marching-cubes triangle count from crossed grid edges on sampled slices."""
        nz = len(self.zs)
        ks = np.unique(np.linspace(0, nz - 2, min(samples, nz - 1)).round().astype(int))
        edges = []
        for k in ks:
            a, b = self.slice(k) < 0, self.slice(k + 1) < 0
            e = np.count_nonzero(a[:, 1:] != a[:, :-1]) + np.count_nonzero(a[1:] != a[:-1])
            edges.append(e + np.count_nonzero(a != b))
        return int(round(2.0 * float(np.mean(edges)) * (nz - 1)))

    def mesh(self, slab_voxels: int = 8_000_000, progress=None):
        """Marching cubes over slabs of slices; returns a ``trimesh.Trimesh`` (merged, outward)."""
        import trimesh
        from skimage.measure import marching_cubes

        nz, ny, nx = self.shape
        depth = max(2, slab_voxels // max(1, ny * nx))
        verts, faces, count = [], [], 0
        prev = self.slice(0)
        for k0 in range(0, nz - 1, depth - 1):
            k1 = min(nz - 1, k0 + depth - 1)
            vol = np.empty((k1 - k0 + 1, ny, nx), dtype=np.float32)
            vol[0] = prev
            for i, k in enumerate(range(k0 + 1, k1 + 1), start=1):
                vol[i] = self.slice(k)
            prev = vol[-1]
            if progress:
                progress(k1, nz - 1)
            if vol.min() >= 0 or vol.max() <= 0:
                continue
            vv, ff, _, _ = marching_cubes(vol, level=0.0, spacing=(self.v,) * 3)
            xyz = np.column_stack(
                [vv[:, 2] + self.xs[0], vv[:, 1] + self.ys[0], vv[:, 0] + self.zs[k0]]
            )
            verts.append(xyz)
            faces.append(ff + count)
            count += len(xyz)
        if not verts:
            raise JobError(
                "the designed part is empty on the preview grid", fix="use a smaller --voxel-um"
            )
        m = trimesh.Trimesh(np.concatenate(verts), np.concatenate(faces), process=False)
        m.merge_vertices()  # slabs share their boundary slice
        if m.volume < 0:
            m.invert()
        return m


_3MF_TYPES = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types">'
    '<Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships'
    '+xml"/><Default Extension="model" ContentType="application/vnd.ms-package.3dmanufacturing-'
    '3dmodel+xml"/></Types>'
)
_3MF_RELS = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">'
    '<Relationship Target="/3D/3dmodel.model" Id="rel0" '
    'Type="http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/></Relationships>'
)


def export_3mf(vertices: np.ndarray, faces: np.ndarray, name: str = "dlpprep preview") -> bytes:
    """A 3MF package (3MF Core Specification 1.x: one mesh object, millimetres, one build
    item), written directly so no XML library is needed; entries have fixed timestamps."""
    import io
    import zipfile
    from xml.sax.saxutils import quoteattr

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    vtx = "".join(f'<vertex x="{x:.6g}" y="{y:.6g}" z="{z:.6g}"/>' for x, y, z in v.tolist())
    tri = "".join(f'<triangle v1="{a}" v2="{b}" v3="{c}"/>' for a, b, c in f.tolist())
    model = (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<model unit="millimeter" xml:lang="en-US" '
        'xmlns="http://schemas.microsoft.com/3dmanufacturing/core/2015/02">'
        f'<metadata name="Title">{name}</metadata><metadata name="Application">dlpprep'
        f'</metadata><resources><object id="1" type="model" name={quoteattr(name)}><mesh>'
        f"<vertices>{vtx}</vertices><triangles>{tri}</triangles></mesh></object></resources>"
        '<build><item objectid="1"/></build></model>'
    )
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for entry, text in (
            ("[Content_Types].xml", _3MF_TYPES),
            ("_rels/.rels", _3MF_RELS),
            ("3D/3dmodel.model", model),
        ):
            info = zipfile.ZipInfo(entry, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, text.encode("utf-8"))
    return buf.getvalue()


def _claim_mesh_output(output: Path, spec, base: Path, job_file) -> Path:
    """-o checked before any work: not an input of the job, not a file dlpprep did not write."""
    from dlpprep.job import job_inputs
    from dlpprep.safety import claim_output

    inputs = job_inputs(spec, base, job_file)
    return claim_output(output, "file", inputs=inputs, field="--output")


@click.command()
@click.argument("job_file", type=click.Path(dir_okay=False, path_type=str))
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False, path_type=Path),
    help="mesh file: .stl, .glb or .3mf (also .ply, .obj)",
)
@click.option(
    "--voxel-um",
    type=FiniteFloat(min=1.0, max=100_000),
    default=100.0,
    show_default=True,
    help="grid spacing of the preview (µm); the triangle count goes as 1/voxel²",
)
@click.option(
    "--max-triangles",
    type=click.IntRange(min=1),
    default=DEFAULT_MAX_TRIANGLES,
    show_default=True,
    help="refuse above this many expected triangles",
)
@click.option("--force", is_flag=True, help="mesh even above --max-triangles")
@click.option("-q", "--quiet", is_flag=True, help="no progress bar")
def preview(job_file, output, voxel_um, max_triangles, force, quiet) -> None:
    """Mesh the designed part of JOB_FILE (object ∩ lattice) for viewing in CAD."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from dlpprep.build import resolve
    from dlpprep.console import err_console
    from dlpprep.job import load_job

    fmt = FORMATS.get(output.suffix.lower())
    if fmt is None:
        raise DlpprepError(
            f"unknown mesh format '{output.suffix}'", field="--output", fix="use .stl, .glb or .3mf"
        )
    spec, base = load_job(job_file)
    output = _claim_mesh_output(output, spec, base, job_file)
    job = resolve(spec, base)
    if not job.setup.bare:
        raise JobError(
            "preview meshes single-object jobs (object:), not plates (parts:)",
            field="parts",
            fix="preview each part from a job of its own",
        )
    grid = PreviewGrid(job.setup.part, voxel_um / 1000.0)
    nz, ny, nx = grid.shape
    expected = grid.estimate_triangles()
    err_console.print(
        f"[bold]{spec.name}[/]: grid {nx} × {ny} × {nz} at {voxel_um:g} µm; expected about "
        f"{expected:,} triangles (~{expected * 50 / 1e6:.0f} MB as binary STL)"
    )
    d = job.design
    if d is not None and min(d.strut_um, d.pore_um) < 3 * voxel_um:
        err_console.print(
            f"[yellow]warning:[/] struts of {d.strut_um:.0f} µm span under 3 voxels of "
            f"{voxel_um:g} µm: the preview loses or breaks them (the slices do not)"
        )
    if expected > max_triangles and not force:
        factor = math.sqrt(expected / max_triangles)
        raise DlpprepError(
            f"the preview would have about {expected:,} triangles, above the limit of "
            f"{max_triangles:,}",
            field="--voxel-um",
            fix=f"use --voxel-um {math.ceil(voxel_um * factor)} or more, or --force",
        )
    with Progress(
        TextColumn("meshing"), BarColumn(), TimeElapsedColumn(), console=err_console, disable=quiet
    ) as bar:
        task = bar.add_task("mesh", total=nz - 1)
        m = grid.mesh(progress=lambda done, total: bar.update(task, completed=done))
    if fmt == "3mf":  # trimesh's 3MF writer needs lxml; this one needs nothing
        data = export_3mf(m.vertices, m.faces, spec.name)
    else:
        data = m.export(file_type=fmt)
    if isinstance(data, str):
        data = data.encode("utf-8")
    write_atomic(output, sign_output(data, output.suffix))
    err_console.print(
        f"wrote {output} ({len(m.faces):,} triangles, {len(data) / 1e6:.1f} MB, "
        f"{reloaded_summary(data, fmt)})"
    )


def reloaded_summary(data: bytes, fmt: str) -> str:
    """Volume and closedness as a reader finds them: the written bytes loaded again with
    trimesh (vertices merged by position, as STL readers do); watertight only if every edge
    is shared by exactly two faces."""
    import trimesh

    try:
        loaded = trimesh.load(io.BytesIO(data), file_type=fmt, force="mesh")
    except Exception as e:  # noqa: BLE001 - a reader we lack: say so rather than guess
        return f"watertight: not checked (reloading .{fmt} failed: {type(e).__name__})"
    loaded.merge_vertices()
    _, counts = np.unique(loaded.edges_sorted, axis=0, return_counts=True)
    bad = int(np.count_nonzero(counts != 2))
    closed = "yes" if bad == 0 else f"no ({bad:,} edges not shared by exactly 2 faces)"
    return f"volume {loaded.volume:.1f} mm³, watertight on reload: {closed}"
