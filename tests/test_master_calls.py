"""The master's exchange (harness.cosim.exchange) makes fewer calls than a plain
read-copy-write per connection and gives exactly its values: checked against a plain
master written out here, with mock units shaped like the paper's (a source, a controller
with direct feedthrough, a plant whose outputs partly depend on its input)."""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from harness.cosim.checks import plan_system
from harness.cosim.exchange import Exchange, _runs
from harness.cosim.execution import Master
from harness.cosim.slave import VariableInfo
from harness.cosim.system import Component, Connection, ExperimentSetup, System


class Port:
    def __init__(self, unit, names):
        self.unit, self.names, self.values = unit, list(names), [0.0] * len(names)

    def read(self):
        self.unit.reads += 1
        self.values[:] = [self.unit.get(n) for n in self.names]
        return self.values

    def write(self):
        self.unit.writes += 1
        for n, v in zip(self.names, self.values):
            self.unit.inputs[n] = v


class Unit:
    def __init__(self, name, inputs, outputs):
        self.name, self.inputs, self.state, self.t = name, {n: 0.0 for n in inputs}, 0.3, 0.0
        self.reads = self.writes = 0
        self.variables = {n: VariableInfo(n, i, "Real", "input", "continuous") for i, n in enumerate(inputs)}
        for n, deps in outputs.items():
            self.variables[n] = VariableInfo(n, len(self.variables), "Real", "output", "continuous", depends_on=deps)

    def port(self, names):
        return Port(self, names)

    def instantiate(self): ...
    def setup_experiment(self, t0, stop): self.t = t0
    def enter_initialization_mode(self): ...
    def exit_initialization_mode(self): ...
    def set_start(self, name, value): ...
    def terminate(self): ...
    def free(self): ...

    def do_step(self, t, h):
        self.step(h)
        self.t = t + h

    def step(self, h): ...


class Source(Unit):
    def __init__(self):
        super().__init__("src", (), {"a": (), "b": ()})

    def get(self, n):
        return math.sin(self.t) if n == "a" else math.cos(3 * self.t)


class Controller(Unit):
    def __init__(self):
        deps = ("ra", "rb", "x")
        super().__init__("ctrl", deps, {"u": deps, "s": ("ra", "x")})

    def get(self, n):
        i = self.inputs
        return 2.0 * (i["ra"] - i["x"]) + i["rb"] if n == "u" else i["ra"] * i["x"] + self.state

    def step(self, h):
        self.state += h * self.inputs["x"]


class Plant(Unit):
    def __init__(self):
        super().__init__("plant", ("u",), {"x": (), "p": ("u",), "q": ()})

    def get(self, n):
        return {"x": self.state, "p": 2.0 * self.inputs["u"] + self.state, "q": self.state ** 2}[n]

    def step(self, h):
        self.state += h * (self.inputs["u"] - self.state)


CONNECTIONS = (Connection("src", "a", "ctrl", "ra"), Connection("src", "b", "ctrl", "rb"),
               Connection("plant", "x", "ctrl", "x"), Connection("ctrl", "u", "plant", "u"))
RECORD = ["src.a", "src.b", "ctrl.u", "ctrl.s", "plant.x", "plant.p", "plant.q"]
N, H = 40, 0.05


def _units():
    return {u.name: u for u in (Source(), Controller(), Plant())}


def _system(units):
    return System(tuple(Component(n, Path(f"{n}.fmu")) for n in units), CONNECTIONS, ExperimentSetup(0.0, N * H, H))


def _plain(algorithm: str) -> list[list[float]]:
    """The rows of a master that reads, copies and writes every connection on its own and
    reads every recorded output again for the row."""
    units = _units()
    order = plan_system(_system(units), {n: u.variables for n, u in units.items()})

    def transfer(c):
        units[c.target].inputs[c.target_variable] = units[c.source].get(c.source_variable)

    def row():
        return [units[name.split(".")[0]].get(name.split(".")[1]) for name in RECORD]

    for c in order:  # initialization: twice, as the master does
        transfer(c)
    for c in order:
        transfer(c)
    rows = [row()]
    for k in range(N):
        for u in units.values():
            u.do_step(k * H, H)
        if algorithm == "gauss-seidel":
            for c in order:
                transfer(c)
            rows.append(row())
        else:
            values = [(c, units[c.source].get(c.source_variable)) for c in order]
            rows.append(row())
            for c, v in values:
                units[c.target].inputs[c.target_variable] = v
    return rows


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_the_exchange_gives_the_values_of_a_plain_master(algorithm):
    units = _units()
    system = _system(units)
    order = plan_system(system, {n: u.variables for n, u in units.items()})
    result = Master(system, units, order, RECORD, algorithm).run()
    assert result.error is None
    expected = _plain(algorithm)
    got = [[float(result[name][k]) for name in RECORD] for k in range(N + 1)]
    assert got == expected  # exactly: the same arithmetic on the same values


def test_gauss_seidel_reads_each_unit_once_unless_its_inputs_changed():
    units = _units()
    system = _system(units)
    order = plan_system(system, {n: u.variables for n, u in units.items()})
    ex = Exchange(units, order, {("src", "Real"): ["a", "b"], ("ctrl", "Real"): ["u", "s"],
                                 ("plant", "Real"): ["x", "p", "q"]})
    ex.gauss_seidel()
    ex.for_record()
    # the source and the controller once; the plant before and after its input is written
    assert {n: (u.reads, u.writes) for n, u in units.items()} == {"src": (1, 0), "ctrl": (1, 1), "plant": (2, 1)}
    assert units["plant"].inputs["u"] == units["ctrl"].get("u")  # the command of this moment


def test_runs_of_neighbouring_values_are_copied_as_slices():
    assert _runs([(0, 0), (1, 1), (2, 2), (5, 3), (6, 4), (0, 7)]) == [(0, 0, 3), (5, 3, 2), (0, 7, 1)]
