"""What the SSP writer and reader share: namespaces, names, typed values, model descriptions."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from lxml import etree

from ..errors import SspError

__all__ = [
    "NS_SSD", "NS_SSC", "NS_SSV", "NS_OSP", "OSP_ANNOTATION_TYPE", "NS_PMARM", "PMARM_ANNOTATION_TYPE", "FMU_TYPE", "SSV_TYPE", "SSD_NAME",
    "PARAMETER_SET_NAME", "q", "format_value", "parse_value", "read_md", "to_bytes",
]

NS_SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
NS_SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
NS_SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
NS_OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
OSP_ANNOTATION_TYPE = "com.opensimulationplatform"
# our own annotation on ssd:DefaultExperiment: what the harness needs beyond the SSP
# (<pmarm:Experiment coupling="jacobi" transient="1.0"/>); other tools skip unknown types
NS_PMARM = "urn:pmarm:ssp:experiment:1"
PMARM_ANNOTATION_TYPE = "pmarm.experiment"
FMU_TYPE = "application/x-fmu-sharedlibrary"
SSV_TYPE = "application/x-ssp-parameter-set"

SSD_NAME = "SystemStructure.ssd"
PARAMETER_SET_NAME = "start_values"



def q(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"




def format_value(vtype: str, value: Any, where: str) -> str:
    """The XML text of ``value`` for an FMU variable of type ``vtype``."""
    if vtype == "Real":
        if isinstance(value, str):
            raise SspError(f"{where}: Real start value must be a number, got {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise SspError(f"{where}: non-finite start value {value!r}")
        return repr(v)
    if vtype == "Integer":
        if isinstance(value, float) and not value.is_integer():
            raise SspError(f"{where}: Integer start value {value!r} is not integral")
        if isinstance(value, str):
            raise SspError(f"{where}: Integer start value must be a number, got {value!r}")
        v = int(value)
        if not -(2**31) <= v < 2**31:
            raise SspError(f"{where}: Integer start value {v} out of 32-bit range")
        return str(v)
    if vtype == "Boolean":
        if isinstance(value, str):
            if value.lower() not in ("true", "false", "1", "0"):
                raise SspError(f"{where}: bad Boolean start value {value!r}")
            return "true" if value.lower() in ("true", "1") else "false"
        if value not in (0, 1):  # True/False/0/1
            raise SspError(f"{where}: bad Boolean start value {value!r}")
        return "true" if value else "false"
    if vtype == "String":
        return str(value)
    raise SspError(f"{where}: variables of type {vtype} are not supported in SSP export")


def parse_value(vtype: str, text: str | None, what: str = "value") -> float | int | bool | str:
    """The value of an ssv typed element (``what`` names it in the SspError of a bad one)."""
    if vtype in ("Real", "Integer"):
        try:
            return float(text) if vtype == "Real" else int(text)
        except (TypeError, ValueError):
            raise SspError(f"{what}: {text!r} is not an xs:{'double' if vtype == 'Real' else 'int'}") from None
    if vtype == "Boolean":
        t = (text or "").strip().lower()
        if t not in ("true", "false", "1", "0"):
            raise SspError(f"{what}: bad xs:boolean {text!r}")
        return t in ("true", "1")
    if vtype == "String":
        return text
    raise SspError(f"parameter type {vtype} is not supported")



def read_md(fmu: Path):
    """The fmpy ModelDescription of an FMU file (SspError when it is not a readable FMU)."""
    from ..cosim.fmi import read_model_description

    try:
        return read_model_description(str(fmu), validate=False)
    except Exception as exc:  # fmpy raises whatever zipfile/lxml raise
        raise SspError(f"{fmu}: not a readable FMU ({type(exc).__name__})") from None


def to_bytes(root) -> bytes:
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
