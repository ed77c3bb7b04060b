"""What the signal, liveness and interrupt tests share: waiting on observed state, and the
temporary entries our commands, units and engines would leave behind."""
from __future__ import annotations

import time
from pathlib import Path

import pytest

LEFTOVER_PATTERNS = ("pmarm-*", "pmarm_*", "ecos_ssp_*")


def leftovers(folder: Path) -> list[str]:
    """The entries of ``folder`` that one of our commands, units or engines would make."""
    return sorted(p.name for pattern in LEFTOVER_PATTERNS for p in Path(folder).glob(pattern))


def wait_for(predicate, procs, what: str, timeout: float = 240.0) -> None:
    """Wait until ``predicate()`` holds (polling observed state), failing when one of the
    processes ``procs`` ends first or after ``timeout`` s (the process killed then)."""
    procs = procs if isinstance(procs, (list, tuple)) else [procs]
    end = time.monotonic() + timeout
    while not predicate():
        for proc in procs:
            if proc.poll() is not None:
                err = proc.stderr.read()[-2000:] if getattr(proc, "stderr", None) else ""
                pytest.fail(f"{proc.args[:4]} ended (rc {proc.returncode}) before {what}: {err}")
        if time.monotonic() > end:
            for proc in procs:
                proc.kill()
            pytest.fail(f"no {what} within {timeout} s")
        time.sleep(0.05)
