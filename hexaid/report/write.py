"""Write a report's three files into one folder, atomically."""

from __future__ import annotations

import json
from pathlib import Path

from hexaid.io.atomic import atomic_dir
from hexaid.report.build import Report

__all__ = ["REPORT_FILES", "report_json_text", "write_report"]

#: the files of a report folder
REPORT_FILES = ("report.html", "report.json", "junit.xml")


def report_json_text(report: Report) -> str:
    """``report.json`` as text (NaN and infinity as null)."""
    from hexaid.jsonable import to_jsonable

    return json.dumps(to_jsonable(report.to_dict()), indent=2, ensure_ascii=False) + "\n"


def write_report(report: Report, out_dir: str | Path) -> Path:
    """Write ``report.html``, ``report.json`` and ``junit.xml`` into ``out_dir``.

    The files are written into a temporary folder beside ``out_dir`` which replaces it at
    the end (:func:`hexaid.io.atomic.atomic_dir`): the folder is complete or unchanged.
    """
    from hexaid.report.figures import report_figures
    from hexaid.report.html import render_html
    from hexaid.report.junit import to_junit_xml

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        from hexaid.errors import InputError

        raise InputError("exists and is not a folder (the report writes a folder)", path=out)
    figs = report_figures(report)
    page = render_html(report, figs)
    with atomic_dir(out) as tmp:
        (tmp / "report.html").write_text(page, encoding="utf-8")
        (tmp / "report.json").write_text(report_json_text(report), encoding="utf-8")
        (tmp / "junit.xml").write_text(to_junit_xml(report), encoding="utf-8")
    return out
