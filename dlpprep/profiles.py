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
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from dlpprep.errors import ProfileError


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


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
    resolution_px: tuple[int, int] = Field(description="(x, y) pixels as the image is sent")
    pixel_pitch_um: tuple[float, float] = Field(description="(x, y) pixel size on the build plane")
    mirror_x: bool = False
    mirror_y: bool = False
    orientation: Literal["landscape", "portrait"] = "landscape"

    @model_validator(mode="after")
    def _positive(self) -> Projector:
        if min(self.resolution_px) <= 0 or min(self.pixel_pitch_um) <= 0:
            raise ValueError("resolution_px and pixel_pitch_um must be positive")
        return self


class Build(_Sourced):
    area_mm: tuple[float, float]
    max_height_mm: float = Field(gt=0)
    layer_heights_um: list[float] = Field(default_factory=lambda: [25.0, 50.0, 100.0])


class Light(_Sourced):
    wavelength_nm: float = Field(gt=0)
    irradiance_mw_dm2: float = Field(gt=0, description="irradiance on the build plane, mW/dm²")


class Exposure(_Sourced):
    layer_s: float = Field(gt=0)
    burn_in_layers: int = Field(ge=0, default=0)
    burn_in_s: float = Field(gt=0, default=60.0)
    fade_layers: int = Field(ge=0, default=0)


class Motion(_Sourced):
    lift_mm: float = Field(ge=0, default=5.0)
    lift_speed_mm_min: float = Field(gt=0, default=60.0)
    retract_speed_mm_min: float = Field(gt=0, default=150.0)
    wait_before_exposure_s: float = Field(ge=0, default=1.0)
    burn_in_lift_mm: float | None = None
    burn_in_lift_speed_mm_min: float | None = None


class Serial(_Sourced):
    baud: int = 115200
    bytesize: Literal[5, 6, 7, 8] = 8
    parity: Literal["N", "E", "O", "M", "S"] = "N"
    stopbits: Literal[1, 2] = 1
    protocol: Literal["marlin"] = "marlin"
    max_in_flight: int = Field(ge=1, default=1)
    timeout_s: float = Field(gt=0, default=5.0)
    long_command_timeout_s: float = Field(gt=0, default=600.0)
    upload_start_command: str = Field(
        default="M28 {name}", description="sent before YMODEM; {name} and {size} are filled in"
    )
    list_command: str = "M20"


class PrinterProfile(_Strict):
    id: str
    vendor: str
    model: str
    technology: Literal["bottom-up-dlp", "top-down-dlp", "msla"] = "bottom-up-dlp"
    notes: str = ""
    projector: Projector
    build: Build
    light: Light
    exposure: Exposure
    motion: Motion
    serial: Serial = Field(default_factory=lambda: Serial(nominal=True))
    archive_format: Literal["zip", "sl1", "png"] = "zip"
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
    penetration_depth_um: float = Field(gt=0, description="Dp of the Jacobs working curve")
    critical_energy_mj_cm2: float = Field(gt=0, description="Ec of the Jacobs working curve")
    density_g_ml: float = Field(gt=0, default=1.1)
    overcure_margin: float = Field(
        ge=0, default=0.25, description="required cure depth beyond the layer, as a fraction"
    )
    print_through_factor: float = Field(
        gt=1, default=4.0, description="cure depth above this × layer warns of print-through"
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
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ProfileError(f"file not found: {path}", fix="check the path") from None
    except yaml.YAMLError as e:
        raise ProfileError(f"{path} is not valid YAML: {e}".splitlines()[0]) from None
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
    """First pydantic error as one line: ``field.path: message``, with a did-you-mean hint."""
    err = e.errors()[0]
    loc = ".".join(str(p) for p in err["loc"])
    where = f"{prefix}.{loc}" if prefix and loc else (prefix or loc)
    if err["type"] == "extra_forbidden":
        hint = _did_you_mean(str(err["loc"][-1]), _keys_at(model, err["loc"])) if model else None
        if hint:
            return f"{where}: unknown key (did you mean '{hint}'?)"
        return f"{where}: unknown key (remove it; docs/job-file.md lists the keys)"
    msg = err["msg"].removeprefix("Value error, ")
    return f"{where}: {msg}"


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
    else:
        known = available(kind)
        if ref_s not in known:
            hint = _did_you_mean(ref_s, list(known))
            fix = f"did you mean '{hint}'?" if hint else "run 'dlpprep profiles list'"
            raise ProfileError(f"no {label} profile '{ref_s}'", field=label, fix=fix)
        path = known[ref_s]
    data = _read_yaml(path)
    data.setdefault("id", path.stem)
    if overrides:
        data = deep_merge(data, overrides)
    try:
        return model.model_validate(data)
    except ValidationError as e:
        prefix = f"{label}_overrides" if overrides else f"{label} profile {path.name}"
        raise ProfileError(format_validation_error(e, prefix, model)) from None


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
