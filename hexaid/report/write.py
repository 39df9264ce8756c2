"""Write a report's three files into one folder, atomically."""

from __future__ import annotations

import json
from pathlib import Path

from hexaid.io.atomic import atomic_dir
from hexaid.report.build import Report

__all__ = ["REPORT_FILES", "FIGURE_GROUPS", "figure_pngs", "report_json_text", "write_report"]

#: the files of a report folder
REPORT_FILES = ("report.html", "report.json", "junit.xml")


def report_json_text(report: Report) -> str:
    """``report.json`` as text (NaN and infinity as null)."""
    from hexaid.jsonable import to_jsonable

    return json.dumps(to_jsonable(report.to_dict()), indent=2, ensure_ascii=False) + "\n"


#: the figures drawn by each process (about equal drawing times; the first group here).  On
#: the 60-minute benchmark flight (CPU s, sixth session): disturbance 0.58, commands 0.36,
#: alignment 0.20, tau 0.58 (its log axes' minor ticks): 0.94 and 0.77, the best split
FIGURE_GROUPS = (("disturbance", "commands"), ("alignment", "tau"))


def figure_pngs(report: Report, jobs: int | None = None) -> dict[str, bytes]:
    """The report's figures as PNG bytes, in display order, drawn in :data:`FIGURE_GROUPS`
    on up to ``jobs`` processes (:func:`hexaid.parallel.run_tasks`: the same bytes as one
    process draws)."""
    import matplotlib.figure  # noqa: F401 - imported once, before the children fork

    from hexaid.parallel import run_tasks
    from hexaid.report.figures import FIGURE_KEYS, report_figures
    from hexaid.report.html import figure_png

    def draw(keys):
        return lambda: {k: figure_png(f) for k, f in report_figures(report, keys).items()}

    parts = run_tasks([draw(g) for g in FIGURE_GROUPS], jobs)
    got = {k: v for part in parts for k, v in part.items()}
    return {k: got[k] for k in FIGURE_KEYS if k in got}


def write_report(report: Report, out_dir: str | Path, jobs: int | None = None) -> Path:
    """Write ``report.html``, ``report.json`` and ``junit.xml`` into ``out_dir``.

    The files are written into a temporary folder beside ``out_dir`` which replaces it at
    the end (:func:`hexaid.io.atomic.atomic_dir`): the folder is complete or unchanged.
    The figures are drawn on up to ``jobs`` processes (:func:`figure_pngs`).
    """
    from hexaid.report.html import render_html
    from hexaid.report.junit import to_junit_xml

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        from hexaid.errors import InputError

        raise InputError("exists and is not a folder (the report writes a folder)", path=out)
    figs = figure_pngs(report, jobs)
    page = render_html(report, figs)
    with atomic_dir(out) as tmp:
        (tmp / "report.html").write_text(page, encoding="utf-8")
        (tmp / "report.json").write_text(report_json_text(report), encoding="utf-8")
        (tmp / "junit.xml").write_text(to_junit_xml(report), encoding="utf-8")
    return out
