"""The build summary of a compensated job: predicted solid before and after the correction."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import fields
from pathlib import Path

import numpy as np

from dlpprep.inspect.readers import Archive, decode_layer, open_archive


class RenderedArchive(Archive):
    """A written archive's description with the job's uncorrected masks, rendered again."""

    def __init__(self, written: Archive, job):
        super().__init__(**{f.name: getattr(written, f.name) for f in fields(Archive)})
        self._job = job

    def iter_layers(self, start: int = 0, stop: int | None = None) -> Iterator[np.ndarray]:
        from dlpprep.build import render_layers

        stop = self.layer_count if stop is None else stop
        for r in render_layers(self._job.setup, jobs=1):
            if r.index >= stop:
                return
            if r.index >= start:
                yield decode_layer(r.png)

    def read_layer(self, k: int) -> np.ndarray:
        return next(self.iter_layers(k, k + 1))


def compensation_lines(job, written_path: Path) -> list[str]:
    """Designed vs. predicted porosity, pore and strut before and after compensation."""
    from dlpprep.asprinted.archive import model_for, simulate_archive

    written = open_archive(written_path)
    original = RenderedArchive(written, job)
    model = model_for(written, job.resin, job.printer)
    before_sim = simulate_archive(original, model)
    before = before_sim.to_dict()
    after = simulate_archive(written, model, design=before_sim.design).to_dict()
    d = before["designed"]

    def row(what: str, key: str | None) -> str:
        def v(doc, designed=False):
            if key is None:
                x = doc["porosity"]
                return "—" if x is None else f"{100 * x:.1f} %"
            f = doc["features"] or {}
            return "—" if f.get(key) is None else f"{f[key]:.0f} µm"

        return (
            f"  {what}: designed {v(d)}, predicted {v(before['as_printed'])} uncorrected → "
            f"{v(after['as_printed'])} compensated"
        )

    return [
        f"compensation ({', '.join(job.spec.exposure.compensate)}): the dose model's "
        f"prediction (dlpprep simulate; roofs cure {before['print_through_um']:.0f} µm down "
        "uncorrected)",
        row("porosity", None),
        row("pore", "pore_um"),
        row("strut", "strut_um"),
        f"  solid added {100 * before['solid_added_fraction']:.1f} % → "
        f"{100 * after['solid_added_fraction']:.1f} %, removed "
        f"{100 * before['solid_removed_fraction']:.1f} % → "
        f"{100 * after['solid_removed_fraction']:.1f} % of the designed volume",
    ]
