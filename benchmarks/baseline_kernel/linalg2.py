"""2×2 linear algebra on tuples (the arm has two joints; no numpy in the FMUs)."""
from __future__ import annotations

from .errors import ModelError

__all__ = ["Mat2", "Vec2", "det2", "inv2", "solve2", "matvec2", "matmul2"]

Vec2 = tuple[float, float]
Mat2 = tuple[tuple[float, float], tuple[float, float]]


def det2(M: Mat2) -> float:
    return M[0][0] * M[1][1] - M[0][1] * M[1][0]


def inv2(M: Mat2) -> Mat2:
    d = det2(M)
    if d == 0.0:
        raise ModelError(f"singular 2x2 matrix {M}")
    return ((M[1][1] / d, -M[0][1] / d), (-M[1][0] / d, M[0][0] / d))


def solve2(M: Mat2, b: Vec2) -> Vec2:
    """x with M x = b (Cramer's rule)."""
    d = det2(M)
    if d == 0.0:
        raise ModelError(f"singular 2x2 matrix {M}")
    return (
        (b[0] * M[1][1] - M[0][1] * b[1]) / d,
        (M[0][0] * b[1] - b[0] * M[1][0]) / d,
    )


def matvec2(M: Mat2, v: Vec2) -> Vec2:
    return (M[0][0] * v[0] + M[0][1] * v[1], M[1][0] * v[0] + M[1][1] * v[1])


def matmul2(A: Mat2, B: Mat2) -> Mat2:
    return (
        (A[0][0] * B[0][0] + A[0][1] * B[1][0], A[0][0] * B[0][1] + A[0][1] * B[1][1]),
        (A[1][0] * B[0][0] + A[1][1] * B[1][0], A[1][0] * B[0][1] + A[1][1] * B[1][1]),
    )
