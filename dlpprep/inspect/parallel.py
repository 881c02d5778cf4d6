"""Per-layer statistics of an archive on several processes, in contiguous chunks of layers.

Each worker decodes its chunk plus the layer just below it (islands need layer k−1), so the
result is the same as one sequential pass: same islands, areas and hulls, layer by layer
(tests/test_checks.py compares them). Only :class:`~dlpprep.inspect.analysis.LayerStats` come
back, a few hundred bytes a layer.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
from collections.abc import Callable, Iterator

from dlpprep.inspect.analysis import (
    Analysis,
    LayerStats,
    analysis_from_stats,
    layer_stats,
    part_stats,
)
from dlpprep.inspect.parts import PartsMask
from dlpprep.inspect.readers import Archive
from dlpprep.memory import reuse_freed_memory
from dlpprep.safety import signals_blocked, worker_signals

CHUNK_LAYERS = 24  # one extra decode per chunk: ~4 % more work for far fewer hand-offs
_TASK: Callable | None = None  # fork_imap's function, inherited by its forked workers


def _init_task() -> None:
    """A worker's start: SIGINT ignored (the parent decides), SIGTERM ends it quietly;
    freed layer buffers kept for reuse."""
    worker_signals()
    reuse_freed_memory()


def _call_task(item):
    assert _TASK is not None
    return _TASK(item)


def fork_imap(fn: Callable, items: list, jobs: int | None = None) -> Iterator:
    """``fn(x)`` for each of ``items``, in order, as each is done, on up to ``jobs`` forked
    processes (default: cores). ``fn`` need not pickle (a closure over an open archive): the
    workers inherit it when they fork; only the items and results cross. In turn where fork is
    missing or one process would do. Closing the iterator (done, error, signal) ends them."""
    global _TASK
    jobs = min(jobs or os.cpu_count() or 1, len(items))
    if jobs <= 1 or "fork" not in mp.get_all_start_methods():
        yield from (fn(x) for x in items)
        return
    _TASK = fn  # read by the workers, which fork below
    try:
        with contextlib.ExitStack() as stack:
            with signals_blocked():  # workers start with signals held, then set their own
                pool = stack.enter_context(mp.get_context("fork").Pool(jobs, _init_task))
            yield from pool.imap(_call_task, items)
    finally:
        _TASK = None


def fork_map(fn: Callable, items: list, jobs: int | None = None) -> list:
    """:func:`fork_imap`, all results at once."""
    return list(fork_imap(fn, items, jobs))


def _stats_of(
    archive: Archive, start: int, stop: int, threshold: int, min_support_px: int, parts=None
) -> Iterator[LayerStats]:
    below = None
    if start > 0:
        _, below = layer_stats(archive.read_layer(start - 1), None, threshold, find_islands=False)
    for k, img in enumerate(archive.iter_layers(start, stop), start=start):
        st, below = layer_stats(img, below, threshold, min_support_px, first=k == 0)
        if parts is not None:
            st.parts = part_stats(img, k, parts, threshold)
        yield st


def archive_layer_stats(
    archive: Archive,
    threshold: int = 128,
    min_support_px: int = 1,
    jobs: int | None = None,
    progress: Callable[[int], None] | None = None,
    parts=None,
) -> list[LayerStats]:
    """:class:`LayerStats` of every layer, in order, on ``jobs`` processes (default: cores);
    with ``parts`` (a :class:`~dlpprep.inspect.parts.PartsMask`) each part's too."""
    n = archive.layer_count
    jobs = jobs or os.cpu_count() or 1
    out: list[LayerStats] = []
    if jobs <= 1 or n < 2 * CHUNK_LAYERS or "fork" not in mp.get_all_start_methods():
        for st in _stats_of(archive, 0, n, threshold, min_support_px, parts):
            out.append(st)
            if progress:
                progress(len(out))
        return out
    chunks = [(a, min(n, a + CHUNK_LAYERS)) for a in range(0, n, CHUNK_LAYERS)]

    def chunk(bounds: tuple[int, int]) -> list[LayerStats]:
        return list(_stats_of(archive, *bounds, threshold, min_support_px, parts))

    for part in fork_imap(chunk, chunks, jobs):
        out += part
        if progress:
            progress(len(out))
    return out


def analyse_layers(
    archive: Archive,
    threshold: int = 128,
    min_support_px: int = 1,
    progress: Callable[[int], None] | None = None,
    jobs: int | None = None,
) -> Analysis:
    """One pass over the layers (on ``jobs`` processes, default one per core): areas,
    envelopes, islands, empty and border layers, montage."""
    mask = PartsMask.from_doc(archive.dlpprep, archive.layer_height_mm)
    stats = archive_layer_stats(archive, threshold, min_support_px, jobs, progress, mask)
    return analysis_from_stats(archive, threshold, stats, mask)
