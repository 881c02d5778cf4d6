"""User-facing errors: one line naming the field and the fix; the CLI maps them to exit code 2."""

from __future__ import annotations


class DlpprepError(Exception):
    """An error caused by the user's input (job file, profile, archive, command line).

    The CLI prints ``error: <message>`` on one line and exits with status 2; no traceback.
    """

    exit_code = 2

    def __init__(self, message: str, *, field: str | None = None, fix: str | None = None):
        self.field = field
        self.fix = fix
        parts = []
        if field:
            parts.append(f"{field}: ")
        parts.append(message)
        if fix:
            parts.append(f" ({fix})")
        super().__init__(one_line("".join(parts)))


def one_line(text: str) -> str:
    """``text`` with line breaks and other control characters escaped (errors are one line)."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


class DesignError(DlpprepError):
    """The requested scaffold cannot be built (inconsistent or out-of-range parameters)."""


class ProfileError(DlpprepError):
    """A printer or resin profile is missing or invalid."""


class JobError(DlpprepError):
    """The job file is invalid."""


class PlacementError(DlpprepError):
    """The part does not fit the printer's build volume."""


class ArchiveError(DlpprepError):
    """An archive cannot be read or is not in a known format."""


class PrinterError(DlpprepError):
    """Talking to the printer failed (the printer's last words are in the message)."""

    exit_code = 1
