"""pmarm_models: the Lilly & Quesada pneumatic-muscle arm and its sliding-mode law.

Pure Python (standard library only), one module per concept of the paper:
muscle (2.1)–(2.5) and Table I, arm (A1)–(A6), actuation (3.1)–(3.10),
equilibrium (4.1)–(4.10), sliding_mode (5.3)–(5.11), paths (6.2), (6.4), (6.5),
kernel (the fused per-step evaluation the plant and the controller run), plant (RK4
integration), reference (the monolithic closed loop and its metrics).
"""
from .errors import ModelError, NonFiniteStateError, ParameterError, WorkspaceError

__all__ = ["ModelError", "NonFiniteStateError", "ParameterError", "WorkspaceError"]
__version__ = "0.1.0"
