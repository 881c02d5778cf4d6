"""Strict YAML reading for job files and profiles: UTF-8, no duplicate keys, bounded nesting.

``yaml.safe_load`` lets the last of two equal keys win silently and recurses without bound;
here a duplicate key, a non-UTF-8 byte, nesting deeper than :data:`MAX_DEPTH` or more than
:data:`MAX_NODES` values (aliases counted each time they are used) is a one-line error.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from dlpprep.errors import DlpprepError

MAX_DEPTH = 32
MAX_NODES = 100_000
MAX_BYTES = 16 * 2**20  # a job file or profile is a few KB


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader whose mappings refuse a key given twice."""


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False):
    """A mapping whose own keys are unique; keys merged in with ``<<`` may be overridden."""
    seen: set[Any] = set()
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, "a key must be a plain value", key_node.start_mark
            ) from None
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"key '{key}' is given twice", key_node.start_mark
            )
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)  # merges, then own keys (they win)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def parse_yaml(text: str, source: str, error: type[DlpprepError] = DlpprepError) -> Any:
    """Parse YAML text strictly; errors name ``source`` and the line."""
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = str(getattr(e, "problem", None) or e).splitlines()[0]
        raise error(f"{source} is not valid YAML{where}: {problem}") from None
    except RecursionError:
        raise error(
            f"{source} is nested too deeply", fix=f"at most {MAX_DEPTH} levels are allowed"
        ) from None
    check_shape(data, source, error)
    return data


def check_shape(data: Any, source: str, error: type[DlpprepError] = DlpprepError) -> None:
    """Refuse nesting deeper than MAX_DEPTH or more than MAX_NODES values (iteratively)."""
    stack: list[tuple[Any, tuple[str, ...]]] = [(data, ())]
    nodes = 0
    while stack:
        v, path = stack.pop()
        nodes += 1
        if len(path) > MAX_DEPTH:
            where = ".".join(path[:3]) + "…"
            raise error(f"{source}: {where} is nested more than {MAX_DEPTH} levels deep")
        if nodes > MAX_NODES:
            raise error(
                f"{source} holds more than {MAX_NODES:,} values",
                fix="a job file needs a few dozen; remove repeated aliases",
            )
        if isinstance(v, dict):
            stack.extend((x, (*path, str(k))) for k, x in v.items())
        elif isinstance(v, list):
            stack.extend((x, (*path, str(i))) for i, x in enumerate(v))


def read_yaml(path: Path, what: str, error: type[DlpprepError] = DlpprepError) -> Any:
    """Read a YAML file as UTF-8 and parse it strictly; every failure is one line."""
    p = Path(path)
    try:
        if p.is_dir():
            raise error(f"{what} {p} is a folder", fix="give the path of a YAML file")
        with open(p, "rb") as f:
            raw = f.read(MAX_BYTES + 1)
    except FileNotFoundError:
        raise error(f"{what} not found: {p}", fix="check the path") from None
    except OSError as e:
        raise error(f"cannot read {what} {p}: {e.strerror}") from None
    if len(raw) > MAX_BYTES:
        raise error(f"{what} {p} is larger than {MAX_BYTES // 2**20} MB", fix="give a YAML file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise error(
            f"{what} {p} is not UTF-8 text (byte 0x{raw[e.start]:02x} at line {line})",
            fix="save it as UTF-8",
        ) from None
    return parse_yaml(text.removeprefix("\ufeff"), str(p), error)
