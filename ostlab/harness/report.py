"""Reporting a suite: the readable table, JSON and JUnit XML (CONFORMANCE.md R1832).

>>> from .runner import SuiteReport, VectorResult
>>> r = SuiteReport(["impl"], results=[VectorResult("schedule/001-x", "schedule", "positive", "pass")])
>>> format_summary_line(r)
'passed 1, failed 0, skipped 0, not consumed 0 (1 vectors)'
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from .runner import SuiteReport

__all__ = ["format_table", "format_summary_line", "format_versions_line", "to_junit_xml"]


def format_summary_line(report: SuiteReport) -> str:
    c = report.count
    total = len(report.results) + len(report.unlisted)
    line = (f"passed {c('pass')}, failed {c('fail')}, skipped {c('skip')}, not consumed {c('not_consumed')} "
            f"({total} vectors)")
    if report.not_selected:
        line += f"; {report.not_selected} of other levels not selected"
    return line


def format_versions_line(report: SuiteReport) -> str:
    """SPEC.md R2408-R2409: the spec version the harness checks against, the corpus's and the implementation's.

    >>> from .runner import SuiteReport
    >>> format_versions_line(SuiteReport(["impl"], implementation={"name": "x", "version": "1", "spec_version": "1.2.0"},
    ...                                  corpus_spec_version="2.0.0")).split("; ")[1:]
    ['corpus built for 2.0.0', 'implementation targets 1.2.0 (another major version: its results may differ from what SPEC_VERSION 2.0.0 requires)']
    """
    from ..spec import SPEC_VERSION
    from .wire import PROTOCOL

    target = (report.implementation or {}).get("spec_version")
    line = (f"  checked against SPEC_VERSION {SPEC_VERSION} ({PROTOCOL}); corpus built for "
            f"{report.corpus_spec_version or '-'}; implementation targets {target or '- (not stated)'}")
    if target and target.split(".")[0] != SPEC_VERSION.split(".")[0]:
        line += f" (another major version: its results may differ from what SPEC_VERSION {SPEC_VERSION} requires)"
    return line


def format_table(report: SuiteReport, *, all_rows: bool = True) -> str:
    """R1832: one row per vector: level, id, result and the reason when it did not pass."""
    impl = report.implementation or {}
    who = f"{impl.get('name', '?')} {impl.get('version', '')}".strip() if impl else "(no init)"
    lines = [f"ostlab conform: {' '.join(report.command)}  [{who}]", format_versions_line(report)]
    width = max([len(r.id) for r in report.results] + [6])
    lines.append(f"  {'level':<9} {'vector':<{width}}  {'result':<12} reason")
    for r in report.results:
        if all_rows or r.status != "pass":
            lines.append(f"  {r.level:<9} {r.id:<{width}}  {r.status.upper():<12} {r.reason}".rstrip())
    for name in report.unlisted:
        lines.append(f"  {'-':<9} {name:<{width}}  {'NOT_CONSUMED':<12} file is not listed in MANIFEST.json")
    for p in report.problems:
        lines.append(f"  problem: {p}")
    lines.append(format_summary_line(report))
    return "\n".join(lines)


def to_junit_xml(report: SuiteReport) -> bytes:
    """R1832: JUnit XML, one testsuite per level, one testcase per vector."""
    root = ET.Element("testsuites", name="ostlab conform")
    for level in sorted({r.level for r in report.results}):
        rows = [r for r in report.results if r.level == level]
        suite = ET.SubElement(root, "testsuite", name=level, tests=str(len(rows)),
                              failures=str(sum(r.status in ("fail", "not_consumed") for r in rows)),
                              skipped=str(sum(r.status == "skip" for r in rows)))
        for r in rows:
            case = ET.SubElement(suite, "testcase", classname=f"ostlab.conform.{level}", name=r.id)
            if r.status == "fail":
                ET.SubElement(case, "failure", message=r.reason[:1000]).text = r.reason
            elif r.status == "not_consumed":
                ET.SubElement(case, "failure", message="not consumed: " + r.reason)
            elif r.status == "skip":
                ET.SubElement(case, "skipped", message=r.reason)
    if report.problems:
        suite = ET.SubElement(root, "testsuite", name="process", tests="1", failures="1", skipped="0")
        case = ET.SubElement(suite, "testcase", classname="ostlab.conform.process", name="shutdown")
        ET.SubElement(case, "failure", message="; ".join(report.problems))
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)
