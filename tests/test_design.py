"""Design stage: the exact [111] relations, the numerical porosity, the paper's fits."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dlpprep.design import design_scaffold
from dlpprep.design import gyroid as gy
from dlpprep.design.lattices.gyroid import GYROID
from dlpprep.errors import DesignError

from .conftest import run_cli


@pytest.mark.parametrize(
    "pore, strut, c, n_over_pi, cell, porosity",
    [
        (700, 200, -1.1491, 1.9245, 1.0392, 0.8826),
        (1400, 400, -1.1491, 0.9623, 2.0785, 0.8826),
        (300, 300, 0.0, 2.8868, 0.6928, 0.5000),
    ],
)
def test_exact_reference_values(pore, strut, c, n_over_pi, cell, porosity):
    d = design_scaffold("gyroid", pore, strut)
    assert d.level_constant == pytest.approx(c, abs=5e-4)
    assert d.period_coefficient_per_mm / math.pi == pytest.approx(n_over_pi, abs=1e-3)
    assert d.cell_size_mm == pytest.approx(cell, abs=1e-4)
    assert d.porosity == pytest.approx(porosity, abs=1e-3)
    assert d.pore_um == pytest.approx(pore) and d.strut_um == pytest.approx(strut)


def test_paper_method_reference_values():
    d = design_scaffold("gyroid", 700, 200, method="paper")
    assert d.level_constant == pytest.approx(-1.1445, abs=5e-4)
    assert d.period_coefficient_per_mm / math.pi == pytest.approx(1.9223, abs=2e-3)
    assert d.porosity == pytest.approx(0.8815, abs=1e-3)
    # the paper's printed N = 1.9138π does not follow from its own fits: eq. 10 via the strut
    assert gy.paper_n_from_strut(d.level_constant, 200) / math.pi == pytest.approx(1.9329, abs=2e-3)


def test_cli_design_json_matches_issue():
    out = run_cli("design", "--pore-um", "700", "--strut-um", "200", "--json", check=True)
    d = json.loads(out.stdout)
    for key in (
        "method",
        "level_constant",
        "period_coefficient_per_mm",
        "cell_size_mm",
        "porosity",
        "pore_um",
        "strut_um",
    ):
        assert key in d
    assert d["level_constant"] == pytest.approx(-1.1491, abs=5e-4)
    assert d["period_coefficient_per_mm"] == pytest.approx(1.9245 * math.pi, abs=1e-3 * math.pi)
    paper = json.loads(
        run_cli(
            "design",
            "--pore-um",
            "700",
            "--strut-um",
            "200",
            "--method",
            "paper",
            "--json",
            check=True,
        ).stdout
    )
    assert paper["level_constant"] == pytest.approx(-1.1445, abs=5e-4)
    assert paper["period_coefficient_per_mm"] == pytest.approx(1.9223 * math.pi, abs=2e-3 * math.pi)


def test_cli_design_table_and_errors():
    out = run_cli("design", "--pore-um", "700", "--strut-um", "200", check=True)
    assert "level constant" in out.stdout and "-1.1491" in out.stdout
    bad = run_cli("design", "--pore-um", "700")
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0 and "any two" in bad.stderr
    assert "Traceback" not in bad.stderr


@pytest.mark.parametrize("c", [-1.45, -1.1491, -0.3, 0.7, 1.4])
def test_porosity_integration_error_below_stated_bound(c):
    """The docstring states |error| < 5e-5 at m = 256 against m = 2048."""
    assert abs(gy.solid_fraction_exact(c, 256) - gy.solid_fraction_exact(c, 2048)) < 5e-5


@pytest.mark.parametrize("c", [-1.1491, -0.5, 0.0, 0.9])
def test_porosity_agrees_with_brute_force_voxel_count(c):
    """Independent check: plain 3-D cell-centred counting of g < C (noisier, so 2e-3)."""
    m = 160
    t = (np.arange(m) + 0.5) / m * 2 * np.pi
    x, y, z = np.meshgrid(t, t, t, indexing="ij", sparse=True)
    solid = (GYROID.evaluate(x, y, z, 1.0) < c).mean()
    assert gy.solid_fraction_exact(c) == pytest.approx(solid, abs=2e-3)


@pytest.mark.parametrize("c", [-1.2, -0.4, 0.0, 0.8])
def test_closed_form_matches_sampled_diagonal(c):
    """Strut along [111] of a 1 mm cell, measured by fine sampling of g on the diagonal."""
    n = 2 * math.pi
    s = np.linspace(0, math.sqrt(3), 400_001)  # arc length along the diagonal of one cell
    t = s / math.sqrt(3)
    g = GYROID.evaluate(t, t, t, n)
    # g = 1.5·sin(2Nt): the cell's diagonal holds two periods, i.e. two struts and two pores
    solid_len = (g < c).mean() * math.sqrt(3) / 2
    pore, strut = gy.feature_sizes_exact(c, n)
    assert strut == pytest.approx(solid_len, abs=1e-4)
    assert pore + strut == pytest.approx(math.sqrt(3) / 2, rel=1e-12)


def test_paper_fits_agree_with_exact_within_2_5um():
    for c in np.linspace(-1.4, 1.4, 29):
        pore, strut = gy.feature_sizes_exact(c, 2 * math.pi)
        assert abs(gy.paper_pore_um_2pi(c) - pore * 1000) < 2.5
        assert abs(gy.paper_strut_um_2pi(c) - strut * 1000) < 2.5


@settings(max_examples=40, deadline=None)
@given(pore=st.floats(150, 3000), ratio=st.floats(0.3, 5.0))
def test_any_two_of_three_round_trip(pore, ratio):
    strut = pore / ratio
    d = design_scaffold("gyroid", pore_um=pore, strut_um=strut)
    by_pore = design_scaffold("gyroid", pore_um=pore, porosity=d.porosity)
    by_strut = design_scaffold("gyroid", strut_um=strut, porosity=d.porosity)
    assert by_pore.strut_um == pytest.approx(strut, rel=2e-3)
    assert by_strut.pore_um == pytest.approx(pore, rel=2e-3)
    assert by_pore.level_constant == pytest.approx(d.level_constant, abs=1e-4)
    all_three = design_scaffold("gyroid", pore, strut, d.porosity)
    assert all_three.period_coefficient_per_mm == pytest.approx(d.period_coefficient_per_mm)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"pore_um": 700}, "any two"),
        ({"pore_um": 700, "strut_um": 200, "porosity": 0.5}, "porosity"),
        ({"pore_um": 700, "porosity": 0.995}, "achievable range"),
        ({"pore_um": -5, "strut_um": 200}, "positive"),
        ({"pore_um": 700, "strut_um": 1}, "outside"),
        ({"type": "lattice-x", "pore_um": 700, "strut_um": 200}, "unknown scaffold type"),
    ],
)
def test_design_errors_name_the_field(kwargs, fragment):
    with pytest.raises(DesignError) as e:
        design_scaffold(**kwargs)
    assert fragment in str(e.value)
    assert str(e.value).startswith("scaffold")
