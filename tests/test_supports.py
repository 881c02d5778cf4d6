"""Supports on the paper's 10 mm porous cube at 45° (P3 Mini, 50 µm): volume and pruning."""

import numpy as np
import pytest

from dlpprep.build import resolve
from dlpprep.job import parse_job
from dlpprep.plate import PlateSlicer


def _cube45(boundary="prune", supports=True, size=10.0):
    data = {
        "name": "cube45",
        "printer": "envisiontec-perfactory-p3-mini-multilens",
        "parts": [
            {
                "object": {"box": {"size_mm": [size] * 3}},
                "scaffold": {"pore_um": 1400, "strut_um": 400},
                "orientation": 45,
            }
        ],
        "base": {"thickness_mm": 0.5, "margin_mm": 1.0},
        "supports": {"enabled": supports},
        "boundary": boundary,
    }
    spec, base = parse_job(data)
    return resolve(spec, base, "/tmp/unused.zip")


@pytest.fixture(scope="module")
def cube45():
    job = _cube45()
    job.setup.prepare()
    return job


def test_support_volume_under_15_percent(cube45):
    st = cube45.setup.stats
    assert st["supports_mm3"] > 0
    assert st["supports_mm3"] / st["part_mm3"] < 0.15
    # the rasterised pillars agree with their analytic volume (clipping at the part and pixels)
    sup = cube45.setup.parts[0].supports
    assert st["supports_mm3"] == pytest.approx(sup.volume_mm3(), rel=0.2)


def test_prune_removes_under_2_percent_and_leaves_no_island(cube45):
    st = cube45.setup.stats
    assert 0 < st["pruned_mm3"] / (st["part_mm3"] + st["pruned_mm3"]) < 0.02
    assert [i for i in cube45.setup.islands if i.pixels >= 3] == []


def test_pillars_stay_out_of_the_pores(cube45):
    """Support pixels inside the envelope lie within one pixel of its surface (the tip bite)."""
    s = cube45.setup
    sl = PlateSlicer(s)
    p = s.parts[0]
    bite = sl.bite_mm
    for k in range(s.pad_layers, s.layer_count, 7):
        lay = sl.part_layers(0, k, envelope=True)
        if "sdf" in lay:
            assert (lay["sdf"][lay["support"]] >= -bite - 1e-6).all()
    # every pillar stands on the pad and meets the part's underside
    assert np.allclose(p.supports.z_base, s.pad_layers * s.layer_mm)
    assert (p.supports.z_top >= p.setup.placement.lo[2] - s.layer_mm).all()
    assert {"lowest", "overhang"} == set(p.supports.kinds)


def test_pillar_cross_section_is_a_disc():
    job = _cube45(size=5.0)
    sup = job.setup.parts[0].supports
    z = sup.z_base + 0.01
    xs = sup.x[0] + np.linspace(-1, 1, 201)
    ys = sup.y[0] + np.linspace(-1, 1, 201)
    d = sup.layer_sdf(z, xs, ys)
    assert d[100, 100] == pytest.approx(-sup.params.diameter_mm / 2, abs=1e-6)
    # radius tapers to the tip at the contact
    assert sup.radius(float(sup.z_top[0]))[0] == pytest.approx(sup.params.tip_diameter_mm / 2)
