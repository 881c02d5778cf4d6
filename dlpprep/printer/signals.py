"""SIGINT, SIGTERM and SIGHUP as one stop request, for print and upload.

A handler only records the signal and calls back (``PrintRunner.request_stop`` for a print:
the link notices within its 50 ms poll and the runner stops safely), so no signal cuts a
line in half. Exit status after a stop is 128 + the signal number, as shells report it.
"""

from __future__ import annotations

import signal
from collections.abc import Callable, Iterator
from contextlib import contextmanager

STOP_SIGNALS = tuple(
    s
    for s in (signal.SIGINT, getattr(signal, "SIGTERM", None), getattr(signal, "SIGHUP", None))
    if s is not None
)


class Interrupted(KeyboardInterrupt):
    """Raised where a stop cannot wait for a safe point (upload: YMODEM is cancelled)."""

    def __init__(self, name: str):
        super().__init__(name)
        self.signal_name = name


def exit_code(name: str) -> int:
    """128 + the signal's number (130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP)."""
    return 128 + int(getattr(signal, name, signal.SIGINT))


@contextmanager
def on_stop_signals(callback: Callable[[str], None]) -> Iterator[None]:
    """Call ``callback(signal name)`` on SIGINT/SIGTERM/SIGHUP inside the block."""
    previous = {}

    def handler(signum: int, _frame: object) -> None:
        callback(signal.Signals(signum).name)

    for s in STOP_SIGNALS:
        previous[s] = signal.signal(s, handler)
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def raise_interrupted(name: str) -> None:
    """A callback for :func:`on_stop_signals` that raises :class:`Interrupted`."""
    raise Interrupted(name)
