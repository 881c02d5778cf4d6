"""What ``dlpprep preview`` says about the mesh it wrote is what a reader finds on reload."""

from __future__ import annotations

import re

import numpy as np
import trimesh

from dlpprep.preview import reloaded_summary

from .conftest import EXAMPLES, run_cli


def _stl(mesh: trimesh.Trimesh) -> bytes:
    return mesh.export(file_type="stl")


def test_closed_box_is_watertight_on_reload():
    assert "watertight on reload: yes" in reloaded_summary(_stl(trimesh.creation.box()), "stl")


def test_two_cubes_touching_on_an_edge_are_not():
    """Two unit cubes sharing one edge: each alone is closed, but once the STL's vertices are
    merged by position that edge is shared by 4 faces, so the union is not watertight."""
    a = trimesh.creation.box(extents=(1, 1, 1))
    b = trimesh.creation.box(extents=(1, 1, 1))
    b.apply_translation((1, 1, 0))
    both = trimesh.util.concatenate([a, b])
    assert a.is_watertight and b.is_watertight
    text = reloaded_summary(_stl(both), "stl")
    m = re.search(r"watertight on reload: no \(([\d,]+) edges", text)
    assert m, text
    # the shared edge is split by the cubes' triangulation into the pieces both cubes have
    reread = trimesh.load(trimesh.util.wrap_as_stream(_stl(both)), file_type="stl")
    reread.merge_vertices()
    _, counts = np.unique(reread.edges_sorted, axis=0, return_counts=True)
    assert int(m.group(1).replace(",", "")) == int(np.count_nonzero(counts != 2)) >= 1


def test_preview_cli_claim_matches_a_reload(tmp_path):
    out = tmp_path / "cyl.stl"
    r = run_cli(
        "preview",
        EXAMPLES / "walker2017-solid-cylinder.yaml",
        "-o",
        out,
        "--voxel-um",
        "200",
        "-q",
    )
    assert r.returncode == 0, r.stderr
    reread = trimesh.load(out)
    said = re.search(
        r"volume ([\d.]+) mm³, watertight on reload: (\w+)", " ".join(r.stderr.split())
    )
    assert said, r.stderr
    assert float(said.group(1)) == round(reread.volume, 1)
    assert (said.group(2) == "yes") == reread.is_watertight
