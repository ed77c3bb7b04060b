"""harness.cfmu's builder (cache by content, one-line errors) and the master's refusals by
variable (harness.cosim.checks.check_supported), without running a unit."""
from __future__ import annotations

import shutil
import zipfile

import pytest

from harness.cfmu import CfmuError, build_fmu, load_model
from harness.cosim.checks import check_supported
from harness.cosim.slave import VariableInfo, exchange_type
from harness.errors import SystemCheckError

from tests.conftest import CFMUS


@pytest.fixture
def lag_copy(tmp_path):
    from harness.crosscheck.native import find_cc

    if find_cc() is None:
        pytest.skip("no C compiler")
    return shutil.copytree(CFMUS / "lag", tmp_path / "lag")


def test_a_build_is_cached_by_content(lag_copy, tmp_path):
    cache = tmp_path / "cache"
    first = build_fmu(lag_copy, 3, cache=cache)
    stamp = first.stat().st_mtime_ns
    assert build_fmu(lag_copy, 3, cache=cache) == first and first.stat().st_mtime_ns == stamp  # not rebuilt
    (lag_copy / "model.c").write_text((lag_copy / "model.c").read_text() + "\n/* changed */\n")
    second = build_fmu(lag_copy, 3, cache=cache)
    assert second != first and second.is_file()
    assert build_fmu(lag_copy, 2, cache=cache) not in (first, second)
    names = zipfile.ZipFile(second).namelist()
    assert set(names) == {"modelDescription.xml", "binaries/x86_64-linux/Lag.so"}
    assert "binaries/linux64/Lag.so" in zipfile.ZipFile(build_fmu(lag_copy, 2, cache=cache)).namelist()


def test_resources_go_into_the_fmu(c_fmu):
    names = zipfile.ZipFile(c_fmu("table", 2)).namelist()
    assert "resources/table.txt" in names


def test_a_model_that_does_not_compile_is_one_line(lag_copy, tmp_path):
    (lag_copy / "model.c").write_text("int cfmu_setup(CfmuInstance *c) { return undefined_name; }\n")
    with pytest.raises(CfmuError, match=r"^compiling .*model\.c \(FMI 3\.0\) failed: .*error") as info:
        build_fmu(lag_copy, 3, cache=tmp_path / "cache")
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("edit,message", [
    (('type = "Float64"\ncausality = "parameter"\nstart = 0.2', 'type = "Float16"\ncausality = "parameter"\nstart = 0.2'),
     "T: type must be one of"),
    (('name = "u"\ntype = "Float64"', 'name = "u"\ntype = "UInt16"'), "u: a UInt16 (or array, or clocked) variable is FMI 3.0 only"),
    (('depends = ["x"]', 'depends = ["nothing"]'), "y refers to an unknown variable 'nothing'"),
    (('unit = "s"', 'unit = "furlong"'), "the unit 'furlong' of T is not in [units]"),
])
def test_a_bad_model_toml_is_one_line(tmp_path, edit, message):
    folder = shutil.copytree(CFMUS / "lag", tmp_path / "lag")
    text = (folder / "model.toml").read_text()
    assert edit[0] in text
    (folder / "model.toml").write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(CfmuError) as info:
        load_model(folder)
    assert message in str(info.value) and str(info.value).startswith(str(folder / "model.toml"))


def _var(name, type="Float64", causality="output", dimensions=0, clocked=False):
    return VariableInfo(name, 1, type, causality, "discrete", dimensions=dimensions, clocked=clocked)


@pytest.mark.parametrize("variable,message", [
    (_var("b", "Binary", "input"), "unit.b: a Binary variable is not supported"),
    (_var("a", dimensions=2), "unit.a: an array variable is not supported"),
    (_var("c", "Clock", "local"), "unit.c: a clock (the unit needs Event Mode) is not supported"),
    (_var("d", "Int32", clocked=True), "unit.d: a clocked variable is not supported"),
])
def test_what_the_master_cannot_exchange_is_named(variable, message):
    with pytest.raises(SystemCheckError, match=message.replace("(", r"\(").replace(")", r"\)")):
        check_supported("unit", {"ok": _var("ok"), variable.name: variable})


def test_local_arrays_and_binaries_are_no_obstacle():
    check_supported("unit", {"a": _var("a", causality="local", dimensions=1),
                             "b": _var("b", "Binary", "local"), "y": _var("y", "UInt64")})


def test_fmi2_and_fmi3_types_that_hold_the_same_values_are_one():
    assert exchange_type("Real") == exchange_type("Float64") and exchange_type("Integer") == exchange_type("Int32")
    assert len({exchange_type(t) for t in ("Float32", "Float64", "Int64", "Boolean", "String", "Enumeration")}) == 6
