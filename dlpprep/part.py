"""One part of a job: its entry (``object:`` + ``scaffold:`` or one of ``parts:``) turned into
its design, shape and the single-part slice setup of each placed copy.

Every job is a plate (:mod:`dlpprep.plate`); a job with ``object:`` is a plate of one part made
from the same fields. This module is the one road from a part entry to what the slicer samples:
the design is solved with its grade and pore definition, the object becomes a shape, and
:func:`copy_setup` gives the :class:`~dlpprep.slicer.SliceSetup` of a copy once it is placed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dlpprep.design.architecture import Design
from dlpprep.design.grading import Grade, make_grade, solve_scaffold
from dlpprep.design.objects import Box, Cylinder, Ellipsoid, Sphere
from dlpprep.placement import Placement, orientation_matrix
from dlpprep.profiles import PrinterProfile
from dlpprep.slicer import ImplicitShape, Shape, SliceSetup


@dataclass
class ResolvedPart:
    """A part entry with its design, grade, shape and rotated bounds (mm, before placement)."""

    entry: Any  # dlpprep.job.PartSpec
    label: str
    design: Design | None
    grade: Grade | None
    shape: Shape
    rotation: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


def shape_from_spec(entry: Any, base_dir: Path) -> Shape:
    """The object of a job or part entry as something the slicer can sample."""
    o = entry.object
    kind = o.kind
    if kind == "box":
        return ImplicitShape(Box(tuple(o.box.size_mm)))
    if kind == "sphere":
        return ImplicitShape(Sphere(o.sphere.diameter_mm))
    if kind == "cylinder":
        return ImplicitShape(Cylinder(o.cylinder.diameter_mm, o.cylinder.height_mm))
    if kind == "ellipsoid":
        return ImplicitShape(Ellipsoid(tuple(o.ellipsoid.size_mm)))
    from dlpprep.design.mesh import load_mesh_shape  # trimesh: only for mesh jobs

    return load_mesh_shape(o.mesh, base_dir)


def resolve_part(entry: Any, base_dir: Path, label: str, field_prefix: str) -> ResolvedPart:
    """Design (grade and pore definition included), shape and bounds of one part entry.

    ``field_prefix`` names the entry in errors (``scaffold`` for a single-object job,
    ``parts.N.scaffold`` for a plate entry). A grade is set on the part's own frame: its
    ends are the part's bounds before rotation."""
    design = grade = None
    shape = shape_from_spec(entry, base_dir)
    sc = entry.scaffold
    if sc is not None:
        design = solve_scaffold(sc, field_prefix)
        if sc.grade is not None:  # C varies in space, N fixed by the design
            g = sc.grade
            p_lo, p_hi = shape.bounds(np.eye(3))
            grade = make_grade(design, g.quantity, g.values, g.along, g.from_surface_mm, p_lo, p_hi)
    o = entry.orientation
    rotation = orientation_matrix(o if isinstance(o, str) else o.model_dump())
    lo, hi = shape.bounds(rotation)
    return ResolvedPart(entry, label, design, grade, shape, rotation, lo, hi)


def copy_setup(
    part: ResolvedPart, printer: PrinterProfile, pl: Placement, layer_mm: float, slicing: Any
) -> SliceSetup:
    """The single-part slice setup of one placed copy of ``part`` (``slicing``: the job's
    ``slicing:`` section)."""
    sc = part.entry.scaffold
    return SliceSetup(
        printer=printer,
        shape=part.shape,
        placement=pl,
        layer_mm=layer_mm,
        design=part.design,
        frame=sc.frame if sc else "part",
        origin_mm=tuple(sc.origin_mm) if sc else (0.0, 0.0, 0.0),
        antialias=slicing.antialias,
        supersample=slicing.supersample,
        skin_mm=sc.skin_um / 1000.0 if sc else 0.0,
        skin_faces=tuple(sc.skin_faces) if sc else ("top", "bottom", "sides"),
        grade=part.grade,
    )
