"""Every value given to a unit is checked against its FMI type and declared range before
anything runs: by the system check for any FMU (harness.cosim.checks, from the
modelDescription's types and min/max) and by the scenario for the pmarm units on every
engine (fmus.start_values.check_start_values), one ``error:`` line, exit 2, no files.
"""
from __future__ import annotations

import pytest
from click.testing import CliRunner

from harness.cli import cli
from harness.cosim.checks import plan_system
from harness.cosim.slave import VariableInfo
from harness.cosim.system import Component, System
from harness.errors import SystemCheckError
from harness.scenario import ScenarioError, scenario_from_dict

_VARS = {
    "n": VariableInfo("n", 0, "Integer", "parameter", "fixed", min=1.0),
    "x": VariableInfo("x", 1, "Real", "parameter", "fixed", min=0.0, max=2.0),
    "b": VariableInfo("b", 2, "Boolean", "parameter", "fixed"),
    "s": VariableInfo("s", 3, "String", "parameter", "fixed"),
    "u": VariableInfo("u", 4, "Real", "input", "continuous"),
}
SYSTEM_CASES = {  # case: (variable, value, what the message says)
    "integer wraps at 32 bits": ("n", 4294967302, "does not fit an Integer [-2147483648, 2147483647]"),
    "integer below min": ("n", 0, "outside the declared range [1, inf]"),
    "integer as a bool": ("n", True, "is not integral"),
    "integer with a fraction": ("n", 1.5, "is not integral"),
    "real above max": ("x", 2.5, "outside the declared range [0, 2]"),
    "real not finite": ("x", float("inf"), "is non-finite"),
    "real as a string": ("x", "1.0", "is not a Real"),
    "boolean as a number": ("b", 1, "is not a Boolean"),
    "string as a number": ("s", 3, "is not a String"),
    "input not finite": ("u", float("nan"), "is non-finite"),
}


def _system(name: str, value) -> System:
    return System((Component("unit", "unit.fmu", {name: value}),), ())


@pytest.mark.parametrize("case", SYSTEM_CASES)
def test_a_start_value_that_does_not_fit_its_variable_is_refused(case):
    name, value, says = SYSTEM_CASES[case]
    with pytest.raises(SystemCheckError) as exc:
        plan_system(_system(name, value), {"unit": _VARS}, require_connected_inputs=False)
    message = str(exc.value)
    assert message.startswith(f"start value for unit.{name}: ") and says in message and "\n" not in message


@pytest.mark.parametrize("name,value", [("n", 2**31 - 1), ("x", 2.0), ("x", 0), ("b", False), ("s", ""), ("u", -1e9)])
def test_values_that_fit_pass(name, value):
    plan_system(_system(name, value), {"unit": _VARS}, require_connected_inputs=False)


SCENARIO_CASES = {  # case: (scenario, what the message names)
    "n_s wraps at 32 bits": ({"actuator": {"n_s": 4294967302}}, "n_s must be a whole number in [-2147483648"),
    "n_e wraps to a negative": ({"actuator": {"n_e": 2**32 - 2}}, "n_e must be a whole number"),
    "n_s one past int32": ({"actuator": {"n_s": 2**31}}, "n_s must be a whole number"),
}


@pytest.mark.parametrize("case", SCENARIO_CASES)
def test_the_scenario_refuses_what_a_unit_cannot_take(case):
    data, says = SCENARIO_CASES[case]
    with pytest.raises(ScenarioError, match=says.replace("[", r"\[")):
        scenario_from_dict(data)


@pytest.mark.parametrize("engine", ["harness", "reference", "libcosim", "ecos"])
def test_every_engine_refuses_before_simulating(engine, tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text("[actuator]\nn_s = 4294967302\n")
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["run", str(scenario), "--engine", engine, "--no-plots", "--out", str(out)])
    assert r.exit_code == 2, r.output
    lines = [line for line in r.output.splitlines() if line]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "n_s" in lines[0], r.output
    assert not out.exists()
