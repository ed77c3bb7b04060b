"""C FMUs from outside pythonfmu (tests/cfmus, built with cc by harness.cfmu) in our master.

Each runnable unit alone equals fmpy.simulate_fmu at the same step; FMI 2.0 and FMI 3.0
units mix in one system with every scalar type exchanged; what the master cannot run
(arrays, clocks, model exchange only) is refused with one line naming the component and
the variable; a chain of first-order lags equals its recurrence and costs O(N) calls a step.
"""
from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from harness.cosim.checks import plan_system
from harness.cosim.execution import Master
from harness.cosim.fmi3 import open_slave
from harness.cosim.system import Component, Connection, ExperimentSetup, System
from harness.engines.harness import record_list
from harness.errors import SystemCheckError

pytestmark = pytest.mark.integration

RUNNABLE = [("lag", 2), ("lag", 3), ("feedthrough", 2), ("feedthrough", 3), ("counter", 2), ("counter", 3),
            ("table", 2), ("table", 3)]
ALL_FMI3_TYPES = ["float64", "float32", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64",
                  "boolean", "string"]


def run(system: System, record: list[str] | None = None, algorithm: str = "gauss-seidel"):
    """``system`` run by our master with the slave of each unit's FMI version (inputs left
    unconnected keep their start values)."""
    slaves = {}
    try:
        for c in system.components:
            slaves[c.name] = open_slave(c.name, c.fmu)
        variables = {n: s.variables for n, s in slaves.items()}
        order = plan_system(system, variables, require_connected_inputs=False)
        master = Master(system, slaves, order, record or record_list(variables), algorithm)
    except BaseException:
        for s in slaves.values():
            s.free()
        raise
    return master.run()


def alone(fmu, stop=1.0, step=0.01, **starts) -> System:
    return System((Component("unit", fmu, starts),), (), ExperimentSetup(0.0, stop, step))


# -- every FMU is a valid FMU -----------------------------------------------------------
@pytest.mark.parametrize("model,version,options", [
    *[(m, v, {}) for m, v in RUNNABLE], ("gain_array", 3, {}), ("ticker", 3, {}),
    ("lag", 2, {"interfaces": ("ModelExchange",), "name": "LagME"}),
    ("lag", 3, {"interfaces": ("ModelExchange",), "name": "LagME"}),
])
def test_every_c_fmu_passes_fmpy_validation(c_fmu, model, version, options):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    fmu = c_fmu(model, version, **options)
    assert validate_fmu(str(fmu)) == []
    assert read_model_description(str(fmu)).fmiVersion == f"{version}.0"


# -- alone: our master equals fmpy.simulate_fmu ------------------------------------------
@pytest.mark.parametrize("model,version", RUNNABLE)
def test_alone_equals_fmpy_simulate_fmu(c_fmu, model, version):
    import fmpy

    fmu = c_fmu(model, version)
    ours = run(alone(fmu))
    ref = fmpy.simulate_fmu(str(fmu), stop_time=1.0, output_interval=0.01)
    assert ours.error is None
    np.testing.assert_allclose(ours.time, ref["time"], rtol=0, atol=1e-12)
    names = list(ref.dtype.names[1:])
    assert names and sorted(f"unit.{n}" for n in names) == sorted(ours.columns)  # every output recorded
    for n in names:
        np.testing.assert_allclose(ours.columns[f"unit.{n}"], ref[n].astype(float), rtol=0, atol=1e-12, err_msg=n)
    moving = [n for n in names if np.ptp(ref[n].astype(float)) > 0]
    assert moving or model == "feedthrough"  # the lag, the counter and the table change over time


def test_lag_alone_is_the_exact_step_response(c_fmu):
    ours = run(alone(c_fmu("lag", 3), T=0.25, k=3.0, u=0.5))
    t = ours.time
    np.testing.assert_allclose(ours.columns["unit.y"], 1.5 * (1 - np.exp(-t / 0.25)), rtol=0, atol=1e-12)


def test_table_reads_its_resource_file(c_fmu):
    for version in (2, 3):
        r = run(alone(c_fmu("table", version)))
        y = dict(zip(np.round(r.time, 9), r.columns["unit.y"]))
        assert (y[0.0], y[0.24], y[0.25], y[0.5], y[0.79], y[0.8], y[1.0]) == (1.5, 1.5, -2.0, 4.25, 4.25, 0.125, 0.125)
        assert set(r.columns["unit.rows"]) == {4.0}


@pytest.mark.parametrize("version,function", [(2, "fmi2ExitInitializationMode"), (3, "fmi3ExitInitializationMode")])
def test_a_unit_error_names_the_function_and_the_units_log_line(c_fmu, version, function, caplog):
    with caplog.at_level(logging.ERROR, logger="pmarm.fmu"):
        r = run(alone(c_fmu("table", version), file="missing.txt"))
    assert r.error.startswith(f"unit: {function} returned error")
    assert "cannot open the table" in r.error and r.error.endswith("missing.txt")
    assert [rec.name for rec in caplog.records] == ["pmarm.fmu.unit"]


# -- what the master refuses, before anything runs -----------------------------------------
@pytest.mark.parametrize("model,version,options,message", [
    ("gain_array", 3, {}, "unit.u: an array variable is not supported"),
    ("ticker", 3, {}, "unit.tick: a clock (the unit needs Event Mode) is not supported"),
    ("lag", 2, {"interfaces": ("ModelExchange",), "name": "LagME"},
     "component unit: LagME.fmu is a model-exchange-only FMU: pmarm is a co-simulation master"),
    ("lag", 3, {"interfaces": ("ModelExchange",), "name": "LagME"},
     "component unit: LagME.fmu is a model-exchange-only FMU: pmarm is a co-simulation master"),
])
def test_unsupported_units_are_refused_with_one_line(c_fmu, model, version, options, message):
    with pytest.raises(SystemCheckError) as info:
        run(alone(c_fmu(model, version, **options)))
    assert str(info.value).startswith(message) and "\n" not in str(info.value)


def test_fmpy_runs_the_refused_array_fmu(c_fmu):
    """The array FMU is a working unit (what pmarm refuses, fmpy runs): y = k u."""
    import fmpy

    r = fmpy.simulate_fmu(str(c_fmu("gain_array", 3)), stop_time=0.1, output_interval=0.05)
    np.testing.assert_array_equal(r["y"][-1], [2.5, -5.0, 1.25])


def test_a_connection_of_different_types_is_refused(c_fmu):
    a, b = c_fmu("feedthrough", 3), c_fmu("feedthrough", 2)
    comps = (Component("a", a), Component("b", b))
    bad = System(comps, (Connection("a", "out_float32", "b", "in_float64"),))
    with pytest.raises(SystemCheckError, match=r"a.out_float32 -> b.in_float64: type mismatch, Float32 output to "
                                               r"Real input"):
        run(bad)


# -- FMI 2.0 and FMI 3.0 in one system ------------------------------------------------------
def test_every_fmi3_type_crosses_a_connection(c_fmu):
    ft = c_fmu("feedthrough", 3)
    starts = {"in_float64": -0.125, "in_float32": 1.75, "in_int8": 100, "in_uint8": 7, "in_int16": 30000,
              "in_uint16": 65535, "in_int32": 123456789, "in_uint32": 3000000000, "in_int64": -(2 ** 40) - 3,
              "in_uint64": 2 ** 50 + 1, "in_boolean": False, "in_string": "seventeen chars.."}
    conns = tuple(Connection("a", f"out_{t}", "b", f"in_{t}") for t in ALL_FMI3_TYPES)
    r = run(System((Component("a", ft, starts), Component("b", ft)), conns, ExperimentSetup(0.0, 0.05, 0.01)))
    assert r.error is None
    for t in ALL_FMI3_TYPES[:-1]:
        assert set(r.columns[f"b.out_{t}"]) == {float(starts[f"in_{t}"])}, t
    assert set(r.columns["b.out_string_length"]) == {17.0}  # the string arrived (String is not recorded)
    assert "b.out_string" not in r.columns


def _lag_feed_lag(c_fmu, versions) -> System:
    """lag → feedthrough → lag, counter → feedthrough; the units' FMI versions as given."""
    v_lag1, v_ft, v_lag2, v_counter = versions
    comps = (Component("lag1", c_fmu("lag", v_lag1), {"T": 0.1, "u": 1.0}),
             Component("counter", c_fmu("counter", v_counter)),
             Component("ft", c_fmu("feedthrough", v_ft), {"in_string": "co-simulation"}),
             Component("lag2", c_fmu("lag", v_lag2), {"T": 0.3, "k": 0.5}))
    conns = (Connection("lag1", "y", "ft", "in_float64"), Connection("ft", "out_float64", "lag2", "u"),
             Connection("counter", "count", "ft", "in_int32"), Connection("counter", "odd", "ft", "in_boolean"))
    return System(comps, conns, ExperimentSetup(0.0, 1.0, 0.01))


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_mixed_fmi2_fmi3_chain_equals_the_all_fmi2_chain(c_fmu, algorithm):
    record = ["lag1.y", "ft.out_float64", "ft.out_int32", "ft.out_boolean", "ft.out_string_length", "lag2.y"]
    mixed = run(_lag_feed_lag(c_fmu, (2, 3, 2, 2)), record, algorithm)
    mixed2 = run(_lag_feed_lag(c_fmu, (3, 2, 3, 3)), record, algorithm)
    plain = run(_lag_feed_lag(c_fmu, (2, 2, 2, 2)), record, algorithm)
    assert mixed.error is mixed2.error is plain.error is None
    for name in record:
        np.testing.assert_array_equal(mixed.columns[name], plain.columns[name], err_msg=name)
        np.testing.assert_array_equal(mixed2.columns[name], plain.columns[name], err_msg=name)
    # 100 steps of 3 (Integer into Int32); Jacobi reads the feedthrough before it sees the last count
    assert mixed.columns["ft.out_int32"][-1] == (300.0 if algorithm == "gauss-seidel" else 297.0)
    np.testing.assert_array_equal(mixed.columns["ft.out_boolean"], mixed.columns["ft.out_int32"] % 2)
    assert set(mixed.columns["ft.out_string_length"]) == {13.0}
    assert mixed.columns["lag2.y"][-1] > 0.4  # the signal went through


# -- a chain of N lags: the recurrence, and O(N) calls per step -------------------------------
def lag_chain(c_fmu, n: int, stop: float = 1.0, step: float = 0.01, versions=(3,)) -> System:
    comps = tuple(Component(f"lag{i}", c_fmu("lag", versions[i % len(versions)]), {"T": 0.05 + 0.01 * i, "k": 1.0})
                  for i in range(n))
    conns = tuple(Connection(f"lag{i}", "y", f"lag{i + 1}", "u") for i in range(n - 1))
    return System(comps, conns, ExperimentSetup(0.0, stop, step))


def test_a_20_lag_chain_equals_its_recurrence(c_fmu):
    """Gauss–Seidel: lag i+1 steps from t_k with the output of lag i at t_k (no delay in
    the transfer, one step of the lag's own discretization)."""
    n, h, steps = 20, 0.01, 100
    r = run(lag_chain(c_fmu, n, versions=(2, 3)))
    assert r.error is None
    x = np.zeros(n)
    expected = [x.copy()]
    for _ in range(steps):
        u = np.concatenate([[1.0], x[:-1]])
        a = np.exp(-h / (0.05 + 0.01 * np.arange(n)))
        x = u + (x - u) * a
        expected.append(x.copy())
    expected = np.array(expected)
    for i in range(n):
        np.testing.assert_allclose(r.columns[f"lag{i}.y"], expected[:, i], rtol=0, atol=1e-12)
    assert 0 < r.columns["lag19.y"][-1] < r.columns["lag0.y"][-1] < 1


class _Counting:
    """A slave whose ports and steps count their FMI calls."""

    def __init__(self, slave, calls: list):
        self._s, self._calls = slave, calls
        self.name, self.variables = slave.name, slave.variables

    def __getattr__(self, name):
        return getattr(self._s, name)

    def do_step(self, t, h):
        self._calls[0] += 1
        self._s.do_step(t, h)

    def port(self, names):
        port, calls = self._s.port(names), self._calls

        class Counted:
            def __getattr__(self, a):
                return getattr(port, a)

            def __setattr__(self, a, v):
                setattr(port, a, v)

            def read(self):
                calls[0] += 1
                return port.read()

            def write(self):
                calls[0] += 1
                port.write()
        return Counted()


def _calls_per_step(c_fmu, n: int) -> float:
    system = lag_chain(c_fmu, n, stop=0.2)
    calls = [0]
    slaves = {c.name: _Counting(open_slave(c.name, c.fmu), calls) for c in system.components}
    variables = {k: s.variables for k, s in slaves.items()}
    master = Master(system, slaves, plan_system(system, variables, require_connected_inputs=False),
                    record_list(variables))
    before = []
    master.recorder.observe = (lambda k, f=master.recorder.observe: (before.append(calls[0]), f(k)))
    assert master.run().error is None
    return (before[-1] - before[1]) / (len(before) - 2)  # between the first and the last stepped row


def test_a_lag_chain_makes_a_linear_number_of_fmi_calls_per_step(c_fmu):
    per = {n: _calls_per_step(c_fmu, n) for n in (5, 10, 20)}
    assert per[20] - per[10] == 2 * (per[10] - per[5]) > 0  # a N + b: O(N)
    assert per[20] <= 3 * 20  # a doStep, a read and a write per unit at most
    assert math.isclose(per[20], 20 + 2 * 19 + 1)  # doSteps, reads for the transfers, writes, the last unit's read
