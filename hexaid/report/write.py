"""Write a report's three files into one folder, atomically."""

from __future__ import annotations

import json
from pathlib import Path

from hexaid.io.atomic import atomic_dir
from hexaid.report.build import Report

__all__ = ["REPORT_FILES", "FIGURE_GROUPS", "EARLY_FIGURES", "early_figures", "figure_pngs",
           "report_json_text", "write_report"]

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


#: the figures that need only the report's series, pulls, alignment and τ (not its metrics
#: or τ range): :func:`early_figures` draws them in a second process while the metrics and
#: the τ range are computed.  On the 60-minute benchmark flight 1.14 CPU-s, against the τ
#: figure's 0.58 and the metrics' and τ range's 0.76 here
EARLY_FIGURES = ("disturbance", "alignment", "commands")


def _draw(report, keys: tuple[str, ...]) -> dict[str, bytes]:
    """PNG bytes of the figures ``keys`` of ``report`` (:func:`report_figures`)."""
    from hexaid.report.figures import report_figures
    from hexaid.report.html import figure_png

    return {k: figure_png(f) for k, f in report_figures(report, keys).items()}


def early_figures(draft, jobs: int | None = None):
    """Start drawing :data:`EARLY_FIGURES` of ``draft`` in a second process
    (:func:`hexaid.parallel.in_child`); returns a callable that waits for their PNG bytes
    (``{key: bytes}``), to pass to :func:`write_report` as ``drawn``.

    ``draft`` is what :func:`~hexaid.report.build.build_report` gives its ``on_series``:
    an object with the report's ``series``, ``pulls``, ``alignment``, ``tau_s`` and
    ``tau_range`` (None).  The bytes are those :func:`figure_pngs` draws from the report.
    With ``jobs`` 1 they are drawn here at once.
    """
    import matplotlib.figure  # noqa: F401 - imported once, before the child forks

    import hexaid.report.figures  # noqa: F401
    import hexaid.report.html  # noqa: F401
    from hexaid.parallel import in_child

    return in_child(lambda: _draw(draft, EARLY_FIGURES), jobs)


def figure_pngs(report: Report, jobs: int | None = None, drawn=None) -> dict[str, bytes]:
    """The report's figures as PNG bytes, in display order, drawn in :data:`FIGURE_GROUPS`
    on up to ``jobs`` processes (:func:`hexaid.parallel.run_tasks`: the same bytes as one
    process draws).  With ``drawn`` (the callable :func:`early_figures` returns) only the
    figures not in :data:`EARLY_FIGURES` are drawn here, and ``drawn()`` gives the rest."""
    import matplotlib.figure  # noqa: F401 - imported once, before the children fork

    from hexaid.parallel import run_tasks
    from hexaid.report.figures import FIGURE_KEYS

    if drawn is not None:
        mine = _draw(report, tuple(k for k in FIGURE_KEYS if k not in EARLY_FIGURES))
        got = {**drawn(), **mine}
    else:
        parts = run_tasks([lambda g=g: _draw(report, g) for g in FIGURE_GROUPS], jobs)
        got = {k: v for part in parts for k, v in part.items()}
    return {k: got[k] for k in FIGURE_KEYS if k in got}


def write_report(report: Report, out_dir: str | Path, jobs: int | None = None,
                 drawn=None) -> Path:
    """Write ``report.html``, ``report.json`` and ``junit.xml`` into ``out_dir``.

    The files are written into a temporary folder beside ``out_dir`` which replaces it at
    the end (:func:`hexaid.io.atomic.atomic_dir`): the folder is complete or unchanged.
    The figures are drawn on up to ``jobs`` processes (:func:`figure_pngs`; ``drawn``:
    those :func:`early_figures` started drawing).
    """
    from hexaid.report.html import render_html
    from hexaid.report.junit import to_junit_xml

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        from hexaid.errors import InputError

        raise InputError("exists and is not a folder (the report writes a folder)", path=out)
    figs = figure_pngs(report, jobs, drawn)
    page = render_html(report, figs)
    with atomic_dir(out) as tmp:
        (tmp / "report.html").write_text(page, encoding="utf-8")
        (tmp / "report.json").write_text(report_json_text(report), encoding="utf-8")
        (tmp / "junit.xml").write_text(to_junit_xml(report), encoding="utf-8")
    return out
