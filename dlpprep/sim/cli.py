"""``dlpprep mock-printer``: the simulated printer of :mod:`dlpprep.sim.mock` on a pty."""

from __future__ import annotations

import json
import signal
import sys
import threading
from pathlib import Path

import click

from dlpprep.errors import DlpprepError
from dlpprep.sim.faults import Faults
from dlpprep.sim.mock import MockPrinter


@click.command("mock-printer")
@click.option("--faults", default="", help="fault spec, e.g. flip=10k,drop=50k,resend=40 (docs)")
@click.option(
    "--storage",
    type=click.Path(file_okay=False, path_type=Path),
    help="folder for uploaded files (default: a temporary one)",
)
@click.option("--time-scale", type=float, default=1.0, help="run waits this many times faster")
@click.option(
    "--resend-style",
    type=click.Choice(["no-ok", "ok"]),
    default="no-ok",
    help="'ok': follow 'Resend: n' with ok, as older firmware does",
)
@click.option("--no-list", is_flag=True, help="answer M20 with 'Unknown command'")
@click.option(
    "--log",
    "log_path",
    type=click.Path(dir_okay=False, path_type=Path),
    help="write the event log (JSON) here when the mock exits",
)
def mock_printer(faults, storage, time_scale, resend_style, no_list, log_path) -> None:
    """Run a simulated DLP printer on a pseudo-terminal and print its port path."""
    spec = Faults.parse(faults)
    m = MockPrinter(
        storage, spec, time_scale=time_scale, resend_style=resend_style, list_files=not no_list
    )
    m.start()
    click.echo(m.port)
    sys.stdout.flush()
    click.echo(f"mock printer on {m.port} (faults: {spec.describe()}); Ctrl-C to stop", err=True)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    try:
        while not done.wait(0.2):
            if m.cable_pulled or m.error:
                break
    except KeyboardInterrupt:
        pass
    finally:
        stored = m.files()
        m.stop()
    ex = m.exposures
    click.echo(
        f"mock printer: {len(ex)} exposures, files {stored}, "
        f"light {'ON' if m.light_on else 'off'}, stats {json.dumps(m.stats)}",
        err=True,
    )
    if log_path:
        log_path.write_text(
            json.dumps(
                {
                    "events": [{"t": e.t, "kind": e.kind, **e.data} for e in m.events],
                    "exposures": [vars(x) for x in ex],
                    "stats": m.stats,
                    "light_on": m.light_on,
                },
                indent=1,
            )
        )
    if m.error:
        raise DlpprepError(f"mock printer failed: {m.error}")
