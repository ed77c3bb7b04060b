"""Resident-memory growth of a repeated call (psutil), for the leak tests.

``rss_growth_per_call(fn, n)`` runs ``fn`` ``warmup`` times (caches, allocator arenas and
the interpreter's own free lists settle), then ``n`` times, and returns the growth of the
process's resident set size per call in bytes. Use it with a generous bound and many
calls: RSS moves in pages, so one call says nothing; a leak shows as a slope.
``fmu_life_cycle(fmu, unpack_dir)`` is such a call: one FMI 2.0 life cycle of an instance.
"""
from __future__ import annotations

import gc
from typing import Callable

import psutil

__all__ = ["rss_growth_per_call", "fmu_slave", "fmu_life_cycle"]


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


def fmu_slave(fmu, unpack_dir):
    """An fmpy FMU2Slave of ``fmu``, unpacked into ``unpack_dir`` (instance "leak")."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    unpacked = extract(str(fmu), str(unpack_dir))
    return FMU2Slave(guid=md.guid, unzipDirectory=unpacked, modelIdentifier=md.coSimulation.modelIdentifier,
                     instanceName="leak")


def fmu_life_cycle(fmu, unpack_dir) -> Callable[[], None]:
    """One life cycle of an instance of ``fmu`` (:func:`fmu_slave`): instantiate, set up,
    initialize, one step, terminate, free."""
    slave = fmu_slave(fmu, unpack_dir)

    def cycle() -> None:
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        slave.doStep(0.0, 0.01)
        slave.terminate()
        slave.freeInstance()

    return cycle
