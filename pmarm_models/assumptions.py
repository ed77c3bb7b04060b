"""Section V's assumptions (5.1)–(5.2) and the sliding condition, measured along a run.

(5.1) |â_i − a_i| ≤ A_i and (5.2) G = (I + Δ) Ĝ with |Δ_ij| ≤ δ_ij, evaluated at each
recorded state with the true plant (a, G) and the controller's model (â, Ĝ), both with
the inflation directions that the recorded commands imply.

They are sufficient conditions for the sliding condition (5.5), which drives σ into the
boundary layer |σ_i| ≤ Γ_i and keeps it there; inside it, |θ̃_i| → ≤ Γ_i/μ_i (5.14).
What a run shows directly is whether σ stayed in the layer: the fraction of samples
with |σ_i| > Γ_i and the largest |σ_i|, next to the measured |â − a|, |Δ| and the
smallest true-to-model gain ratio 1 + Δ_ii.
"""
from __future__ import annotations

from .actuation import INITIAL_DIRECTION, drift_and_gain, update_direction
from .linalg2 import inv2, matmul2
from .metrics import late
from .reference import ClosedLoop

__all__ = ["measure_assumptions", "SERIES"]

_ROUNDING = 1e-12  # |Δ_ij| of a perfect model is rounding noise, not a violation of δ_ij = 0

# the series measure_assumptions reads (signal names of pmarm_models.signals)
SERIES = (
    "time theta1 theta2 dtheta1 dtheta2 theta1_ref theta2_ref dtheta1_ref dtheta2_ref dp_s dp_e"
).split()


def measure_assumptions(loop: ClosedLoop, s: dict) -> dict:
    """(5.1), (5.2) and the sliding margins along the series ``s`` (keys: SERIES).

    Over the samples with t ≥ the experiment's transient ("late") and over all.
    """
    plant, model, p = loop.plant, loop.model, loop.controller
    mu = p.mu
    transient = loop.experiment.transient
    direction, prev = INITIAL_DIRECTION, (0.0, 0.0)
    Gamma = p.Gamma
    worst = {w: {"drift": [0.0, 0.0], "Delta": [[0.0, 0.0], [0.0, 0.0]], "sigma": [0.0, 0.0],
                 "gain_fraction": [float("inf")] * 2, "outside": [0, 0], "n": 0}
             for w in ("all", "late")}
    for k in range(len(s["time"])):
        dp = (s["dp_s"][k], s["dp_e"][k])
        direction = update_direction(prev, dp, direction)
        prev = dp
        th, dth = (s["theta1"][k], s["theta2"][k]), (s["dtheta1"][k], s["dtheta2"][k])
        a, G = drift_and_gain(th, dth, plant.arm, plant.act, plant.nominal, direction)
        a_hat, G_hat = drift_and_gain(th, dth, model.arm, model.act, model.nominal, direction)
        D = matmul2(G, inv2(G_hat))  # I + Δ
        Delta = [[D[i][j] - (1.0 if i == j else 0.0) for j in range(2)] for i in range(2)]
        e = (th[0] - s["theta1_ref"][k], th[1] - s["theta2_ref"][k])
        de = (dth[0] - s["dtheta1_ref"][k], dth[1] - s["dtheta2_ref"][k])
        sigma = (de[0] + mu[0] * e[0], de[1] + mu[1] * e[1])  # (5.3)
        for w in ("all", "late") if late(s["time"][k], transient) else ("all",):
            W = worst[w]
            W["n"] += 1
            for i in range(2):
                W["drift"][i] = max(W["drift"][i], abs(a[i] - a_hat[i]))
                W["gain_fraction"][i] = min(W["gain_fraction"][i], 1 + Delta[i][i])
                W["sigma"][i] = max(W["sigma"][i], abs(sigma[i]))
                W["outside"][i] += abs(sigma[i]) > Gamma[i]
                for jj in range(2):
                    W["Delta"][i][jj] = max(W["Delta"][i][jj], abs(Delta[i][jj]))
    A, delta = [p.A1, p.A2], [list(r) for r in p.delta]
    out: dict = {"A": A, "delta": delta, "Gamma": list(Gamma)}
    for w, W in worst.items():
        n = max(W["n"], 1)
        out[w] = {
            "max_drift_error": W["drift"],
            "max_Delta": W["Delta"],
            "min_gain_fraction": W["gain_fraction"],
            "max_abs_sigma": W["sigma"],
            "fraction_outside_boundary_layer": [W["outside"][i] / n for i in range(2)],
            "drift_bound_holds": [W["drift"][i] <= A[i] for i in range(2)],
            "gain_bound_holds": all(W["Delta"][i][j] <= delta[i][j] + _ROUNDING for i in range(2) for j in range(2)),
        }
    return out
