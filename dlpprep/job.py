"""The job file (YAML): schema, validation and loading.

This schema is the user's contract (docs/job-file.md). Unknown keys are errors with a
"did you mean" hint; relative paths resolve against the job file's folder.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from dlpprep.errors import JobError
from dlpprep.export import FORMAT_NAMES
from dlpprep.profiles import available, format_validation_error
from dlpprep.yamlfile import check_shape, read_yaml

MAX_SIZE_MM = 10_000.0  # no build volume is larger; also the bound on positions and origins
MAX_PARTS = 1000  # parts on one plate, copies counted


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


# every number in a job is finite (allow_inf_nan=False) and within one of these ranges
Mm = Annotated[float, Field(gt=0, le=MAX_SIZE_MM)]
Coord = Annotated[float, Field(ge=-MAX_SIZE_MM, le=MAX_SIZE_MM)]
Angle = Annotated[float, Field(ge=-3600, le=3600)]
FeatureUm = Annotated[float, Field(ge=1, le=100_000)]
Fraction = Annotated[float, Field(gt=0, lt=1)]


def _positive3(v: tuple[float, float, float]) -> tuple[float, float, float]:
    if min(v) <= 0:
        raise ValueError("sizes must be positive")
    return v


class BoxSpec(_Strict):
    size_mm: tuple[Mm, Mm, Mm]
    _pos = field_validator("size_mm")(_positive3)


class EllipsoidSpec(_Strict):
    size_mm: tuple[Mm, Mm, Mm]
    _pos = field_validator("size_mm")(_positive3)


class SphereSpec(_Strict):
    diameter_mm: Mm


class CylinderSpec(_Strict):
    diameter_mm: Mm
    height_mm: Mm


class MeshSpec(_Strict):
    path: str
    units: Literal["mm", "cm", "m", "in", "um"] = "mm"
    scale: float = Field(gt=0, le=1e6, default=1.0)


SHAPE_KINDS = ("box", "cylinder", "sphere", "ellipsoid", "mesh")


class ObjectSpec(_Strict):
    """Exactly one shape."""

    box: BoxSpec | None = None
    cylinder: CylinderSpec | None = None
    sphere: SphereSpec | None = None
    ellipsoid: EllipsoidSpec | None = None
    mesh: MeshSpec | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> ObjectSpec:
        given = [k for k in SHAPE_KINDS if getattr(self, k)]
        if len(given) != 1:
            raise ValueError(
                "give exactly one of box, cylinder, sphere, ellipsoid, mesh"
                + (f" (got {', '.join(given)})" if given else "")
            )
        return self

    @property
    def kind(self) -> str:
        return next(k for k in SHAPE_KINDS if getattr(self, k))


class GradeSpec(_Strict):
    """Porosity or pore size varying linearly along a part axis or inward from the surface."""

    porosity: tuple[Fraction, Fraction] | None = None
    pore_um: tuple[FeatureUm, FeatureUm] | None = None
    along: Literal["x", "y", "z"] | None = None
    from_surface_mm: Mm | None = None

    @model_validator(mode="after")
    def _one_each(self) -> GradeSpec:
        if (self.porosity is None) == (self.pore_um is None):
            raise ValueError("give exactly one of porosity: [from, to] or pore_um: [from, to]")
        if (self.along is None) == (self.from_surface_mm is None):
            raise ValueError("give exactly one of along: x|y|z or from_surface_mm: depth")
        return self

    @property
    def quantity(self) -> str:
        return "porosity" if self.porosity is not None else "pore_um"

    @property
    def values(self) -> tuple[float, float]:
        return self.porosity if self.porosity is not None else self.pore_um  # type: ignore


class ScaffoldSpec(_Strict):
    type: str = "gyroid"
    pore_um: FeatureUm | None = None
    strut_um: FeatureUm | None = None
    porosity: Fraction | None = None
    method: Literal["exact", "paper"] = "exact"
    frame: Literal["part", "machine"] = Field(
        default="part", description="lattice fixed to the part (rotates with it) or the printer"
    )
    origin_mm: tuple[Coord, Coord, Coord] = (0.0, 0.0, 0.0)
    pore_definition: Literal["diagonal", "inscribed_sphere"] = Field(
        default="diagonal",
        description="pore_um as the [111] chord (the paper's) or the largest inscribed sphere",
    )
    grade: GradeSpec | None = None
    skin_um: float = Field(
        default=0.0,
        ge=0,
        le=MAX_SIZE_MM * 1000,
        description="solid shell of this thickness under the object's surface",
    )
    skin_faces: list[Literal["top", "bottom", "sides"]] = Field(
        default_factory=lambda: ["top", "bottom", "sides"],
        min_length=1,
        description="which faces get the skin (docs/mesh-objects.md); others open to the outside",
    )


class Rotation(_Strict):
    rx: Angle = 0.0
    ry: Angle = 0.0
    rz: Angle = 0.0


class BurnIn(_Strict):
    layers: int = Field(ge=0, le=10_000)
    s: float = Field(gt=0, le=3600)


Compensation = Literal["print-through", "irradiance"]


class ExposureSpec(_Strict):
    layer_s: float | None = Field(default=None, gt=0, le=3600)
    burn_in: BurnIn | None = None
    compensate: list[Compensation] | None = Field(
        default=None,
        description="mask corrections from the dose model (docs/as-printed.md): print-through, "
        "irradiance",
    )

    @field_validator("compensate", mode="before")
    @classmethod
    def _one_or_list(cls, v: Any) -> Any:
        return [v] if isinstance(v, str) else v


class OutputSpec(_Strict):
    path: str | None = None
    format: Literal[FORMAT_NAMES] | None = None  # the format registry's names


class SlicingSpec(_Strict):
    antialias: Literal["none", "gradient", "supersample"] = "none"
    supersample: int = Field(default=4, ge=2, le=16)
    jobs: int | None = Field(
        default=None, ge=1, le=256, description="worker processes; default: cores"
    )


class BoundarySpec(_Strict):
    """What to do where the object's walls cut the lattice (docs/build-plate.md)."""

    mode: Literal["keep", "prune", "skin"] = "keep"
    skin_mm: float = Field(default=0.15, gt=0, le=5)


Boundary = Literal["keep", "prune", "skin"] | BoundarySpec


class PartSpec(_Strict):
    """One entry of ``parts:``: an object with its own scaffold, orientation and copies."""

    name: str | None = None
    object: ObjectSpec
    scaffold: ScaffoldSpec | None = None
    orientation: Literal["vertical", "45", "90"] | Rotation = "vertical"
    copies: int = Field(default=1, ge=1, le=1000)
    position_mm: tuple[Coord, Coord] | None = None
    boundary: Boundary | None = None

    @field_validator("orientation", mode="before")
    @classmethod
    def _orientation_str(cls, v: Any) -> Any:
        return _orientation_value(v)

    @model_validator(mode="after")
    def _one_position(self) -> PartSpec:
        if self.position_mm is not None and self.copies != 1:
            raise ValueError("position_mm places one copy: give copies: 1 (or leave it out)")
        return self


class BaseSpec(_Strict):
    """A solid pad under each part (or one under all, ``shared: true``), exposed as burn-in."""

    thickness_mm: float = Field(gt=0, le=20)
    margin_mm: float = Field(default=1.0, ge=0, le=50)
    shared: bool = False


class SupportsSpec(_Strict):
    enabled: bool = True
    tip_diameter_mm: float = Field(default=0.3, gt=0, le=50)
    diameter_mm: float = Field(default=0.4, gt=0, le=50)
    angle_deg: float = Field(default=30.0, ge=0, lt=90)
    spacing_mm: float = Field(default=2.5, gt=0, le=1000)
    height_mm: float = Field(
        default=1.0, ge=0, le=1000, description="clearance under the lowest point"
    )
    tip_length_mm: float = Field(default=0.6, gt=0, le=1000)

    @model_validator(mode="after")
    def _tip_not_wider(self) -> SupportsSpec:
        if self.tip_diameter_mm > self.diameter_mm:
            raise ValueError("tip_diameter_mm must not exceed diameter_mm (the tip breaks off)")
        return self


class PackingSpec(_Strict):
    gap_mm: float = Field(default=2.0, ge=0, le=1000)


def _orientation_value(v: Any) -> Any:
    if isinstance(v, int | float) and not isinstance(v, bool):
        if float(v) in (45.0, 90.0):
            return str(int(v))
        if float(v) == 0.0:
            return "vertical"
        raise ValueError("use vertical, 45, 90 or {rx, ry, rz} for other angles")
    return v


class JobSpec(_Strict):
    name: str = Field(min_length=1, max_length=200)
    printer: str = Field(min_length=1, max_length=4096)
    printer_overrides: dict[str, Any] = Field(default_factory=dict)
    resin: str | None = Field(default=None, min_length=1, max_length=4096)
    object: ObjectSpec | None = None
    parts: list[PartSpec] | None = Field(default=None, min_length=1, max_length=MAX_PARTS)
    scaffold: ScaffoldSpec | None = None
    orientation: Literal["vertical", "45", "90"] | Rotation = "vertical"
    position_mm: tuple[Coord, Coord] | None = None
    base: BaseSpec | None = None
    supports: SupportsSpec | None = None
    boundary: Boundary = "keep"
    packing: PackingSpec = Field(default_factory=PackingSpec)
    layer_um: float = Field(default=50.0, ge=1, le=1000)
    exposure: ExposureSpec = Field(default_factory=ExposureSpec)
    output: OutputSpec = Field(default_factory=OutputSpec)
    slicing: SlicingSpec = Field(default_factory=SlicingSpec)

    @field_validator("orientation", mode="before")
    @classmethod
    def _orientation_str(cls, v: Any) -> Any:
        return _orientation_value(v)

    @field_validator("parts")
    @classmethod
    def _parts_bounded(cls, v: list[PartSpec] | None) -> list[PartSpec] | None:
        copies = sum(p.copies for p in v or [])
        if copies > MAX_PARTS:
            raise ValueError(f"{copies} parts in all (copies counted); at most {MAX_PARTS}")
        return v

    @field_validator("name")
    @classmethod
    def _printable_name(cls, v: str) -> str:
        if any(ord(c) < 32 or ord(c) == 127 for c in v) or not v.strip():
            raise ValueError("the name must be printable text (no control characters)")
        return v

    @model_validator(mode="after")
    def _object_or_parts(self) -> JobSpec:
        if (self.object is None) == (self.parts is None):
            raise ValueError("give exactly one of object (one part) or parts (a list of parts)")
        if self.parts is not None:
            top = {"scaffold", "orientation", "position_mm"} & self.model_fields_set
            if top:
                raise ValueError(
                    f"with parts, give {', '.join(sorted(top))} inside each part, not at the top"
                )
        return self


def parse_job(data: Any, base_dir: Path | None = None, source: str = "job") -> tuple[JobSpec, Path]:
    """Validate a job mapping; return it with the folder that relative paths resolve against."""
    if not isinstance(data, dict):
        raise JobError(f"{source} must be a mapping of keys (see docs/job-file.md)")
    check_shape(data, source, JobError)
    try:
        spec = JobSpec.model_validate(data)
    except ValidationError as e:
        raise JobError(format_validation_error(e, "", JobSpec)) from None
    return spec, (base_dir or Path.cwd())


def load_job(path: str | Path) -> tuple[JobSpec, Path]:
    """Read and validate a job file; relative paths in it resolve against its folder."""
    p = Path(path)
    data = read_yaml(p, "job file", JobError)
    return parse_job(data, p.resolve().parent, str(p))


def job_inputs(spec: JobSpec, base_dir: Path, job_file: str | Path) -> list[Path]:
    """Every file a job reads: the job file, meshes, printer and resin profiles given by path
    (an output is never allowed to be one of them)."""
    paths = [Path(job_file)]
    objects = [spec.object] if spec.object is not None else [p.object for p in spec.parts or []]
    paths += [base_dir / o.mesh.path for o in objects if o is not None and o.mesh is not None]
    for ref, kind in ((spec.printer, "printers"), (spec.resin, "resins")):
        if ref:
            known = available(kind)
            paths.append(known[ref] if ref in known else base_dir / Path(ref).expanduser())
    return paths
