"""Process-wide memory settings for the layer workers (render and read-back)."""

from __future__ import annotations

import ctypes


def reuse_freed_memory() -> None:
    """Ask glibc to keep freed layer-sized buffers for reuse instead of unmapping them.

    Every layer allocates a few dozen frame-sized temporaries; above glibc's mmap threshold
    each one is a fresh mapping whose pages fault in zeroed, every time. Raising the thresholds
    makes them reuse the same memory (measured: anti-aliased full-HD layers 38 → 24 ms to
    render; a full-HD layer's read-back checks 7.4–8.1 → 5.3–5.5 ms). The working set stays what one
    layer needs, but freed memory is kept, not returned: call it in worker processes and
    command-line runs only. Not glibc (macOS, musl, Windows): nothing happens.
    """
    try:
        libc = ctypes.CDLL("libc.so.6")
        m_trim_threshold, m_mmap_threshold = -1, -3
        libc.mallopt(m_mmap_threshold, 1 << 30)
        libc.mallopt(m_trim_threshold, 1 << 30)
    except (OSError, AttributeError):
        pass
