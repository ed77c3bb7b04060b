"""``pmarm validate FILE.ssp``: an SSP checked without simulating it.

Three verdicts: the SSD (and every ``.ssv`` it binds) against the SSP 1.0 XML schemas
fmpy ships (``fmpy/ssp/schema``); every FMU inside with both FMU checkers
(:func:`harness.validation.validate`); and the checks ``pmarm run --ssp`` makes before
simulating (:func:`harness.ssp.anysystem.preflight`).
"""
from __future__ import annotations

import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

__all__ = ["SspReport", "validate_ssp", "schema_problems"]


@dataclass
class SspReport:
    """What validation found: schema problems, FMU verdicts (instance → CheckResults) and
    the pre-run check's problem (None when it passed)."""

    schema: list[str] = field(default_factory=list)
    fmus: dict = field(default_factory=dict)
    system: str | None = None

    @property
    def problems(self) -> int:
        fmu = sum(len(r.messages) for rs in self.fmus.values() for r in rs if not r.ok)
        return len(self.schema) + fmu + (self.system is not None)


def _schema(name: str):
    import fmpy

    return etree.XMLSchema(file=str(Path(fmpy.__file__).parent / "ssp" / "schema" / name))


def schema_problems(ssp: Path) -> list[str]:
    """The SSD and its .ssv files checked against the SSP 1.0 schemas: one line per problem."""
    out = []
    with zipfile.ZipFile(ssp) as z:
        members = {n: z.read(n) for n in z.namelist() if n.endswith((".ssd", ".ssv"))}
    for name, data in sorted(members.items()):
        schema = _schema("SystemStructureDescription.xsd" if name.endswith(".ssd")
                         else "SystemStructureParameterValues.xsd")
        try:
            doc = etree.fromstring(data, etree.XMLParser(resolve_entities=False, no_network=True))
        except etree.XMLSyntaxError as exc:
            out.append(f"{name}: not well-formed XML (line {exc.lineno})")
            continue
        if not schema.validate(doc):
            out.extend(f"{name}:{e.line}: {e.message}" for e in schema.error_log)
    return out


def validate_ssp(ssp: Path) -> SspReport:
    """Validate the SSP at ``ssp`` (a zip; SspError for a file that is no SSP)."""
    from ..archives import check_archive
    from ..errors import SspError, SystemCheckError, UserError
    from ..validation import validate
    from .anysystem import preflight
    from .common import SSD_NAME
    from .read import read_pmarm_experiment, read_ssp

    check_archive(ssp, SSD_NAME, error=SspError)
    report = SspReport(schema=schema_problems(ssp))
    with tempfile.TemporaryDirectory(prefix="pmarm-validate-") as tmp:
        try:
            system = read_ssp(ssp, Path(tmp))
        except SspError as exc:
            report.system = str(exc)
            return report
        for comp in system.components:
            report.fmus[comp.name] = validate(comp.fmu)
        try:
            preflight(system, read_pmarm_experiment(ssp).get("coupling", "gauss-seidel"))
        except (SystemCheckError, UserError) as exc:
            report.system = str(exc)
    return report
