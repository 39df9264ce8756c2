"""hexaid.report: the acceptance report — d̂ of the replay against the load cell.

:func:`build_report` (plain data in, a frozen :class:`Report` out) aligns the load cell's
clock on the ``force`` estimate, maps the load cell to an NED disturbance, compares the
``dob`` d̂ and the ``force`` estimate with Q·d and judges the metrics by
:class:`Criteria` (``default_criteria.toml``, overridable by a TOML file);
:func:`write_report` writes ``report.html``, ``report.json`` and ``junit.xml``.  The figure
and HTML modules (matplotlib) are imported on first use.
"""

from __future__ import annotations

from typing import Any

from hexaid.report.align import Alignment, align_clocks, masked_ncc
from hexaid.report.build import DEPARTURES, Report, ReportSeries, build_report
from hexaid.report.criteria import (
    DEFAULT_CRITERIA_PATH,
    Criteria,
    Criterion,
    CriterionResult,
    evaluate,
    load_criteria,
)
from hexaid.report.loadcell_disturbance import (
    LoadCellDisturbance,
    TetherGeometry,
    loadcell_disturbance,
    tether_geometry,
    unit_vectors,
)
from hexaid.report.metrics import ConvergenceSettings, Metrics, compare, lag_s
from hexaid.report.pulls import Pull, detect_pulls
from hexaid.report.sample import find_sample

__all__ = [
    "Alignment", "align_clocks", "masked_ncc",
    "DEPARTURES", "Report", "ReportSeries", "build_report",
    "DEFAULT_CRITERIA_PATH", "Criteria", "Criterion", "CriterionResult", "evaluate",
    "load_criteria",
    "LoadCellDisturbance", "TetherGeometry", "loadcell_disturbance", "tether_geometry",
    "unit_vectors",
    "ConvergenceSettings", "Metrics", "compare", "lag_s",
    "Pull", "detect_pulls",
    "find_sample",
    "write_report", "render_html", "to_junit_xml", "report_figures",
]


def __getattr__(name: str) -> Any:
    if name == "write_report":
        from hexaid.report.write import write_report

        return write_report
    if name == "render_html":
        from hexaid.report.html import render_html

        return render_html
    if name == "to_junit_xml":
        from hexaid.report.junit import to_junit_xml

        return to_junit_xml
    if name == "report_figures":
        from hexaid.report.figures import report_figures

        return report_figures
    raise AttributeError(f"module 'hexaid.report' has no attribute {name!r}")
