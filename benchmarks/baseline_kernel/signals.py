"""The signals between the units (ARCHITECTURE.md): names, units, descriptions — once.

FMU variables, result columns and CSV headers are all generated from these tables.
"""
from __future__ import annotations

__all__ = ["TRAJECTORY_OUTPUTS", "PLANT_INPUTS", "PLANT_STATE_OUTPUTS", "PLANT_OUTPUTS", "CONTROLLER_INPUTS", "CONTROLLER_OUTPUTS"]

# name -> (unit, description)
TRAJECTORY_OUTPUTS: dict[str, tuple[str, str]] = {
    "theta1_ref": ("rad", "desired shoulder angle theta1*"),
    "theta2_ref": ("rad", "desired elbow angle theta2*"),
    "dtheta1_ref": ("rad/s", "desired shoulder rate dtheta1*/dt"),
    "dtheta2_ref": ("rad/s", "desired elbow rate dtheta2*/dt"),
    "ddtheta1_ref": ("rad/s2", "desired shoulder acceleration d2theta1*/dt2"),
    "ddtheta2_ref": ("rad/s2", "desired elbow acceleration d2theta2*/dt2"),
    "x_ref": ("m", "desired end-effector x"),
    "y_ref": ("m", "desired end-effector y"),
}

PLANT_INPUTS: dict[str, tuple[str, str]] = {
    "dp_s": ("kPa", "shoulder pressure differential: P_bs = P0bs + dp_s, P_ts = P0ts - dp_s"),
    "dp_e": ("kPa", "elbow pressure differential: P_be = P0be + dp_e, P_te = P0te - dp_e"),
}

PLANT_STATE_OUTPUTS: dict[str, tuple[str, str]] = {
    "theta1": ("rad", "shoulder angle"),
    "theta2": ("rad", "elbow angle (relative to the upper arm)"),
    "dtheta1": ("rad/s", "shoulder angular rate"),
    "dtheta2": ("rad/s", "elbow angular rate"),
}

PLANT_OUTPUTS: dict[str, tuple[str, str]] = {
    **PLANT_STATE_OUTPUTS,
    "x": ("m", "end-effector x"),
    "y": ("m", "end-effector y"),
    "P_bs": ("kPa", "shoulder bicep pressure"),
    "P_ts": ("kPa", "shoulder tricep pressure"),
    "P_be": ("kPa", "elbow bicep pressure"),
    "P_te": ("kPa", "elbow tricep pressure"),
    "tau_s": ("N.m", "shoulder joint torque"),
    "tau_e": ("N.m", "elbow joint torque"),
}

CONTROLLER_INPUTS: dict[str, tuple[str, str]] = {
    **{k: v for k, v in TRAJECTORY_OUTPUTS.items() if k not in ("x_ref", "y_ref")},
    **PLANT_STATE_OUTPUTS,
}

CONTROLLER_OUTPUTS: dict[str, tuple[str, str]] = {
    **PLANT_INPUTS,
    "sigma1": ("rad/s", "shoulder sliding variable sigma1"),
    "sigma2": ("rad/s", "elbow sliding variable sigma2"),
    "k1": ("rad/s2", "shoulder switching gain in use"),
    "k2": ("rad/s2", "elbow switching gain in use"),
}
