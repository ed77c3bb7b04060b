"""An FMU that is not what was built: the GUID is the hash of every entry, the units refuse a
modelDescription.xml changed after the build, and ``pmarm validate`` names what is wrong
(a missing or broken library for this platform, a GUID that is not the content's hash).
Doctored copies of a built unit, one row per case.
"""
from __future__ import annotations

import zipfile
from pathlib import Path

import pytest
from fmpy import extract

from fmus import bundle
from harness.validation import check_archive

from fmi2_raw import RawUnit

pytestmark = pytest.mark.integration

MARKER = "binaries/linux64/pmarm_shim.txt"


def _entries(fmu: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(fmu) as z:
        return {i.filename: z.read(i) for i in z.infolist()}


def _swap_theta(xml: bytes) -> bytes:
    """theta1 and theta2 exchange their value references (2 and 3)."""
    a, b = b'name="theta1" valueReference="2"', b'name="theta2" valueReference="3"'
    assert a in xml and b in xml
    return xml.replace(a, b'name="theta1" valueReference="3"').replace(b, b'name="theta2" valueReference="2"')


DOCTORED = {  # case: (change of the entries, what validate says)
    "library missing": (lambda e: e.pop("binaries/linux64/PMArmPlant.so"), "it has binaries for win64"),
    "library broken": (lambda e: e.update({"binaries/linux64/PMArmPlant.so": b"\x7fELF" + b"\0" * 60}),
                       "does not load"),
    "value references swapped": (lambda e: e.update({"modelDescription.xml": _swap_theta(e["modelDescription.xml"])}),
                                 "is not the hash of the archive's content"),
    "a resource edited": (lambda e: e.update({"resources/slavemodule.txt": e["resources/slavemodule.txt"] + b" "}),
                          "is not the hash of the archive's content"),
}


@pytest.mark.parametrize("case", DOCTORED)
def test_validate_names_a_doctored_unit(built_fmus, tmp_path, case):
    change, says = DOCTORED[case]
    entries = _entries(built_fmus["PMArmPlant"])
    change(entries)
    bad = bundle.write_fmu(tmp_path / "PMArmPlant.fmu", entries)
    result = check_archive(bad)
    assert result.status == "invalid" and any(says in m for m in result.messages), result
    assert check_archive(built_fmus["PMArmPlant"]).status == "valid"


def test_the_guid_is_the_hash_of_every_entry(built_fmus):
    entries = _entries(built_fmus["SlidingModeController"])
    guid = bundle.content_guid({n: d.replace(_guid_of(entries).encode(), bundle.GUID_PLACEHOLDER.encode(), 1)
                                for n, d in entries.items()})
    assert guid == _guid_of(entries)
    assert f"guid={guid}\n".encode() in entries[MARKER]  # the GUID the shim requires of the host
    placeholders = {n: d.replace(guid.encode(), bundle.GUID_PLACEHOLDER.encode(), 1) for n, d in entries.items()}
    for name in entries:  # one changed byte anywhere: another GUID
        changed = dict(placeholders)
        changed[name] = changed[name] + b"\0"
        assert bundle.content_guid(changed) != guid, name


def _guid_of(entries: dict[str, bytes]) -> str:
    xml = entries["modelDescription.xml"]
    start = xml.index(b'guid="') + 6
    return xml[start:xml.index(b'"', start)].decode()


def test_a_unit_refuses_a_model_description_changed_after_the_build(built_fmus, tmp_path):
    """The host read the swapped description (same GUID): the unit does not run under it."""
    entries = _entries(built_fmus["PMArmPlant"])
    entries["modelDescription.xml"] = _swap_theta(entries["modelDescription.xml"])
    bad = bundle.write_fmu(tmp_path / "PMArmPlant.fmu", entries)
    u = RawUnit(bad, extract(str(bad), str(tmp_path / "x")))
    assert not u.c
    assert any("is not the one this unit was built with" in m for _, m in u.messages), u.messages
