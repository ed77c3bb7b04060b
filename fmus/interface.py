"""Every variable of the three units, once: FMI type, causality, variability, unit,
description, range, start value and the ModelStructure dependencies.

The adapters register their variables from these tables (so the binary and the XML
cannot disagree) and ``fmus.build`` writes modelDescription.xml from them: units with
their SI base-unit exponents, declared types, min/max, Outputs and InitialUnknowns.
Signals come from ``pmarm_models.signals`` (names, units, descriptions), parameters
from ``fmus.parameters``.

Dependencies, as the adapters really compute (see their docstrings):

* ``Variable.depends``: the inputs an output depends on at the same instant (direct
  feedthrough; ModelStructure/Outputs). ``()`` means none.
* ``Variable.initial_depends``: the inputs and parameters an output or calculated
  parameter depends on during initialization (ModelStructure/InitialUnknowns). Where
  a parameter switches a computation on (``nominal_from_equilibrium``, ``gain_mode``,
  ``*_set``) the union over its values is declared.
"""
from __future__ import annotations

from dataclasses import dataclass

from pmarm_models.arm import THETA1_RANGE, THETA2_RANGE
from pmarm_models.equilibrium import THETA_EQ
from pmarm_models.muscle import P_MAX_KPA, P_MIN_KPA
from pmarm_models.signals import (
    CONTROLLER_INPUTS,
    CONTROLLER_OUTPUTS,
    PLANT_INPUTS,
    PLANT_OUTPUTS,
    TRAJECTORY_OUTPUTS,
)

from . import parameters as P

__all__ = ["UNITS", "DECLARED_TYPES", "Variable", "Interface", "PLANT", "CONTROLLER", "TRAJECTORY", "INTERFACES"]

# unit -> SI base-unit exponents and factor (value_SI = factor * value); FMI 2.0 BaseUnit
UNITS: dict[str, dict[str, float]] = {
    "1": {},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "m": {"m": 1},
    "m/s2": {"m": 1, "s": -2},
    "kg": {"kg": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "kPa": {"kg": 1, "m": -1, "s": -2, "factor": 1000.0},
    "N/kPa": {"m": 2, "factor": 0.001},
    "N/(m.kPa)": {"m": 1, "factor": 0.001},
    "N.s/(m.kPa)": {"m": 1, "s": 1, "factor": 0.001},
}

# declared type -> (quantity, unit); a Real variable with that unit gets that declaredType
DECLARED_TYPES: dict[str, tuple[str, str]] = {
    "Angle": ("Angle", "rad"),
    "AngularVelocity": ("AngularVelocity", "rad/s"),
    "AngularAcceleration": ("AngularAcceleration", "rad/s2"),
    "Length": ("Length", "m"),
    "Acceleration": ("Acceleration", "m/s2"),
    "Mass": ("Mass", "kg"),
    "Time": ("Time", "s"),
    "Force": ("Force", "N"),
    "Torque": ("Torque", "N.m"),
    "Pressure": ("Pressure", "kPa"),
}
_TYPE_OF_UNIT = {unit: name for name, (_, unit) in DECLARED_TYPES.items()}


@dataclass(frozen=True)
class Variable:
    """One ScalarVariable. ``start`` is given for parameters and inputs only."""

    name: str
    type: str  # Real | Integer | Boolean | String
    causality: str  # parameter | calculatedParameter | input | output
    variability: str  # fixed | discrete | continuous
    description: str
    unit: str | None = None
    start: P.Value | None = None
    min: float | None = None
    max: float | None = None
    depends: tuple[str, ...] | None = None
    initial_depends: tuple[str, ...] | None = None

    @property
    def declared_type(self) -> str | None:
        return _TYPE_OF_UNIT.get(self.unit) if self.type == "Real" else None


@dataclass(frozen=True)
class Interface:
    """The variables of one unit, in value-reference order."""

    model_name: str
    description: str
    variables: tuple[Variable, ...]

    def __post_init__(self) -> None:
        names = [v.name for v in self.variables]
        if len(set(names)) != len(names):
            raise RuntimeError(f"{self.model_name}: duplicate variable names")
        known = set(names)
        for v in self.variables:
            if v.type == "Real" and v.unit not in UNITS:
                raise RuntimeError(f"{self.model_name}.{v.name}: unit {v.unit!r} is not in UNITS")
            for d in (v.depends or ()) + (v.initial_depends or ()):
                if d not in known:
                    raise RuntimeError(f"{self.model_name}.{v.name} depends on unknown variable {d}")
            for d in v.depends or ():
                if self.variable(d).causality != "input":
                    raise RuntimeError(f"{self.model_name}.{v.name}: output dependency {d} is not an input")

    def variable(self, name: str) -> Variable:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(name)

    def of(self, causality: str) -> tuple[Variable, ...]:
        return tuple(v for v in self.variables if v.causality == causality)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.variables)


def _parameters(table: dict[str, P.Parameter]) -> list[Variable]:
    return [
        Variable(p.name, p.type, "parameter", "fixed", p.description, p.unit, p.default, p.min, p.max)
        for p in table.values()
    ]


def _inputs(signals: dict[str, tuple[str, str]], start: dict[str, float]) -> list[Variable]:
    return [
        Variable(n, "Real", "input", "continuous", d, u, float(start.get(n, 0.0)))
        for n, (u, d) in signals.items()
    ]


def _group(table: dict[str, P.Parameter], *prefixes: str) -> tuple[str, ...]:
    return tuple(n for n in table if n.startswith(prefixes))


# -- PMArmPlant ----------------------------------------------------------------------------

_PP = P.PLANT_PARAMETERS
_ARM = ("l1", "l2", "lc1", "lc2", "m1", "m2", "g")
_S_COEFF = ("length_unit",) + _group(_PP, "shoulder_")
_E_COEFF = ("length_unit",) + _group(_PP, "elbow_")
_EQ = ("nominal_from_equilibrium", "theta1_eq", "theta2_eq")
# P0ts: given, or (4.3) from P0bs, the pose, the gravity torque f1 and the shoulder muscles
_NOM_S = ("P0ts", "P0bs") + _EQ + ("l1", "lc1", "lc2", "m1", "m2", "g", "n_s", "r_s") + _S_COEFF
# P0be: given, or (4.8) from P0te, the pose, the gravity torque f2 and the elbow muscles
_NOM_E = ("P0be", "P0te") + _EQ + ("lc2", "m2", "g", "n_e", "r_e") + _E_COEFF


def _plant() -> Interface:
    v: list[Variable] = _inputs(PLANT_INPUTS, {})
    deps = {
        "theta1": ((), ("theta1_0",)),
        "theta2": ((), ("theta2_0",)),
        "dtheta1": ((), ("dtheta1_0",)),
        "dtheta2": ((), ("dtheta2_0",)),
        "x": ((), ("theta1_0", "theta2_0", "l1", "l2")),
        "y": ((), ("theta1_0", "theta2_0", "l1", "l2")),
        "P_bs": (("dp_s",), ("dp_s", "P0bs", "clamp_pressures")),
        "P_ts": (("dp_s",), ("dp_s", "clamp_pressures") + _NOM_S),
        "P_be": (("dp_e",), ("dp_e", "clamp_pressures") + _NOM_E),
        "P_te": (("dp_e",), ("dp_e", "P0te", "clamp_pressures")),
        "tau_s": (("dp_s",), ("dp_s", "theta1_0", "dtheta1_0", "clamp_pressures") + _NOM_S),
        "tau_e": (("dp_e",), ("dp_e", "theta2_0", "dtheta2_0", "clamp_pressures") + _NOM_E),
    }
    for name, (unit, description) in PLANT_OUTPUTS.items():
        d, i = deps[name]
        v.append(Variable(name, "Real", "output", "continuous", description, unit, depends=d, initial_depends=i))
    v.append(Variable(
        "pressure_in_band", "Boolean", "output", "discrete",
        f"all four commanded pressures lie in the valid band [{P_MIN_KPA}, {P_MAX_KPA}] kPa",
        depends=("dp_s", "dp_e"), initial_depends=("dp_s", "dp_e") + _NOM_S + _NOM_E,
    ))
    v += _parameters(_PP)
    v += _nominal_in_use("")
    return Interface(
        "PMArmPlant",
        "Two-link planar arm (A1) driven by four pneumatic-muscle groups (3.1)-(3.5), "
        "Lilly & Quesada; classical RK4 with the pressure differentials held over each step",
        _dedup(v),
    )


def _nominal_in_use(prefix: str) -> list[Variable]:
    """P0ts_used, P0be_used: the nominal pressures a unit works with (plant or controller model)."""
    return [
        Variable("P0ts_used", "Real", "calculatedParameter", "fixed",
                 f"{prefix}nominal shoulder tricep pressure in use: P0ts, or (4.3) when nominal_from_equilibrium",
                 "kPa", initial_depends=_NOM_S),
        Variable("P0be_used", "Real", "calculatedParameter", "fixed",
                 f"{prefix}nominal elbow bicep pressure in use: P0be, or (4.8) when nominal_from_equilibrium",
                 "kPa", initial_depends=_NOM_E),
    ]


# -- SlidingModeController -------------------------------------------------------------------

_CP = P.CONTROLLER_PARAMETERS
_SMC = P.LAW_PARAMETER_NAMES
_MODEL = tuple(n for n in _CP if n not in _SMC)
_C_INPUTS = tuple(CONTROLLER_INPUTS)
# (5.9) needs |ddtheta_r - a_hat| of both joints: ddtheta* , dtheta* and the state (not theta*)
_GAIN_INPUTS = tuple(n for n in _C_INPUTS if n not in ("theta1_ref", "theta2_ref"))


def _controller() -> Interface:
    start = {  # the equilibrium pose at rest, on the reference: Δp = 0 holds the arm
        "theta1": THETA_EQ[0], "theta2": THETA_EQ[1],
        "theta1_ref": THETA_EQ[0], "theta2_ref": THETA_EQ[1],
    }
    v: list[Variable] = _inputs(CONTROLLER_INPUTS, start)
    sigma = {
        i: tuple(f"{q}{i}{s}" for q in ("theta", "dtheta") for s in ("", "_ref")) for i in (1, 2)
    }
    deps = {
        "dp_s": (_C_INPUTS, _C_INPUTS + tuple(_CP)),
        "dp_e": (_C_INPUTS, _C_INPUTS + tuple(_CP)),
        "sigma1": (sigma[1], sigma[1] + ("mu1",)),
        "sigma2": (sigma[2], sigma[2] + ("mu2",)),
        # fixed gains depend on nothing; (5.9) ("bound") on the state and the reference rates
        "k1": (_GAIN_INPUTS, _GAIN_INPUTS + tuple(n for n in _SMC if not n.startswith("Gamma")) + _MODEL),
        "k2": (_GAIN_INPUTS, _GAIN_INPUTS + tuple(n for n in _SMC if not n.startswith("Gamma")) + _MODEL),
    }
    for name, (unit, description) in CONTROLLER_OUTPUTS.items():
        d, i = deps[name]
        v.append(Variable(name, "Real", "output", "continuous", description, unit, depends=d, initial_depends=i))
    v += _parameters(_CP)
    v += _nominal_in_use("controller model: ")
    return Interface(
        "SlidingModeController",
        "Two-input sliding-mode law with boundary layers (5.3)-(5.11), Lilly & Quesada; "
        "its own model of the arm and muscles, its own inflation status",
        _dedup(v),
    )


# -- TrajectorySource ------------------------------------------------------------------------

def _trajectory() -> Interface:
    ranges = {"theta1_ref": THETA1_RANGE, "theta2_ref": THETA2_RANGE}
    path = ("path", "path_file", "time_offset")
    v: list[Variable] = []
    for name, (unit, description) in TRAJECTORY_OUTPUTS.items():
        lo, hi = ranges.get(name, (None, None))
        i = path if name in ("x_ref", "y_ref") else path + ("l1", "l2")
        v.append(Variable(name, "Real", "output", "continuous", description, unit, None, lo, hi, (), i))
    v += _parameters(P.TRAJECTORY_PARAMETERS)
    return Interface(
        "TrajectorySource",
        "Section VI desired paths (6.2), (6.4), (6.5) or a sampled path, and the joint "
        "references through the inverse kinematics (A6) and the Jacobian",
        _dedup(v),
    )


def _dedup(v: list[Variable]) -> tuple[Variable, ...]:
    """Sort and de-duplicate every dependency list (in declaration order of the variables)."""
    order = {x.name: i for i, x in enumerate(v)}
    out = []
    for x in v:
        kw = {}
        for attr in ("depends", "initial_depends"):
            d = getattr(x, attr)
            if d is not None:
                kw[attr] = tuple(sorted(set(d), key=order.__getitem__))
        out.append(Variable(**{**x.__dict__, **kw}))
    return tuple(out)


PLANT = _plant()
CONTROLLER = _controller()
TRAJECTORY = _trajectory()
INTERFACES = {i.model_name: i for i in (PLANT, CONTROLLER, TRAJECTORY)}
