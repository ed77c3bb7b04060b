"""Build PMArmPlant.fmu, SlidingModeController.fmu and TrajectorySource.fmu.

Each unit is packed by pythonfmu 0.7 (``FmuBuilder.build_FMU``) with the bundled
sources of ``pmarm_models`` and the runtime modules of ``fmus`` in its resources
folder, so it needs nothing on the host but a Python interpreter. pythonfmu writes no
units, ranges, declared types or InitialUnknowns, so the build then rewrites
modelDescription.xml from :mod:`fmus.interface` (the same tables the adapters register
their variables from): UnitDefinitions with SI base-unit exponents, TypeDefinitions,
a description and a unit on every Real variable, min/max, exact start values, the
ModelStructure (Outputs and InitialUnknowns with their dependencies) and the
DefaultExperiment, and sets the capability flags (``needsExecutionTool="false"``,
``canGetAndSetFMUstate`` and ``canSerializeFMUstate`` true). Every zip is rewritten
atomically; the files appear in ``out_dir`` only when all three are complete.

:func:`variable_table` renders a built FMU's variables as a Markdown table (README).
"""
from __future__ import annotations

import math
import os
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path

from lxml import etree

from pmarm_models.errors import ModelError
from pmarm_models.reference import Experiment

from . import parameters
from .path_csv import read_path_csv
from .interface import DECLARED_TYPES, INTERFACES, UNITS, Interface, Variable

__all__ = ["MODELS", "BuildError", "build_fmus", "model_description", "variable_table"]

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
# model name -> adapter script (its stem is the module name inside the FMU)
MODELS = {
    "PMArmPlant": "pmarm_plant.py",
    "SlidingModeController": "sliding_mode_controller.py",
    "TrajectorySource": "trajectory_source.py",
}
RUNTIME_MODULES = ("__init__.py", "_access.py", "_slave.py", "interface.py", "parameters.py", "path_csv.py", *MODELS.values())  # of fmus, bundled
# The module pythonfmu loads (resources/<stem>.py): one statement that binds the bundled
# adapter, see fmus._slave.pythonfmu_entry for why it defines no class of its own.
ENTRY_SOURCE = '''"""pythonfmu entry of {model}: the adapter is fmus.{stem}, bundled beside this file."""
__import__("fmus._slave", fromlist=["pythonfmu_entry"]).pythonfmu_entry(globals(), "fmus.{stem}", "{model}")
'''
GENERATION_TOOL_SUFFIX = " + pmarm fmus.build"
CO_SIMULATION = {  # capability flags, in the order of the FMI 2.0 schema
    "needsExecutionTool": "false",
    "canHandleVariableCommunicationStepSize": "true",
    "canInterpolateInputs": "false",
    "maxOutputDerivativeOrder": "0",
    "canRunAsynchronuously": "false",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canNotUseMemoryManagementFunctions": "true",
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
    "providesDirectionalDerivative": "false",
}


class BuildError(RuntimeError):
    """An FMU could not be built; the message says which and why."""


def build_fmus(out_dir: Path, *, native_shim: bool = True, path_csv: Path | None = None) -> dict[str, Path]:
    """Build the three FMUs into ``out_dir``; returns {model name: path of the .fmu}.

    native_shim: also install ``fmus.native.shim`` (non-Python hosts); BuildError when
        that module is not available.
    path_csv: a ``t,x,y`` CSV copied into TrajectorySource's resources as
        :data:`fmus.parameters.SAMPLED_PATH_FILE` (``path = "sampled"`` reads it).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if path_csv is not None:
        try:
            read_path_csv(path_csv)  # refuse a bad CSV now, not in the FMU
        except ModelError as exc:
            raise BuildError(f"path_csv: {exc}") from None
    install_shim = None
    if native_shim:
        try:
            from .native.shim import install_shim
        except ImportError as exc:
            raise BuildError(f"native_shim requested but fmus.native.shim cannot be imported: {exc}") from None

    work = Path(tempfile.mkdtemp(prefix=".pmarm-build-", dir=out_dir))
    try:
        bundle = _stage_bundle(work / "bundle")
        built: dict[str, Path] = {}
        for model, script in MODELS.items():
            extra: list[Path] = []
            if model == "TrajectorySource" and path_csv is not None:
                csv_dir = work / "csv"
                csv_dir.mkdir()
                extra.append(Path(shutil.copyfile(path_csv, csv_dir / parameters.SAMPLED_PATH_FILE)))
            fmu = _pythonfmu_build(HERE / script, work / model, [bundle / "pmarm_models", bundle / "fmus", *extra])
            _rewrite_model_description(fmu, INTERFACES[model])
            if install_shim is not None:
                install_shim(fmu)
            built[model] = fmu
        result = {}
        for model, fmu in built.items():
            dest = out_dir / f"{model}.fmu"
            os.replace(fmu, dest)
            result[model] = dest
        return result
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _stage_bundle(dest: Path) -> Path:
    """dest/pmarm_models (all sources) and dest/fmus (the runtime modules only)."""
    pm = dest / "pmarm_models"
    pm.mkdir(parents=True)
    for f in sorted((ROOT / "pmarm_models").glob("*.py")):
        shutil.copy2(f, pm / f.name)
    fm = dest / "fmus"
    fm.mkdir()
    for name in RUNTIME_MODULES:
        shutil.copy2(HERE / name, fm / name)
    return dest


def _pythonfmu_build(script: Path, dest: Path, project_files: list[Path]) -> Path:
    """pythonfmu's builder on an entry module named like ``script`` (ENTRY_SOURCE),
    leaving sys.path and sys.modules as they were (the builder inserts the entry's folder
    and imports it)."""
    from pythonfmu import FmuBuilder

    src = dest / "src"
    src.mkdir(parents=True)
    stem = script.stem
    model = next(m for m, s in MODELS.items() if s == script.name)
    (src / script.name).write_text(ENTRY_SOURCE.format(model=model, stem=stem), encoding="utf-8")
    saved_path = list(sys.path)
    try:
        fmu = FmuBuilder.build_FMU(
            src / script.name,
            dest=dest,
            project_files=project_files,
            needsExecutionTool=False,
            canGetAndSetFMUstate=True,
            canSerializeFMUstate=True,
        )
    except Exception as exc:  # the builder raises bare Exceptions and AssertionErrors
        raise BuildError(f"pythonfmu could not build {script.name}: {type(exc).__name__}: {exc}") from exc
    finally:
        sys.path[:] = saved_path
        sys.modules.pop(stem, None)
    return Path(fmu)


def _rewrite_model_description(fmu: Path, iface: Interface) -> None:
    """Replace modelDescription.xml inside ``fmu`` (atomically: temporary zip, then rename)."""
    with zipfile.ZipFile(fmu) as z:
        entries = [(info, z.read(info)) for info in z.infolist()]
    names = [info.filename for info, _ in entries]
    if "modelDescription.xml" not in names:
        raise BuildError(f"{fmu.name}: pythonfmu wrote no modelDescription.xml")
    xml = model_description(dict(zip(names, (d for _, d in entries)))["modelDescription.xml"], iface)
    tmp = fmu.with_name(f".{fmu.name}.tmp")
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            for info, data in entries:
                out = zipfile.ZipInfo(info.filename, date_time=info.date_time)
                out.external_attr = info.external_attr
                out.compress_type = zipfile.ZIP_DEFLATED
                z.writestr(out, xml if info.filename == "modelDescription.xml" else data)
        os.replace(tmp, fmu)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _num(v: float | int) -> str:
    """Round-trip exact text of a number (pythonfmu's %.16g is not)."""
    if isinstance(v, bool):
        raise TypeError(v)
    if isinstance(v, int):
        return str(v)
    if not math.isfinite(v):
        raise BuildError(f"non-finite number {v!r} in modelDescription.xml")
    return repr(float(v))


def _start_text(v: Variable) -> str:
    if v.type == "Boolean":
        return "true" if v.start else "false"
    if v.type == "String":
        return str(v.start)
    return _num(v.start)


def _check_against_pythonfmu(sv: etree._Element, v: Variable, model: str) -> None:
    """The binary's variables (as pythonfmu saw them) must be the interface's."""
    for attr, want in (("name", v.name), ("causality", v.causality), ("variability", v.variability)):
        if sv.get(attr) != want:
            raise BuildError(f"{model}: variable {v.name}: pythonfmu wrote {attr}={sv.get(attr)!r}, expected {want!r}")
    typed = sv[0]
    if typed.tag != v.type:
        raise BuildError(f"{model}: variable {v.name}: pythonfmu wrote type {typed.tag}, expected {v.type}")
    if v.start is None:
        return
    got = typed.get("start")
    if v.type == "Real":
        ok = got is not None and math.isclose(float(got), float(v.start), rel_tol=1e-15, abs_tol=1e-300)
    else:
        ok = got == _start_text(v)
    if not ok:
        raise BuildError(f"{model}: variable {v.name}: the FMU starts at {got!r}, the interface says {v.start!r}")


def model_description(pythonfmu_xml: bytes, iface: Interface) -> bytes:
    """The complete modelDescription.xml for ``iface`` from the one pythonfmu wrote
    (its guid, date, log categories and value references are kept)."""
    src = etree.fromstring(pythonfmu_xml, etree.XMLParser(remove_blank_text=True))
    model = iface.model_name
    svs = src.find("ModelVariables").findall("ScalarVariable")
    if len(svs) != len(iface.variables):
        raise BuildError(f"{model}: pythonfmu wrote {len(svs)} variables, the interface has {len(iface.variables)}")
    for i, (sv, v) in enumerate(zip(svs, iface.variables)):
        _check_against_pythonfmu(sv, v, model)
        if int(sv.get("valueReference")) != i:
            raise BuildError(f"{model}: variable {v.name} has value reference {sv.get('valueReference')}, expected {i}")

    root = etree.Element("fmiModelDescription")
    for attr in ("fmiVersion", "modelName", "guid"):
        root.set(attr, src.get(attr))
    root.set("description", iface.description)
    for attr in ("author", "version", "license"):
        if src.get(attr) is not None:
            root.set(attr, src.get(attr))
    root.set("generationTool", (src.get("generationTool") or "PythonFMU") + GENERATION_TOOL_SUFFIX)
    root.set("generationDateAndTime", src.get("generationDateAndTime"))
    root.set("variableNamingConvention", "structured")
    root.set("numberOfEventIndicators", "0")

    cs = etree.SubElement(root, "CoSimulation", modelIdentifier=src.find("CoSimulation").get("modelIdentifier"))
    for k, val in CO_SIMULATION.items():
        cs.set(k, val)

    _unit_and_type_definitions(root, iface)

    categories = src.find("LogCategories")
    if categories is not None:
        root.append(categories)
    e = Experiment()
    etree.SubElement(root, "DefaultExperiment", startTime=_num(e.start_time), stopTime=_num(e.stop_time),
                     stepSize=_num(e.step))

    variables = etree.SubElement(root, "ModelVariables")
    index = {}
    for i, v in enumerate(iface.variables):
        index[v.name] = i + 1
        sv = etree.SubElement(variables, "ScalarVariable", name=v.name, valueReference=str(i),
                              description=v.description, causality=v.causality, variability=v.variability)
        typed = etree.SubElement(sv, v.type)
        if v.declared_type:
            typed.set("declaredType", v.declared_type)
        if v.unit and v.type == "Real":
            typed.set("unit", v.unit)
        if v.min is not None:
            typed.set("min", _num(v.min))
        if v.max is not None:
            typed.set("max", _num(v.max))
        if v.start is not None:
            typed.set("start", _start_text(v))

    structure = etree.SubElement(root, "ModelStructure")
    outputs = [v for v in iface.variables if v.causality == "output"]
    if outputs:
        node = etree.SubElement(structure, "Outputs")
        for v in outputs:
            etree.SubElement(node, "Unknown", index=str(index[v.name]),
                             dependencies=" ".join(str(index[d]) for d in v.depends or ()))
    initial = [v for v in iface.variables if v.causality in ("output", "calculatedParameter")]
    if initial:
        node = etree.SubElement(structure, "InitialUnknowns")
        for v in initial:
            deps = v.initial_depends
            unknown = etree.SubElement(node, "Unknown", index=str(index[v.name]))
            if deps is not None:  # absent: depends on every known
                unknown.set("dependencies", " ".join(str(index[d]) for d in deps))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _unit_and_type_definitions(root, iface: Interface) -> None:
    """UnitDefinitions (SI base-unit exponents) and TypeDefinitions of the units ``iface`` uses."""
    used_types = [t for t in DECLARED_TYPES if any(v.declared_type == t for v in iface.variables)]
    used_units = [u for u in UNITS if any(v.unit == u for v in iface.variables if v.type == "Real")]
    units = etree.SubElement(root, "UnitDefinitions")
    for u in used_units:
        base = etree.SubElement(etree.SubElement(units, "Unit", name=u), "BaseUnit")
        for k, e in UNITS[u].items():
            base.set(k, _num(e))
    types = etree.SubElement(root, "TypeDefinitions")
    for t in used_types:
        quantity, unit = DECLARED_TYPES[t]
        etree.SubElement(etree.SubElement(types, "SimpleType", name=t), "Real", quantity=quantity, unit=unit)


def variable_table(fmu_path: Path) -> str:
    """The variables of a built FMU as a Markdown table: name, causality, variability,
    type, unit, default (start value) and description, read from its modelDescription.xml."""
    with zipfile.ZipFile(fmu_path) as z:
        root = etree.fromstring(z.read("modelDescription.xml"))
    lines = [
        f"**{root.get('modelName')}** — {root.get('description', '')}",
        "",
        "| name | causality | variability | type | unit | default | description |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]

    def cell(text: str | None) -> str:
        return (text or "").replace("|", "\\|")

    for sv in root.find("ModelVariables").iter("ScalarVariable"):
        typed = sv[0]
        start = typed.get("start")
        default = "(calculated)" if start is None else (f'"{start}"' if typed.tag == "String" else start)
        lines.append("| " + " | ".join(cell(x) for x in (
            f"`{sv.get('name')}`", sv.get("causality"), sv.get("variability"), typed.tag,
            typed.get("unit") or "", default, sv.get("description"),
        )) + " |")
    return "\n".join(lines) + "\n"


def variables_document(fmus: dict[str, Path]) -> str:
    """docs/FMUS.md: the variable tables of the built units (regenerate with
    ``python -m fmus.build docs/FMUS.md``)."""
    head = (
        "# The FMUs' variables\n\n"
        "Generated from the built FMUs' modelDescription.xml by `python -m fmus.build docs/FMUS.md`;\n"
        "a test checks that this file matches the FMUs.\n"
    )
    order = ("PMArmPlant", "SlidingModeController", "TrajectorySource")
    return head + "".join("\n" + variable_table(fmus[name]) + "\n" for name in order)


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        text = variables_document(build_fmus(Path(tmp)))
    Path(sys.argv[1]).write_text(text)
    print(sys.argv[1])
