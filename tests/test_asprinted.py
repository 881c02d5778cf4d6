"""As printed: the dose model against closed forms derived here, and print-through compensation.

Closed forms (bottom-up, light of layer j entering at (j+1)·h, decaying as exp(−d/Dp)):
- one large window exposed at E over void: the dose d below its top is E·exp(−d/Dp), so it
  cures Cd = Dp·ln(E/Ec) deep (Jacobs);
- a roof of n layers over void, a = exp(−h/Dp): at depth d under its underside the dose is
  Σ_{i<n} E·a^{i+1}·exp(−d/Dp) = E·a·(1 − aⁿ)/(1 − a)·exp(−d/Dp), so it cures
  Dp·ln(E·a·(1 − aⁿ)/(Ec·(1 − a))) into the void.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from dlpprep.asprinted.compensate import compensate_print_through
from dlpprep.asprinted.dose import DoseModel
from dlpprep.asprinted.simulate import predict

H, W = 24, 24


def _model(dp=60.0, ec=20.0, layer=50.0, n=4, irr=350.0) -> DoseModel:
    return DoseModel(dp_um=dp, ec_mj_cm2=ec, layer_um=layer, irradiance_mw_dm2=irr, z_samples=n)


def _stack(solid_layers: list[np.ndarray]) -> list[np.ndarray]:
    return [np.where(s, 255, 0).astype(np.uint8) for s in solid_layers]


def _run(masks, seconds, model):
    layers = list(predict(masks, [seconds] * len(masks), model, (0, H, 0, W)))
    dose = np.stack([p.dose_top for p in layers])  # (layers, H, W)
    cured = np.concatenate([p.cured for p in layers])  # (layers·N, H, W)
    return dose, cured


def _dose_column(dose, model, r, c):
    """(z µm, dose) of every sample of a pixel column, from the top-of-layer doses B_j."""
    z_in = model.sample_heights_um()
    h = model.layer_um
    zs = np.concatenate([j * h + z_in for j in range(dose.shape[0])])
    ds = np.concatenate(
        [dose[j, r, c] * np.exp(-(h - z_in) / model.dp_um) for j in range(len(dose))]
    )
    return zs, ds


def _crossing(zs, ds, ec):
    """Height where the sampled dose crosses Ec, ln D interpolated linearly between samples."""
    ok = ds >= ec
    i = int(np.flatnonzero(ok)[0])  # lowest cured sample; the one below is not
    z0, z1 = zs[i - 1], zs[i]
    l0, l1 = math.log(ds[i - 1]), math.log(ds[i])
    return z0 + (math.log(ec) - l0) * (z1 - z0) / (l1 - l0)


@settings(max_examples=25, deadline=None)
@given(
    dp=st.floats(20, 200),
    ratio=st.floats(1.5, 60),
    layer=st.sampled_from([25.0, 50.0, 100.0]),
    n=st.integers(2, 8),
)
def test_single_window_cures_jacobs_depth(dp, ratio, layer, n):
    model = _model(dp=dp, ec=10.0, layer=layer, n=n, irr=100.0)
    seconds = ratio * 10.0 / (0.01 * 100.0)  # E = ratio · Ec
    expected = dp * math.log(ratio)  # Jacobs: Dp·ln(E/Ec)
    assume(expected > layer / n)  # a cured sample above the crossing and one below it
    empty = math.ceil(expected / layer) + 3
    window = np.zeros((H, W), bool)
    window[4:20, 4:20] = True
    masks = _stack([np.zeros((H, W), bool)] * empty + [window])
    dose, cured = _run(masks, seconds, model)
    top = (empty + 1) * layer
    zs, ds = _dose_column(dose, model, 12, 12)
    assert abs((top - _crossing(zs, ds, model.ec_mj_cm2)) - expected) < 1.0
    # the thresholded solid: cured samples times the sample pitch, within one sample
    depth = cured[:, 12, 12].sum() * layer / n
    assert abs(depth - expected) <= layer / n + 1e-9
    assert not cured[:, 0, 0].any()  # dark pixels get no dose (no blur)


@pytest.mark.parametrize("roof", [1, 2, 3, 6, None])
def test_roof_print_through_closed_form(roof):
    model = _model()
    h, seconds, a = model.layer_um, 30.0, math.exp(-50.0 / 60.0)
    e = 0.01 * 350.0 * seconds
    n = 30 if roof is None else roof  # 30 layers: a^30 ≈ 1e-11, a deep roof
    expected = 60.0 * math.log(e * a * (1 - a**n) / (20.0 * (1 - a)))
    floor, void = 4, 8
    full = np.ones((H, W), bool)
    layers = [full] * floor + [np.zeros((H, W), bool)] * void + [full] * n
    dose, cured = _run(_stack(layers), seconds, model)
    col = cured[:, 12, 12]
    void_samples = col[floor * 4 : (floor + void) * 4]
    assert not void_samples[0], "the void's floor end stays open"
    cured_in_void = len(void_samples) - int(np.flatnonzero(~void_samples)[-1]) - 1
    assert abs(cured_in_void * h / 4 - expected) <= h / 4 + 1e-9
    assert model.print_through_um(seconds, None if roof is None else roof) == pytest.approx(
        expected, rel=1e-9 if roof else 1e-6
    )


def _tunnel_block(layers=40, tunnel=(12, 22), rows=(8, 16)):
    """A block on the platform with a tunnel through it along x (rows × layers void)."""
    out = []
    for j in range(layers):
        s = np.zeros((H, W), bool)
        s[2:22, 2:22] = True
        if tunnel[0] <= j < tunnel[1]:
            s[rows[0] : rows[1], :] = False
        out.append(s)
    return out


def _tunnel_top_um(cured, model, r=12, c=12, floor_layer=12):
    """Height of the tunnel's ceiling at a pixel: top of the open samples above its floor."""
    col = cured[:, r, c]
    n = model.z_samples
    open_idx = np.flatnonzero(~col[floor_layer * n :]) + floor_layer * n
    return (open_idx[-1] + 1) * model.layer_um / n


def test_tunnel_under_roof_predicted_low_and_compensated_at_design():
    model = _model()
    seconds = 30.0
    design = _tunnel_block()
    masks = _stack(design)
    h = model.layer_um
    ceiling = 22 * h
    through = model.print_through_um(seconds)  # deep roof: 18 layers over the tunnel
    _, cured = _run(masks, seconds, model)
    top = _tunnel_top_um(cured, model)
    assert abs(top - (ceiling - through)) <= h / 4 + 1e-9
    fixed = list(compensate_print_through(masks, [seconds] * len(masks), model))
    assert len(fixed) == len(masks)
    _, cured_c = _run(fixed, seconds, model)
    assert abs(_tunnel_top_um(cured_c, model) - ceiling) <= h / 2 + 1e-9
    # the outside of the part: every column without a tunnel predicts the same either way,
    # and the block's extent (footprint and height) is unchanged
    outside = np.ones((H, W), bool)
    outside[8:16, :] = False
    assert np.array_equal(cured[:, outside], cured_c[:, outside])
    for axes in ((1, 2), (0, 2), (0, 1)):  # extent in z, y and x
        assert np.array_equal(cured.any(axis=axes), cured_c.any(axis=axes))
    # the tunnel's floor and walls stay where they were
    assert np.array_equal(cured[: 12 * 4], cured_c[: 12 * 4])
    # dimmed (grey-level jobs): the ceiling within one z-sample, the outside still unchanged
    dimmed = list(compensate_print_through(masks, [seconds] * len(masks), model, dim=True))
    _, cured_d = _run(dimmed, seconds, model)
    assert abs(_tunnel_top_um(cured_d, model) - ceiling) <= h / 4 + 1e-9
    assert np.array_equal(cured[:, outside], cured_d[:, outside])


def test_compensation_streams_and_leaves_roofless_parts_alone():
    """At most 2K layers are read ahead of the first corrected one; a part without roofs
    (every solid run resting on the platform) comes out unchanged."""
    model = _model()
    k = model.lookahead_layers(model.dose_mj_cm2(30.0))
    masks = _stack(_tunnel_block(layers=200, tunnel=(10, 20)))
    read = []

    def source():
        for m in masks:
            read.append(1)
            yield m

    out = compensate_print_through(source(), [30.0] * 200, model)
    first = next(out)
    assert len(read) <= 2 * k
    rest = [first, *out]
    assert len(rest) == 200
    assert any(not np.array_equal(x, y) for x, y in zip(rest, masks, strict=True))
    pillar = _stack([np.pad(np.ones((6, 6), bool), 9)] * 50)
    same = list(compensate_print_through(pillar, [30.0] * 50, model))
    assert all(np.array_equal(x, y) for x, y in zip(same, pillar, strict=True))


def test_lookahead_truncation_bound():
    """The dose the truncated series leaves out is under tolerance·Ec (checked by brute sum)."""
    model = _model()
    e = model.dose_mj_cm2(60.0)
    k = model.lookahead_layers(e)
    a = model.attenuation
    neglected = sum(e * a**i for i in range(k, 2000))
    assert neglected < model.tolerance * model.ec_mj_cm2
    assert sum(e * a**i for i in range(k - 1, 2000)) >= model.tolerance * model.ec_mj_cm2


@pytest.mark.parametrize("seed", range(6))
def test_closed_voids_match_a_3d_labelling(seed):
    """The streaming union-find against scipy's 3-D labelling of the whole stack (6-connected):
    closed = void components touching neither the side border nor the top slice."""
    from scipy import ndimage

    from dlpprep.asprinted.voids import ClosedVoids

    rng = np.random.default_rng(seed)
    vol = rng.random((30, 20, 20)) < 0.35 + 0.05 * (seed % 3)  # void where True
    cv = ClosedVoids()
    for s in vol:
        cv.push(s)
    lab, n = ndimage.label(vol)  # default structure: 6-connectivity in 3-D
    open_ids = set(np.unique(lab[-1])) | set(np.unique(lab[:, 0])) | set(np.unique(lab[:, -1]))
    open_ids |= set(np.unique(lab[:, :, 0])) | set(np.unique(lab[:, :, -1]))
    sizes = np.bincount(lab.ravel(), minlength=n + 1)
    closed = sum(int(sizes[i]) for i in range(1, n + 1) if i not in open_ids)
    assert cv.finish() == closed
    assert closed > 0 or seed % 3 == 2  # the sparser stacks do hold closed voids


def test_closed_voids_of_a_hollow_box():
    """A solid shell in open void: the cavity (4·4·4 voxels) is closed, the rest is open."""
    from dlpprep.asprinted.voids import ClosedVoids

    vol = np.ones((20, 16, 16), bool)
    vol[5:11, 5:11, 5:11] = False  # the shell …
    vol[6:10, 6:10, 6:10] = True  # … around a cavity
    cv = ClosedVoids()
    for s in vol:
        cv.push(s)
    assert cv.finish() == 64


@settings(max_examples=40, deadline=None)
@given(runs=st.lists(st.tuples(st.integers(3, 9), st.integers(3, 12)), min_size=2, max_size=6))
def test_compensated_columns_put_every_roof_at_its_designed_height(runs):
    """Random pixel columns of (void, solid) runs on a solid floor, streamed through the
    look-ahead buffer: compensation only darkens, and under every roof at least 3 layers thick
    the predicted void ends at its designed height within half a layer (+ one z-sample)."""
    model = _model()
    n, h = model.z_samples, model.layer_um
    column = [True] * 3
    roofs = []  # (designed void top layer, roof length)
    for void, solid in runs:
        column += [False] * void
        roofs.append((len(column), solid))
        column += [True] * solid
    masks = [np.full((1, 1), 255 if c else 0, np.uint8) for c in column]
    fixed = list(compensate_print_through(masks, [30.0] * len(masks), model))
    assert all(f[0, 0] <= m[0, 0] for f, m in zip(fixed, masks, strict=True))
    layers = list(predict(fixed, [30.0] * len(fixed), model, (0, 1, 0, 1)))
    cured = np.concatenate([p.cured[:, 0, 0] for p in layers])
    for top, _ in roofs:
        below = top * n - 1  # the highest sample of the designed void
        j = below
        if cured[j]:  # cured down past the designed top: find the open samples' top
            while j >= 0 and cured[j]:
                j -= 1
            predicted = (j + 1) * h / n
        else:
            while j + 1 < len(cured) and not cured[j + 1]:
                j += 1
            predicted = (j + 1) * h / n
        assert abs(predicted - top * h) <= h / 2 + h / n + 1e-9


@settings(max_examples=40, deadline=None)
@given(runs=st.lists(st.tuples(st.integers(8, 14), st.integers(1, 12)), min_size=2, max_size=5))
def test_dimmed_compensation_puts_thin_roofs_at_their_height_too(runs):
    """With grey dimming every roof, one layer thick included, ends at its designed underside
    within 1 µm (the 1/255 grey step; the light of the next roof up, through ≥ 8 void layers,
    adds E·a⁹/Ec ≈ 0.3 % of Ec, 0.2 µm); dimming never brightens."""
    model = _model(n=8)
    n, h = model.z_samples, model.layer_um
    column = [True] * 3
    tops = []
    for void, solid in runs:
        column += [False] * void
        tops.append(len(column))
        column += [True] * solid
    masks = [np.full((1, 1), 255 if c else 0, np.uint8) for c in column]
    fixed = list(compensate_print_through(masks, [30.0] * len(masks), model, dim=True))
    assert all(f[0, 0] <= m[0, 0] for f, m in zip(fixed, masks, strict=True))
    assert any(0 < f[0, 0] < 255 for f in fixed), "some layer is dimmed"
    layers = list(predict(fixed, [30.0] * len(fixed), model, (0, 1, 0, 1)))
    dose = np.array([p.dose_top[0, 0] for p in layers])
    for top in tops:
        # the closed form at the designed underside: the dose there from the layers above
        # (B of the roof's first layer, carried down one layer's thickness) is Ec
        at_underside = dose[top] * math.exp(-h / model.dp_um)
        depth = model.dp_um * math.log(at_underside / model.ec_mj_cm2)  # > 0: cures below
        assert abs(depth) <= 1.0 + 1e-9
        cured = np.concatenate([p.cured[:, 0, 0] for p in layers])
        assert not cured[top * n - 1] and cured[top * n]  # open just below, cured just above
