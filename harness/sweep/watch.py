"""A sweep's watch on its workers: when the cluster has had no worker for ``timeout``
seconds (every worker killed, the nannies gone or given up), the sweep cannot go on.

:class:`WorkerWatch` asks ``count()`` (the cluster's workers) every ``poll`` seconds in a
daemon thread while it is entered; after ``timeout`` seconds at zero it sets ``gone`` (the
message) and calls ``stop()`` once, which cancels the sweep's futures, so the loop
waiting on them ends and the committed rows stay as they are.
"""
from __future__ import annotations

import threading
import time
from typing import Callable

__all__ = ["WorkerWatch"]


class WorkerWatch:
    """Calls ``stop()`` once ``count()`` has been 0 for ``timeout`` s (a context manager)."""

    def __init__(self, count: Callable[[], int], timeout: float, stop: Callable[[], None], poll: float = 0.25):
        self.count, self.timeout, self.stop, self.poll = count, float(timeout), stop, min(poll, timeout / 4)
        self.gone: str | None = None
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> "WorkerWatch":
        self._thread = threading.Thread(target=self._run, name="pmarm-worker-watch", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._done.set()
        if self._thread is not None:
            self._thread.join()

    def _workers(self) -> int:
        try:
            return int(self.count())
        except Exception:  # noqa: BLE001 - a scheduler that cannot answer has no usable worker
            return 0

    def _run(self) -> None:
        since = None
        while not self._done.wait(self.poll):
            if self._workers() > 0:
                since = None
                continue
            now = time.monotonic()
            since = now if since is None else since
            if now - since >= self.timeout:
                self.gone = f"no Dask worker for {self.timeout:g} s (--timeout): the sweep stops; the committed rows are kept"
                self.stop()
                return
