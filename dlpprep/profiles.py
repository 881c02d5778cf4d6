"""Printer and resin profiles: YAML files validated by a schema.

Profiles live in the repository's ``profiles/`` folder, which is installed with the package as
``dlpprep.bundled_profiles``; users add their own by path, or in ``$DLPPREP_PROFILES`` (a folder
with ``printers/`` and ``resins/``), or in ``~/.config/dlpprep/profiles``. Every section carries a
``source`` (where its numbers come from) or ``nominal: true`` (unverified: calibrate before use).
"""

from __future__ import annotations

import copy
import difflib
import os
import re
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from dlpprep.errors import ProfileError
from dlpprep.export import FORMAT_NAMES, FORMATS
from dlpprep.safety import MAX_SIDE_PX, check_frame
from dlpprep.yamlfile import check_shape, read_yaml


class _Strict(BaseModel):
    # every number finite (no NaN, no infinity) and, below, within a physical range
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    # keys an older schema had that nothing ever read: accepted and dropped, so older user
    # profiles and the printer records in older archives' dlpprep.json still load
    # (docs/profiles.md, "Retired keys"); any other unknown key is an error
    RETIRED_KEYS: ClassVar[tuple[str, ...]] = ()

    @model_validator(mode="before")
    @classmethod
    def _drop_retired_keys(cls, data: Any) -> Any:
        if isinstance(data, dict) and any(k in data for k in cls.RETIRED_KEYS):
            data = {k: v for k, v in data.items() if k not in cls.RETIRED_KEYS}
        return data


Pixels = Annotated[int, Field(gt=0, le=MAX_SIDE_PX)]
PitchUm = Annotated[float, Field(ge=0.1, le=10_000)]
SizeMm = Annotated[float, Field(gt=0, le=10_000)]
Seconds = Annotated[float, Field(gt=0, le=3600)]
Speed = Annotated[float, Field(gt=0, le=100_000)]


class _Sourced(_Strict):
    """A section of numbers that must say where they come from."""

    source: str | None = None
    nominal: bool = False

    @model_validator(mode="after")
    def _needs_source_or_nominal(self) -> _Sourced:
        if not self.source and not self.nominal:
            raise ValueError("give a 'source' for these numbers or mark them 'nominal: true'")
        return self


class Projector(_Sourced):
    resolution_px: tuple[Pixels, Pixels] = Field(description="(x, y) pixels as the image is sent")
    pixel_pitch_um: tuple[PitchUm, PitchUm] = Field(
        description="(x, y) pixel size on the build plane"
    )
    mirror_x: bool = False
    mirror_y: bool = False
    orientation: Literal["landscape", "portrait"] = "landscape"

    @model_validator(mode="after")
    def _positive(self) -> Projector:
        if min(self.resolution_px) <= 0 or min(self.pixel_pitch_um) <= 0:
            raise ValueError("resolution_px and pixel_pitch_um must be positive")
        return self


class Build(_Sourced):
    area_mm: tuple[SizeMm, SizeMm]
    max_height_mm: SizeMm
    layer_heights_um: list[Annotated[float, Field(gt=0, le=1000)]] = Field(
        default_factory=lambda: [25.0, 50.0, 100.0], max_length=1000
    )


class Light(_Sourced):
    RETIRED_KEYS = ("wavelength_nm",)

    irradiance_mw_dm2: float = Field(
        gt=0, le=1e7, description="irradiance on the build plane, mW/dm²"
    )
    irradiance_map: str | None = Field(
        default=None,
        description="CSV grid of measured irradiance ÷ irradiance_mw_dm2 over the frame "
        "(docs/as-printed.md); relative paths from the profile's folder",
    )
    blur_sigma_um: float | None = Field(
        default=None,
        ge=0,
        le=10_000,
        description="projector blur, Gaussian σ on the build plane, µm",
    )


class Exposure(_Sourced):
    layer_s: Seconds
    burn_in_layers: int = Field(ge=0, le=10_000, default=0)
    burn_in_s: Seconds = 60.0
    fade_layers: int = Field(ge=0, le=10_000, default=0)


class Motion(_Sourced):
    lift_mm: float = Field(ge=0, le=1000, default=5.0)
    lift_speed_mm_min: Speed = 60.0
    retract_speed_mm_min: Speed = 150.0
    wait_before_exposure_s: float = Field(ge=0, le=3600, default=1.0)
    burn_in_lift_mm: float | None = Field(default=None, ge=0, le=1000)
    burn_in_lift_speed_mm_min: Speed | None = None


class Serial(_Sourced):
    RETIRED_KEYS = ("protocol",)  # the line protocol (printer/protocol.py) is the only one

    baud: int = Field(default=115200, gt=0, le=10_000_000)
    bytesize: Literal[5, 6, 7, 8] = 8
    parity: Literal["N", "E", "O", "M", "S"] = "N"
    stopbits: Literal[1, 2] = 1
    max_in_flight: int = Field(ge=1, le=1000, default=1)
    timeout_s: float = Field(gt=0, le=86400, default=5.0)
    long_command_timeout_s: float = Field(gt=0, le=86400, default=600.0)
    upload_start_command: str = Field(
        default="M28 {name}", description="sent before YMODEM; {name} and {size} are filled in"
    )
    list_command: str = "M20"


class PrinterProfile(_Strict):
    RETIRED_KEYS = ("technology",)  # dlpprep slices for bottom-up printers (DLP and MSLA)

    id: str
    vendor: str
    model: str
    notes: str = ""
    projector: Projector
    build: Build
    light: Light
    exposure: Exposure
    motion: Motion
    serial: Serial = Field(default_factory=lambda: Serial(nominal=True))
    archive_format: Literal[FORMAT_NAMES] = "zip"  # the format registry's names
    archive_suffix: str | None = Field(
        default=None,
        pattern=r"^\.[a-z0-9]+$",
        description="file extension of archive_format archives (the SL1S lists only .sl1s)",
    )
    firmware: Literal["generic", "prusa-sl1-2022", "prusa-sl1"] = Field(
        default="generic",
        description="firmware generation: how the printer steps from the burn-in to the normal "
        "exposure (docs/profiles.md)",
    )
    machine_type: str = Field(default="", description="machineType / printerModel in archives")

    @model_validator(mode="after")
    def _suffix_of_the_format(self) -> PrinterProfile:
        known = FORMATS[self.archive_format].suffixes
        if self.archive_suffix is not None and self.archive_suffix not in known:
            raise ValueError(
                f"archive_suffix: {self.archive_suffix} does not name {self.archive_format} "
                f"archives (their extensions: {', '.join(known) or 'none, a folder'})"
            )
        return self

    @model_validator(mode="after")
    def _fade_the_firmware_accepts(self) -> PrinterProfile:
        if self.firmware == "prusa-sl1" and self.exposure.fade_layers < 2:
            raise ValueError(
                "exposure.fade_layers: the current SL1 firmware fades over at least 2 layers"
            )
        return self

    def suffix_for(self, fmt: str, default: str) -> str:
        """The file extension of a ``fmt`` archive for this printer (``default``: the
        format's own)."""
        return (
            self.archive_suffix if self.archive_suffix and fmt == self.archive_format else default
        )

    @property
    def resolution(self) -> tuple[int, int]:
        return self.projector.resolution_px

    @property
    def pixel_pitch_mm(self) -> tuple[float, float]:
        px, py = self.projector.pixel_pitch_um
        return px / 1000.0, py / 1000.0

    @property
    def image_extent_mm(self) -> tuple[float, float]:
        """Size of the projected image on the build plane (resolution × pitch)."""
        (rx, ry), (px, py) = self.resolution, self.pixel_pitch_mm
        return rx * px, ry * py


class ResinProfile(_Strict):
    id: str
    name: str
    notes: str = ""
    source: str | None = None
    nominal: bool = False
    penetration_depth_um: float = Field(gt=0, le=1e5, description="Dp of the Jacobs working curve")
    critical_energy_mj_cm2: float = Field(
        gt=0, le=1e5, description="Ec of the Jacobs working curve"
    )
    density_g_ml: float = Field(gt=0, le=30, default=1.1)
    overcure_margin: float = Field(
        ge=0,
        le=100,
        default=0.25,
        description="required cure depth beyond the layer, as a fraction",
    )
    print_through_factor: float = Field(
        gt=1,
        le=1000,
        default=4.0,
        description="cure depth above this × layer warns of print-through",
    )

    @model_validator(mode="after")
    def _needs_source_or_nominal(self) -> ResinProfile:
        if not self.source and not self.nominal:
            raise ValueError("give a 'source' for the working curve or mark it 'nominal: true'")
        return self


Kind = Literal["printers", "resins"]
_MODELS: dict[str, type[BaseModel]] = {"printers": PrinterProfile, "resins": ResinProfile}


def profile_dirs(kind: Kind) -> list[Path]:
    """Folders searched for profiles, first match wins: user folders, then the bundled ones."""
    dirs: list[Path] = []
    env = os.environ.get("DLPPREP_PROFILES")
    if env:
        dirs += [Path(p) / kind for p in env.split(os.pathsep) if p]
    dirs.append(Path.home() / ".config" / "dlpprep" / "profiles" / kind)
    dirs.append(bundled_dir() / kind)
    return dirs


def bundled_dir() -> Path:
    """The profiles shipped with dlpprep: the installed package data, or, when running from a
    source checkout (the package imported from the repo), the repo's ``profiles/`` folder."""
    try:
        return Path(str(resources.files("dlpprep.bundled_profiles")))
    except ModuleNotFoundError:
        return Path(__file__).resolve().parent.parent / "profiles"


def available(kind: Kind) -> dict[str, Path]:
    """Map of profile id → file, user profiles shadowing bundled ones."""
    found: dict[str, Path] = {}
    for d in reversed(profile_dirs(kind)):
        if d.is_dir():
            for f in sorted(d.glob("*.yaml")):
                found[f.stem] = f
    return dict(sorted(found.items()))


def _read_yaml(path: Path) -> dict[str, Any]:
    data = read_yaml(path, "profile", ProfileError)
    if not isinstance(data, dict):
        raise ProfileError(f"{path} must hold a mapping of fields")
    return data


def deep_merge(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """Recursive dict merge: mappings merge key by key, anything else replaces."""
    out = copy.deepcopy(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _keys_at(model: type[BaseModel], loc: tuple[Any, ...]) -> list[str]:
    """Field names of the sub-model that ``loc`` (minus its last item) points into."""
    for part in loc[:-1]:
        f = model.model_fields.get(str(part)) if isinstance(part, str) else None
        ann = f.annotation if f is not None else None
        sub = [a for a in (getattr(ann, "__args__", None) or (ann,)) if isinstance(a, type)]
        sub = [a for a in sub if issubclass(a, BaseModel)]
        if not sub:
            if isinstance(part, int):
                continue
            return []
        model = sub[0]
    return list(model.model_fields)


def format_validation_error(
    e: ValidationError, prefix: str = "", model: type[BaseModel] | None = None
) -> str:
    """The most telling pydantic error as one line: ``field.path: message``, with a
    did-you-mean hint. For a union (``orientation: vertical | {rx, ry, rz}``) that is the
    error of the branch the input went deepest into, without pydantic's branch tags."""
    errors = e.errors()
    err = min(errors, key=lambda x: (x["type"] in ("model_type", "dict_type"), -len(x["loc"])))
    path = _field_path(err["loc"])
    loc = ".".join(str(p) if str(p).isprintable() else repr(str(p)) for p in path)
    where = f"{prefix}.{loc}" if prefix and loc else (prefix or loc)
    if err["type"] == "extra_forbidden":
        hint = _did_you_mean(str(path[-1]), _keys_at(model, path)) if model else None
        if hint:
            return f"{where}: unknown key (did you mean '{hint}'?)"
        return f"{where}: unknown key (remove it; docs/job-file.md lists the keys)"
    msg = err["msg"].removeprefix("Value error, ")
    return f"{where}: {msg}" if where else msg


_TAG = re.compile(r"[a-z][a-z-]*\[.*\]")  # pydantic's union tags: literal['a','b'], …


def _field_path(loc: tuple[Any, ...]) -> tuple[Any, ...]:
    """``loc`` without pydantic's union-branch tags (``literal['a','b']``, ``Rotation``); the
    last part is always kept (it may be a user's key)."""
    models = {c.__name__ for c in _subclasses(BaseModel)}
    out = [
        p
        for i, p in enumerate(loc)
        if i == len(loc) - 1 or not (isinstance(p, str) and (p in models or _TAG.fullmatch(p)))
    ]
    if out and isinstance(out[-1], str) and _TAG.fullmatch(out[-1]) and len(out) > 1:
        out.pop()  # a union branch's own error: name the field
    return tuple(out)


def _subclasses(cls: type) -> list[type]:
    out = []
    for c in cls.__subclasses__():
        out += [c, *_subclasses(c)]
    return out


def _did_you_mean(word: str, choices: set[str] | list[str]) -> str | None:
    m = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return m[0] if m else None


def _load(kind: Kind, ref: str | Path, overrides: dict[str, Any] | None, base_dir: Path | None):
    model = _MODELS[kind]
    label = "printer" if kind == "printers" else "resin"
    ref_s = str(ref)
    if ref_s.endswith((".yaml", ".yml")) or os.sep in ref_s or "/" in ref_s:
        path = Path(ref_s).expanduser()
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        if not path.exists():
            raise ProfileError(f"profile file not found: {path}", field=label, fix="check the path")
        if not path.is_file():
            raise ProfileError(f"{path} is not a file", field=label, fix="give a YAML profile")
    else:
        known = available(kind)
        if ref_s not in known:
            hint = _did_you_mean(ref_s, list(known))
            fix = f"did you mean '{hint}'?" if hint else "run 'dlpprep profiles list'"
            raise ProfileError(f"no {label} profile '{ref_s}'", field=label, fix=fix)
        path = known[ref_s]
    data = _read_yaml(path)
    data.setdefault("id", path.stem)
    _resolve_irradiance_map(data, path.parent)
    if overrides:
        check_shape(overrides, f"{label}_overrides", ProfileError)
        overrides = copy.deepcopy(overrides)
        _resolve_irradiance_map(overrides, base_dir or Path.cwd())  # the job's folder
        data = deep_merge(data, overrides)
    prefix = f"{label}_overrides" if overrides else f"{label} profile {path.name}"
    try:
        profile = model.model_validate(data)
    except ValidationError as e:
        raise ProfileError(format_validation_error(e, prefix, model)) from None
    if isinstance(profile, PrinterProfile):
        check_frame(profile.resolution, f"{prefix}.projector.resolution_px")
    return profile


def _resolve_irradiance_map(data: dict[str, Any], folder: Path) -> None:
    """A relative ``light.irradiance_map`` is read from the profile's own folder."""
    light = data.get("light")
    m = light.get("irradiance_map") if isinstance(light, dict) else None
    if isinstance(m, str) and m and not Path(m).expanduser().is_absolute():
        light["irradiance_map"] = str((folder / Path(m)).resolve())


def load_printer(
    ref: str | Path, overrides: dict[str, Any] | None = None, base_dir: Path | None = None
) -> PrinterProfile:
    """Load a printer profile by id (searched in :func:`profile_dirs`) or by YAML path."""
    return _load("printers", ref, overrides, base_dir)


def load_resin(
    ref: str | Path, overrides: dict[str, Any] | None = None, base_dir: Path | None = None
) -> ResinProfile:
    """Load a resin profile by id or by YAML path."""
    return _load("resins", ref, overrides, base_dir)
