"""Every output of the three units in every engine's Result, also from an engine that
cannot record some of their types: those are derived from variables it can record.

:func:`recording_plan` says what such an engine records, :func:`with_all_outputs`
completes its Result (:data:`DERIVED_OUTPUTS`: column → its sources and how it follows
from them); what cannot be derived is all NaN (docs/EXCHANGE.md, per engine).
"""
from __future__ import annotations

from pmarm_models.reference import ClosedLoop

from ..paper import output_names, output_type

__all__ = ["DERIVED_OUTPUTS", "recording_plan", "pressure_in_band", "with_all_outputs"]


def recording_plan(types: tuple[str, ...]) -> list[str]:
    """What an engine that records only variables of ``types`` records of the paper's
    system: every output of those types, and the variables the others are derived from."""
    record = [n for n in output_names() if output_type(n) in types]
    for column, (sources, _) in DERIVED_OUTPUTS.items():
        if output_type(column) not in types:
            record += [s for s in sources if s not in record]
    return record


def pressure_in_band(loop: ClosedLoop, dp_s, dp_e) -> list[float]:
    """plant.pressure_in_band (1.0 / 0.0) for the pressure differentials the plant holds
    (``pmarm_models.plant.in_band`` of the commanded pressures (3.4)–(3.5), before any clamp)."""
    from pmarm_models.actuation import pressures
    from pmarm_models.plant import in_band

    nominal = loop.plant.nominal
    return [float(in_band(pressures(nominal, (a, b)))) for a, b in zip(dp_s, dp_e)]


# outputs an engine that cannot record their type gets from variables it can record:
# column -> (the variables it is computed from, f(loop, *their columns))
DERIVED_OUTPUTS = {"plant.pressure_in_band": (("plant.dp_s", "plant.dp_e"), pressure_in_band)}


def with_all_outputs(result, loop: ClosedLoop):
    """``result`` with the columns of :func:`output_names`, in that order.

    An output the engine could not record is computed from the variables of
    :data:`DERIVED_OUTPUTS` it recorded instead (which are then dropped); one that
    cannot be computed either is all NaN (documented per engine in docs/EXCHANGE.md).
    """
    import numpy as np

    from ..results import Result

    cols, units = {}, {}
    for name in output_names():
        if name in result.columns:
            cols[name], units[name] = result.columns[name], result.units.get(name, "")
        elif name in DERIVED_OUTPUTS and all(s in result.columns for s in DERIVED_OUTPUTS[name][0]):
            sources, derive = DERIVED_OUTPUTS[name]
            cols[name] = np.asarray(derive(loop, *(result.columns[s] for s in sources)), dtype=float)
            units[name] = ""
        else:
            cols[name], units[name] = np.full(len(result.time), np.nan), ""
    return Result(result.time, cols, units, result.engine, result.error, result.interrupted)
