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


def test_support_volume_under_30_percent(cube45):
    st = cube45.setup.stats
    assert st["supports_mm3"] > 0
    assert st["supports_mm3"] / st["part_mm3"] < 0.30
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
    assert {"lowest", "overhang"} <= set(p.supports.kinds) <= {"lowest", "overhang", "stub"}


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


def _islands_read_back(path):
    """Independent check on the written archive (not dlpprep's islands module): 8-connected
    components of 3+ pixels in layer k ≥ 2 (1-based) with no pixel over solid of layer k−1."""
    import io
    import zipfile

    from PIL import Image
    from scipy import ndimage

    found = []
    with zipfile.ZipFile(path) as z:
        n = sum(1 for f in z.namelist() if f[:-4].isdigit())
        prev = None
        for k in range(1, n + 1):
            m = np.asarray(Image.open(io.BytesIO(z.read(f"{k}.png")))) > 127
            if prev is not None:
                lab, cnt = ndimage.label(m, structure=np.ones((3, 3)))
                touched = np.zeros(cnt + 1, dtype=bool)
                touched[lab[m & prev]] = True
                sizes = np.bincount(lab.ravel(), minlength=cnt + 1)
                found += [(k, int(sizes[i])) for i in range(1, cnt + 1) if not touched[i]]
            prev = m
    return [f for f in found if f[1] >= 3]


SWEEP_PROFILES = (
    "envisiontec-perfactory-p3-mini-multilens",
    "generic-dlp-1080p",
    "prusa-sl1s",
    "envisiontec-d4k",
)


@pytest.mark.parametrize("seed", range(6))
def test_seeded_sweep_supported_tilted_batches_have_no_islands(seed, tmp_path):
    """Pore, strut, orientation and profile drawn from a seed; two 4 mm cubes on supports, a
    pad and ``boundary: prune``; the archive read back has no island of 3+ pixels."""
    from dlpprep.build import build

    rng = np.random.default_rng(seed)
    pore = float(rng.uniform(600, 1400))
    strut = float(rng.uniform(0.2, 0.4) * pore)
    profile = SWEEP_PROFILES[seed % len(SWEEP_PROFILES)]
    orientation = (
        "45"
        if seed % 3 == 0
        else {"rx": float(rng.uniform(20, 70)), "ry": float(rng.uniform(-40, 40)), "rz": 0.0}
    )
    pitch = float(rng.choice([35.0, 50.0]))
    size_px = int(round(18.0 / (pitch / 1000.0)))
    data = {
        "name": f"sweep{seed}",
        "printer": profile,
        "printer_overrides": {
            "projector": {"resolution_px": [size_px, size_px], "pixel_pitch_um": [pitch, pitch]},
            "build": {"area_mm": [size_px * pitch / 1000.0] * 2},
        },
        "parts": [
            {
                "object": {"box": {"size_mm": [4, 4, 4]}},
                "scaffold": {"pore_um": pore, "strut_um": strut},
                "orientation": orientation,
                "copies": 2,
            }
        ],
        "base": {"thickness_mm": 0.3, "margin_mm": 0.5},
        "supports": {"enabled": True},
        "boundary": "prune",
        "output": {"format": "zip"},
    }
    spec, base = parse_job(data, tmp_path)
    job = resolve(spec, base, tmp_path / "sweep.zip")
    result = build(job, jobs=1)
    assert _islands_read_back(result.path) == [], (pore, strut, orientation, profile, pitch)
    st = job.setup.stats  # tips hold the big stubs: little is left to prune (4 mm cubes)
    assert st["pruned_mm3"] / (st["part_mm3"] + st["pruned_mm3"]) < 0.05


def test_layer_mask_is_the_union_of_discs():
    """The pillars' boolean layer (no distance image) against the discs' closed form here:
    a pixel centre is inside when it lies within r(z) of some contact's axis."""
    job = _cube45(size=5.0)
    sup = job.setup.parts[0].supports
    rng = np.random.default_rng(3)
    xs = np.arange(sup.x.min() - 1, sup.x.max() + 1, 0.05) + 0.025
    ys = np.arange(sup.y.min() - 1, sup.y.max() + 1, 0.05) + 0.025
    for z in rng.uniform(sup.z_base, sup.z_top.max() + 0.5, 6):
        r = sup.radius(float(z))
        d = np.hypot(xs[None, :, None] - sup.x, ys[:, None, None] - sup.y) - r
        want = ((d < 0) & (r > 0)).any(axis=2)
        assert (sup.layer_mask(float(z), xs, ys) == want).all()
        assert (sup.layer_mask(float(z), xs, ys) == (sup.layer_sdf(float(z), xs, ys) < 0)).all()
        pick = rng.random(len(sup)) < 0.5
        part = ((d < 0) & (r > 0) & pick).any(axis=2)
        assert (sup.layer_mask(float(z), xs, ys, pick) == part).all()
