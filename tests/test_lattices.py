"""The lattice registry: one complete record per type, and every user of a lattice sees its form."""

import math

import numpy as np
import pytest

from dlpprep.build import resolve
from dlpprep.design import LATTICES, design_scaffold
from dlpprep.design.lattices import Lattice
from dlpprep.job import parse_job


def _gyroid(x, y, z, n):
    """Schoen's gyroid, written out here (not the package's polynomial)."""
    return (
        np.sin(n * x) * np.cos(n * y)
        + np.sin(n * y) * np.cos(n * z)
        + np.sin(n * z) * np.cos(n * x)
    )


@pytest.mark.parametrize("name", sorted(LATTICES))
def test_every_record_is_complete(name):
    lat = LATTICES[name]
    assert isinstance(lat, Lattice) and lat.name == name
    assert lat.form == ("sheet" if name.endswith("-sheet") else "network")
    lo, hi = lat.level_range
    assert lo < hi and lat.valid_level(0.5 * (lo + hi) if lat.form == "network" else hi / 2)
    p_lo, p_hi = lat.calibration.porosity_range()
    assert 0.0 <= p_lo < p_hi <= 1.0
    assert "exact" in lat.methods and lat.line.norm > 0


def test_sheet_field_is_a_wall_around_the_zero_surface():
    d = design_scaffold("gyroid-sheet", pore_um=800, porosity=0.7)
    rng = np.random.default_rng(1)
    x, y, z = rng.uniform(0, 3, (3, 500))
    n, t = d.period_coefficient_per_mm, d.level_constant
    assert np.allclose(d.field_at(x, y, z), np.abs(_gyroid(x, y, z, n)) - t, atol=1e-9)
    d = design_scaffold("gyroid", pore_um=800, strut_um=300)
    n, c = d.period_coefficient_per_mm, d.level_constant
    assert np.allclose(d.field_at(x, y, z), _gyroid(x, y, z, n) - c, atol=1e-9)


@pytest.mark.parametrize("type_", ["gyroid", "gyroid-sheet"])
def test_support_tips_land_in_solid(type_):
    """Support tips are placed where the scaffold is solid just above the contact, for sheets
    too (they used to be scored with the network field g − C: 0 % of sheet tips in solid)."""
    scaffold = {"type": type_, "pore_um": 1000}
    scaffold.update({"strut_um": 400} if type_ == "gyroid" else {"porosity": 0.75})
    spec, base = parse_job(
        {
            "name": "tips",
            "printer": "envisiontec-perfactory-p3-mini-multilens",
            "parts": [
                {"object": {"box": {"size_mm": [6, 6, 6]}}, "scaffold": scaffold, "orientation": 45}
            ],
            "base": {"thickness_mm": 0.5, "margin_mm": 1.0},
            "supports": {"enabled": True},
        }
    )
    job = resolve(spec, base, "/tmp/unused.zip")
    job.setup.prepare()
    part = job.setup.parts[0]
    sup, s = part.supports, part.setup
    assert len(sup) > 5
    d = s.design
    b = np.stack([sup.x, sup.y, sup.z_top + s.layer_mm])
    p = s.placement.rotation.T @ (b - s.placement.translation[:, None])
    p = p + np.asarray(s.origin_mm, dtype=float)[:, None]
    g = _gyroid(p[0], p[1], p[2], d.period_coefficient_per_mm)
    f = np.abs(g) - d.level_constant if type_.endswith("sheet") else g - d.level_constant
    assert np.mean(f < 0) > 0.5, f"only {np.mean(f < 0):.0%} of tips in solid"
    assert math.isfinite(float(f.max()))
