"""Printability limits shared by the build's design checks and ``inspect``'s findings.

A leaf module (no dlpprep imports), so any stage can use them without an import cycle.
"""

from __future__ import annotations

# Vendor guidance: a strut or pore narrower than 3 pixel pitches (or spanning fewer than 3
# layers) may not print. A length in pixels (or layers), not to be confused with
# dlpprep.islands.SPECK_PX, an island's size as a pixel *count* (also 3).
MIN_FEATURE_PX = 3
