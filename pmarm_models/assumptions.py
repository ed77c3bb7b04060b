"""Section V's assumptions (5.1)–(5.2) measured along a trajectory.

(5.1) |â_i − a_i| ≤ A_i and (5.2) G = (I + Δ) Ĝ with |Δ_ij| ≤ δ_ij. Evaluated at each
recorded state with the true plant (a, G) and the controller's model (â, Ĝ), both
with the inflation directions that the recorded commands imply. When a claim of
Section VI fails, these numbers say which assumption the experiment violates.
"""
from __future__ import annotations

from .actuation import INITIAL_DIRECTION, drift_and_gain, update_direction
from .linalg2 import inv2, matmul2
from .reference import ClosedLoop

__all__ = ["measure_assumptions"]


def measure_assumptions(loop: ClosedLoop, theta1, theta2, dtheta1, dtheta2, dp_s, dp_e) -> dict:
    """max_k |â_i − a_i| and max_k |Δ_ij| along the series, next to A_i and δ_ij."""
    plant, model, p = loop.plant, loop.model, loop.controller
    direction, prev = INITIAL_DIRECTION, (0.0, 0.0)
    worst_a = [0.0, 0.0]
    worst_D = [[0.0, 0.0], [0.0, 0.0]]
    for k in range(len(theta1)):
        dp = (dp_s[k], dp_e[k])
        direction = update_direction(prev, dp, direction)
        prev = dp
        th, dth = (theta1[k], theta2[k]), (dtheta1[k], dtheta2[k])
        a, G = drift_and_gain(th, dth, plant.arm, plant.act, plant.nominal, direction)
        a_hat, G_hat = drift_and_gain(th, dth, model.arm, model.act, model.nominal, direction)
        for i in range(2):
            worst_a[i] = max(worst_a[i], abs(a_hat[i] - a[i]))
        D = matmul2(G, inv2(G_hat))  # I + Δ
        for i in range(2):
            for j in range(2):
                worst_D[i][j] = max(worst_D[i][j], abs(D[i][j] - (1.0 if i == j else 0.0)))
    A = [p.A1, p.A2]
    delta = [list(r) for r in p.delta]
    return {
        "max_drift_error": worst_a,
        "A": A,
        "max_Delta": worst_D,
        "delta": delta,
        "drift_bound_holds": [worst_a[i] <= A[i] for i in range(2)],
        "gain_bound_holds": all(worst_D[i][j] <= delta[i][j] for i in range(2) for j in range(2)),
    }
