"""Packing: inside the area, no overlap (with the gap), deterministic; misfits named."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dlpprep.errors import PlacementError
from dlpprep.packing import Footprint, check_layout, pack


def test_eight_cubes_45_on_p3_deterministic():
    fps = [Footprint(f"cube #{i + 1}", 12.0, 16.142) for i in range(8)]
    a = pack(fps, (70.0, 52.5), 2.0)
    assert a == pack(list(fps), (70.0, 52.5), 2.0)
    check_layout(fps, a, (70.0, 52.5), 2.0)
    assert len(set(a)) == 8


def test_misfit_names_the_parts():
    fps = [Footprint(f"cube #{i + 1}", 5, 7) for i in range(8)]
    with pytest.raises(PlacementError, match=r"cube #7, cube #8"):
        pack(fps, (20, 20), 2)
    with pytest.raises(PlacementError, match="big"):
        pack([Footprint("big", 30, 5)], (20, 20), 2)


def test_fixed_position_overlap_is_an_error():
    fps = [Footprint("a", 5, 5, (10, 10)), Footprint("b", 5, 5, (12, 10))]
    with pytest.raises(PlacementError, match="a and b"):
        pack(fps, (40, 40), 1)


@settings(max_examples=150, deadline=None)
@given(
    sizes=st.lists(st.tuples(st.floats(0.5, 15), st.floats(0.5, 15)), min_size=1, max_size=20),
    gap=st.floats(0, 4),
)
def test_layout_properties(sizes, gap):
    fps = [Footprint(f"p{i}", w, d) for i, (w, d) in enumerate(sizes)]
    area = (60.0, 45.0)
    try:
        c = pack(fps, area, gap)
    except PlacementError as e:
        assert "do not fit" in str(e)
        return
    assert c == pack(fps, area, gap)
    for (x, y), f in zip(c, fps, strict=True):
        assert -1e-9 <= x - f.width_mm / 2 and x + f.width_mm / 2 <= area[0] + 1e-9
        assert -1e-9 <= y - f.depth_mm / 2 and y + f.depth_mm / 2 <= area[1] + 1e-9
    for i in range(len(fps)):
        for j in range(i + 1, len(fps)):
            (xi, yi), (xj, yj) = c[i], c[j]
            sep_x = abs(xi - xj) - (fps[i].width_mm + fps[j].width_mm) / 2
            sep_y = abs(yi - yj) - (fps[i].depth_mm + fps[j].depth_mm) / 2
            assert max(sep_x, sep_y) >= gap - 1e-6
