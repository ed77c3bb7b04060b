"""Resident-memory growth of a repeated call (psutil), for the leak tests.

``rss_growth_per_call(fn, n)`` runs ``fn`` ``warmup`` times (caches, allocator arenas and
the interpreter's own free lists settle), then ``n`` times, and returns the growth of the
process's resident set size per call in bytes. Use it with a generous bound and many
calls: RSS moves in pages, so one call says nothing; a leak shows as a slope.
"""
from __future__ import annotations

import gc
from typing import Callable

import psutil

__all__ = ["rss_growth_per_call"]


def rss_growth_per_call(fn: Callable[[], object], n: int, warmup: int = 200) -> float:
    """Bytes of RSS growth per call of ``fn`` over ``n`` calls after ``warmup`` calls."""
    process = psutil.Process()
    for _ in range(warmup):
        fn()
    gc.collect()
    before = process.memory_info().rss
    for _ in range(n):
        fn()
    gc.collect()
    return (process.memory_info().rss - before) / n
