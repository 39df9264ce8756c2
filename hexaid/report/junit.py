"""``junit.xml``: one ``<testcase>`` per criterion, for CI systems.

Layout (the common JUnit XML schema):
``<testsuites name tests failures errors skipped>`` holding one ``<testsuite name tests
failures errors skipped time timestamp>`` with ``<properties>`` (clock offset, drift, log),
then a ``<testcase name classname time>`` per criterion; a failed criterion has a
``<failure message type>`` child (the message names the quantity, its value and the
requirement), a skipped one a ``<skipped message>``.  An inconclusive verdict adds a
``verdict`` testcase that fails with type ``InconclusiveVerdict`` and the reasons, so a CI
gate counts it as a failure even when no criterion failed.
"""

from __future__ import annotations

import datetime as _dt
import xml.etree.ElementTree as ET

from hexaid.report.build import Report

__all__ = ["to_junit_xml"]


def to_junit_xml(report: Report, suite_name: str = "hexaid.report",
                 timestamp: _dt.datetime | None = None) -> str:
    """The report's criteria as JUnit XML text (UTF-8, with declaration)."""
    results = report.results
    inconclusive = report.verdict == "inconclusive"
    n_fail = sum(1 for r in results if not r.passed and not r.skipped) + int(inconclusive)
    n_skip = sum(1 for r in results if r.skipped)
    ts = (timestamp or _dt.datetime.now(_dt.timezone.utc)).replace(microsecond=0)
    counts = {"tests": str(len(results) + int(inconclusive)), "failures": str(n_fail), "errors": "0",
              "skipped": str(n_skip), "time": "0"}
    root = ET.Element("testsuites", {"name": "hexaid report", **counts})
    suite = ET.SubElement(root, "testsuite", {
        "name": suite_name, **counts,
        "timestamp": ts.strftime("%Y-%m-%dT%H:%M:%S"), "hostname": "hexaid"})
    props = ET.SubElement(suite, "properties")
    al = report.alignment
    for name, value in (("log", report.log), ("loadcell", report.loadcell_path),
                        ("vehicle", report.vehicle_path),
                        ("clock_offset_s", al.clock_offset_s), ("drift_ppm", al.drift_ppm),
                        ("verdict", report.verdict), ("pass", report.passed)):
        ET.SubElement(props, "property", {"name": name, "value": "" if value is None
                                          else str(value)})
    if inconclusive:
        case = ET.SubElement(suite, "testcase", {"name": "verdict",
                                                 "classname": "hexaid.report", "time": "0"})
        f = ET.SubElement(case, "failure", {"message": "inconclusive: " + "; ".join(report.reasons),
                                            "type": "InconclusiveVerdict"})
        f.text = "\n".join(report.reasons)
    for r in results:
        case = ET.SubElement(suite, "testcase", {
            "name": r.name, "classname": f"hexaid.report.{r.criterion.section}", "time": "0"})
        if r.skipped:
            ET.SubElement(case, "skipped", {"message": r.message})
        elif not r.passed:
            f = ET.SubElement(case, "failure", {"message": r.message,
                                                "type": "AcceptanceCriterionFailed"})
            f.text = (f"{r.name}: value {r.value!r}, requirement {r.criterion.describe()}")
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"
