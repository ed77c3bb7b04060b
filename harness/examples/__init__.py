"""The example scenarios shipped in the package: one TOML per experiment of Section VI.

Regenerate them with ``python -m harness.examples`` (written from
:func:`harness.experiments.experiment_data`).
"""
from __future__ import annotations

from pathlib import Path

from ..errors import ScenarioError
from ..experiments import PAPER_EXPERIMENTS, experiment_data

__all__ = ["example_toml", "examples", "example_path"]


def example_toml(name: str) -> str:
    """The TOML of the example ``name`` (regenerate examples/ with ``python -m harness.examples``)."""
    import tomli_w

    d = experiment_data(name)
    head = f"# {d['description']}\n# Run: pmarm run --example {name} --out out/{name}\n"
    return head + tomli_w.dumps(d)


def examples() -> dict[str, str]:
    """name → description of every example scenario shipped in the package."""
    import tomllib

    out = {}
    for p in sorted(_EXAMPLES.glob("*.toml")):
        out[p.stem] = tomllib.loads(p.read_text()).get("description", "")
    return out


def example_path(name: str) -> Path:
    """The packaged scenario file of example ``name`` (ScenarioError naming the choices)."""
    p = _EXAMPLES / f"{name}.toml"
    if "/" in name or not p.is_file():
        raise ScenarioError(f"--example: no example {name!r} (pmarm examples lists them: {', '.join(examples())})")
    return p


_EXAMPLES = Path(__file__).resolve().parent


if __name__ == "__main__":
    out = _EXAMPLES
    for n, *_ in PAPER_EXPERIMENTS:
        (out / f"{n}.toml").write_text(example_toml(n))
        print(out / f"{n}.toml")
