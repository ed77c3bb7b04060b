"""A crosscheck's report: DIR/crosscheck.json, DIR/junit.xml and DIR/crosscheck.md.

* ``crosscheck.json``: the hosts (row, kind, baseline, default tolerance, the FMI
  edition it ran, why skipped)
  and every check with, per signal, max |Δ| over all rows, the tolerance and the verdict.
* ``junit.xml``: one ``<testcase>`` per host row × experiment (``classname`` the
  experiment, ``name`` the host row), a failed check as ``<failure>``, a host that could
  not run as ``<error>``, a missing host as ``<skipped>``; the per-signal table in
  ``<system-out>``. Written with xml.etree and parsed back before it is kept.
* ``crosscheck.md``: the matrix host × experiment of max |Δθ| (over both joints), then
  per host the worst max |Δ| of every signal over the experiments.
"""
from __future__ import annotations

import math
import platform
import xml.etree.ElementTree as ET
from pathlib import Path

from ..results import replacing_set, write_atomic, write_json
from .compare import SIGNALS, Check

__all__ = ["write_report", "report_dict", "junit_tree", "markdown", "signal_table"]


def _host_dict(host, reason: str | None) -> dict:
    return {"name": host.name, "label": host.label, "kind": host.kind, "baseline": host.baseline_label,
            "default_tolerance": host.tolerance, "what": host.what, "fmi": host.fmi, "available": reason is None,
            "skipped_reason": reason}


def report_dict(report) -> dict:
    """The JSON of a :class:`harness.crosscheck.matrix.Report`."""
    import numpy
    import fmpy

    return {
        "passed": report.passed,
        "interrupted": report.interrupted is not None,
        "counts": report.counts(),
        "tolerance_override": report.tolerance,
        "experiments": report.experiments,
        "hosts": [_host_dict(h, report.skipped.get(h.label)) for h in report.hosts],
        "checks": [c.as_dict() for c in report.checks],
        "platform": {"python": platform.python_version(), "machine": platform.machine(),
                     "fmpy": fmpy.__version__, "numpy": numpy.__version__},
    }


def signal_table(check: Check) -> str:
    """The per-signal lines of a check (``signal  max|Δ|  tolerance  pass|FAIL``)."""
    lines = [f"{check.label} vs {check.baseline}, {check.experiment}: {check.status}"
             + (f" ({check.message})" if check.message else "")]
    for s in check.signals:
        lines.append(f"  {s.name:24s} max|Δ| {s.max_abs_diff:10.3g}  tolerance {s.tolerance:8.3g}  "
                     f"{'pass' if s.passed else 'FAIL'}")
    return "\n".join(lines)


def junit_tree(report) -> ET.ElementTree:
    """One testsuite, one testcase per check (failures, errors, skips recorded natively)."""
    counts = report.counts()
    root = ET.Element("testsuites", name="pmarm crosscheck")
    suite = ET.SubElement(root, "testsuite", {
        "name": "pmarm crosscheck", "tests": str(len(report.checks)), "failures": str(counts["fail"]),
        "errors": str(counts["error"]), "skipped": str(counts["skipped"]),
        "time": f"{sum(c.seconds for c in report.checks):.3f}",
    })
    for c in report.checks:
        case = ET.SubElement(suite, "testcase", {"classname": f"crosscheck.{c.experiment}", "name": c.label,
                                                 "time": f"{c.seconds:.3f}"})
        if c.status == "fail":
            ET.SubElement(case, "failure", message=c.message, type="mismatch").text = signal_table(c)
        elif c.status == "error":
            ET.SubElement(case, "error", message=c.message, type="host error").text = c.message
        elif c.status == "skipped":
            ET.SubElement(case, "skipped", message=c.message)
        ET.SubElement(case, "system-out").text = signal_table(c)
    ET.indent(root)
    return ET.ElementTree(root)


def _fmt(x: float | None) -> str:
    if x is None:
        return "—"
    if not math.isfinite(x):
        return str(x)
    return "0" if x == 0 else f"{x:.2g}"


def _cell(c: Check | None) -> str:
    if c is None:
        return ""
    if c.status == "baseline":
        return "baseline"
    if c.status == "skipped":
        return "skipped"
    if c.status == "error":
        return "error"
    return _fmt(c.max_theta()) + ("" if c.status == "pass" else " ✗")


def markdown(report) -> str:
    """The matrix (host × experiment, max |Δθ| [rad]) and the per-host signal table."""
    head = "| host | baseline | " + " | ".join(report.experiments) + " |"
    lines = ["# pmarm crosscheck", "",
             f"{'PASSED' if report.passed else 'FAILED'}: " + ", ".join(f"{n} {s}" for s, n in report.counts().items() if n),
             "", "max |Δθ| over both joints and every row [rad] (✗: a signal above its tolerance)", "",
             head, "|" + "---|" * (len(report.experiments) + 2)]
    for h in report.hosts:
        cells = [_cell(report.check(h.label, e)) for e in report.experiments]
        lines.append(f"| {h.label} | {h.baseline_label if h.baseline else '—'} | " + " | ".join(cells) + " |")
    lines += ["", "Worst max |Δ| over the experiments, per signal (tolerance in brackets)", "",
              "| host | " + " | ".join(SIGNALS) + " |", "|" + "---|" * (len(SIGNALS) + 1)]
    for h in report.hosts:
        checks = [c for c in report.checks if c.label == h.label and c.signals]
        if not checks:
            continue
        cells = []
        for name in SIGNALS:
            found = [s for c in checks for s in c.signals if s.name == name]
            worst = max((s.max_abs_diff for s in found), default=None)
            tol = max((s.tolerance for s in found), default=None)
            cells.append(f"{_fmt(worst)} ({_fmt(tol)})" if found else "—")
        lines.append(f"| {h.label} | " + " | ".join(cells) + " |")
    notes = [f"* {label}: skipped — {why}" for label, why in report.skipped.items()]
    notes += [f"* {c.label}, {c.experiment}: {c.status} — {c.message}" for c in report.checks
              if c.status in ("fail", "error") or (c.status == "skipped" and c.label not in report.skipped)]
    return "\n".join(lines + ([""] + notes if notes else []) + [""])


def write_report(report, out: Path) -> dict[str, Path]:
    """Write the three files into ``out`` as a whole (the previous ones stay until the
    three new ones are complete); their paths. The JUnit file is parsed back first."""
    out = Path(out)
    paths = {"json": out / "crosscheck.json", "junit": out / "junit.xml", "markdown": out / "crosscheck.md"}
    with replacing_set(out, [p.name for p in paths.values()]) as stage:
        write_json(stage / paths["json"].name, report_dict(report))
        tree = junit_tree(report)
        junit = stage / paths["junit"].name
        write_atomic(junit, lambda f: tree.write(f, encoding="utf-8", xml_declaration=True), mode="wb")
        ET.parse(junit)  # a file CI cannot parse is worse than none
        write_atomic(stage / paths["markdown"].name, lambda f: f.write(markdown(report)))
    return paths
