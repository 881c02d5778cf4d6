"""``dlpprep upload`` and ``dlpprep print``: thin click commands.

The work is in :mod:`~dlpprep.printer.upload` and :mod:`~dlpprep.printer.job`; this module reads
options, shows progress on stderr and prints a one-paragraph summary.
"""

from __future__ import annotations

import logging
import sys
from functools import partial
from pathlib import Path

import click
from rich.console import Console
from rich.progress import (
    BarColumn,
    DownloadColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
    TransferSpeedColumn,
)

from dlpprep.errors import ArchiveError, DlpprepError
from dlpprep.profiles import PrinterProfile, load_printer

DEFAULT_PRINTER = "generic-dlp-1080p"


def _stderr() -> Console:
    return Console(stderr=True)


def _profile_for(
    archive: Path | None, printer: str | None, timeout: float | None
) -> PrinterProfile:
    """The printer profile: ``--printer``, else the one recorded in the archive, else generic."""
    from dlpprep.export.reading import dlpprep_doc, open_zip, read_member

    ref = printer
    if ref is None and archive is not None:
        try:  # no or unreadable record: generic
            with open_zip(archive) as z:
                meta = dlpprep_doc(set(z.namelist()), partial(read_member, z))
        except ArchiveError:
            meta = None
        p = (meta or {}).get("printer")
        ref = p.get("id") if isinstance(p, dict) else p if isinstance(p, str) else None
    overrides = {"serial": {"timeout_s": timeout}} if timeout else None
    try:
        return load_printer(ref or DEFAULT_PRINTER, overrides)
    except DlpprepError:
        if printer is not None:
            raise
        return load_printer(DEFAULT_PRINTER, overrides)


def _verbose(v: int) -> None:
    if v:
        logging.basicConfig(
            level=logging.DEBUG if v > 1 else logging.INFO,
            format="%(relativeCreated)8.0f ms %(message)s",
            stream=sys.stderr,
        )


_port = click.option(
    "--port", "-p", required=True, help="pyserial URL: /dev/ttyUSB0, COM3, socket://h:p"
)
_printer = click.option("--printer", help="printer profile id or YAML (default: the archive's)")
_baud = click.option("--baud", type=int, help="override the profile's baud rate")
_timeout = click.option(
    "--timeout", type=float, help="seconds to wait for 'ok' (profile: serial.timeout_s)"
)
_verb = click.option("-v", "--verbose", count=True, help="log the exchange (-vv: every line)")


@click.command("upload")
@click.argument("archive", type=click.Path(dir_okay=False, path_type=Path))
@_port
@click.option("--name", help="name in the printer's storage (default: the archive's file name)")
@_printer
@_baud
@_timeout
@click.option("--no-handshake", is_flag=True, help="send YMODEM at once (boot loaders, rb)")
@_verb
def upload(archive, port, name, printer, baud, timeout, no_handshake, verbose) -> None:
    """Put ARCHIVE into the printer's storage (YMODEM, confirmed by the printer's listing)."""
    from dlpprep.printer.signals import Interrupted, exit_code, on_stop_signals, raise_interrupted

    _verbose(verbose)
    try:
        with on_stop_signals(raise_interrupted):
            _upload(archive, port, name, printer, baud, timeout, no_handshake)
    except Interrupted as e:
        click.echo(
            f"error: upload stopped by {e.signal_name}; the printer keeps no partial file "
            "(run the upload again)",
            err=True,
        )
        sys.exit(exit_code(e.signal_name))


def _upload(archive, port, name, printer, baud, timeout, no_handshake) -> None:
    from dlpprep.printer.session import connect
    from dlpprep.printer.transport import open_for_profile
    from dlpprep.printer.upload import upload as do_upload

    if not archive.is_file():
        raise DlpprepError(f"archive not found: {archive}", fix="check the path")
    profile = _profile_for(archive, printer, timeout)
    s = profile.serial
    size = archive.stat().st_size
    if no_handshake:
        transport, link = open_for_profile(port, s, baud), None
    else:
        session = connect(port, s, baud=baud)
        transport, link = session.transport, session.link
    try:
        with Progress(
            TextColumn("upload"),
            BarColumn(),
            DownloadColumn(),
            TransferSpeedColumn(),
            TimeRemainingColumn(),
            console=_stderr(),
            transient=True,
        ) as bar:
            task = bar.add_task("upload", total=size)
            result = do_upload(
                transport,
                archive,
                link=link,
                name=name,
                start_command=s.upload_start_command,
                list_command=s.list_command,
                progress=lambda n: bar.advance(task, n),
            )
    finally:
        transport.close()
    if result.warning:
        click.echo(f"warning: {result.warning}", err=True)
    extra = f"; line protocol: {link.stats.summary()}" if link is not None else ""
    click.echo(result.summary() + extra)


@click.command("print")
@click.argument("archive", type=click.Path(dir_okay=False, path_type=Path))
@_port
@click.option("--from-storage", "stored", metavar="NAME", help="start stored job NAME (M23/M24)")
@click.option(
    "--resume-from-layer", type=int, default=1, metavar="K", help="continue at layer K (K.png)"
)
@click.option(
    "--allow-missing-images",
    is_flag=True,
    help="print even if the printer's storage does not list the archive",
)
@_printer
@_baud
@_timeout
@_verb
def print_job(
    archive, port, stored, resume_from_layer, allow_missing_images, printer, baud, timeout, verbose
) -> None:
    """Print ARCHIVE: stream its G-code layer by layer, or run a job stored on the printer."""
    from dlpprep.printer.gcode import read_archive
    from dlpprep.printer.job import check_resume
    from dlpprep.printer.session import connect

    _verbose(verbose)
    job = read_archive(archive)
    check_resume(resume_from_layer, len(job.layers))  # before anything is sent
    profile = _profile_for(archive, printer, timeout)
    session = connect(port, profile.serial, baud=baud)
    try:
        _check_storage(session.link, profile, archive, port, stored, allow_missing_images)
        if stored:
            _print_stored(session.link, stored)
        else:
            _print_streamed(session.link, job, profile, resume_from_layer)
    finally:
        session.close()


def _check_storage(link, profile, archive, port, stored, allow_missing) -> None:
    """The layer images (``M6054 "k.png"``) come from the printer's storage: check it has them."""
    from dlpprep.printer.upload import list_storage

    files = list_storage(link, profile.serial.list_command)
    want = stored or archive.name
    if files is None:
        click.echo(
            "warning: the printer cannot list its storage; cannot check that the layer "
            f"images of {want} are on it (if it lists with another command, set "
            "serial.list_command in the printer profile)",
            err=True,
        )
    elif want.lower() not in {f.lower() for f in files}:
        if stored:
            raise DlpprepError(
                f"the printer has no stored job {stored!r}",
                fix=f"stored: {', '.join(files) or 'nothing'}",
            )
        fix = f"run 'dlpprep upload {archive} --port {port}' first"
        if not allow_missing:
            raise DlpprepError(
                f"{want} is not in the printer's storage, so M6054 would find no layer images",
                fix=f"{fix}, or pass --allow-missing-images",
            )
        click.echo(f"warning: {want} is not in the printer's storage ({fix})", err=True)


def _print_stored(link, stored) -> None:
    from dlpprep.printer.job import run_stored

    with Progress(
        TextColumn("print (stored)"),
        BarColumn(),
        TimeElapsedColumn(),
        console=_stderr(),
        transient=True,
    ) as bar:
        task = bar.add_task("print", total=None)
        res = run_stored(
            link, stored, on_progress=lambda a, b: bar.update(task, completed=a, total=b)
        )
    click.echo(
        f"stored job {stored} finished in {res.seconds:.0f} s; "
        f"line protocol: {link.stats.summary()}"
    )


def _print_streamed(link, job, profile, resume_from_layer) -> None:
    from dlpprep.printer.job import PrintRunner, PrintStopped
    from dlpprep.printer.signals import exit_code, on_stop_signals

    total = len(job.layers)
    with Progress(
        TextColumn("print"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("layers"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=_stderr(),
        transient=True,
    ) as bar:
        task = bar.add_task("print", total=total, completed=resume_from_layer - 1)
        runner = PrintRunner(
            link,
            job,
            lift_mm=profile.motion.lift_mm,
            lift_speed_mm_min=profile.motion.lift_speed_mm_min,
            max_z_mm=profile.build.max_height_mm,
            on_layer=lambda layer: bar.update(task, completed=layer.number),
        )
        try:
            with on_stop_signals(runner.request_stop):
                res = runner.run(resume_from_layer)
        except PrintStopped as e:
            bar.stop()
            click.echo(f"error: {e}", err=True)
            sys.exit(exit_code(e.signal_name))
        except DlpprepError as e:
            k = runner.layers_done + 1
            raise type(e)(
                f"print stopped during layer {min(k, total)}/{total}: {e} "
                f"(continue with --resume-from-layer {min(k, total)})"
            ) from None
    click.echo(
        f"printed {res.layers_done - resume_from_layer + 1} layers "
        f"({resume_from_layer}..{res.layers_done} of {total}) in {res.seconds:.1f} s; "
        f"line protocol: {link.stats.summary()}"
    )
