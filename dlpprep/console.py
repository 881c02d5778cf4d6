"""The terminal: one stderr console for progress and warnings, one stdout console for results,
and the counted progress bar every long command shows."""

from __future__ import annotations

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

err_console = Console(stderr=True, highlight=False)
out_console = Console(highlight=False)


def counted_bar(
    label: str,
    unit: str,
    *,
    quiet: bool = False,
    transient: bool = False,
    console: Console | None = None,
) -> Progress:
    """``label ━━━━ 12/200 unit 0:00:03 0:00:41`` on stderr (``label`` may use task fields)."""
    return Progress(
        TextColumn(label),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn(unit),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console or err_console,
        disable=quiet,
        transient=transient,
    )
