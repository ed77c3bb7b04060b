"""pmarm benchmarks: ``python -m benchmarks`` (what ``make bench`` runs)."""


class BenchmarkError(RuntimeError):
    """A benchmark cannot run or its runs did not complete; the message says why."""
