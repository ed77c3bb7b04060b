"""Build PMArmPlant.fmu, SlidingModeController.fmu and TrajectorySource.fmu.

Each unit is an FMI 2.0 co-simulation FMU run by pythonfmu 0.7's binary, packed here
(not by pythonfmu's builder) so that it travels: its resources hold its own copy of
``pmarm_models``, of the runtime modules of ``fmus``, of its adapter script and of the
pure-Python part of ``pythonfmu``, all under names private to the build's sources
(:mod:`fmus.bundle`), so whatever a host process has imported, each unit runs the code
it carries and needs nothing on the host but a CPython 3.9+ standard library. The
adapter is instantiated once at build time to have pythonfmu write the variables;
pythonfmu writes no units, ranges, declared types or InitialUnknowns, so the build then
rewrites modelDescription.xml from :mod:`fmus.interface` (the same tables the adapters
register their variables from): UnitDefinitions with SI base-unit exponents,
TypeDefinitions, a description and a unit on every Real variable, min/max, exact start
values, the ModelStructure (Outputs and InitialUnknowns with their dependencies) and
the DefaultExperiment, and sets the capability flags (``needsExecutionTool="false"``,
``canGetAndSetFMUstate`` and ``canSerializeFMUstate`` true).

Binaries: pythonfmu's ``linux64`` library behind the native shim (``fmus.native``,
which finds a libpython for non-Python hosts; ``pmarm_shim.txt`` records the build
interpreter's libpython, the only build-machine path in the archive) and pythonfmu's
stock ``win64`` DLL (never run here, no shim); pythonfmu ships nothing else.

Reproducible: the same sources built with the same interpreter give the same bytes (no
date, the GUID a hash of the content, fixed zip order and timestamps);
:func:`sha256_of` gives an FMU's hash, :func:`build_key` the cache key of a build
(sources and interpreter) and :func:`fmu_binding_ok` whether a built FMU's recorded
libpython still exists. The files appear in ``out_dir`` only when all three are complete.

:func:`variable_table` renders a built FMU's variables as a Markdown table (README).
"""
from __future__ import annotations

import hashlib
import importlib
import math
import os
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree

from lxml import etree

from pmarm_models.errors import ModelError
from pmarm_models.reference import Experiment

from . import build3, bundle, parameters
from ._access import description_digest
from .bundle import BuildError
from .cache_key import BINARIES, BINARIES3, MODELS, build_key, fmu_binding_ok  # noqa: F401 (the build's API)
from .mdtext import number as _num
from .path_csv import read_path_csv
from .interface import DECLARED_TYPES, INTERFACES, UNITS, Interface, Variable

__all__ = ["MODELS", "BuildError", "build_fmus", "build_key", "fmu_binding_ok", "model_description",
           "sha256_of", "variable_table"]

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RUNTIME_MODULES = bundle.RUNTIME_MODULES  # of fmus, bundled
GENERATION_TOOL_SUFFIX = " + pmarm fmus.build"
_MARKER_NAME = "pmarm_shim.txt"  # fmus.native.shim.MARKER_NAME (holds the GUID the shim checks)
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


def build_fmus(out_dir: Path, *, native_shim: bool = True, path_csv: Path | None = None,
               fmi: int = 2) -> dict[str, Path]:
    """Build the three FMUs into ``out_dir``; returns {model name: path of the .fmu}.

    fmi: 2 (the FMI 2.0 editions) or 3 (the FMI 3.0 ones, :mod:`fmus.build3`), from the same
        sources; a folder holds one edition (the FMI 3.0 ones go to ``build3.FMI3_SUBDIR``
        beside the FMI 2.0 ones in the CLI and the cache).

    native_shim: put ``fmus.native``'s shim in front of pythonfmu's linux64 library
        (non-Python hosts); BuildError when it cannot be built (no C compiler, no
        shared libpython for this interpreter).
    path_csv: a ``t,x,y`` CSV copied into TrajectorySource's resources as
        :data:`fmus.parameters.SAMPLED_PATH_FILE` (``path = "sampled"`` reads it).
    """
    if fmi not in (2, 3):
        raise BuildError(f"fmi: {fmi!r}: the units come in FMI 2 and FMI 3 editions")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv = None
    if path_csv is not None:
        try:
            read_path_csv(path_csv)  # refuse a bad CSV now, not in the FMU
        except ModelError as exc:
            raise BuildError(f"path_csv: {exc}") from None
        csv = Path(path_csv).read_bytes()
    files = bundle.source_files(tuple(MODELS.values()) + (build3.RUNTIME3 if fmi == 3 else ()))
    digest = bundle.sources_digest(files)
    shim = _shim_parts(fmi) if native_shim else None
    work = Path(tempfile.mkdtemp(prefix=".pmarm-build-", dir=out_dir))
    try:
        built = {}
        for model, script in MODELS.items():
            extra = {f"resources/{parameters.SAMPLED_PATH_FILE}": csv} if model == "TrajectorySource" and csv else {}
            built[model] = _build_one(model, script, files, digest, extra, shim, work, fmi)
        result = {}
        for model, fmu in built.items():
            dest = out_dir / f"{model}.fmu"
            os.replace(fmu, dest)
            result[model] = dest
        return result
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _shim_parts(fmi: int = 2) -> tuple[bytes, str]:
    """(the compiled shim, the marker text recording this interpreter's libpython)."""
    try:
        from .native import shim
    except ImportError as exc:
        raise BuildError(f"native_shim requested but fmus.native.shim cannot be imported: {exc}") from None
    with tempfile.TemporaryDirectory(prefix="pmarm-shim-") as tmp:
        try:
            so = shim.build_shim(Path(tmp) / "shim.so", fmi=fmi).read_bytes()
            guid = bundle.GUID_PLACEHOLDER if fmi == 2 else None  # the FMI 2.0 shim checks the GUID
            marker = shim.marker_text(shim.python_config(sys.executable), guid=guid)
        except shim.ShimBuildError as exc:
            raise BuildError(f"native shim: {exc}") from None
    return so, marker


def _build_one(model: str, script: str, files: dict[str, bytes], digest: str, extra: dict[str, bytes],
               shim: tuple[bytes, str] | None, work: Path, fmi: int = 2) -> Path:
    """One .fmu in ``work``: bundle, modelDescription.xml, binaries, content GUID (FMI 3.0:
    instantiation token)."""
    entry = bundle.ENTRY_SOURCE if fmi == 2 else build3.ENTRY_SOURCE3
    entries = {**bundle.bundle_entries(files, digest, script, model, entry), **extra}
    pythonfmu_xml = _pythonfmu_description(entries, digest, script, model, work / model)
    if fmi == 2:
        xml = model_description(pythonfmu_xml, INTERFACES[model], guid=bundle.GUID_PLACEHOLDER)
        model_id = etree.fromstring(xml).find("CoSimulation").get("modelIdentifier")
        entries.update(_binaries(model_id, shim))
    else:
        src = etree.fromstring(pythonfmu_xml, etree.XMLParser(remove_blank_text=True))
        _check_variables(src, INTERFACES[model])  # the bundled edition registers the interface's variables
        slave = entries[f"resources/{bundle.slave_module_name(digest, script)}.py"].decode()
        if build3.entry_class(slave) != model:
            raise BuildError(f"{model}: pythonfmu3 would find class {build3.entry_class(slave)!r} in its entry module")
        model_id = src.find("CoSimulation").get("modelIdentifier")
        xml = build3.model_description(INTERFACES[model], model_id, author=src.get("author"),
                                       version=src.get("version"), license=src.get("license"))
        entries.update(_binaries(model_id, shim, fmi))
    entries["modelDescription.xml"] = xml
    if fmi == 2:
        marker = f"binaries/linux64/{_MARKER_NAME}" if shim is not None else None
        if marker is not None:  # the units refuse a modelDescription.xml changed after the build
            entries[marker] += f"description_sha256={description_digest(xml)}\n".encode()
        entries = bundle.with_guid(entries, bundle.content_guid(entries), marker)
    else:
        token = f'instantiationToken="{build3.TOKEN_PLACEHOLDER}"'.encode()
        value = f'instantiationToken="{{{bundle.content_guid(entries)}}}"'.encode()
        entries["modelDescription.xml"] = xml.replace(token, value, 1)
    libraries = frozenset(n for n in entries if n.startswith("binaries/") and n.endswith((".so", ".dll")))
    return bundle.write_fmu(work / f"{model}.fmu", entries, executables=libraries)


def _binaries(model_id: str, shim: tuple[bytes, str] | None, fmi: int = 2) -> dict[str, bytes]:
    """binaries/<platform>/<model_id><suffix> of pythonfmu (``fmi=3``: pythonfmu3), its Linux
    library (linux64, x86_64-linux) behind the shim."""
    package, platforms, linux = ((bundle.pythonfmu_dir(), BINARIES, "linux64") if fmi == 2 else
                                 (bundle.pythonfmu3_dir(), BINARIES3, "x86_64-linux"))
    src = package / "resources" / "binaries"
    out = {}
    for platform, suffix in platforms.items():
        libs = sorted((src / platform).glob(f"*{suffix}"))
        if len(libs) != 1:
            raise BuildError(f"{package.name} ships {len(libs)} {platform} libraries in {src / platform}, expected 1")
        out[f"binaries/{platform}/{model_id}{suffix}"] = libs[0].read_bytes()
    if shim is not None:
        from .native.shim import shim_entries

        so, marker = shim
        out.update(shim_entries(model_id, out[f"binaries/{linux}/{model_id}.so"], so, marker, fmi=fmi))
    return out


def _pythonfmu_description(entries: dict[str, bytes], digest: str, script: str, model: str, dest: Path) -> bytes:
    """pythonfmu's modelDescription.xml of the slave in ``entries``, imported from a copy
    of its resources as the binary does; sys.path and sys.modules are left as they were."""
    resources = dest / "resources"
    for name, data in entries.items():
        if name.startswith("resources/"):
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            (dest / name).write_bytes(data)
    module = bundle.slave_module_name(digest, script)
    module_prefix = f"_pmarm_{digest[:12]}_"
    saved_path, before = list(sys.path), set(sys.modules)
    sys.path.insert(0, str(resources))
    try:
        slave = importlib.import_module(module)  # the entry module binds the adapter class as ``model``
        base = importlib.import_module(bundle.module_names(digest)["pythonfmu"]).Fmi2Slave
        cls = vars(slave).get(model)
        if not (isinstance(cls, type) and issubclass(cls, base)):
            raise BuildError(f"{script}: the entry module binds no Fmi2Slave class {model}")
        instance = cls(instance_name="dummyInstance", resources=str(resources))
        return ElementTree.tostring(instance.to_xml(), "UTF-8")
    except BuildError:
        raise
    except Exception as exc:  # the model's or pythonfmu's errors, whatever they are
        raise BuildError(f"{script}: the bundled slave cannot be instantiated: {type(exc).__name__}: {exc}") from exc
    finally:
        sys.path[:] = saved_path
        for name in set(sys.modules) - before:
            if name.startswith(module_prefix):
                del sys.modules[name]


def sha256_of(path: Path) -> str:
    """The sha256 (hex) of a file, e.g. a built FMU."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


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


def model_description(pythonfmu_xml: bytes, iface: Interface, guid: str | None = None) -> bytes:
    """The complete modelDescription.xml for ``iface`` from the one pythonfmu wrote (its
    log categories and value references are kept; its guid unless ``guid`` is given;
    its generationDateAndTime is dropped, so that a build is reproducible)."""
    src = etree.fromstring(pythonfmu_xml, etree.XMLParser(remove_blank_text=True))
    model = iface.model_name
    _check_variables(src, iface)

    root = etree.Element("fmiModelDescription")
    for attr in ("fmiVersion", "modelName"):
        root.set(attr, src.get(attr))
    root.set("guid", guid if guid is not None else src.get("guid"))
    root.set("description", iface.description)
    for attr in ("author", "version", "license"):
        if src.get(attr) is not None:
            root.set(attr, src.get(attr))
    root.set("generationTool", (src.get("generationTool") or "PythonFMU") + GENERATION_TOOL_SUFFIX)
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


def _check_variables(src: etree._Element, iface: Interface) -> None:
    """pythonfmu's modelDescription ``src`` has the variables of ``iface``, value reference = position."""
    model = iface.model_name
    svs = src.find("ModelVariables").findall("ScalarVariable")
    if len(svs) != len(iface.variables):
        raise BuildError(f"{model}: pythonfmu wrote {len(svs)} variables, the interface has {len(iface.variables)}")
    for i, (sv, v) in enumerate(zip(svs, iface.variables)):
        _check_against_pythonfmu(sv, v, model)
        if int(sv.get("valueReference")) != i:
            raise BuildError(f"{model}: variable {v.name} has value reference {sv.get('valueReference')}, expected {i}")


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
