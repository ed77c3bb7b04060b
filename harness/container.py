"""The closed loop as one FMU: the three units in an FMU container (fmu-manipulation-toolbox).

:func:`build_closed_loop` writes ``PMArmClosedLoop.fmu``, an FMI 2.0 co-simulation FMU
whose binary is the toolbox's native container (linux64 and win64): it embeds
TrajectorySource, SlidingModeController and PMArmPlant, wires them as
:func:`harness.paper.paper_system` does, and exposes as outputs, named
``instance.variable`` like the harness's result columns:

* every output of the plant (``plant.theta1`` … ``plant.pressure_in_band``),
* every output of the trajectory (``trajectory.theta1_ref`` … ``trajectory.y_ref``),
* the controller's Δp (``controller.dp_s``, ``controller.dp_e``).

**Start values.** The container's description carries a START entry for every parameter
of every unit (:func:`fmus.start_values.start_values` of the scenario's loop); the
container binary sets them with ``fmi2Set*`` on the embedded units after instantiating
them, before their initialization — the importer's job in FMI 2.0. The embedded units
are unmodified copies: rewriting only their modelDescription start attributes would not
change what they compute (a pythonfmu unit starts at its own Python defaults, and the
container applies no embedded start attribute it is not told to), and would make the
copies contradict their own binaries.

**Coupling (measured, tests/test_container.py, docs/EXCHANGE.md).** In its default
"parallel" mode the container sets every unit's inputs from the outputs of the previous
communication point, steps all three, then reads every output: that is the harness's
Jacobi, to the last bit. Its "sequential" mode (``sequential=True``) steps the units one
after the other in the order trajectory, controller, plant, each with the outputs just
computed by those before it — a third semantics, equal to neither harness coupling.
The closed-loop FMU is built in parallel mode: :data:`COUPLING` is ``"jacobi"``.
"""
from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from pmarm_models import signals

from .errors import FmuError
from .paper import INSTANCES

__all__ = [
    "FMU_NAME",
    "crosscheck_result",
    "COUPLING",
    "INSTALL_HINT",
    "ClosedLoopFmu",
    "available",
    "exposed_outputs",
    "description",
    "build_closed_loop",
]

FMU_NAME = "PMArmClosedLoop.fmu"
COUPLING = "jacobi"  # what the container's parallel mode computes (measured)
INSTALL_HINT = "pip install 'pmarm[container]' (fmu-manipulation-toolbox)"
_IDENTIFIER = Path(FMU_NAME).stem
_FILES = {inst: f"{model}.fmu" for inst, model in INSTANCES.items()}
# exposed outputs: instance -> the unit's outputs it exposes (the rest are dropped)
_EXPOSED = {
    "trajectory": tuple(signals.TRAJECTORY_OUTPUTS),
    "controller": tuple(signals.PLANT_INPUTS),  # dp_s, dp_e
    "plant": (*signals.PLANT_OUTPUTS, "pressure_in_band"),
}
_DROPPED = {"controller": tuple(n for n in signals.CONTROLLER_OUTPUTS if n not in signals.PLANT_INPUTS)}


@dataclass(frozen=True)
class ClosedLoopFmu:
    """A built closed-loop FMU: its path, size [bytes], coupling and the builder's warnings."""

    path: Path
    size: int
    coupling: str
    step: float
    warnings: tuple[str, ...] = field(default=())


def available() -> str | None:
    """None when fmu-manipulation-toolbox can be imported, else what to install."""
    try:
        import fmu_manipulation_toolbox.container  # noqa: F401
    except ImportError:
        return INSTALL_HINT
    return None


def exposed_outputs() -> list[str]:
    """"instance.variable" of every output of the closed-loop FMU, in its order."""
    return [f"{inst}.{n}" for inst in ("plant", "trajectory", "controller") for n in _EXPOSED[inst]]


def _links() -> list[list[str]]:
    f = _FILES
    links = [[f["trajectory"], n, f["controller"], n] for n in signals.CONTROLLER_INPUTS if n.endswith("_ref")]
    links += [[f["plant"], n, f["controller"], n] for n in signals.PLANT_STATE_OUTPUTS]
    links += [[f["controller"], n, f["plant"], n] for n in signals.PLANT_INPUTS]
    return links


def _text(value) -> str:
    """A start value as the container's description writes it (round-trip exact)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def description(loop, sampled_path_file: str | None = None, sequential: bool = False) -> dict:
    """The container's description (the toolbox's JSON format) for ``loop``.

    Every link is explicit and nothing is exposed automatically; START entries carry
    every parameter of every unit; ``step_size`` is the loop's communication step.
    """
    from fmus.start_values import start_values

    starts = start_values(loop, sampled_path_file=sampled_path_file)
    f = _FILES
    return {
        "name": FMU_NAME,
        "step_size": loop.experiment.step,
        "mt": False,
        "profiling": False,
        "sequential": sequential,
        "auto_link": False,
        "auto_input": False,
        "auto_output": False,
        "auto_parameter": False,
        "auto_local": False,
        "fmu": [f[inst] for inst in INSTANCES],  # the order the units step in (sequential mode)
        "link": _links(),
        "output": [[f[inst], n, f"{inst}.{n}"] for inst in ("plant", "trajectory", "controller") for n in _EXPOSED[inst]],
        "drop": [[f[inst], n] for inst, names in _DROPPED.items() for n in names],
        "start": [[f[inst], name, _text(v)] for inst, values in starts.items() for name, v in values.items()],
    }


class _Collect(logging.Handler):
    """The toolbox's warnings and errors during one build."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(f"{record.levelname.lower()}: {record.getMessage()}")


def _assemble(desc: dict, work: Path, loop, fmi: int = 2) -> None:
    """The toolbox's FMUContainer from ``desc`` (its Python API, as its Assembly does),
    with the loop's experiment as DefaultExperiment; writes work/FMU_NAME (an FMI ``fmi``.0 FMU)."""
    from fmu_manipulation_toolbox.container import FMUContainer

    doc = work / f"{_IDENTIFIER}.json"
    doc.write_text(json.dumps(desc, indent=2) + "\n")
    container = FMUContainer(_IDENTIFIER, work, description_pathname=doc, fmi_version=fmi)
    for name in desc["fmu"]:
        container.get_fmu(name)
    for link in desc["link"]:
        container.add_link(*link)
    for out in desc["output"]:
        container.add_output(*out)
    for drop in desc["drop"]:
        container.drop_port(*drop)
    for start in desc["start"]:
        container.add_start_value(*start)
    container.add_implicit_rule(auto_input=False, auto_output=False, auto_link=False, auto_parameter=False,
                                auto_local=False)
    e = loop.experiment
    container.start_time, container.stop_time = e.start_time, e.stop_time
    container.make_fmu(FMU_NAME, desc["step_size"], mt=False, profiling=False, sequential=desc["sequential"])


def build_closed_loop(loop, out_dir: Path, fmu_dir: Path | None = None, path_csv: Path | None = None,
                      sequential: bool = False, fmi: int = 2) -> ClosedLoopFmu:
    """Write ``out_dir/PMArmClosedLoop.fmu`` for the closed loop ``loop``.

    fmu_dir: the three units to embed (default: the build cache); path_csv: the sampled
    path the TrajectorySource carries. sequential: the toolbox's sequential mode instead
    of its parallel one (for measuring; see the module docstring). The file appears
    atomically. FmuError when the toolbox is missing or refuses the description.
    fmi: 3 for the FMI 3.0 container of the FMI 3.0 editions of the units.
    """
    missing = available()
    if missing:
        raise FmuError(f"the closed-loop FMU needs fmu-manipulation-toolbox: {missing}")
    from fmu_manipulation_toolbox.assembly import AssemblyError
    from fmu_manipulation_toolbox.container import FMUContainerError

    from .fmu_cache import ensure_fmus

    units = ensure_fmus(fmu_dir, path_csv=path_csv, fmi=fmi)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    desc = description(loop, sampled_path_file="path.csv" if path_csv else None, sequential=sequential)
    logger = logging.getLogger("fmu_manipulation_toolbox")
    collect = _Collect()
    saved = (logger.level, logger.propagate)
    logger.addHandler(collect)
    logger.setLevel(logging.WARNING)
    logger.propagate = False  # the toolbox's messages are returned, not printed
    work = Path(tempfile.mkdtemp(prefix=".pmarm-container-", dir=out_dir))
    try:
        for inst, name in _FILES.items():
            shutil.copyfile(units[inst], work / name)
        _assemble(desc, work, loop, fmi)
        dest = out_dir / FMU_NAME
        os.replace(work / FMU_NAME, dest)
    except (FMUContainerError, AssemblyError) as exc:
        raise FmuError(f"fmu-manipulation-toolbox refused the closed loop: {exc.reason}") from None
    except (OSError, zipfile.BadZipFile) as exc:
        raise FmuError(f"building {FMU_NAME} failed: {exc}") from None
    finally:
        logger.removeHandler(collect)
        logger.setLevel(saved[0])
        logger.propagate = saved[1]
        shutil.rmtree(work, ignore_errors=True)
    return ClosedLoopFmu(dest, dest.stat().st_size, "sequential" if sequential else COUPLING,
                         loop.experiment.step, tuple(collect.messages))


def crosscheck_result(trial):
    """The crosscheck host ``container``: the closed-loop FMU of ``trial``'s Jacobi loop,
    run by ``fmpy.simulate_fmu`` at the nominal step in a child process (the container
    binary loads the units' libraries into its host process, which must be a fresh one);
    (Result with the compared signals under the harness's names, the coupling its parallel
    container implements)."""
    import subprocess
    import sys

    import numpy as np

    from .crosscheck.compare import COMPARED
    from .errors import EngineError
    from .results import Result

    loop = trial.loops[COUPLING]
    built = build_closed_loop(loop, trial.workdir / "container", fmu_dir=trial.fmu_dir, path_csv=trial.path_csv)
    e = loop.experiment
    out = trial.workdir / "container" / "rows.npy"
    cmd = [sys.executable, "-m", "harness.container", str(built.path), str(e.n_steps), repr(e.step),
           repr(e.start_time), str(out), *COMPARED]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    if proc.returncode != 0 or not out.is_file():
        tail = " ".join((proc.stderr or proc.stdout).strip().splitlines()[-3:])
        raise EngineError("container", f"the closed-loop FMU's process exited {proc.returncode}: {tail}")
    rows = np.load(out)
    columns = {name: np.asarray(rows[:, j + 1], dtype=float) for j, name in enumerate(COMPARED)}
    return Result(np.asarray(rows[:, 0], dtype=float), columns, engine="container"), COUPLING


def _run_main(argv: list[str]) -> None:
    """``python -m harness.container FMU N_STEPS STEP START OUT.npy OUTPUT...``: the rows."""
    from types import SimpleNamespace

    import numpy as np

    from .crosscheck.replay import fmpy_unit

    fmu, n, h, t0, out, *outputs = argv
    unit = SimpleNamespace(fmu=Path(fmu), name="closed_loop", start_values={})
    np.save(out, fmpy_unit(unit, {}, outputs, int(n), float(h), float(t0)))


if __name__ == "__main__":
    import sys

    _run_main(sys.argv[1:])
