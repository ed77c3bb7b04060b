"""Frozen copy of pmarm_models at commit 5f6725f (before the kernel speed-up of issue 11).

Imported as ``benchmarks.baseline_kernel``: the benchmark and tests/test_kernel_baseline.py
run it side by side with today's pmarm_models. Do not edit (except this docstring).

pmarm_models: the Lilly & Quesada pneumatic-muscle arm and its sliding-mode law.

Pure Python (standard library only), one module per concept of the paper:
muscle (2.1)–(2.5) and Table I, arm (A1)–(A6), actuation (3.1)–(3.10),
equilibrium (4.1)–(4.10), sliding_mode (5.3)–(5.11), paths (6.2), (6.4), (6.5),
plant (RK4 integration), reference (the monolithic closed loop and its metrics).
"""
from .errors import ModelError, NonFiniteStateError, ParameterError, WorkspaceError

__all__ = ["ModelError", "NonFiniteStateError", "ParameterError", "WorkspaceError"]
__version__ = "0.1.0"
