"""The tables of the docs that are rendered from the code, so that they cannot drift.

    python -m harness.docs            # rewrite the generated blocks of README.md and docs/*.md
    python -m harness.docs --check    # exit 1 naming each file whose blocks differ

A generated block is the text between ``<!-- generated: NAME -->`` and
``<!-- end generated: NAME -->``; :data:`TABLES` maps NAME to the function that renders
it: ``hosts`` (:data:`harness.crosscheck.hosts.HOSTS`), ``engines`` (the engine
registry, :data:`harness.engines.CAPABILITIES`) and ``engine-choices`` (each command's
``--engine`` choices, read off its click options). tests/test_docs.py checks the committed files.
"""
from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Callable

__all__ = ["TABLES", "FILES", "render", "render_file", "main"]

ROOT = Path(__file__).resolve().parents[1]
FILES = ("README.md", "docs/CI.md")
_BLOCK = re.compile(r"(<!-- generated: (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- end generated: (?P=name) -->)", re.S)


def _hosts() -> str:
    from .crosscheck.hosts import hosts_table

    return hosts_table()


def _docstring_line(module: str) -> str:
    """The first line of ``module``'s docstring, read without importing it (roles as code)."""
    import ast
    import importlib.util

    source = Path(importlib.util.find_spec(module).origin).read_text(encoding="utf-8")
    line = (ast.get_docstring(ast.parse(source)) or "").strip().splitlines()[0]
    return re.sub(r":\w+:`([^`]+)`", r"`\1`", line).rstrip(".")


def _engines() -> str:
    """The markdown table of the engine registry (:data:`harness.engines.CAPABILITIES`)."""
    from .engines import CAPABILITIES

    yes = {True: "yes", False: "no"}
    lines = ["| engine (`--engine`) | what runs the system | couplings | units it loads | runs an SSP "
             "| in process | records |", "|---|---|---|---|---|---|---|"]
    for name, (module, c) in CAPABILITIES.items():
        units = f"FMI {', '.join(c.fmi_versions)} FMUs" if c.uses_fmus else "none (computes the loop itself)"
        lines.append(f"| `{name}` | {_docstring_line(module)} | {', '.join(c.couplings)} | {units} "
                     f"| {yes[c.runs_ssp]} | {yes[c.in_process]} | {', '.join(c.record_types)} |")
    return "\n".join(lines) + "\n"


def _engine_choices() -> str:
    """The ``--engine`` choices of every command that has one, read off the click commands."""
    import importlib

    from .cli import COMMANDS
    from .engines import CAPABILITIES

    lines = ["| command | `--engine` |", "|---|---|"]
    for name, module in COMMANDS.items():
        command = importlib.import_module(f"harness.cli.{module}").command
        for p in command.params:
            if p.name == "engine" and getattr(p.type, "choices", None):
                lines.append(f"| `pmarm {name}` | {', '.join(f'`{c}`' for c in p.type.choices)} |")
                if name == "run":
                    ssp = [e for e, (_, c) in CAPABILITIES.items() if c.runs_ssp]
                    lines.append(f"| `pmarm run --ssp` | {', '.join(f'`{e}`' for e in ssp)} (the engines that run an SSP) |")
    return "\n".join(lines) + "\n"


TABLES: dict[str, Callable[[], str]] = {"hosts": _hosts, "engines": _engines, "engine-choices": _engine_choices}


def render(text: str, where: str = "text") -> str:
    """``text`` with every generated block rendered anew; KeyError for an unknown block."""
    def block(m: re.Match) -> str:
        name = m.group("name")
        if name not in TABLES:
            raise KeyError(f"{where}: unknown generated block {name!r} (expected one of {', '.join(TABLES)})")
        return m.group(1) + TABLES[name]() + m.group(4)

    return _BLOCK.sub(block, text)


def render_file(path: Path) -> tuple[str, str]:
    """(the committed text, the text with its blocks rendered) of ``path``."""
    text = Path(path).read_text(encoding="utf-8")
    return text, render(text, str(path))


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    check = argv == ["--check"]
    if argv and not check:
        print("usage: python -m harness.docs [--check]", file=sys.stderr)
        return 2
    missing = [name for name in FILES if not (ROOT / name).is_file()]
    if missing:
        print(f"error: {ROOT / missing[0]} not found: python -m harness.docs runs in a source checkout", file=sys.stderr)
        return 2
    stale = []
    for name in FILES:
        path = ROOT / name
        old, new = render_file(path)
        if old != new:
            stale.append(name)
            if not check:
                path.write_text(new, encoding="utf-8")
    for name in stale:
        print(f"{name}: {'differs from the code' if check else 'rewritten'}")
    return 1 if check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
