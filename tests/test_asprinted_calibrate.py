"""Working-curve calibration: the windowpane job read back by the archive reader, and the fit of
Dp and Ec from synthetic pane thicknesses made here from Jacobs' law with seeded noise."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
import yaml
from scipy import ndimage

from dlpprep.asprinted.calibrate import fit_working_curve
from dlpprep.errors import DlpprepError
from dlpprep.inspect.readers import open_archive
from tests.conftest import run_cli

DP, EC = 60.0, 20.0


def _synthetic(seed: int, noise: float = 0.03, panes: int = 10):
    """Doses in geometric steps 0.6·Ec … 10·Ec; thickness Dp·ln(E/Ec)·(1 + noise·N(0,1))."""
    rng = np.random.default_rng(seed)
    e = EC * 0.6 * (10 / 0.6) ** (np.arange(panes) / (panes - 1))
    t = np.where(e > EC, DP * np.log(np.maximum(e, EC) / EC), 0.0)
    return e, t * (1 + noise * rng.standard_normal(panes))


def test_fit_recovers_dp_and_ec_within_5_percent_from_3_percent_noise():
    e, t = _synthetic(seed=2026)
    f = fit_working_curve(e.tolist(), t.tolist())
    assert abs(f.penetration_depth_um / DP - 1) < 0.05
    assert abs(f.critical_energy_mj_cm2 / EC - 1) < 0.05
    lo, hi = f.penetration_depth_interval_um
    assert lo < f.penetration_depth_um < hi
    assert f.points_below_ec == 2 and f.points_used == 8
    assert len(f.residuals_um) == 8


def test_fit_is_exact_without_noise_and_intervals_cover_the_truth():
    e, t = _synthetic(seed=0, noise=0.0)
    f = fit_working_curve(e.tolist(), t.tolist())
    assert f.penetration_depth_um == pytest.approx(DP, rel=1e-9)
    assert f.critical_energy_mj_cm2 == pytest.approx(EC, rel=1e-9)
    clean = DP * np.log(e[e > EC] / EC)
    cover_dp = cover_ec = within = 0
    for seed in range(300):
        rng = np.random.default_rng(seed)
        # homoscedastic 3 µm errors (what the regression assumes): 95 % intervals hold the
        # truth about 95 % of the time
        f = fit_working_curve(e[e > EC].tolist(), (clean + 3.0 * rng.standard_normal(8)).tolist())
        lo, hi = f.penetration_depth_interval_um
        cover_dp += lo <= DP <= hi
        lo, hi = f.critical_energy_interval_mj_cm2
        cover_ec += lo <= EC <= hi
        # 3 % relative errors: the estimates land within 5 % for nearly every data set
        f = fit_working_curve(*[v.tolist() for v in _synthetic(seed)])
        within += (
            abs(f.penetration_depth_um / DP - 1) < 0.05
            and abs(f.critical_energy_mj_cm2 / EC - 1) < 0.05
        )
    assert 0.91 <= cover_dp / 300 <= 0.99
    assert 0.91 <= cover_ec / 300 <= 0.99
    assert within / 300 >= 0.9


def test_fit_refuses_too_few_cured_panes():
    with pytest.raises(DlpprepError, match="thickness_um"):
        fit_working_curve([10.0, 15.0, 40.0], [0.0, 0.0, 41.0])


def test_windowpane_job_reads_back_and_fit_cli_writes_a_resin(tmp_path):
    out = tmp_path / "panes.zip"
    p = run_cli(
        "calibrate",
        "working-curve",
        "--printer",
        "envisiontec-perfactory-p3-mini-multilens",
        "-o",
        out,
        "--json",
        check=True,
    )
    doc = json.loads(p.stdout)
    panes = doc["panes"]
    assert len(panes) >= 8
    doses = [q["dose_mj_cm2"] for q in panes]
    assert doses[0] < EC < doses[-1] and doses[-1] == pytest.approx(10 * EC, rel=0.01)
    ratios = np.array(doses[1:]) / np.array(doses[:-1])
    assert np.allclose(ratios, ratios[0], rtol=1e-3)  # geometric steps
    arc = open_archive(out)  # the layers as the reader sees them
    assert arc.layer_count == len(panes)
    irr = 350.0
    for k, q in enumerate(panes):
        # each layer's light time (from run.gcode) gives the pane's dose
        assert 0.01 * irr * arc.layer_exposure_s[k] == pytest.approx(q["dose_mj_cm2"], abs=1e-3)
        img = arc.read_layer(k) > 127
        lab, n = ndimage.label(img)
        assert n == 1, "pane and tab are one piece"
        holes = ndimage.label(ndimage.binary_fill_holes(img) & ~img)[1]
        assert holes >= 1, "the pane number is cut into the tab"
    # measured thicknesses: Jacobs' law at the job's doses, pane numbers only
    csv_path = tmp_path / "panes.csv"
    with open(csv_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["pane", "thickness_um"])
        for q in panes:
            d = q["dose_mj_cm2"]
            w.writerow([q["pane"], f"{DP * math.log(d / EC) if d > EC else 0.0:.3f}"])
    resin = tmp_path / "fitted.yaml"
    p = run_cli("calibrate", "fit", csv_path, "--job", out, "-o", resin, "--json", check=True)
    fit = json.loads(p.stdout)
    assert fit["penetration_depth_um"] == pytest.approx(DP, rel=1e-3)
    assert fit["critical_energy_mj_cm2"] == pytest.approx(EC, rel=1e-3)
    prof = yaml.safe_load(resin.read_text())
    assert prof["penetration_depth_um"] == pytest.approx(DP, rel=1e-3)
    assert "windowpane fit" in prof["source"]
    # the fit replaces a profile it wrote itself, never a file dlpprep did not write
    p = run_cli("calibrate", "fit", csv_path, "--job", out, "-o", resin)
    assert p.returncode == 0, p.stderr
    mine = tmp_path / "mine.yaml"
    mine.write_text("name: my own resin\n")
    p = run_cli("calibrate", "fit", csv_path, "--job", out, "-o", mine)
    assert (
        p.returncode == 2 and "not written by dlpprep" in p.stderr and "Traceback" not in p.stderr
    )
    assert mine.read_text() == "name: my own resin\n"
    p = run_cli("calibrate", "fit", csv_path)
    assert p.returncode == 2 and "--job" in p.stderr


def test_fitted_resin_is_a_valid_profile(tmp_path):
    from dlpprep.profiles import load_resin

    csv_path = tmp_path / "m.csv"
    e, t = _synthetic(seed=7)
    csv_path.write_text(
        "dose_mj_cm2,thickness_um\n" + "".join(f"{a},{b}\n" for a, b in zip(e, t, strict=True))
    )
    run_cli("calibrate", "fit", csv_path, "-o", tmp_path / "r.yaml", check=True)
    r = load_resin(tmp_path / "r.yaml")
    assert abs(r.penetration_depth_um / DP - 1) < 0.05
    bad = tmp_path / "bad.csv"
    bad.write_text("dose,thick\n1,2\n")
    p = run_cli("calibrate", "fit", bad)
    assert p.returncode == 2 and "columns" in p.stderr
