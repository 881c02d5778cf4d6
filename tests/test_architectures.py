"""More architectures: Schwarz P, D, I-WP, Neovius networks and the sheet variants."""

from __future__ import annotations

import math
import zipfile

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from dlpprep.cli import cli
from dlpprep.design import LATTICES, design_scaffold
from dlpprep.design import gyroid as gy
from dlpprep.design.calibration import DIAG_111, NumericCalibration, apply_field
from dlpprep.design.lattices.gyroid import GYROID
from dlpprep.errors import DesignError
from tests.conftest import small_printer

NEW_TYPES = ["schwarz-p", "schwarz-d", "iwp", "neovius"]
SHEETS = [f"{t}-sheet" for t in ["gyroid", *NEW_TYPES]]
ALL_NEW = NEW_TYPES + SHEETS


def test_registry_has_every_type_and_form():
    for t in ALL_NEW:
        assert t in LATTICES
    assert all(LATTICES[t].form == "sheet" for t in SHEETS)
    assert all(LATTICES[t].form == "network" for t in NEW_TYPES)


def test_numeric_calibration_matches_gyroid_exact():
    """The generic measured calibration, applied to the gyroid, reproduces the exact one."""
    cal = NumericCalibration("g", GYROID, "network", DIAG_111, (-1.41, 1.41))
    for c in np.linspace(-1.35, 1.35, 11):
        assert abs(cal.porosity(c) - gy.porosity_exact(c, 1024)) < 2e-4
        p, s = cal.sizes(c, 2 * math.pi)
        pe, se = gy.feature_sizes_exact(c, 2 * math.pi)
        assert p == pytest.approx(pe, abs=1e-10) and s == pytest.approx(se, abs=1e-10)


def test_closed_forms_along_the_feature_lines():
    """Schwarz D along [100] at y = z = a/8: g = √2 sin(s + π/4), so d_p + d_s = a and
    d_p = (a/2)(1 − (2/π) asin(C/√2)); Schwarz P along [111]: g = 3 cos s."""
    c, n = 0.4, 2 * math.pi
    p, s = LATTICES["schwarz-d"].calibration.sizes(c, n)
    assert p == pytest.approx(0.5 * (1 - 2 / math.pi * math.asin(c / math.sqrt(2))), abs=1e-10)
    assert p + s == pytest.approx(1.0, abs=1e-10)
    p, s = LATTICES["schwarz-p"].calibration.sizes(c, n)
    assert p == pytest.approx(math.sqrt(3) * math.acos(c / 3) / math.pi, abs=1e-10)
    assert p + s == pytest.approx(math.sqrt(3), abs=1e-10)


@pytest.mark.parametrize("type_", ALL_NEW)
@settings(max_examples=5, deadline=None)
@given(frac=st.floats(0.1, 0.9), pore=st.floats(300.0, 1200.0))
def test_any_two_of_three_round_trip(type_, frac, pore):
    cal = LATTICES[type_].calibration
    lo_p, hi_p = cal.porosity_range()
    porosity = lo_p + (hi_p - lo_p) * frac
    d = design_scaffold(type_, pore_um=pore, porosity=porosity)
    assert d.pore_um == pytest.approx(pore, rel=1e-6)
    d2 = design_scaffold(type_, pore_um=d.pore_um, strut_um=d.strut_um)
    d3 = design_scaffold(type_, strut_um=d.strut_um, porosity=d.porosity)
    for other in (d2, d3):
        assert other.porosity == pytest.approx(porosity, rel=0.01)
        assert other.pore_um == pytest.approx(pore, rel=0.01)
        assert other.strut_um == pytest.approx(d.strut_um, rel=0.01)
        assert other.period_coefficient_per_mm == pytest.approx(
            d.period_coefficient_per_mm, rel=0.01
        )


def test_unreachable_porosity_is_a_clear_error():
    with pytest.raises(DesignError, match="porosity 0.21–0.79"):
        design_scaffold("schwarz-p", pore_um=500, porosity=0.95)


def _layer_porosity(zip_path, inner_px):
    """Porosity per layer inside the part's footprint, from the archive's PNGs."""
    out = []
    with zipfile.ZipFile(zip_path) as z:
        names = sorted((n for n in z.namelist() if n[:-4].isdigit()), key=lambda n: int(n[:-4]))
        for n in names:
            with z.open(n) as f:
                img = np.asarray(Image.open(f))
            r0, r1, c0, c1 = inner_px
            out.append(1.0 - np.count_nonzero(img[r0:r1, c0:c1]) / img[r0:r1, c0:c1].size)
    return np.array(out)


@pytest.mark.parametrize("type_", ALL_NEW)
def test_each_type_builds_and_slices(type_, write_job, tmp_path):
    """A 2 × 2 × 1-cell box (1.5 mm cells, 25 µm pixels, 50 µm layers) through `dlpprep build`:
    the porosity of the sliced part, from the archive's PNGs, is the designed one."""
    cal = LATTICES[type_].calibration
    lo_p, hi_p = cal.porosity_range()
    porosity = round(0.5 * (lo_p + hi_p), 3)
    c = cal.level_from_porosity(porosity)
    pore_um = cal.sizes(c, 2 * math.pi / 1.5)[0] * 1000.0
    job = write_job(
        {
            "name": type_,
            "printer": "envisiontec-perfactory-p3-mini-multilens",
            "printer_overrides": small_printer(200, 200, 25.0),
            "object": {"box": {"size_mm": [3, 3, 1.5]}},
            "scaffold": {"type": type_, "porosity": porosity, "pore_um": pore_um},
            "layer_um": 50,
            "output": {"path": str(tmp_path / "out.zip")},
        }
    )
    res = CliRunner().invoke(cli, ["build", str(job), "-q", "-j", "1"])
    assert res.exit_code == 0, res.output
    # the 3 mm part spans pixels 40..160 of the 5 mm frame (centred)
    por = _layer_porosity(tmp_path / "out.zip", (40, 160, 40, 160))
    assert len(por) == 30
    assert abs(por.mean() - porosity) < 0.02, (por.mean(), porosity)


def test_sheet_field_in_the_slicer():
    """The slicer's field for a sheet is |g| − t; the network path stays g − C."""
    from dlpprep.build import resolve
    from dlpprep.job import parse_job
    from dlpprep.slicer import Slicer

    for type_ in ("gyroid", "gyroid-sheet", "schwarz-d-sheet"):
        spec, base = parse_job(
            {
                "name": "t",
                "printer": "envisiontec-perfactory-p3-mini-multilens",
                "printer_overrides": small_printer(80, 80, 50.0),
                "object": {"box": {"size_mm": [3, 3, 3]}},
                "scaffold": {"type": type_, "porosity": 0.7, "pore_um": 600},
            }
        )
        job = resolve(spec, base)
        s = Slicer(job.setup.part)
        z = 1.23
        f = s.lattice_value(z, s.xs, s.ys)
        a, b, c = job.setup.part.placement.layer_affine(z)
        p = [a[k] * s.xs[None, :] + b[k] * s.ys[:, None] + c[k] for k in range(3)]
        g = job.design.poly.evaluate(*p, job.design.period_coefficient_per_mm)
        ref = apply_field(g, job.design.level_constant, job.design.field_form)
        assert np.allclose(f, ref, atol=2e-5)
        f2, gx, gy_ = s.lattice_value(z, s.xs, s.ys, derivatives=True)
        step = 1e-4
        fx = s.lattice_value(z, s.xs + step, s.ys) - s.lattice_value(z, s.xs - step, s.ys)
        mask = np.abs(f2) < 0.2  # away from the kink of |g| at g = 0
        assert np.allclose((fx / (2 * step))[mask], gx[mask], atol=0.05)
