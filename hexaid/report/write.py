"""Write a report's three files into one folder, atomically."""

from __future__ import annotations

import json
from pathlib import Path

from hexaid.io.atomic import atomic_dir
from hexaid.report.build import Report

__all__ = ["REPORT_FILES", "FIGURE_GROUPS", "early_figures", "figure_pngs", "import_figure_modules",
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


def import_figure_modules() -> None:
    """Import what the report's figures and page need (matplotlib, about 0.4 CPU-s) in the
    process that draws them or forks the children that do (a :class:`hexaid.parallel.Worker`
    imports them itself, piece by piece: ``hexaid.cli.report.FIGURE_IMPORTS``)."""
    import matplotlib.backends.backend_agg  # noqa: F401 - the PNG writer savefig loads

    import hexaid.report.figures  # noqa: F401
    import hexaid.report.html  # noqa: F401


def _draw_data(data, jobs: int | None = 1) -> dict[str, bytes]:
    """PNG bytes of the figures of ``data`` (:func:`hexaid.report.figdata.figure_data`), in
    display order, each figure on one of up to ``jobs`` processes
    (:func:`hexaid.parallel.run_tasks`; the default 1: all here; the same bytes).

    The report's worker draws on two processes at a time, the second a child: one figure each
    for two figures, :data:`FIGURE_GROUPS` (:func:`_draw_groups`) for all four (sent at once
    when the report's process has no force replay left to make after its clock alignment,
    session 13).  The core of the report's process, which computes the metrics meanwhile,
    then draws them when the metrics are done instead of waiting for the worker (issue 18)."""
    import functools

    from hexaid.parallel import run_tasks
    from hexaid.report.figdata import FIGURE_KEYS

    keys = [k for k in FIGURE_KEYS if k in data]
    import_figure_modules()   # once, before the child forks (else each imports matplotlib)
    parts = run_tasks([functools.partial(_draw_some, data, g) for g in _draw_groups(keys)], jobs)
    got = {k: png for part in parts for k, png in part.items()}
    return {k: got[k] for k in keys}


def _draw_groups(keys: list[str]) -> list[tuple[str, ...]]:
    """``keys`` in the groups :func:`_draw_data` gives its processes: one figure each for up
    to two figures, :data:`FIGURE_GROUPS` for more (about equal drawing times)."""
    if len(keys) <= 2:
        return [(k,) for k in keys]
    groups = [tuple(k for k in grp if k in keys) for grp in FIGURE_GROUPS]
    grouped = {k for grp in groups for k in grp}
    return [g for g in groups if g] + [(k,) for k in keys if k not in grouped]


def _draw_some(data, keys: tuple[str, ...]) -> dict[str, bytes]:
    """``{key: PNG bytes}`` of the figures ``keys`` of ``data``, one after the other."""
    return {k: _draw_one(data, k) for k in keys}


def _draw_one(data, key: str) -> bytes:
    """PNG bytes of the figure ``key`` of ``data`` (:func:`hexaid.report.figdata.figure_data`)."""
    from hexaid.report.figdata import FIGURE_KEYS
    from hexaid.report.figures import figures_from_data
    from hexaid.report.html import figure_png

    only = {k: v for k, v in data.items() if k not in FIGURE_KEYS or k == key}
    return figure_png(figures_from_data(only)[key])


def _draw(report, keys: tuple[str, ...]) -> dict[str, bytes]:
    """PNG bytes of the figures ``keys`` of ``report`` (:func:`report_figures`)."""
    from hexaid.report.figdata import figure_data

    return _draw_data(figure_data(report, keys))


def early_figures(draft, keys: tuple[str, ...] | None = None, jobs: int | None = None,
                  worker=None):
    """Start drawing the figures ``keys`` (default all) of ``draft`` in another process;
    returns a callable that waits for their PNG bytes (``{key: bytes}``), to pass to
    :func:`write_report` as ``drawn``.

    ``draft`` and ``keys`` are what :func:`~hexaid.report.build.build_report` gives its
    ``on_figures``: an object with the report's ``series``, ``pulls``, ``alignment``,
    ``tau_s`` and ``tau_range``, what the figures need.  Their data is thinned here
    (:func:`hexaid.report.figdata.figure_data`, about 100 kB) and drawn by ``worker`` (a
    :class:`hexaid.parallel.Worker`, which imports matplotlib itself: this process then
    never does, issue 18; on two processes, :func:`_draw_data`), else in a child
    forked now (:func:`hexaid.parallel.in_child`; with ``jobs`` 1 here at once).  The bytes
    are those :func:`figure_pngs` draws from the report.
    """
    from hexaid.report.figdata import figure_data

    data = figure_data(draft, keys)
    if worker is not None:
        return worker.submit(_draw_data, data, None)
    import_figure_modules()   # imported once, before the child forks
    from hexaid.parallel import in_child

    return in_child(lambda: _draw_data(data), jobs)


def figure_pngs(report: Report, jobs: int | None = None, drawn=None) -> dict[str, bytes]:
    """The report's figures as PNG bytes, in display order, drawn in :data:`FIGURE_GROUPS`
    on up to ``jobs`` processes (:func:`hexaid.parallel.run_tasks`: the same bytes as one
    process draws).  With ``drawn`` (the callable :func:`early_figures` returns) those it
    gives are not drawn again."""
    from hexaid.report.figdata import figure_keys

    keys = figure_keys(report)
    got = {} if drawn is None else dict(drawn())
    rest = tuple(k for k in keys if k not in got)
    if rest and drawn is not None:
        got.update(_draw(report, rest))
    elif rest:
        import_figure_modules()   # imported once, before the children fork
        from hexaid.parallel import run_tasks

        groups = [g for g in (tuple(k for k in grp if k in rest) for grp in FIGURE_GROUPS) if g]
        for part in run_tasks([lambda g=g: _draw(report, g) for g in groups], jobs):
            got.update(part)
    return {k: got[k] for k in keys if k in got}


def write_report(report: Report, out_dir: str | Path, jobs: int | None = None,
                 drawn=None) -> Path:
    """Write ``report.html``, ``report.json`` and ``junit.xml`` into ``out_dir``.

    The files are written into a temporary folder beside ``out_dir`` which replaces it at
    the end (:func:`hexaid.io.atomic.atomic_dir`): the folder is complete or unchanged.
    The figures are drawn on up to ``jobs`` processes (:func:`figure_pngs`; ``drawn``:
    those :func:`early_figures` started drawing).
    """
    from hexaid.report.html import render_html
    from hexaid.report.interactive import interactive_disturbance
    from hexaid.report.junit import to_junit_xml

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        from hexaid.errors import InputError

        raise InputError("exists and is not a folder (the report writes a folder)", path=out)
    # what needs no figure first, while ``drawn``'s figures are drawn elsewhere (issue 18)
    texts = {"report.json": report_json_text(report), "junit.xml": to_junit_xml(report)}
    interactive = interactive_disturbance(report)
    texts["report.html"] = render_html(report, figure_pngs(report, jobs, drawn), interactive)
    with atomic_dir(out) as tmp:
        for name in REPORT_FILES:
            (tmp / name).write_text(texts[name], encoding="utf-8")
    return out
