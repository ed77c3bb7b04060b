"""pmarm benchmarks: ``python -m benchmarks`` (what ``make bench`` runs)."""
