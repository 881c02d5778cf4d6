"""Every shipped example prints: built through the CLI, read back with an island check written
here (not dlpprep's islands module): no leading empty layer, and no 8-connected component of
3+ pixels on a layer above the first that touches nothing solid on the layer below."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

from .conftest import EXAMPLES, run_cli

EIGHT = np.ones((3, 3), dtype=bool)
MIN_ISLAND_PX = 3


def read_back(path) -> tuple[int, list[tuple[int, int]]]:
    """(leading empty layers, [(1-based layer, pixels)] of islands of 3+ px) of a ChiTuBox
    zip, from its PNGs alone (``1.png`` is layer 1)."""
    with zipfile.ZipFile(path) as z:
        n = sum(1 for f in z.namelist() if f.endswith(".png") and f[:-4].isdigit())
        leading, islands, prev = 0, [], None
        for k in range(1, n + 1):
            cur = np.asarray(Image.open(io.BytesIO(z.read(f"{k}.png"))).convert("L")) > 127
            if prev is None:
                if not cur.any():
                    leading += 1
                    continue
                prev = cur
                continue
            rows, cols = np.flatnonzero(cur.any(1)), np.flatnonzero(cur.any(0))
            if len(rows):
                box = np.s_[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
                c, p = cur[box], prev[box]
                lab, count = ndimage.label(c, structure=EIGHT)
                touched = np.zeros(count + 1, dtype=bool)
                touched[lab[c & p]] = True
                sizes = np.bincount(lab.ravel(), minlength=count + 1)
                islands += [
                    (k, int(sizes[i]))
                    for i in range(1, count + 1)
                    if not touched[i] and sizes[i] >= MIN_ISLAND_PX
                ]
            prev = cur
    return leading, islands


def test_the_check_finds_what_it_should(tmp_path):
    """The checker itself: a floating 3 × 3 block on layer 3 and a leading empty layer."""
    frames = [np.zeros((20, 20), np.uint8) for _ in range(4)]
    frames[1][2:6, 2:6] = 255
    frames[2][2:6, 2:6] = 255
    frames[2][10:13, 10:13] = 255  # rests on nothing
    frames[3][10:13, 10:13] = 255
    frames[3][2:4, 15:16] = 255  # 2 px: a speck, not counted
    path = tmp_path / "t.zip"
    with zipfile.ZipFile(path, "w") as z:
        for k, f in enumerate(frames, 1):
            buf = io.BytesIO()
            Image.fromarray(f).save(buf, "PNG")
            z.writestr(f"{k}.png", buf.getvalue())
    assert read_back(path) == (1, [(3, 9)])


# The vertebrae (D4K, 2800 × 1660 px, about 1000 and 1600 layers, ~1700 support pillars) build
# in about 36–53 s and 67 s and, with this file's read-back, take 93 s and 140 s on two shared
# cores, over the suite's budget: they carry the `large` mark, which the default run deselects
# (pyproject.toml) and CI runs as its own step (`python3 -m pytest -q -m large`, .ci/run);
# docs/build-plate.md gives their measured cost.
LARGE = {"vertebra-L2.yaml", "vertebra-L2-45.yaml"}
EXAMPLE_JOBS = [
    pytest.param(p.name, marks=[pytest.mark.large] if p.name in LARGE else [])
    for p in sorted(EXAMPLES.glob("*.yaml"))
]


def test_every_example_is_listed():
    assert len(EXAMPLE_JOBS) == len(list(EXAMPLES.glob("*.yaml"))) >= 10
    assert LARGE <= {p.name for p in EXAMPLES.glob("*.yaml")}


@pytest.mark.parametrize("name", EXAMPLE_JOBS)
def test_example_prints(name, tmp_path):
    out = tmp_path / (name[:-5] + ".zip")
    r = run_cli(
        "build", EXAMPLES / name, "-o", out, "--format", "zip", "-q", "--no-check", cwd=tmp_path
    )
    assert r.returncode == 0, r.stderr
    leading, islands = read_back(out)
    assert leading == 0, f"{name}: {leading} empty layer(s) before the first solid one"
    assert islands == [], f"{name}: {len(islands)} island(s), first {islands[:5]}"
