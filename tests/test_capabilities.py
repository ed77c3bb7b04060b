"""Engines are told apart by what they can do, never by their names.

The registry (harness/engines/__init__.py) and the command line (harness/cli) are the only
places that name engines; everywhere else a caller asks :func:`harness.engines.capabilities`.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

from harness.engines import CAPABILITIES, ENGINES, Capabilities, capabilities
from harness.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
ALLOWED = ("harness/cli/", "harness/engines/__init__.py")
NAMES = set(ENGINES) | {"batch"}  # the sweep's chunk engine is an engine name too


def _literals(node) -> list[str]:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return [node.value]
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return [v for e in node.elts for v in _literals(e)]
    return []


def name_comparisons(source: str) -> list[tuple[int, str]]:
    """(line, engine name) of every comparison of something with an engine name literal
    (==, !=, in, not in, and match cases)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare) and any(isinstance(op, (ast.Eq, ast.NotEq, ast.In, ast.NotIn)) for op in node.ops):
            for side in (node.left, *node.comparators):
                found += [(node.lineno, v) for v in _literals(side) if v in NAMES]
        elif isinstance(node, ast.MatchValue):
            found += [(node.lineno, v) for v in _literals(node.value) if v in NAMES]
    return found


def test_the_check_finds_a_comparison_of_engine_names():
    assert name_comparisons('if engine == "harness":\n    pass\n') == [(1, "harness")]
    assert name_comparisons('x = a if e != "reference" else b\n') == [(1, "reference")]
    assert name_comparisons('ok = e in ("libcosim", "ecos")\n') == [(1, "libcosim"), (1, "ecos")]
    assert name_comparisons('match e:\n    case "batch":\n        pass\n') == [(2, "batch")]
    assert name_comparisons('for name in ("ecos", "proxyfmu"):\n    pass\nrun("harness")\n') == []


def test_no_engine_name_is_compared_outside_the_registry_and_the_cli():
    offenders = []
    for path in sorted((ROOT / "harness").rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        if rel.startswith(ALLOWED):
            continue
        offenders += [f"{rel}:{line}: compares with {name!r}" for line, name in name_comparisons(path.read_text())]
    assert not offenders, "ask harness.engines.capabilities instead:\n" + "\n".join(offenders)


def test_every_engine_declares_its_capabilities():
    assert set(CAPABILITIES) == set(ENGINES)
    for name in ENGINES:
        caps = capabilities(name)
        assert isinstance(caps, Capabilities)
        assert caps.couplings and set(caps.couplings) <= {"gauss-seidel", "jacobi"}
        assert caps.uses_fmus == bool(caps.fmi_versions), name
        assert caps.runs_ssp <= caps.uses_fmus, name  # an SSP names FMUs


def test_an_unknown_engine_is_a_user_error_naming_the_choices():
    with pytest.raises(ScenarioError, match=r"unknown engine 'nope': expected harness, reference, libcosim, ecos"):
        capabilities("nope")


def test_the_foreign_engines_record_what_they_declare():
    from harness.engines import ecos, libcosim

    assert libcosim.RECORDS == capabilities("libcosim").record_types == ("Real", "Integer")
    assert ecos.RECORDS == capabilities("ecos").record_types == ("Real", "Integer", "Boolean")


def test_our_master_declares_what_its_recorder_records_of_fmi_2_and_3_units():
    from harness.cosim.observers import RECORDABLE_TYPES

    caps = capabilities("harness")
    assert caps.fmi_versions == ("2.0", "3.0")
    assert caps.record_types == RECORDABLE_TYPES  # the FMI 2.0 and 3.0 number types
