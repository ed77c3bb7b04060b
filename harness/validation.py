"""FMU validation by two independent checkers, reported per checker.

* ``fmpy``: :func:`fmpy.validation.validate_fmu` — the modelDescription.xml against the
  FMI 2.0 schema, plus fmpy's own rules (units, declared types, ModelStructure indices,
  variable names under the naming convention, …).
* ``fmu-manipulation-toolbox``: the checkers of ``fmutool -check`` through its Python API
  (:func:`fmu_manipulation_toolbox.checker.get_checkers`): the XSD of the FMU's FMI
  version ("FMU Generic Conformity Checks") and the rules the schema cannot express
  ("FMU Semantic Checks": unique names, causality × variability, initial and start,
  ModelStructure). Checkers other packages register under the toolbox's entry point
  group run too.

* ``archive``: the shared library of this platform (``binaries/<platform>/<modelIdentifier>``)
  is in the archive and loads (dlopen in a child process, so a library that crashes on
  load cannot take the caller with it; when it is missing, the message names the
  platforms the FMU has); and for a unit built by pmarm, its GUID is still the hash of
  its content (fmus.bundle.content_guid): an archive changed after the build (e.g. a
  modelDescription.xml edited by hand) is invalid.

A checker that is not installed gives a ``skipped`` result saying what to install; it is
never left out silently.
"""
from __future__ import annotations

import logging
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

__all__ = ["CheckResult", "CHECKERS", "check_archive", "check_fmpy", "check_toolbox", "validate"]

TOOLBOX = "fmu-manipulation-toolbox"
TOOLBOX_INSTALL = "pip install 'pmarm[container]'"


@dataclass(frozen=True)
class CheckResult:
    """What one checker said about one FMU.

    status: "valid", "invalid" (``messages`` are the problems) or "skipped"
        (``messages`` say why and how to install the checker);
    checks: the names of the checks that ran.
    """

    checker: str
    status: str
    messages: tuple[str, ...] = ()
    checks: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return self.status != "invalid"


def check_fmpy(fmu: Path) -> CheckResult:
    """fmpy's validate_fmu."""
    from fmpy.validation import validate_fmu

    try:
        problems = validate_fmu(str(fmu))
    except (zipfile.BadZipFile, OSError) as exc:  # not a zip archive, unreadable
        problems = [f"{type(exc).__name__}: {exc}"]
    checks = ("validate_fmu",)
    if problems:
        return CheckResult("fmpy", "invalid", tuple(str(p) for p in problems), checks)
    return CheckResult("fmpy", "valid", (), checks)


class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


def check_toolbox(fmu: Path) -> CheckResult:
    """The checkers of ``fmutool -check`` (fmu-manipulation-toolbox), when installed."""
    try:
        from fmu_manipulation_toolbox.checker import get_checkers
        from fmu_manipulation_toolbox.operations import FMU, FMUError, OperationError
    except ImportError:
        return CheckResult(TOOLBOX, "skipped", (f"not installed ({TOOLBOX_INSTALL})",))
    logger = logging.getLogger("fmu_manipulation_toolbox")
    handler = _Records()
    saved = (logger.level, logger.propagate)
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    logger.propagate = False  # the findings are returned, not printed
    checks: list[str] = []
    failure: str | None = None
    try:
        with FMU(str(fmu)) as archive:
            for checker in get_checkers():
                operation = checker()
                checks.append(repr(operation))
                archive.apply_operation(operation)
    except (FMUError, OperationError) as exc:
        failure = f"{type(exc).__name__}: {exc.reason}"
    finally:
        logger.removeHandler(handler)
        logger.setLevel(saved[0])
        logger.propagate = saved[1]
    errors = [r.getMessage() for r in handler.records if r.levelno >= logging.ERROR]
    if failure:
        errors.append(failure)
    if errors:
        warnings = [f"warning: {r.getMessage()}" for r in handler.records if r.levelno == logging.WARNING]
        return CheckResult(TOOLBOX, "invalid", tuple(errors + warnings), tuple(checks))
    return CheckResult(TOOLBOX, "valid", tuple(r.getMessage() for r in handler.records), tuple(checks))


_LOAD = ("import ctypes, sys\n"
         "lib = ctypes.CDLL(sys.argv[1])\n"
         "missing = [f for f in sys.argv[2:] if not hasattr(lib, f)]\n"
         "sys.exit('does not export ' + ', '.join(missing) if missing else 0)\n")
_EXPORTS = {"2": ("fmi2Instantiate", "fmi2DoStep", "fmi2FreeInstance"),
            "3": ("fmi3InstantiateCoSimulation", "fmi3DoStep", "fmi3FreeInstance")}


def _platform(fmi_version: str = "2.0") -> tuple[str, str]:
    """(platform folder of FMI ``fmi_version``, library suffix) of this machine."""
    from fmpy import platform, platform_tuple, sharedLibraryExtension

    return (platform_tuple if fmi_version.startswith("3") else platform), sharedLibraryExtension


def _guid_problem(z: zipfile.ZipFile, root) -> str | None:
    """For a unit built by pmarm: why its GUID is not the hash of its content, or None."""
    from fmus.build import GENERATION_TOOL_SUFFIX
    from fmus.bundle import GUID_PLACEHOLDER, content_guid

    if not (root.get("generationTool") or "").endswith(GENERATION_TOOL_SUFFIX):
        return None
    guid = root.get("guid") or ""
    entries = {i.filename: z.read(i) for i in z.infolist() if not i.is_dir()}
    for name, data in entries.items():
        if name == "modelDescription.xml" or name.endswith("/pmarm_shim.txt"):
            entries[name] = data.replace(guid.encode(), GUID_PLACEHOLDER.encode(), 1)
    if content_guid(entries) != guid:
        return (f"the GUID {guid} is not the hash of the archive's content: the FMU was changed after "
                "the build (its units refuse a modelDescription.xml that is not theirs)")
    return None


def check_archive(fmu: Path) -> CheckResult:
    """This platform's library of ``fmu``: present, and loadable in a child process; a
    pmarm unit's GUID: the hash of its content."""
    from xml.etree import ElementTree

    checks = ("binaries", "GUID")
    try:
        with zipfile.ZipFile(fmu) as z:
            names = z.namelist()
            root = ElementTree.fromstring(z.read("modelDescription.xml"))
            version = root.get("fmiVersion") or "2.0"
            platform, suffix = _platform(version)
            cs = root.find("CoSimulation")
            identifier = cs.get("modelIdentifier") if cs is not None else None
            if not identifier:
                return CheckResult("archive", "invalid", ("no CoSimulation modelIdentifier",), checks)
            library = f"binaries/{platform}/{identifier}{suffix}"
            if library not in names:
                have = sorted({n.split("/")[1] for n in names
                               if n.count("/") == 2 and n.startswith("binaries/") and n.split("/")[2].startswith(f"{identifier}.")})
                return CheckResult("archive", "invalid", (
                    f"no {library}: the FMU cannot run on this platform ({platform}); it has binaries for "
                    f"{', '.join(have) if have else 'no platform'}",), checks)
            guid_problem = _guid_problem(z, root)
            with tempfile.TemporaryDirectory(prefix="pmarm-validate-") as tmp:
                folder = f"binaries/{platform}/"
                z.extractall(tmp, [n for n in names if n.startswith(folder)])
                exports = _EXPORTS["3" if version.startswith("3") else "2"]
                proc = subprocess.run([sys.executable, "-c", _LOAD, str(Path(tmp) / library), *exports],
                                      capture_output=True, text=True, timeout=120)
    except (zipfile.BadZipFile, OSError, KeyError, ElementTree.ParseError) as exc:
        return CheckResult("archive", "invalid", (f"{type(exc).__name__}: {exc}",), checks)
    if proc.returncode != 0:
        status = f"killed by signal {-proc.returncode}" if proc.returncode < 0 else f"exit status {proc.returncode}"
        why = (proc.stderr.strip().splitlines() or [status])[-1]
        return CheckResult("archive", "invalid", (f"{library} does not load: {why}",), checks)
    if guid_problem:
        return CheckResult("archive", "invalid", (guid_problem,), checks)
    return CheckResult("archive", "valid", (), checks)


CHECKERS = {"fmpy": check_fmpy, TOOLBOX: check_toolbox, "archive": check_archive}


def validate(fmu: Path) -> list[CheckResult]:
    """Every checker's result for ``fmu``, in the order of :data:`CHECKERS`."""
    return [check(Path(fmu)) for check in CHECKERS.values()]
