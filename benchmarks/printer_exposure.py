"""Exposure accuracy of `dlpprep print`, measured at the printer end (the pty mock, real time).

    python benchmarks/printer_exposure.py [FAULTS ...]      e.g. "" "resend=3,seed=4"

Prints each exposure's error against its plan (ms) as the mock printer recorded light-on to
light-off. Run it on an otherwise idle machine: the numbers are wall-clock.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from dlpprep.printer.gcode import read_archive  # noqa: E402
from dlpprep.printer.job import PrintRunner  # noqa: E402
from dlpprep.printer.session import connect  # noqa: E402
from dlpprep.profiles import load_printer  # noqa: E402
from dlpprep.sim.mock import MockPrinter  # noqa: E402
from dlpprep.sim.synthetic import write_archive  # noqa: E402

EXPOSURE_S = 4.0


def main(specs: list[str]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        arc = write_archive(
            d / "bench.zip", 5, exposure_s=EXPOSURE_S, burn_in_layers=0, lift_mm=0.5,
            lift_speed=600.0, retract_speed=600.0, wait_s=0.1,
        )  # fmt: skip
        job = read_archive(arc)
        for i, spec in enumerate(specs):
            with MockPrinter(d / f"store{i}", spec, time_scale=1.0) as m:
                s = connect(m.port, load_printer("generic-dlp-1080p").serial)
                try:
                    PrintRunner(s.link, job).run()
                finally:
                    s.close()
                errs = " ".join(f"{1000 * (e.duration - EXPOSURE_S):+.1f}" for e in m.exposures)
                print(f"faults={spec or 'none':18s} {EXPOSURE_S:g} s exposures, error ms: {errs}")


if __name__ == "__main__":
    main(sys.argv[1:] or ["", "resend=3,seed=4"])
