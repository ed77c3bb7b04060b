"""The one writer of a sweep store: an exclusive lock held for the sweep's lifetime.

A sweep takes ``DIR/sweep.sqlite.lock`` (``fcntl.flock``, exclusive, non-blocking)
before it looks at the store, and holds it until the store is closed; a second sweep
on the same folder is refused at once, whatever its parameters. Under the lock the
sweep knows whether the store existed (nobody else may create it meanwhile), so it
can prove that it made the store (see :class:`harness.sweep.store.SweepStore`'s
creator) rather than infer it.

The holder removes the lock file when it releases it; a process that opened the old
file just before could lock the removed inode, so a lock counts only when the path
still names the inode locked. A process killed with the lock leaves the file behind,
unlocked (the kernel drops the lock with the process): the next sweep takes it.
"""
from __future__ import annotations

import fcntl
import os
from pathlib import Path

from ..errors import SweepError

__all__ = ["LOCK_SUFFIX", "StoreLock"]

LOCK_SUFFIX = ".lock"


class StoreLock:
    """``store``'s lock, held from :meth:`acquire` until :meth:`release` (a context manager).

    Raises SweepError naming the holder's pid when another process holds it.
    """

    def __init__(self, store: Path):
        self.store = Path(store)
        self.path = Path(f"{store}{LOCK_SUFFIX}")
        self._fd: int | None = None

    def acquire(self) -> "StoreLock":
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise SweepError(f"{self.path}: cannot create the store's lock ({exc.strerror})") from None
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise self._busy(os.pread(fd, 100, 0).decode(errors="replace").strip()) from None
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if not same:  # the holder released and removed it between our open and our lock
                raise self._busy("")
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"pid {os.getpid()}\n".encode(), 0)
        except BaseException:
            os.close(fd)
            raise
        self._fd = fd
        return self

    def _busy(self, holder: str) -> SweepError:
        who = f" ({holder})" if holder else ""
        return SweepError(f"{self.store} is in use by another sweep{who}: wait for it to end, or give another --out")

    def release(self) -> None:
        """Remove the lock file and drop the lock (a no-op when not held)."""
        if self._fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)  # while held: nobody else can hold this inode
        finally:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "StoreLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
