"""SSP 1.0 export and import of a :class:`~harness.system.System`.

An SSP package written by :func:`write_ssp` is a zip holding

``SystemStructure.ssd``
    one ``ssd:Component`` per instance (type ``application/x-fmu-sharedlibrary``,
    source ``resources/<file>.fmu``) with an ``ssd:Connector`` for every FMU
    variable the system uses (connected, or given a start value), typed
    ``ssc:Real`` (with ``unit`` where the FMU declares one) / ``ssc:Integer`` /
    ``ssc:Boolean`` / ``ssc:String``; the ``ssd:Connections``; ``ssd:Units``
    (the FMUs' unit definitions); and ``ssd:DefaultExperiment`` with
    ``startTime``/``stopTime`` and the step size as the OSP annotation
    ``<ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm>
    <osp:FixedStepAlgorithm baseStepSize="..."/></osp:Algorithm></ssc:Annotation>``.
``parameters/<instance>.ssv``
    the instance's start values as an SSP 1.0 ``ssv:ParameterSet`` named
    :data:`PARAMETER_SET_NAME`, referenced from the component through
    ``<ssd:ParameterBindings><ssd:ParameterBinding source="parameters/<instance>.ssv"/>``.
``resources/<file>.fmu``
    the FMUs.

Why this layout (checked in the engines' sources and by running them):

* libcosim 0.11 (``cosim/ssp/ssp_parser.cpp``, ``ssp_loader.cpp``) reads only
  *component-level* ``ssd:ParameterBindings`` (``source`` file relative to the
  .ssd, or inline ``ssd:ParameterValues``), with bare variable names; it
  ignores the ``prefix`` attribute and system-level bindings.  Without
  explicit set name it applies the first set of every component.  Values are
  applied only to variables of causality parameter or input (others: a logged
  warning, value dropped) — so :func:`write_ssp` refuses start values for
  other causalities.  It takes the step size only from the
  ``osp:FixedStepAlgorithm`` annotation (without it
  ``cosim_ssp_execution_create`` has no algorithm); the stop time is not used.
* Ecos 0.7 (``ecos/ssp/ssp.cpp``, ``ssp_loader.cpp``) also reads only
  component-level bindings with bare names, requires ``version="1.0"`` and the
  file name ``SystemStructure.ssd``, groups the sets of all components by their
  ``ssv:ParameterSet`` ``name`` and applies a set only when that name is given to
  ``init()``; it never reads the step size from the SSP (it is an argument of
  ``ecos_simulation_create_from_ssp``).  Hence one set name for all components.
* Both match XML prefixes literally (boost property_tree / pugixml), so the
  files use exactly the prefixes ``ssd``, ``ssc``, ``ssv`` and ``osp``.

:func:`read_ssp` parses namespace-aware (any prefixes) and is the inverse of
:func:`write_ssp`.
"""
from __future__ import annotations

import math
import shutil
import zipfile
from pathlib import Path, PurePosixPath
from typing import Any

from lxml import etree

from harness.result import write_atomic
from harness.system import Component, Connection, ExperimentSetup, System

__all__ = [
    "PARAMETER_SET_NAME",
    "SSD_NAME",
    "read_ssp",
    "read_experiment",
    "parameter_set_names",
    "read_model_descriptions",
    "write_ssp",
]

NS_SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
NS_SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
NS_SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
NS_OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
OSP_ANNOTATION_TYPE = "com.opensimulationplatform"
FMU_TYPE = "application/x-fmu-sharedlibrary"
SSV_TYPE = "application/x-ssp-parameter-set"

SSD_NAME = "SystemStructure.ssd"
PARAMETER_SET_NAME = "start_values"

_SSD_NSMAP = {"ssd": NS_SSD, "ssc": NS_SSC, "ssv": NS_SSV, "osp": NS_OSP}
_SSV_NSMAP = {"ssv": NS_SSV, "ssc": NS_SSC}
_SSC_TYPES = ("Real", "Integer", "Boolean", "String")
_BASE_UNIT_ATTRS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _q(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"


# ---------------------------------------------------------------- values


def _format_value(vtype: str, value: Any, where: str) -> str:
    """The XML text of ``value`` for an FMU variable of type ``vtype``."""
    if vtype == "Real":
        if isinstance(value, str):
            raise ValueError(f"{where}: Real start value must be a number, got {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"{where}: non-finite start value {value!r}")
        return repr(v)
    if vtype == "Integer":
        if isinstance(value, float) and not value.is_integer():
            raise ValueError(f"{where}: Integer start value {value!r} is not integral")
        if isinstance(value, str):
            raise ValueError(f"{where}: Integer start value must be a number, got {value!r}")
        v = int(value)
        if not -(2**31) <= v < 2**31:
            raise ValueError(f"{where}: Integer start value {v} out of 32-bit range")
        return str(v)
    if vtype == "Boolean":
        if isinstance(value, str):
            if value.lower() not in ("true", "false", "1", "0"):
                raise ValueError(f"{where}: bad Boolean start value {value!r}")
            return "true" if value.lower() in ("true", "1") else "false"
        if value not in (0, 1):  # True/False/0/1
            raise ValueError(f"{where}: bad Boolean start value {value!r}")
        return "true" if value else "false"
    if vtype == "String":
        return str(value)
    raise ValueError(f"{where}: variables of type {vtype} are not supported in SSP export")


def _parse_value(vtype: str, text: str) -> float | int | bool | str:
    if vtype == "Real":
        return float(text)
    if vtype == "Integer":
        return int(text)
    if vtype == "Boolean":
        t = text.strip().lower()
        if t not in ("true", "false", "1", "0"):
            raise ValueError(f"bad xs:boolean {text!r}")
        return t in ("true", "1")
    if vtype == "String":
        return text
    raise ValueError(f"parameter type {vtype} is not supported")


# ---------------------------------------------------------------- model descriptions


def _read_md(fmu: Path):
    from fmpy import read_model_description

    return read_model_description(str(fmu), validate=False)


def _variable_unit(v) -> str | None:
    if v.type != "Real":
        return None
    if v.unit:
        return v.unit
    if v.declaredType is not None and getattr(v.declaredType, "unit", None):
        return v.declaredType.unit
    return None


# ---------------------------------------------------------------- write


def write_ssp(
    system: System,
    path: Path,
    parameter_values: dict[str, dict[str, float | int | bool | str]] | None = None,
) -> None:
    """Write ``system`` as a standard SSP 1.0 package at ``path`` (atomically).

    parameter_values: instance → {variable → value}, merged over each component's
        ``start_values`` (these win); all of them go into the instance's .ssv.

    Raises ValueError for unknown instances/variables, connections that are not
    output → input of one type (or feed an input twice), start values on variables that are neither
    parameters nor inputs (libcosim would drop them), and unsupported types.
    """
    path = Path(path)
    parameter_values = parameter_values or {}
    names = [c.name for c in system.components]
    if len(set(names)) != len(names):
        raise ValueError(f"duplicate instance names in {names}")
    unknown = set(parameter_values) - set(names)
    if unknown:
        raise ValueError(f"parameter_values for unknown instances: {sorted(unknown)}")
    exp = system.experiment
    if not (exp.step > 0 and exp.stop_time > exp.start_time):
        raise ValueError(f"bad experiment {exp}")

    mds = {}
    variables: dict[str, dict[str, Any]] = {}
    for c in system.components:
        fmu = Path(c.fmu)
        if not fmu.is_file():
            raise ValueError(f"{c.name}: FMU {fmu} not found")
        md = _read_md(fmu)
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            raise ValueError(f"{c.name}: {fmu} is not an FMI 2.0 co-simulation FMU")
        mds[c.name] = md
        variables[c.name] = {v.name: v for v in md.modelVariables}

    def var(instance: str, name: str):
        try:
            return variables[instance][name]
        except KeyError:
            raise ValueError(f"{instance} ({system.component(instance).fmu}) has no variable {name!r}") from None

    # the wiring checks of every engine (harness.checks): names, causality, types,
    # inputs fed twice or not at all, start values only on parameters and inputs
    from dataclasses import replace

    from .checks import plan_system
    from .fmu_slave import model_variables

    with_values = replace(
        system,
        components=tuple(replace(c, start_values={**c.start_values, **parameter_values.get(c.name, {})}) for c in system.components),
    )
    plan_system(
        with_values,
        {c.name: model_variables(Path(c.fmu), mds[c.name]) for c in system.components},
        require_connected_inputs=False,
    )

    # used variables per instance, in a stable order
    used: dict[str, dict[str, Any]] = {n: {} for n in names}
    for conn in system.connections:
        src, dst = var(conn.source, conn.source_variable), var(conn.target, conn.target_variable)
        used[conn.source][src.name] = src
        used[conn.target][dst.name] = dst

    starts: dict[str, dict[str, Any]] = {}
    for c in system.components:
        values = {**c.start_values, **parameter_values.get(c.name, {})}
        for name in values:  # checked above: parameters and inputs only (libcosim drops the rest)
            used[c.name][name] = var(c.name, name)
        starts[c.name] = values

    # FMU files -> archive names (one copy per distinct file)
    arcnames: dict[Path, str] = {}
    taken: set[str] = set()
    for c in system.components:
        key = Path(c.fmu).resolve()
        if key in arcnames:
            continue
        base = key.name
        arc = f"resources/{base}"
        if arc in taken:
            arc = f"resources/{c.name}_{base}"
        taken.add(arc)
        arcnames[key] = arc

    # units used anywhere, with their definitions from the FMUs
    unit_defs: dict[str, Any] = {}
    for c in system.components:
        defs = {u.name: u for u in (mds[c.name].unitDefinitions or [])}
        for v in used[c.name].values():
            u = _variable_unit(v)
            if u and u not in unit_defs:
                unit_defs[u] = defs.get(u)

    ssd = _build_ssd(system, path.stem or "system", used, starts, arcnames, unit_defs)
    ssvs = {
        c.name: _build_ssv(c.name, starts[c.name], variables[c.name], unit_defs)
        for c in system.components
        if starts[c.name]
    }

    def write(f):
        with zipfile.ZipFile(f, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr(SSD_NAME, _to_bytes(ssd))
            for name, ssv in ssvs.items():
                z.writestr(f"parameters/{name}.ssv", _to_bytes(ssv))
            for fmu, arc in arcnames.items():
                z.write(fmu, arc, compress_type=zipfile.ZIP_STORED)

    write_atomic(path, write, mode="wb")


def _to_bytes(root) -> bytes:
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _units_element(parent_tag: str, unit_defs: dict[str, Any]):
    units = etree.Element(parent_tag)
    for name, u in unit_defs.items():
        unit = etree.SubElement(units, _q(NS_SSC, "Unit"), name=name)
        attrs = {}
        bu = u.baseUnit if u is not None else None
        if bu is not None:
            for a in _BASE_UNIT_ATTRS:
                if getattr(bu, a):
                    attrs[a] = str(int(getattr(bu, a)))
            if bu.factor != 1.0:
                attrs["factor"] = repr(float(bu.factor))
            if bu.offset != 0.0:
                attrs["offset"] = repr(float(bu.offset))
        etree.SubElement(unit, _q(NS_SSC, "BaseUnit"), **attrs)
    return units


def _build_ssd(system, name, used, starts, arcnames, unit_defs):
    root = etree.Element(_q(NS_SSD, "SystemStructureDescription"), nsmap=_SSD_NSMAP)
    root.set("version", "1.0")
    root.set("name", name)
    root.set("generationTool", "pmarm harness")
    sysel = etree.SubElement(root, _q(NS_SSD, "System"), name=name)
    elements = etree.SubElement(sysel, _q(NS_SSD, "Elements"))
    for c in system.components:
        comp = etree.SubElement(
            elements,
            _q(NS_SSD, "Component"),
            name=c.name,
            type=FMU_TYPE,
            source=arcnames[Path(c.fmu).resolve()],
        )
        if used[c.name]:
            connectors = etree.SubElement(comp, _q(NS_SSD, "Connectors"))
            for v in used[c.name].values():
                if v.type not in _SSC_TYPES:
                    raise ValueError(f"{c.name}.{v.name}: type {v.type} is not supported in SSP export")
                conn = etree.SubElement(connectors, _q(NS_SSD, "Connector"), name=v.name, kind=v.causality)
                t = etree.SubElement(conn, _q(NS_SSC, v.type))
                unit = _variable_unit(v)
                if unit:
                    t.set("unit", unit)
        if starts[c.name]:
            bindings = etree.SubElement(comp, _q(NS_SSD, "ParameterBindings"))
            etree.SubElement(
                bindings, _q(NS_SSD, "ParameterBinding"), type=SSV_TYPE, source=f"parameters/{c.name}.ssv"
            )
    if system.connections:
        conns = etree.SubElement(sysel, _q(NS_SSD, "Connections"))
        for k in system.connections:
            etree.SubElement(
                conns,
                _q(NS_SSD, "Connection"),
                startElement=k.source,
                startConnector=k.source_variable,
                endElement=k.target,
                endConnector=k.target_variable,
            )
    if unit_defs:
        root.append(_units_element(_q(NS_SSD, "Units"), unit_defs))
    exp = system.experiment
    de = etree.SubElement(
        root, _q(NS_SSD, "DefaultExperiment"), startTime=repr(float(exp.start_time)), stopTime=repr(float(exp.stop_time))
    )
    ann = etree.SubElement(etree.SubElement(de, _q(NS_SSD, "Annotations")), _q(NS_SSC, "Annotation"), type=OSP_ANNOTATION_TYPE)
    alg = etree.SubElement(ann, _q(NS_OSP, "Algorithm"))
    etree.SubElement(alg, _q(NS_OSP, "FixedStepAlgorithm"), baseStepSize=repr(float(exp.step)))
    return root


def _build_ssv(instance, values, variables, unit_defs):
    root = etree.Element(_q(NS_SSV, "ParameterSet"), nsmap=_SSV_NSMAP)
    root.set("version", "1.0")
    root.set("name", PARAMETER_SET_NAME)
    params = etree.SubElement(root, _q(NS_SSV, "Parameters"))
    used_units = {}
    for name, value in values.items():
        v = variables[name]
        p = etree.SubElement(params, _q(NS_SSV, "Parameter"), name=name)
        t = etree.SubElement(p, _q(NS_SSV, v.type))
        t.set("value", _format_value(v.type, value, f"{instance}.{name}"))
        unit = _variable_unit(v)
        if unit:
            t.set("unit", unit)
            used_units[unit] = unit_defs.get(unit)
    if used_units:
        root.append(_units_element(_q(NS_SSV, "Units"), used_units))
    return root


# ---------------------------------------------------------------- read


def _open_ssd(path: Path):
    """(ssd root element) of the SSP zip or directory at ``path``."""
    path = Path(path)
    if path.is_dir():
        return etree.parse(str(path / SSD_NAME)).getroot()
    with zipfile.ZipFile(path) as z:
        return etree.fromstring(z.read(SSD_NAME))


def _check_version(root) -> None:
    if root.tag != _q(NS_SSD, "SystemStructureDescription"):
        raise ValueError(f"not an SSP 1.0 SystemStructureDescription: root {root.tag}")


def read_experiment(path: Path) -> ExperimentSetup:
    """The experiment stored in the SSP at ``path`` (zip or extracted directory).

    startTime/stopTime from ``ssd:DefaultExperiment`` and the step from the OSP
    ``osp:FixedStepAlgorithm baseStepSize`` annotation; missing attributes take the
    :class:`ExperimentSetup` defaults.
    """
    root = _open_ssd(path)
    _check_version(root)
    return _experiment(root)


def _experiment(root) -> ExperimentSetup:
    default = ExperimentSetup()
    de = root.find(_q(NS_SSD, "DefaultExperiment"))
    if de is None:
        return default
    start = float(de.get("startTime", default.start_time))
    stop = float(de.get("stopTime", default.stop_time))
    step = default.step
    for ann in de.iterfind(f"{_q(NS_SSD, 'Annotations')}/{_q(NS_SSC, 'Annotation')}"):
        if ann.get("type") != OSP_ANNOTATION_TYPE:
            continue
        fs = ann.find(f"{_q(NS_OSP, 'Algorithm')}/{_q(NS_OSP, 'FixedStepAlgorithm')}")
        if fs is not None and fs.get("baseStepSize") is not None:
            step = float(fs.get("baseStepSize"))
    return ExperimentSetup(start_time=start, stop_time=stop, step=step)


def parameter_set_names(path: Path) -> list[str]:
    """Names of the ``ssv:ParameterSet`` s bound to components, in document order.

    (Ecos applies a parameter set only by name; see the module docstring.)
    """
    path = Path(path)
    root = _open_ssd(path)
    names: list[str] = []
    for comp, binding in _component_bindings(root):
        ps = _binding_parameter_set(binding, lambda src: _read_member(path, src))
        n = ps.get("name")
        if n not in names:
            names.append(n)
    return names


def read_model_descriptions(path: Path) -> dict:
    """Instance name → fmpy ``ModelDescription`` of its FMU, read inside the SSP at ``path``."""
    import io

    from fmpy import read_model_description

    path = Path(path)
    root = _open_ssd(path)
    _check_version(root)
    out = {}
    for comp in root.find(_q(NS_SSD, "System")).iterfind(f"{_q(NS_SSD, 'Elements')}/{_q(NS_SSD, 'Component')}"):
        data = _read_member(path, comp.get("source"))
        out[comp.get("name")] = read_model_description(io.BytesIO(data), validate=False)
    return out


def _read_member(path: Path, member: str) -> bytes:
    path = Path(path)
    if path.is_dir():
        return (path / member).read_bytes()
    with zipfile.ZipFile(path) as z:
        return z.read(str(PurePosixPath(member)))


def _component_bindings(root):
    system = root.find(_q(NS_SSD, "System"))
    for comp in system.iterfind(f"{_q(NS_SSD, 'Elements')}/{_q(NS_SSD, 'Component')}"):
        for b in comp.iterfind(f"{_q(NS_SSD, 'ParameterBindings')}/{_q(NS_SSD, 'ParameterBinding')}"):
            yield comp, b


def _binding_parameter_set(binding, load):
    src = binding.get("source")
    if src is not None:
        if binding.get("sourceBase", "SSD") != "SSD":
            raise ValueError("ParameterBinding sourceBase='component' is not supported")
        return etree.fromstring(load(src))
    ps = binding.find(f"{_q(NS_SSD, 'ParameterValues')}/{_q(NS_SSV, 'ParameterSet')}")
    if ps is None:
        raise ValueError("ParameterBinding without source or inline ssv:ParameterSet")
    return ps


def _safe_extract(z: zipfile.ZipFile, dest: Path) -> None:
    dest = dest.resolve()
    for info in z.infolist():
        target = (dest / info.filename).resolve()
        if dest != target and dest not in target.parents:
            raise ValueError(f"unsafe path in SSP archive: {info.filename!r}")
    z.extractall(dest)


def read_ssp(path: Path, workdir: Path) -> System:
    """Read the SSP at ``path``: extract it into ``workdir`` and return its System.

    Components (FMU paths point into ``workdir``), connections, component-level
    parameter bindings (→ ``Component.start_values``; with several bindings on one
    component, later ones override earlier ones here, while libcosim applies only
    the first and Ecos only the one it is given by name — write_ssp writes one) and
    the experiment (see
    :func:`read_experiment`). Nested systems, system-level parameter bindings
    (neither libcosim nor Ecos applies them), non-FMU components, parameter
    mappings and Enumeration/Binary parameters raise ValueError.
    """
    path, workdir = Path(path), Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    if path.is_dir():
        shutil.copytree(path, workdir, dirs_exist_ok=True)
    else:
        with zipfile.ZipFile(path) as z:
            _safe_extract(z, workdir)
    ssd_path = workdir / SSD_NAME
    root = etree.parse(str(ssd_path)).getroot()
    _check_version(root)
    system = root.find(_q(NS_SSD, "System"))
    if system is None:
        raise ValueError("SSD has no ssd:System")
    if system.find(_q(NS_SSD, "ParameterBindings")) is not None:
        raise ValueError("system-level ssd:ParameterBindings are not supported (libcosim and Ecos ignore them)")

    components = []
    elements = system.find(_q(NS_SSD, "Elements"))
    for el in (elements if elements is not None else []):
        if not isinstance(el.tag, str):
            continue  # comments
        if el.tag != _q(NS_SSD, "Component"):
            raise ValueError(f"unsupported element {etree.QName(el).localname!r} (only FMU components)")
        name = el.get("name")
        ctype = el.get("type", FMU_TYPE)
        if ctype != FMU_TYPE:
            raise ValueError(f"{name}: component type {ctype} is not supported")
        fmu = (ssd_path.parent / el.get("source")).resolve()
        start_values: dict[str, float | int | bool | str] = {}
        for b in el.iterfind(f"{_q(NS_SSD, 'ParameterBindings')}/{_q(NS_SSD, 'ParameterBinding')}"):
            if b.find(f"{_q(NS_SSD, 'ParameterValues')}") is None and b.get("source") is None:
                raise ValueError(f"{name}: ParameterBinding without source or values")
            if b.find(_q(NS_SSD, "ParameterMapping")) is not None:
                raise ValueError(f"{name}: ParameterMapping is not supported")
            ps = _binding_parameter_set(b, lambda src: (ssd_path.parent / src).read_bytes())
            prefix = b.get("prefix", "")
            for p in ps.iterfind(f"{_q(NS_SSV, 'Parameters')}/{_q(NS_SSV, 'Parameter')}"):
                typed = [t for t in p if isinstance(t.tag, str) and etree.QName(t).namespace == NS_SSV
                         and etree.QName(t).localname != "Annotations"]
                if len(typed) != 1:
                    raise ValueError(f"{name}: parameter {p.get('name')!r} has no single type element")
                vtype = etree.QName(typed[0]).localname
                start_values[prefix + p.get("name")] = _parse_value(vtype, typed[0].get("value"))
        components.append(Component(name=name, fmu=fmu, start_values=start_values))

    connections = []
    conns = system.find(_q(NS_SSD, "Connections"))
    for k in (conns if conns is not None else []):
        if not isinstance(k.tag, str):
            continue
        if k.find(_q(NS_SSC, "LinearTransformation")) is not None or any(
            isinstance(t.tag, str) and etree.QName(t).localname.endswith("Transformation") for t in k
        ):
            raise ValueError(f"connection {k.get('startElement')}.{k.get('startConnector')}: transformations are not supported")
        if k.get("startElement") is None or k.get("endElement") is None:
            raise ValueError("connections to the system's own connectors are not supported")
        connections.append(
            Connection(
                source=k.get("startElement"),
                source_variable=k.get("startConnector"),
                target=k.get("endElement"),
                target_variable=k.get("endConnector"),
            )
        )
    return System(components=tuple(components), connections=tuple(connections), experiment=_experiment(root))
