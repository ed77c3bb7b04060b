"""Errors of the model layer: each a ValueError that states what was expected and found."""
from __future__ import annotations

__all__ = ["ModelError", "WorkspaceError", "ParameterError", "NonFiniteStateError"]


class ModelError(ValueError):
    """Base class of every error raised by pmarm_models."""


class ParameterError(ModelError):
    """A parameter is outside its valid range."""


class WorkspaceError(ModelError):
    """A path point is out of the arm's reach or outside the joint ranges."""


class NonFiniteStateError(ModelError):
    """The integrated state or a computed input became NaN or infinite."""
