"""SSP 1.0 export/import (harness.ssp): round trip, schema, content, errors."""
from __future__ import annotations

import zipfile
from pathlib import Path

import pytest
import xmlschema
from lxml import etree

import fmpy
from harness.ssp import (
    NS_OSP,
    NS_SSC,
    NS_SSD,
    NS_SSV,
    PARAMETER_SET_NAME,
    parameter_set_names,
    read_experiment,
    read_model_descriptions,
    read_ssp,
    write_ssp,
)
from harness.cosim.system import Component, Connection, ExperimentSetup, System

try:
    from toy_fmus import toy_fmus  # noqa: F401  (pytest fixture)
except ImportError:  # tests/ imported as a package
    from tests.toy_fmus import toy_fmus  # noqa: F401

pytestmark = pytest.mark.integration

SCHEMA_DIR = Path(fmpy.__file__).parent / "ssp" / "schema"
NS = {"ssd": NS_SSD, "ssc": NS_SSC, "ssv": NS_SSV, "osp": NS_OSP}


def chain(fmus, **src_starts) -> System:
    starts = {"a": 2.0, "b": 1.0, "n0": 3, "enabled": False, "label": "hello", **src_starts}
    return System(
        components=(
            Component("src", fmus["source"], starts),
            Component("hold", fmus["hold"], {"k": 3.0}),
        ),
        connections=(Connection("src", "y", "hold", "u"),),
        experiment=ExperimentSetup(start_time=0.0, stop_time=1.0, step=0.25),
    )


@pytest.fixture
def ssp(toy_fmus, tmp_path) -> Path:
    path = tmp_path / "chain.ssp"
    write_ssp(chain(toy_fmus), path)
    return path


def members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as z:
        return {n: z.read(n) for n in z.namelist()}


def test_round_trip(toy_fmus, ssp, tmp_path):
    original = chain(toy_fmus)
    back = read_ssp(ssp, tmp_path / "x")
    assert [c.name for c in back.components] == ["src", "hold"]
    for c0, c1 in zip(original.components, back.components):
        assert c1.start_values == c0.start_values
        # types survive (bool stays bool, int stays int)
        assert {k: type(v) for k, v in c1.start_values.items()} == {k: type(v) for k, v in c0.start_values.items()}
        assert c1.fmu.is_file() and tmp_path / "x" in c1.fmu.parents
        assert c1.fmu.read_bytes() == Path(c0.fmu).read_bytes()
    assert back.connections == original.connections
    assert back.experiment == original.experiment
    # and once more: read → write → read is stable
    again = tmp_path / "again.ssp"
    write_ssp(back, again)
    assert read_ssp(again, tmp_path / "y").components[0].start_values == original.components[0].start_values


def test_parameter_values_override_start_values(toy_fmus, tmp_path):
    path = tmp_path / "p.ssp"
    write_ssp(chain(toy_fmus), path, parameter_values={"src": {"a": 5, "fail_at": 7}, "hold": {"k": 0.5}})
    back = read_ssp(path, tmp_path / "x")
    src, hold = back.components
    assert src.start_values["a"] == 5.0 and isinstance(src.start_values["a"], float)  # FMU type wins
    assert src.start_values["fail_at"] == 7 and src.start_values["b"] == 1.0
    assert hold.start_values == {"k": 0.5}


def test_schema_valid(ssp, tmp_path):
    ssd_schema = xmlschema.XMLSchema(str(SCHEMA_DIR / "SystemStructureDescription.xsd"))
    ssv_schema = xmlschema.XMLSchema(str(SCHEMA_DIR / "SystemStructureParameterValues.xsd"))
    files = members(ssp)
    ssvs = [n for n in files if n.endswith(".ssv")]
    assert sorted(ssvs) == ["parameters/hold.ssv", "parameters/src.ssv"]
    ssd_schema.validate(etree.fromstring(files["SystemStructure.ssd"]))
    for n in ssvs:
        ssv_schema.validate(etree.fromstring(files[n]))
    # lxml's validator agrees
    for xsd, name in [("SystemStructureDescription.xsd", "SystemStructure.ssd"),
                      ("SystemStructureParameterValues.xsd", "parameters/src.ssv")]:
        schema = etree.XMLSchema(etree.parse(str(SCHEMA_DIR / xsd)))
        assert schema.validate(etree.fromstring(files[name])), schema.error_log
    # and fmpy's own SSP reader (which validates) reads it
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(ssp), validate=True)
    assert [c.name for c in ssd.system.elements] == ["src", "hold"]


def test_ssd_content(ssp):
    files = members(ssp)
    assert sorted(n for n in files if n.startswith("resources/")) == ["resources/ToyHold.fmu", "resources/ToySource.fmu"]
    root = etree.fromstring(files["SystemStructure.ssd"])
    assert root.get("version") == "1.0"
    # the engines match prefixes literally
    assert root.tag == f"{{{NS_SSD}}}SystemStructureDescription" and root.prefix == "ssd"
    comps = root.findall("ssd:System/ssd:Elements/ssd:Component", NS)
    assert [(c.get("name"), c.get("type"), c.get("source")) for c in comps] == [
        ("src", "application/x-fmu-sharedlibrary", "resources/ToySource.fmu"),
        ("hold", "application/x-fmu-sharedlibrary", "resources/ToyHold.fmu"),
    ]

    def connectors(comp):
        out = {}
        for c in comp.findall("ssd:Connectors/ssd:Connector", NS):
            (t,) = list(c)
            out[c.get("name")] = (c.get("kind"), etree.QName(t).localname, t.get("unit"))
        return out

    assert connectors(comps[0]) == {
        "y": ("output", "Real", "m"),
        "a": ("parameter", "Real", None),
        "b": ("parameter", "Real", None),
        "n0": ("parameter", "Integer", None),
        "enabled": ("parameter", "Boolean", None),
        "label": ("parameter", "String", None),
    }
    assert connectors(comps[1]) == {"u": ("input", "Real", "m"), "k": ("parameter", "Real", None)}
    for comp in comps:
        (b,) = comp.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS)
        assert b.get("source") == f"parameters/{comp.get('name')}.ssv"
        ps = etree.fromstring(files[b.get("source")])
        assert ps.get("name") == PARAMETER_SET_NAME and ps.prefix == "ssv"
    src_params = {
        p.get("name"): (etree.QName(p[0]).localname, p[0].get("value"))
        for p in etree.fromstring(files["parameters/src.ssv"]).findall("ssv:Parameters/ssv:Parameter", NS)
    }
    assert src_params == {
        "a": ("Real", "2.0"),
        "b": ("Real", "1.0"),
        "n0": ("Integer", "3"),
        "enabled": ("Boolean", "false"),
        "label": ("String", "hello"),
    }
    (conn,) = root.findall("ssd:System/ssd:Connections/ssd:Connection", NS)
    assert dict(conn.attrib) == {"startElement": "src", "startConnector": "y", "endElement": "hold", "endConnector": "u"}
    (unit,) = root.findall("ssd:Units/ssc:Unit", NS)
    assert unit.get("name") == "m" and unit.find("ssc:BaseUnit", NS).attrib == {"m": "1"}
    de = root.find("ssd:DefaultExperiment", NS)
    assert (de.get("startTime"), de.get("stopTime")) == ("0.0", "1.0")
    ann = de.find("ssd:Annotations/ssc:Annotation", NS)
    assert ann.get("type") == "com.opensimulationplatform"
    assert ann.find("osp:Algorithm/osp:FixedStepAlgorithm", NS).get("baseStepSize") == "0.25"


def test_helpers(ssp):
    assert read_experiment(ssp) == ExperimentSetup(0.0, 1.0, 0.25)
    assert parameter_set_names(ssp) == [PARAMETER_SET_NAME]
    mds = read_model_descriptions(ssp)
    assert sorted(mds) == ["hold", "src"] and mds["src"].modelName == "ToySource"


def test_no_start_values_no_binding(toy_fmus, tmp_path):
    system = System(
        (Component("src", toy_fmus["source"]), Component("hold", toy_fmus["hold"])),
        (Connection("src", "y", "hold", "u"),),
    )
    path = tmp_path / "bare.ssp"
    write_ssp(system, path)
    assert not [n for n in members(path) if n.endswith(".ssv")]
    back = read_ssp(path, tmp_path / "x")
    assert [c.start_values for c in back.components] == [{}, {}]
    assert back.experiment == ExperimentSetup()


def test_shared_fmu_copied_once(toy_fmus, tmp_path):
    system = System(
        (Component("h1", toy_fmus["hold"], {"k": 1.0}), Component("h2", toy_fmus["hold"], {"k": 2.0})),
        (),
    )
    path = tmp_path / "two.ssp"
    write_ssp(system, path)
    assert [n for n in members(path) if n.startswith("resources/")] == ["resources/ToyHold.fmu"]
    back = read_ssp(path, tmp_path / "x")
    assert back.components[0].fmu == back.components[1].fmu
    assert [c.start_values["k"] for c in back.components] == [1.0, 2.0]


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(components_src={"nope": 1.0}), "no variable 'nope'"),
        (dict(components_src={"y": 1.0}), "start value for src.y: a .* output cannot be set"),
        (dict(components_src={"n0": 1.5}), "not integral"),
        (dict(components_src={"a": float("nan")}), "non-finite"),
        (dict(connection=Connection("src", "y", "hold", "y")), "not an input"),
        (dict(connection=Connection("src", "count", "hold", "u")), "type mismatch, Integer output to Real input"),
        (dict(connection=Connection("src", "y", "ghost", "u")), "unknown instance"),
        (dict(connection=Connection("hold", "y", "hold", "u")), "fed twice"),
        (dict(parameter_values={"ghost": {"k": 1}}), "unknown instances"),
    ],
)
def test_errors_write_nothing(toy_fmus, tmp_path, change, message):
    system = chain(toy_fmus, **change.get("components_src", {}))
    if "connection" in change:
        system = System(system.components, system.connections + (change["connection"],), system.experiment)
    path = tmp_path / "bad.ssp"
    with pytest.raises(ValueError, match=message):
        write_ssp(system, path, parameter_values=change.get("parameter_values"))
    assert list(tmp_path.iterdir()) == []


def test_write_is_atomic(toy_fmus, tmp_path, monkeypatch):
    path = tmp_path / "chain.ssp"
    write_ssp(chain(toy_fmus), path)
    before = path.read_bytes()

    import harness.ssp as ssp_module

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(ssp_module.write, "to_bytes", boom)
    with pytest.raises(OSError, match="disk full"):
        write_ssp(chain(toy_fmus, a=9.0), path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["chain.ssp"]


def test_read_rejects_path_traversal(tmp_path):
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(bad, "w") as z:
        z.writestr("SystemStructure.ssd", "<x/>")
        z.writestr("../evil.txt", "x")
    with pytest.raises(ValueError, match="leads out of the archive"):
        read_ssp(bad, tmp_path / "x")
    assert not (tmp_path / "evil.txt").exists()


def test_read_inline_parameter_values(toy_fmus, ssp, tmp_path):
    """A foreign-style SSD with inline ssd:ParameterValues and other prefixes reads the same."""
    files = members(ssp)
    root = etree.fromstring(files["SystemStructure.ssd"])
    comp = root.find("ssd:System/ssd:Elements/ssd:Component[@name='hold']", NS)
    binding = comp.find("ssd:ParameterBindings/ssd:ParameterBinding", NS)
    del binding.attrib["source"]
    values = etree.SubElement(binding, f"{{{NS_SSD}}}ParameterValues")
    values.append(etree.fromstring(files["parameters/hold.ssv"].replace(b"3.0", b"4.0")))
    # re-serialise with different prefixes: the reader must be namespace-aware
    text = etree.tostring(root).replace(b"ssd:", b"d:").replace(b"xmlns:ssd=", b"xmlns:d=")
    other = tmp_path / "inline.ssp"
    with zipfile.ZipFile(other, "w") as z:
        for name, data in files.items():
            if name != "parameters/hold.ssv":
                z.writestr(name, text if name == "SystemStructure.ssd" else data)
    back = read_ssp(other, tmp_path / "x")
    assert back.component("hold").start_values == {"k": 4.0}
    assert back.component("src").start_values["label"] == "hello"
