"""Checks of a system before anything runs, and the dependency order of its connections.

:func:`plan_system` rejects, with a message that names the variables: unknown
instances or variables, a source that is not an output, a target that is not an input,
type mismatches, an input fed twice, unconnected inputs, start values for unknown or
non-settable variables or that do not fit the variable (its FMI type: a finite Real, a
32-bit Integer, a Boolean, a String; its declared min and max), and algebraic loops (a cycle through direct-feedthrough
dependencies). It returns the connections in dependency order (harness.cosim.execution).
"""
from __future__ import annotations

import math
from graphlib import CycleError, TopologicalSorter

from ..errors import SystemCheckError
from .slave import VariableInfo
from .system import Connection, System

__all__ = ["SystemCheckError", "plan_system", "start_value_problem"]

FMI_INTEGER = (-2**31, 2**31 - 1)  # fmi2Integer is a 32-bit int


def plan_system(
    system: System, variables: dict[str, dict[str, VariableInfo]], require_connected_inputs: bool = True
) -> list[Connection]:
    """Validate ``system`` against the units' variables; connections in dependency order.

    require_connected_inputs: False for a description that may stay open (an SSP
    export): unconnected inputs keep their start values.
    """
    names = [c.name for c in system.components]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise SystemCheckError(f"duplicate instance name(s): {', '.join(sorted(dup))}")

    def var(inst: str, name: str, role: str) -> VariableInfo:
        if inst not in variables:
            raise SystemCheckError(f"{role} refers to unknown instance {inst!r} (instances: {', '.join(names)})")
        if name not in variables[inst]:
            raise SystemCheckError(f"{role}: instance {inst!r} has no variable {name!r}")
        return variables[inst][name]

    fed: dict[tuple[str, str], Connection] = {}
    for c in system.connections:
        s = var(c.source, c.source_variable, f"connection {c}")
        t = var(c.target, c.target_variable, f"connection {c}")
        if s.causality != "output":
            raise SystemCheckError(f"connection {c}: source {c.source}.{c.source_variable} is a {s.causality}, not an output")
        if t.causality != "input":
            raise SystemCheckError(f"connection {c}: target {c.target}.{c.target_variable} is a {t.causality}, not an input")
        if s.type != t.type:
            raise SystemCheckError(f"connection {c}: type mismatch, {s.type} output to {t.type} input")
        key = (c.target, c.target_variable)
        if key in fed:
            raise SystemCheckError(f"input {c.target}.{c.target_variable} is fed twice: by {fed[key]} and {c}")
        fed[key] = c

    for comp in system.components:
        for name, v in variables[comp.name].items():
            if require_connected_inputs and v.causality == "input" and (comp.name, name) not in fed:
                raise SystemCheckError(f"input {comp.name}.{name} is not connected")
        for name in comp.start_values:
            v = var(comp.name, name, f"start value of {comp.name}")
            if v.causality not in ("parameter", "input") or v.variability == "constant":
                raise SystemCheckError(
                    f"start value for {comp.name}.{name}: a {v.variability} {v.causality} cannot be set"
                )
            problem = start_value_problem(v, comp.start_values[name])
            if problem:
                raise SystemCheckError(f"start value for {comp.name}.{name}: {problem}")

    # variable graph: a connection into A.u must precede any connection out of A.y
    # when y depends directly on u
    graph: dict[Connection, set[Connection]] = {c: set() for c in system.connections}
    into = {(c.target, c.target_variable): c for c in system.connections}
    for c in system.connections:
        deps = variables[c.source][c.source_variable].depends_on
        for u in deps:
            if (c.source, u) in into:
                graph[c].add(into[(c.source, u)])
    ts = TopologicalSorter(graph)
    try:
        order = list(ts.static_order())
    except CycleError as exc:
        cycle = exc.args[1]
        raise SystemCheckError(
            "algebraic loop through direct feedthrough: " + " => ".join(str(c) for c in cycle)
        ) from None
    # keep connections of one (source, target) pair adjacent where the order allows
    return _group(order, graph)


def start_value_problem(v: VariableInfo, value) -> str | None:
    """Why ``value`` cannot be given to the variable ``v`` (its FMI type, its min/max), or None."""
    if v.type == "Real":
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        what = "a finite Real"
    elif v.type in ("Integer", "Enumeration"):
        ok = isinstance(value, int) and not isinstance(value, bool) and FMI_INTEGER[0] <= value <= FMI_INTEGER[1]
        what = f"a 32-bit {v.type} in [{FMI_INTEGER[0]}, {FMI_INTEGER[1]}]"
    elif v.type == "Boolean":
        ok, what = isinstance(value, bool), "a Boolean"
    else:
        ok, what = isinstance(value, str), "a String"
    if not ok:
        return f"{value!r} is not {what}"
    if v.type != "Boolean" and v.type != "String":
        if v.min is not None and value < v.min or v.max is not None and value > v.max:
            lo = "-inf" if v.min is None else f"{v.min:.6g}"
            hi = "inf" if v.max is None else f"{v.max:.6g}"
            return f"{value!r} is outside the declared range [{lo}, {hi}]"
    return None


def _group(order: list[Connection], graph: dict[Connection, set[Connection]]) -> list[Connection]:
    """A topological order that batches connections with the same (source, target)."""
    remaining = list(order)
    placed: set[Connection] = set()
    out: list[Connection] = []
    while remaining:
        ready = [c for c in remaining if graph[c] <= placed]
        head = ready[0]
        batch = [c for c in ready if (c.source, c.target) == (head.source, head.target)]
        for c in batch:
            out.append(c)
            placed.add(c)
            remaining.remove(c)
    return out
