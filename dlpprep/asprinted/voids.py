"""Closed voids of a stream of slices (one per layer): void no longer reaching the outside.

Each slice's void is labelled (4-connected in the plane, scipy.ndimage) and joined to the
slice below where void lies over void (6-connectivity in 3-D), in a union-find over the
labels; a component is open when it touches the window's border (the window has a margin of
void around the part) or the top slice (the vat). Below the first slice is the platform.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage


class ClosedVoids:
    """Streaming union-find of void components; :meth:`finish` gives the closed void count."""

    def __init__(self) -> None:
        self.parent: list[int] = [0]  # label 0: the outside
        self.size: list[int] = [0]
        self.prev: np.ndarray | None = None  # the last slice's labels (local, int32)
        self.prev_base = 0  # global id of its label 1
        self.prev_n = 0  # its label count

    def _find(self, i: int) -> int:
        p = self.parent
        while p[i] != i:
            p[i] = p[p[i]]
            i = p[i]
        return i

    def _union(self, a: int, b: int) -> None:
        ra, rb = self._find(a), self._find(b)
        if ra != rb:
            lo, hi = min(ra, rb), max(ra, rb)  # the outside (0) stays a root
            self.parent[hi] = lo
            self.size[lo] += self.size[hi]

    def push(self, void: np.ndarray) -> None:
        """The next slice's void (bool, the window); its label i is global id base + i − 1."""
        lab, n = ndimage.label(void)
        base = len(self.parent)
        self.parent += list(range(base, base + n))
        if n == 1:  # a porous scaffold's void is one piece per slice: no histogram needed
            self.size.append(int(np.count_nonzero(lab)))
        else:
            self.size += np.bincount(lab.ravel(), minlength=n + 1)[1:].tolist()
        border = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
        for b in border[border > 0].tolist():
            self._union(0, base + b - 1)
        if self.prev is not None:
            both = (lab > 0) & (self.prev > 0)
            if n == 1 and self.prev_n == 1 and both.any():
                self._union(base, self.prev_base)  # one piece over one piece
            elif both.any():
                key = lab[both].astype(np.int64) << 32 | self.prev[both]
                # each distinct pair starts at least one run of equal keys: unique of run starts
                key = np.unique(key[np.r_[True, key[1:] != key[:-1]]])
                cur = ((key >> 32) + (base - 1)).tolist()
                below = ((key & 0xFFFFFFFF) + (self.prev_base - 1)).tolist()
                for a, b in zip(cur, below, strict=True):
                    self._union(a, b)
        self.prev, self.prev_base, self.prev_n = lab, base, n

    def finish(self) -> int:
        """Closed void voxels (slices × pixels): components reaching neither border nor top."""
        if self.prev is not None:  # the top slice: open to the vat
            for b in np.unique(self.prev[self.prev > 0]).tolist():
                self._union(0, self.prev_base + b - 1)
        roots = {self._find(i) for i in range(1, len(self.parent))}
        return int(sum(self.size[r] for r in roots if r != 0))
