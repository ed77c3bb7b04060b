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
