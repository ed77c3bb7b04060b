"""The master algorithm with in-process mock slaves (no FMU): coupling semantics,
one-step delays, system checks, and clean stops on unit failures."""
from __future__ import annotations

from pathlib import Path

import pytest

from harness.cosim.checks import plan_system
from harness.errors import SystemCheckError
from harness.cosim.execution import Master
from harness.cosim.slave import VariableInfo
from harness.errors import SlaveError
from harness.cosim.system import Component, Connection, ExperimentSetup, System


class MockPort:
    def __init__(self, slave, names):
        self.slave, self.names = slave, names
        self.values = [0.0] * len(names)

    def read(self):
        for i, n in enumerate(self.names):
            self.values[i] = self.slave.get(n)
        return self.values

    def write(self):
        for n, v in zip(self.names, self.values):
            self.slave.inputs[n] = v


class MockSlave:
    """A unit with Real inputs/outputs; ``outputs(self)`` computes outputs.

    feedthrough: output -> inputs it depends on directly.
    """

    def __init__(self, name, inputs=(), outputs=(), feedthrough=None, fail_at=None):
        self.name = name
        self.inputs = {n: 0.0 for n in inputs}
        self.state = 0.0
        self.t = 0.0
        self.fail_at = fail_at
        self.freed = False
        self.calls: list[str] = []
        ft = feedthrough or {}
        self.variables = {}
        vr = 0
        for n in inputs:
            self.variables[n] = VariableInfo(n, vr, "Real", "input", "continuous")
            vr += 1
        for n in outputs:
            self.variables[n] = VariableInfo(n, vr, "Real", "output", "continuous", depends_on=tuple(ft.get(n, ())))
            vr += 1
        self.variables["p"] = VariableInfo("p", vr, "Real", "parameter", "fixed")

    def instantiate(self):
        self.calls.append("instantiate")

    def setup_experiment(self, t0, tstop):
        self.t = t0

    def enter_initialization_mode(self):
        self.calls.append("enter")

    def exit_initialization_mode(self):
        self.calls.append("exit")

    def port(self, names):
        return MockPort(self, names)

    def set_start(self, name, value):
        setattr(self, name, value)

    def do_step(self, t, h):
        if self.fail_at is not None and t >= self.fail_at - 1e-12:
            raise SlaveError(self.name, "fmi2DoStep", 3, "[error] boom: the state is not finite", time=t)
        self.step(t, h)
        self.t = t + h

    def step(self, t, h):
        pass

    def get(self, name):
        raise NotImplementedError

    def terminate(self):
        self.calls.append("terminate")

    def free(self):
        self.freed = True


class Clock(MockSlave):
    """y = t (its current time): no inputs."""

    def __init__(self, name="clock", **kw):
        super().__init__(name, outputs=("y",), **kw)

    def get(self, name):
        return self.t


class Adder(MockSlave):
    """y = u + 1, direct feedthrough."""

    def __init__(self, name):
        super().__init__(name, inputs=("u",), outputs=("y",), feedthrough={"y": ("u",)})

    def get(self, name):
        return self.inputs["u"] + 1.0


class Integrator(MockSlave):
    """x' = u (explicit Euler over the step), y = x: no feedthrough."""

    def __init__(self, name, **kw):
        super().__init__(name, inputs=("u",), outputs=("y",), **kw)

    def step(self, t, h):
        self.state += h * self.inputs["u"]

    def get(self, name):
        return self.state


def _run(slaves, conns, algorithm="gauss-seidel", n=10, h=0.1, record=None):
    system = System(
        tuple(Component(s.name, Path(f"{s.name}.fmu")) for s in slaves),
        tuple(conns),
        ExperimentSetup(0.0, n * h, h),
    )
    by_name = {s.name: s for s in slaves}
    order = plan_system(system, {s.name: s.variables for s in slaves})
    rec = record or [f"{s.name}.y" for s in slaves]
    return Master(system, by_name, order, rec, algorithm).run()


def _chain(n_adders):
    slaves = [Clock()] + [Adder(f"a{i}") for i in range(n_adders)]
    conns = [Connection(slaves[i].name, "y", slaves[i + 1].name, "u") for i in range(n_adders)]
    return slaves, conns


def test_gauss_seidel_propagates_a_feedthrough_chain_without_delay():
    slaves, conns = _chain(10)
    r = _run(slaves, conns, "gauss-seidel")
    t = r.time
    assert r["a9.y"] == pytest.approx(t + 10.0, abs=1e-12)


def test_jacobi_delays_each_feedthrough_link_by_one_step():
    # 10 chained adders: the end of the chain sees the clock 10 steps late
    slaves, conns = _chain(10)
    r = _run(slaves, conns, "jacobi", n=20)
    t, h = r.time, 0.1
    y = r["a9.y"]
    # initialization propagates fully (y_0 = 10); after that each link adds one step
    assert y[0] == pytest.approx(10.0, abs=1e-12)
    for k in range(10, len(t)):
        assert y[k] == pytest.approx(t[k] - 10 * h + 10.0, abs=1e-12)
    assert y[5] != pytest.approx(t[5] + 10.0)  # not the Gauss-Seidel answer


def test_feedback_loop_integrator_gauss_seidel_vs_jacobi():
    # x' = -x through an integrator and a feedthrough gain (u = -y): no algebraic loop
    class Neg(MockSlave):
        def __init__(self):
            super().__init__("neg", inputs=("u",), outputs=("y",), feedthrough={"y": ("u",)})

        def get(self, name):
            return -self.inputs["u"]

    integ, neg = Integrator("int"), Neg()
    integ.state = 1.0
    conns = [Connection("int", "y", "neg", "u"), Connection("neg", "y", "int", "u")]
    h, n = 0.1, 10
    gs = _run([integ, neg], conns, "gauss-seidel", n=n, h=h, record=["int.y"])
    # Gauss-Seidel: explicit Euler x_{k+1} = (1 - h) x_k
    assert gs["int.y"] == pytest.approx([(1 - h) ** k for k in range(n + 1)], abs=1e-12)
    integ2, neg2 = Integrator("int"), Neg()
    integ2.state = 1.0
    ja = _run([integ2, neg2], conns, "jacobi", n=n, h=h, record=["int.y"])
    # Jacobi: x_{k+1} = x_k - h x_{k-1} (one-step delay), x_1 = (1 - h) x_0
    x = [1.0, 1 - h]
    for _ in range(n - 1):
        x.append(x[-1] - h * x[-2])
    assert ja["int.y"] == pytest.approx(x, abs=1e-12)


def test_time_is_counted_in_whole_steps():
    slaves, conns = _chain(1)
    r = _run(slaves, conns, n=1000, h=0.001)
    assert r.time[-1] == 1.0  # exactly t0 + 1000 * 0.001 as computed by k*h
    assert all(r.time[k] == k * 0.001 for k in range(1001))


def test_failure_mid_run_stops_cleanly_with_partial_results():
    integ = Integrator("int", fail_at=0.5)
    clock = Clock()
    r = _run([clock, integ], [Connection("clock", "y", "int", "u")], n=10, h=0.1)
    assert r.error is not None
    assert "int: fmi2DoStep returned error at t = 0.5 s" in r.error
    assert "boom" in r.error
    assert len(r.time) == 6  # t = 0 .. 0.5 recorded
    assert clock.freed and integ.freed
    assert "terminate" in clock.calls


@pytest.mark.parametrize(
    "conns, match",
    [
        ([Connection("clock", "y", "nobody", "u")], "unknown instance 'nobody'"),
        ([Connection("clock", "z", "a0", "u")], "has no variable 'z'"),
        ([Connection("a0", "u", "clock", "y")], "is a input, not an output|not an output"),
        ([Connection("clock", "y", "a0", "y")], "not an input"),
        ([], "input a0.u is not connected"),
        ([Connection("clock", "y", "a0", "u"), Connection("a0", "y", "a0", "u")], "fed twice"),
    ],
)
def test_system_checks_name_the_bad_wiring(conns, match):
    clock, a0 = Clock(), Adder("a0")
    system = System((Component("clock", Path("c.fmu")), Component("a0", Path("a.fmu"))), tuple(conns))
    with pytest.raises(SystemCheckError, match=match):
        plan_system(system, {"clock": clock.variables, "a0": a0.variables})


def test_algebraic_loop_is_rejected_naming_the_cycle():
    a, b = Adder("a"), Adder("b")
    system = System(
        (Component("a", Path("a.fmu")), Component("b", Path("b.fmu"))),
        (Connection("a", "y", "b", "u"), Connection("b", "y", "a", "u")),
    )
    with pytest.raises(SystemCheckError, match=r"algebraic loop.*a\.y -> b\.u.*b\.y -> a\.u|algebraic loop.*b\.y -> a\.u.*a\.y -> b\.u"):
        plan_system(system, {"a": a.variables, "b": b.variables})


def test_type_mismatch_is_rejected():
    clock, a0 = Clock(), Adder("a0")
    a0.variables["u"] = VariableInfo("u", 0, "Integer", "input", "discrete")
    system = System((Component("clock", Path("c.fmu")), Component("a0", Path("a.fmu"))), (Connection("clock", "y", "a0", "u"),))
    with pytest.raises(SystemCheckError, match="type mismatch, Real output to Integer input"):
        plan_system(system, {"clock": clock.variables, "a0": a0.variables})


def test_start_value_for_an_output_is_rejected():
    clock = Clock()
    system = System((Component("clock", Path("c.fmu"), {"y": 1.0}),), ())
    with pytest.raises(SystemCheckError, match="start value for clock.y"):
        plan_system(system, {"clock": clock.variables})


def test_a_large_record_streams_to_a_file_with_the_same_rows(monkeypatch):
    import numpy as np

    from harness.cosim import observers

    in_memory = _run(*_chain(3), n=50)
    monkeypatch.setattr(observers, "IN_MEMORY_BYTES", 0)  # every record "large"
    on_disk = _run(*_chain(3), n=50)
    assert all(isinstance(v, np.memmap) for v in on_disk.columns.values())
    assert not any(isinstance(v, np.memmap) for v in in_memory.columns.values())
    assert list(on_disk.columns) == list(in_memory.columns)
    for k in in_memory.columns:
        assert np.array_equal(on_disk[k], in_memory[k])
