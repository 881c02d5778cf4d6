"""docs/job-file.md documents every key of the job schema: the pydantic models of
dlpprep/job.py are walked and each key must appear, in backticks, in a table row of the doc."""

from __future__ import annotations

import re
import types
import typing

from pydantic import BaseModel

from dlpprep.job import JobSpec

from .conftest import REPO


def _submodels(annotation) -> list[type[BaseModel]]:
    args = typing.get_args(annotation)
    if isinstance(annotation, types.UnionType) or args:
        return [m for a in args for m in _submodels(a)]
    return (
        [annotation] if isinstance(annotation, type) and issubclass(annotation, BaseModel) else []
    )


def schema_keys(model: type[BaseModel] = JobSpec, prefix: str = "") -> set[str]:
    """Dotted paths of every key (``supports.tip_diameter_mm``; list items drop the index)."""
    out: set[str] = set()
    for name, f in model.model_fields.items():
        path = f"{prefix}{name}"
        out.add(path)
        for sub in _submodels(f.annotation):
            out |= schema_keys(sub, path + ".")
    return out


def documented(text: str) -> set[str]:
    """Backticked names in the doc's table rows."""
    rows = [line for line in text.splitlines() if line.startswith("|")]
    return {m for row in rows for m in re.findall(r"`([A-Za-z_][\w.]*)`", row)}


def test_every_schema_key_is_in_a_table_of_job_file_md():
    doc = documented((REPO / "docs" / "job-file.md").read_text(encoding="utf-8"))
    keys = schema_keys()

    def named(key: str) -> bool:  # the full path or a tail of it (`grade.along`, `mode`)
        parts = key.split(".")
        return any(".".join(parts[i:]) in doc for i in range(len(parts)))

    missing = sorted(k for k in keys if not named(k))
    assert missing == [], f"docs/job-file.md lacks table rows for: {missing}"
    for top in ("parts", "base", "supports", "boundary", "packing"):
        assert top in doc


def test_the_walk_sees_nested_keys():
    keys = schema_keys()
    assert {"supports.tip_diameter_mm", "parts.copies", "parts.object.mesh.units"} <= keys
    assert "exposure.burn_in.s" in keys and "boundary.skin_mm" in keys
