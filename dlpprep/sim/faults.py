"""The ``--faults`` spec of the mock printer: which line faults to inject, and how often.

A spec is a comma-separated list of ``key=value`` items, for example
``flip=10k,drop=50k,resend=40,busy=25:30,seed=7``. Sizes take ``k``/``M`` suffixes (1024-based).
Intervals are jittered (uniform between half and 1.5 times the value) from ``seed``, so a run is
reproducible and faults do not line up with block or line boundaries. The seconds of ``busy``
and ``delay`` are real (wall-clock) seconds even when the mock's clock runs fast: these faults
exist to exercise the host's real timeouts.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, fields

from dlpprep.errors import DlpprepError

KEYS = {
    "flip": "flip one bit in about every N bytes the printer receives",
    "drop": "drop one byte in about every N bytes the printer receives",
    "resend": "about every N lines, reject a good line with a resend request",
    "busy": "N:S  about every N lines, be busy for S seconds (busy: messages)",
    "delay": "N:S  about every N lines, answer ok only after S seconds",
    "noack": "about every N lines, execute the line but send no ok",
    "disconnect-bytes": "pull the cable after N bytes received",
    "disconnect-lines": "pull the cable after N G-code lines received",
    "seed": "random seed for the jitter and the flipped bit (default 1)",
}


def _size(text: str, key: str) -> int:
    t = text.strip().lower()
    mult = 1
    if t.endswith("k"):
        mult, t = 1024, t[:-1]
    elif t.endswith("m"):
        mult, t = 1024 * 1024, t[:-1]
    try:
        v = int(float(t) * mult)
    except ValueError:
        raise DlpprepError(f"'{text}' is not a number", field=f"--faults {key}") from None
    if v <= 0:
        raise DlpprepError("must be positive", field=f"--faults {key}")
    return v


@dataclass(frozen=True)
class Faults:
    """Parsed fault settings; 0 means off."""

    flip: int = 0
    drop: int = 0
    resend: int = 0
    busy_every: int = 0
    busy_s: float = 0.0
    delay_every: int = 0
    delay_s: float = 0.0
    noack: int = 0
    disconnect_bytes: int = 0
    disconnect_lines: int = 0
    seed: int = 1

    @classmethod
    def parse(cls, spec: str | None) -> Faults:
        """Parse a ``--faults`` spec ('' or None: no faults); a clear error for a bad item."""
        if not spec:
            return cls()
        kw: dict[str, float | int] = {}
        for item in spec.split(","):
            item = item.strip()
            if not item:
                continue
            key, sep, value = item.partition("=")
            key = key.strip().lower()
            if not sep or key not in KEYS:
                known = ", ".join(KEYS)
                raise DlpprepError(
                    f"unknown fault item '{item}'",
                    field="--faults",
                    fix=f"use key=value with {known}",
                )
            if key in ("busy", "delay"):
                every, colon, secs = value.partition(":")
                if not colon:
                    raise DlpprepError(f"'{item}' needs N:SECONDS", field="--faults")
                kw[f"{key}_every"] = _size(every, key)
                try:
                    kw[f"{key}_s"] = float(secs)
                except ValueError:
                    msg = f"'{secs}' is not seconds"
                    raise DlpprepError(msg, field=f"--faults {key}") from None
            elif key == "seed":
                try:
                    kw["seed"] = int(value)
                except ValueError:
                    raise DlpprepError(
                        f"'{value}' is not an integer", field="--faults seed", fix="e.g. seed=7"
                    ) from None
            else:
                kw[key.replace("-", "_")] = _size(value, key)
        return cls(**kw)  # type: ignore[arg-type]

    def describe(self) -> str:
        on = [f"{f.name}={getattr(self, f.name)}" for f in fields(self) if getattr(self, f.name)]
        return ", ".join(on) if on else "none"


class Every:
    """A jittered 'about every N' counter: ``hit()`` is True on the events' positions."""

    def __init__(self, n: int, rng: random.Random):
        self.n, self.rng = n, rng
        self.left = self._next() if n else 0

    def _next(self) -> int:
        return self.rng.randint(max(1, self.n // 2), max(1, (3 * self.n) // 2))

    def hit(self) -> bool:
        if not self.n:
            return False
        self.left -= 1
        if self.left <= 0:
            self.left = self._next()
            return True
        return False

    def skip(self, count: int) -> list[int]:
        """Offsets (0-based) within the next ``count`` items where an event falls."""
        if not self.n:
            return []
        hits = []
        pos = 0
        while self.left <= count - pos:
            pos += self.left
            hits.append(pos - 1)
            self.left = self._next()
        self.left -= count - pos
        return hits
