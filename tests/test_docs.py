"""The docs' tables rendered from the code (harness.docs): the committed README.md and
docs/CI.md hold exactly what the host list and the engine registry render."""
from __future__ import annotations

import dataclasses

import pytest

from harness import docs
from harness.crosscheck import hosts
from harness.engines import CAPABILITIES


@pytest.mark.parametrize("name", docs.FILES)
def test_the_committed_generated_blocks_are_what_the_code_renders(name):
    old, new = docs.render_file(docs.ROOT / name)
    assert "<!-- generated: " in old, f"{name} has no generated block"
    assert old == new, f"{name} is stale: run python -m harness.docs"


def test_every_host_and_engine_is_in_the_readme():
    readme = (docs.ROOT / "README.md").read_text(encoding="utf-8")
    for name in hosts.HOST_NAMES:
        assert f"| `{name}`" in readme, name
    for name in CAPABILITIES:
        assert f"| `{name}` |" in readme, name


def test_a_changed_host_list_makes_the_committed_docs_stale(monkeypatch):
    text = (docs.ROOT / "docs" / "CI.md").read_text(encoding="utf-8")
    extra = dataclasses.replace(hosts.HOSTS[-1], name="new-host", label="new-host", what="a new host")
    monkeypatch.setattr(hosts, "HOSTS", [*hosts.HOSTS, extra])
    rendered = docs.render(text)
    assert rendered != text and "| `new-host` | a new host |" in rendered


def test_an_unknown_block_is_refused():
    with pytest.raises(KeyError, match="unknown generated block 'nosuch'"):
        docs.render("<!-- generated: nosuch -->\nx\n<!-- end generated: nosuch -->\n")


def test_check_reports_a_stale_file(tmp_path, monkeypatch, capsys):
    (tmp_path / "docs").mkdir()
    for name in docs.FILES:
        (tmp_path / name).write_text("<!-- generated: hosts -->\nold\n<!-- end generated: hosts -->\n")
    monkeypatch.setattr(docs, "ROOT", tmp_path)
    assert docs.main(["--check"]) == 1
    assert "README.md: differs from the code" in capsys.readouterr().out
    assert docs.main([]) == 0 and docs.main(["--check"]) == 0
    assert "| `container` |" in (tmp_path / "README.md").read_text()


def _ownership_rows() -> list[tuple[str, str]]:
    """(first cell, whole row) of docs/ARCHITECTURE.md's ownership table."""
    text = (docs.ROOT / "docs" / "ARCHITECTURE.md").read_text(encoding="utf-8")
    return [(line.split("|")[1], line) for line in text.splitlines() if line.startswith("| `")]


def unowned_modules(rows: list[tuple[str, str]]) -> list[str]:
    """The modules of pmarm_models, fmus, harness and benchmarks that no row names."""
    missing = []
    for package in ("pmarm_models", "fmus", "harness", "benchmarks"):
        for path in sorted((docs.ROOT / package).rglob("*.py")):
            rel = path.relative_to(docs.ROOT).as_posix()
            if path.stem in ("__init__", "__main__") or "/examples/" in rel:
                continue
            stem = path.stem
            folder = rel.rsplit("/", 1)[0] + "/"
            named = False
            while folder and not named:
                for head, row in rows:
                    here = f"`{folder}" in head or f"`{rel}`" in head or (folder == "harness/" and f"`{stem}.py`" in head)
                    if here and any(f"`{n}`" in row or f"`{n}." in row or f" {n}.py" in row
                                    for n in (stem, f"{stem}.py", rel)):
                        named = True
                folder = folder[: folder.rstrip("/").rfind("/") + 1]
            if not named:
                missing.append(rel)
    return missing


def test_every_module_is_in_the_ownership_table():
    assert unowned_modules(_ownership_rows()) == []


def test_a_module_missing_from_the_table_is_found():
    rows = [(head, row.replace("`unpack_cache.py`", "unpack-cache").replace("`fmi.py`", "the binding"))
            for head, row in _ownership_rows() if "`harness/unpack_cache.py`" not in head]
    assert unowned_modules(rows) == ["harness/cosim/fmi.py", "harness/unpack_cache.py"]


def test_outside_a_checkout_it_is_one_error(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(docs, "ROOT", tmp_path)
    assert docs.main(["--check"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "README.md not found" in err[0]
