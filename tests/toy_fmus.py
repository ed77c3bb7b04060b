"""Two tiny pythonfmu FMUs for the SSP and foreign-engine tests.

``ToySource`` (instance usually ``src``)
    parameters a, b (Real), n0 (Integer), enabled (Boolean), label (String),
    fail_at (Integer: when > 0, the fail_at-th and later doSteps fail: return
    False, i.e. fmi2Error, or raise RuntimeError when fail_raises (Boolean) is true);
    outputs y = a*t + b [m], count = n0 + steps taken and
    tag = len(label) + (100 if enabled else 0) (shows that Integer, Boolean and
    String parameters arrived).
    The outputs are computed by getters from the FMU's own time, so they are
    consistent with the parameters at any moment, also in initialization mode.

``ToyHold`` (instance usually ``hold``)
    input u [m], parameter k (Real); outputs
    y = k * (u latched at the start of the last step, or at exitInitializationMode) [m]
    z = forward-Euler integral of u: z(t+h) = z(t) + h*u(t)  [m.s].
    So an output at t_{k+1} depends only on the input at t_k: a chain src -> hold
    shows the engine's coupling delay exactly.

Units are patched into the modelDescription.xml after the build (pythonfmu 0.7
cannot declare them); the binary does not look at units.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

from lxml import etree

SOURCE_SCRIPT = '''
from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real, Integer, Boolean, String


class ToySource(Fmi2Slave):
    author = "pmarm tests"
    description = "y = a*t + b"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a = 1.0
        self.b = 0.0
        self.n0 = 0
        self.enabled = True
        self.label = "none"
        self.fail_at = 0
        self.fail_raises = False
        self.t = 0.0
        self.steps = 0
        tunable = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable)
        self.register_variable(Real("a", **tunable))
        self.register_variable(Real("b", **tunable))
        self.register_variable(Integer("n0", **tunable))
        self.register_variable(Boolean("enabled", **tunable))
        self.register_variable(String("label", **tunable))
        self.register_variable(Integer("fail_at", **tunable))
        self.register_variable(Boolean("fail_raises", **tunable))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous,
                                    getter=lambda: self.a * self.t + self.b))
        self.register_variable(Integer("count", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete,
                                       getter=lambda: self.n0 + self.steps))
        self.register_variable(Integer("tag", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete,
                                       getter=lambda: len(self.label) + (100 if self.enabled else 0)))

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.t = start_time

    def do_step(self, current_time, step_size):
        if self.fail_at > 0 and self.steps + 1 >= self.fail_at:
            if self.fail_raises:
                raise RuntimeError("toy failure")
            return False
        self.t = current_time + step_size
        self.steps += 1
        return True
'''

HOLD_SCRIPT = '''
from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real


class ToyHold(Fmi2Slave):
    author = "pmarm tests"
    description = "y = k*u(t_k) and Euler integral of u"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.k = 1.0
        self.held = 0.0
        self.z = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous))
        self.register_variable(Real("k", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous,
                                    getter=lambda: self.k * self.held))
        self.register_variable(Real("z", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous))

    def exit_initialization_mode(self):
        self.held = self.u

    def do_step(self, current_time, step_size):
        self.z += step_size * self.u
        self.held = self.u
        return True
'''

# variable name -> unit, per model
UNITS = {
    "ToySource": {"y": "m"},
    "ToyHold": {"u": "m", "y": "m", "z": "m.s"},
}
UNIT_DEFINITIONS = {"m": {"m": "1"}, "m.s": {"m": "1", "s": "1"}}


def build_fmu(script_name: str, text: str, dest: Path) -> Path:
    """Build one FMU from ``text`` (saved as ``script_name``) into ``dest``."""
    dest.mkdir(parents=True, exist_ok=True)
    work = dest / f"_{Path(script_name).stem}_src"
    work.mkdir(exist_ok=True)
    script = work / script_name
    script.write_text(text)
    proc = subprocess.run(
        [sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(dest)],
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"pythonfmu build of {script_name} failed:\n{proc.stdout}\n{proc.stderr}")
    shutil.rmtree(work)
    model = {"toy_source.py": "ToySource", "toy_hold.py": "ToyHold"}[script_name]
    fmu = dest / f"{model}.fmu"
    _patch_units(fmu, UNITS[model])
    return fmu


def _patch_units(fmu: Path, units: dict[str, str]) -> None:
    """Add ``unit`` attributes and a UnitDefinitions element to the modelDescription."""
    with zipfile.ZipFile(fmu) as z:
        entries = {i.filename: z.read(i.filename) for i in z.infolist()}
    root = etree.fromstring(entries["modelDescription.xml"])
    used = sorted(set(units.values()))
    defs = etree.Element("UnitDefinitions")
    for u in used:
        unit = etree.SubElement(defs, "Unit", name=u)
        etree.SubElement(unit, "BaseUnit", **UNIT_DEFINITIONS[u])
    # UnitDefinitions comes before TypeDefinitions/LogCategories/DefaultExperiment/ModelVariables
    anchor = next(
        e for e in root
        if e.tag in ("TypeDefinitions", "LogCategories", "DefaultExperiment", "VendorAnnotations", "ModelVariables")
    )
    anchor.addprevious(defs)
    for sv in root.iter("ScalarVariable"):
        if sv.get("name") in units:
            sv[0].set("unit", units[sv.get("name")])
    entries["modelDescription.xml"] = etree.tostring(
        root, xml_declaration=True, encoding="UTF-8", pretty_print=True
    )
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in entries.items():
            z.writestr(name, data)
    tmp.replace(fmu)


def build_toy_fmus(dest: Path) -> dict[str, Path]:
    """Build both toy FMUs into ``dest``; returns {"source": path, "hold": path}."""
    return {
        "source": build_fmu("toy_source.py", SOURCE_SCRIPT, dest),
        "hold": build_fmu("toy_hold.py", HOLD_SCRIPT, dest),
    }


# ---------------------------------------------------------------- pytest fixture

import pytest  # noqa: E402

_BUILT: dict[str, Path] = {}


@pytest.fixture(scope="session")
def toy_fmus(tmp_path_factory) -> dict[str, Path]:
    """{"source": ToySource.fmu, "hold": ToyHold.fmu}, built once per session.

    Import it into a test module (``from toy_fmus import toy_fmus``); the module-level
    cache keeps one build even when several modules import the fixture.
    """
    if not _BUILT:
        _BUILT.update(build_toy_fmus(tmp_path_factory.mktemp("toy_fmus")))
    return dict(_BUILT)
