"""The layering goals of ARCHITECTURE.md, read from the sources with ``ast``:

no import cycle among the project's modules nor among the subpackages and top-level
modules of ``harness/`` (a.x → b.y and b.z → a.w is a cycle of the packages a and b
even when no module imports itself back), click and tqdm only in ``harness/cli``,
modules of at most 450 lines (vendored FMI headers are not Python) and functions of at
most 80. A synthetic tree proves the checks can fail.
"""
from __future__ import annotations

import ast
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("pmarm_models", "fmus", "harness")
MAX_MODULE_LINES = 450
MAX_FUNCTION_LINES = 80
UI_LIBRARIES = ("click", "tqdm")


def modules(root: Path) -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for p in sorted((root / pkg).rglob("*.py")):
            name = ".".join(p.relative_to(root).with_suffix("").parts)
            out[name.removesuffix(".__init__")] = p
    return out


def imports(name: str, path: Path, tree: ast.AST) -> set[str]:
    """Every module name ``name`` imports (absolute, with relative imports resolved)."""
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package[: len(package) - (node.level - 1)]
                base = ".".join(parts + ([base] if base else []))
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names)
    return out


def graph(root: Path) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """(module → project modules it imports, module → UI libraries it imports)."""
    mods = modules(root)
    deps: dict[str, set[str]] = {}
    ui: dict[str, set[str]] = {}
    for m, path in mods.items():
        names = imports(m, path, ast.parse(path.read_text()))
        ui[m] = {n.split(".")[0] for n in names} & set(UI_LIBRARIES)
        found = set()
        for n in names:
            while n:
                if n in mods:
                    if n != m and not m.startswith(n + "."):  # a module importing its own package: not a cycle
                        found.add(n)
                    break
                n = n.rpartition(".")[0]
        deps[m] = found
    return deps, ui


def cycle(deps: dict[str, set[str]]) -> list[str] | None:
    try:
        list(TopologicalSorter(deps).static_order())
    except CycleError as exc:
        return exc.args[1]
    return None


def package_graph(deps: dict[str, set[str]]) -> dict[str, set[str]]:
    """The import graph of harness/'s units (its subpackages and top-level modules:
    ``harness.sweep.plan`` is ``harness.sweep``), without a unit's imports of itself."""
    def unit(m: str) -> str | None:
        parts = m.split(".")
        return ".".join(parts[:2]) if parts[0] == "harness" and len(parts) > 1 else None

    out: dict[str, set[str]] = {}
    for m, ds in deps.items():
        if unit(m) is not None:
            out.setdefault(unit(m), set()).update(u for u in map(unit, ds) if u is not None and u != unit(m))
    return out


def long_functions(root: Path) -> list[tuple[str, int]]:
    out = []
    for m, path in modules(root).items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    out.append((f"{m}.{node.name}", n))
    return out


def test_no_import_cycle():
    deps, _ = graph(ROOT)
    assert len(deps) > 40
    assert cycle(deps) is None


def test_no_package_cycle_in_harness():
    units = package_graph(graph(ROOT)[0])
    assert "harness.batch" in units["harness.sweep"]  # the check sees the imports between packages
    assert cycle(units) is None


def test_the_package_check_finds_a_cycle_no_module_check_sees(tmp_path):
    for p in ("pmarm_models", "fmus", "harness/p", "harness/q"):
        (tmp_path / p).mkdir(parents=True)
    for p in ("harness", "harness/p", "harness/q"):
        (tmp_path / p / "__init__.py").write_text("")
    (tmp_path / "harness/p/a.py").write_text("from ..q import b\n")
    (tmp_path / "harness/q/b.py").write_text("x = 1\n")
    (tmp_path / "harness/q/c.py").write_text("from harness.p.d import y\n")
    (tmp_path / "harness/p/d.py").write_text("y = 2\n")
    (tmp_path / "harness/top.py").write_text("from .p import a\n")
    deps, _ = graph(tmp_path)
    assert cycle(deps) is None  # no module imports itself back
    units = package_graph(deps)
    assert units["harness.p"] == {"harness.q"} and units["harness.top"] == {"harness.p"}
    assert sorted(set(cycle(units))) == ["harness.p", "harness.q"]


def test_click_and_tqdm_only_in_the_cli():
    _, ui = graph(ROOT)
    outside = {m: libs for m, libs in ui.items() if libs and not (m == "harness.cli" or m.startswith("harness.cli."))}
    assert outside == {}
    assert ui["harness.cli"] == {"click"}  # the check sees the imports it looks for


def test_modules_and_functions_are_small():
    sizes = {m: len(p.read_text().splitlines()) for m, p in modules(ROOT).items()}
    assert {m: n for m, n in sizes.items() if n > MAX_MODULE_LINES} == {}
    assert long_functions(ROOT) == []


def test_the_checks_find_a_cycle_and_a_ui_import(tmp_path):
    pkg = tmp_path / "harness"
    (pkg / "cli").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .b import x\nimport tqdm\n")
    (pkg / "b.py").write_text("from harness import a\nx = 1\n")
    (pkg / "cli" / "__init__.py").write_text("import click\nfrom .. import a\n")
    (pkg / "long.py").write_text("def f():\n" + "    pass\n" * (MAX_FUNCTION_LINES + 1))
    for p in ("pmarm_models", "fmus"):
        (tmp_path / p).mkdir()
    deps, ui = graph(tmp_path)
    assert sorted(set(cycle(deps))) == ["harness.a", "harness.b"]
    assert ui["harness.a"] == {"tqdm"} and ui["harness.cli"] == {"click"}
    assert long_functions(tmp_path) == [("harness.long.f", MAX_FUNCTION_LINES + 2)]  # def line + body


@pytest.mark.parametrize("module", ["harness.cli", "harness.errors", "harness.engines"])
def test_light_modules_import_nothing_heavy(module):
    """The CLI's entry and the registries import no engine, Dask, scipy or matplotlib."""
    import subprocess
    import sys

    code = (
        f"import sys, {module}; heavy = {{'scipy', 'dask', 'distributed', 'matplotlib', 'fmpy', 'libcosimpy', 'ecospy', 'pydantic'}}; "
        "print(sorted(heavy & {m.split('.')[0] for m in sys.modules}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True).stdout
    assert out.strip() == "[]"


HEAVY = {"scipy", "dask", "distributed", "matplotlib", "fmpy", "libcosimpy", "ecospy", "numpy", "pydantic"}


@pytest.mark.parametrize(
    "argv, allowed",
    [
        (["--help"], set()),
        (["run", "--help"], {"numpy"}),
        (["sweep", "--help"], set()),
        # a run without figures on the in-process reference: no plotting, Dask, scipy or FMI tools
        (["run", "--example", "circle_set1", "--engine", "reference", "--no-plots", "--out", "OUT"], {"numpy", "pydantic"}),
    ],
    ids=["help", "run-help", "sweep-help", "run-reference"],
)
def test_commands_import_only_what_they_need(argv, allowed, tmp_path):
    import subprocess
    import sys

    argv = [str(tmp_path / "out") if a == "OUT" else a for a in argv]
    code = (
        "import sys\nfrom harness.cli import cli\n"
        f"cli.main({argv!r}, prog_name='pmarm', standalone_mode=False)\n"
        f"heavy = {sorted(HEAVY)!r}\n"
        "print(sorted(set(heavy) & {m.split('.')[0] for m in sys.modules}), file=sys.stderr)"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert p.returncode == 0, p.stderr
    imported = set(eval(p.stderr.strip().splitlines()[-1]))
    assert imported <= allowed, imported - allowed


def test_facts_stated_once_agree():
    """Names that two layers use come from one place (or are tied here)."""
    from harness.engines import ENGINES
    from harness.paper import INSTANCES
    from harness.sweep import SWEEP_ENGINES
    from fmus.build import MODELS

    assert set(SWEEP_ENGINES) <= set(ENGINES) | {"batch"}
    assert set(INSTANCES.values()) == set(MODELS)
