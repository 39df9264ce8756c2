"""The batch's summary across flights: one table (CSV, HTML), trends per vehicle, JUnit XML.

:func:`~hexaid.batch.table.summary_table` is one row per flight with the columns of
:data:`~hexaid.batch.table.COLUMNS` (units in
the names), sorted by vehicle, log start time and flight name.  :func:`trends` orders each
vehicle's processed flights by start time (or name, when a log has no start time) for the
T_th, ζ and T_d trend (flights whose thrust model fits worse than
:data:`MIN_FIT_PERCENT` are no identification flights and are left out); :func:`plot_trends`
draws it; :func:`write_summary` writes
``summary.csv``, ``summary.html`` and ``junit.xml`` (one test case per flight), each
atomically, and each flight's own files into ``flights/<name>/``.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import io
import math
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping
from xml.sax.saxutils import escape, quoteattr

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    from matplotlib.figure import Figure

    from hexaid.batch.runner import BatchResult

__all__ = ["TREND_COLUMNS", "MIN_FIT_PERCENT", "trends",
           "plot_trends", "render_html", "fleet_junit_xml", "flight_folder_name",
           "write_summary"]

#: the identified quantities followed over a vehicle's flights
TREND_COLUMNS = ("T_th_s", "zeta", "K_N", "T_d_roll_s", "T_d_pitch_s", "T_d_thrust_s")


#: flights whose thrust model fits worse than this [%] are no identification flights (a
#: hover without excitation, e.g. a tether test): the trends leave them out
MIN_FIT_PERCENT = 60.0


def trends(table: "pd.DataFrame", min_fit_percent: float = MIN_FIT_PERCENT
           ) -> dict[str, "pd.DataFrame"]:
    """Per vehicle, its identified flights in order (start time, else name).

    Parameters
    ----------
    table : pandas.DataFrame
        :func:`~hexaid.batch.table.summary_table` (already in vehicle, start time, name order).
    min_fit_percent : float [%]
        Flights whose thrust model fits the measured thrust worse than this are left out
        (their identification did not have the excitation to mean anything), and so are
        flights whose thrust model is not reliable (``thrust_reliable``: e.g. a tether
        flight, whose pulls enter the measured thrust).

    Returns
    -------
    dict[str, pandas.DataFrame]
        Vehicle name -> ``flight``, ``start_time_utc``, ``thrust_fit_percent`` and
        :data:`TREND_COLUMNS` (with the T_d intervals), one row per flight with a finite
        ``T_th_s`` and a fit of at least ``min_fit_percent``, in flight order; vehicles
        with no such flight are left out.
    """
    out: dict[str, Any] = {}
    cols = ["flight", "start_time_utc", "status", "thrust_fit_percent", *TREND_COLUMNS,
            *[f"T_d_{ch}_{e}_s" for ch in ("roll", "pitch", "thrust") for e in ("lo", "hi")]]
    for name, grp in table.groupby("vehicle", sort=True):
        if not name:
            continue
        fit = grp["thrust_fit_percent"].astype(float)
        keep = grp["T_th_s"].astype(float).notna() & (fit >= min_fit_percent)
        if "thrust_reliable" in grp:       # a model the flight cannot support is no trend point
            keep &= grp["thrust_reliable"].fillna(True).astype(bool)
        g = grp[keep]
        if g.empty:
            continue
        out[str(name)] = g[cols].reset_index(drop=True)
    return out


def plot_trends(trend: "pd.DataFrame", vehicle: str = "") -> "Figure":
    """T_th, ζ and T_d per channel (with 95 % intervals) over one vehicle's flights.

    Parameters
    ----------
    trend : pandas.DataFrame
        One entry of :func:`trends`.
    vehicle : str
        For the title.

    Returns
    -------
    matplotlib.figure.Figure
        Three panels sharing the flight axis (flights in order, labelled by name);
        not attached to pyplot.
    """
    import numpy as np
    from matplotlib.figure import Figure

    n = len(trend)
    x = np.arange(n)
    fig = Figure(figsize=(max(6.0, 0.45 * n + 3.0), 6.0), layout="constrained")
    ax_th, ax_z, ax_td = fig.subplots(3, 1, sharex=True)
    ax_th.plot(x, 1e3 * trend["T_th_s"].astype(float), "o-", label="T_th")
    ax_th.set_ylabel("T_th [ms]")
    ax_z.plot(x, trend["zeta"].astype(float), "o-", color="C1", label="ζ")
    ax_z.set_ylabel("ζ [-]")
    for k, ch in enumerate(("roll", "pitch", "thrust")):
        y = 1e3 * trend[f"T_d_{ch}_s"].astype(float).to_numpy()
        lo = 1e3 * trend[f"T_d_{ch}_lo_s"].astype(float).to_numpy()
        hi = 1e3 * trend[f"T_d_{ch}_hi_s"].astype(float).to_numpy()
        err = np.vstack([np.clip(y - lo, 0, None), np.clip(hi - y, 0, None)])
        err = np.where(np.isfinite(err), err, 0.0)
        ax_td.errorbar(x + (k - 1) * 0.08, y, yerr=err, fmt="o-", capsize=2, color=f"C{k + 2}",
                       label=f"T_d {ch}")
    ax_td.set_ylabel("T_d [ms] (95 %)")
    ax_td.legend(loc="best", fontsize="small")
    ax_td.set_xticks(x)
    ax_td.set_xticklabels([str(f) for f in trend["flight"]], rotation=45, ha="right",
                          fontsize="small")
    for ax in (ax_th, ax_z, ax_td):
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{vehicle}: identified over {n} flight{'s' if n != 1 else ''} "
                 "(in order of log start time, else name)")
    return fig


def _png_data_uri(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _fmt(v: Any, col: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isinf(v):
            return "∞" if v > 0 else "-∞"
        if col.endswith("_s") and col not in ("duration_s", "elapsed_s", "clock_offset_s"):
            return f"{v * 1e3:.1f} ms"
        return f"{v:.4g}"
    return str(v)


_CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em;color:#222}
table{border-collapse:collapse;font-size:12px}
th,td{border:1px solid #ccc;padding:2px 6px;text-align:right;white-space:nowrap}
td.t,th.t{text-align:left}
td.err{text-align:left;color:#900}
tr.pass td.s{background:#d8f5d8} tr.fail td.s{background:#f8d0d0}
tr.error td.s{background:#f5c0c0;font-weight:bold} tr.ok td.s{background:#e8eef8}
tr.inconclusive td.s{background:#ffe2b0} td.unreliable{color:#8a5a00;background:#fff6e5}
td.unreliable::after{content:" ?";font-weight:bold}
.counts span{margin-right:1.2em}
"""

#: columns of the HTML table (the CSV has them all)
_HTML_COLUMNS = ("flight", "vehicle", "status", "format", "start_time_utc", "K_N", "K_mps2",
                 "T_th_s", "zeta", "T_d_roll_s", "T_d_pitch_s", "T_d_thrust_s", "tau_s",
                 "tau_min_small_gain_s", "tau_min_exact_s", "tau_max_s", "d_hat_rms_mps2",
                 "dob_rmse_mps2", "dob_correlation", "failures", "verdict_reasons", "error")
#: HTML cells marked unreliable, by the summary column that says whether they are
_RELIABLE_OF = {"K_N": "thrust_reliable", "K_mps2": "thrust_reliable", "T_th_s": "thrust_reliable",
                "zeta": "thrust_reliable", "T_d_roll_s": "T_d_roll_reliable",
                "T_d_pitch_s": "T_d_pitch_reliable", "T_d_thrust_s": "T_d_thrust_reliable"}


def render_html(result: "BatchResult", table: "pd.DataFrame | None" = None,
                links: Mapping[str, str] | None = None) -> str:
    """The summary page: counts, the table across flights, trends per vehicle.

    Parameters
    ----------
    result : BatchResult
    table : pandas.DataFrame, optional
        :func:`~hexaid.batch.table.summary_table` of ``result`` (computed when not given).
    links : mapping flight -> relative URL, optional
        Where each flight's own files are (the flight name links there).

    Returns
    -------
    str
        A self-contained HTML page (figures embedded as PNG).
    """
    tab = result.to_pandas() if table is None else table
    links = links or {}
    c = result.counts
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>hexaid batch</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>hexaid batch: {len(result.results)} flights</h1>",
        "<p class='counts'>" + "".join(
            f"<span><b>{html.escape(k)}</b> {v}</span>" for k, v in c.items()) +
        f"<span>exit code {result.exit_code}</span><span>ran {html.escape(result.executor)}, "
        f"{result.elapsed_s:.1f} s</span></p>",
        "<p>status: <b>pass</b>/<b>fail</b>/<b>inconclusive</b> = the acceptance report's "
        "verdict against the load cell (inconclusive: the report cannot be trusted, see "
        "verdict_reasons); "
        "<b>ok</b> = identified and replayed, no load cell; <b>error</b> = a stage could not "
        "be computed (see the error column). Delays and τ in ms; d̂ in m/s². An estimate "
        "marked <span style='color:#8a5a00'>?</span> is not reliable (summary.csv: the "
        "*_reliable and unreliable columns say why). "
        "summary.csv has every column.</p>",
        "<table><tr>" + "".join(
            f"<th class='{'t' if col in ('flight', 'vehicle', 'error') else ''}'>"
            f"{html.escape(col)}</th>" for col in _HTML_COLUMNS) + "</tr>",
    ]
    parts += [_row_html(r, links) for _, r in tab.iterrows()]
    parts.append("</table>")
    errs = [(r["flight"], r["error"]) for _, r in tab.iterrows() if r["error"]]
    if errs:
        parts.append("<h2>Flights with errors</h2><ul>")
        parts += [f"<li><b>{html.escape(str(f))}</b>: {html.escape(str(e))}</li>"
                  for f, e in errs]
        parts.append("</ul>")
    parts += _trends_html(tab)
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def _row_html(r, links: Mapping[str, str]) -> str:
    """One flight's row of the summary table (long texts cut, with the whole text as a
    tooltip; unreliable estimates marked; the flight name linked to its files)."""
    import numpy as np

    cells = []
    for col in _HTML_COLUMNS:
        v = r.get(col)
        text = html.escape(_fmt(v, col))
        if col == "error" and len(str(v or "")) > 60:
            text = (f"<span title='{html.escape(str(v))}'>"
                    f"{html.escape(str(v)[:57])}…</span>")
        cls = {"flight": "t", "vehicle": "t", "error": "err", "status": "s",
               "verdict_reasons": "err"}.get(col, "")
        if col == "verdict_reasons" and len(str(v or "")) > 60:
            text = (f"<span title='{html.escape(str(v))}'>"
                    f"{html.escape(str(v)[:57])}…</span>")
        rel = r.get(_RELIABLE_OF.get(col, ""), None)
        if isinstance(rel, (bool, np.bool_)) and not rel and text:
            cls = "unreliable"
            text = f"<span title='{html.escape(str(r.get('unreliable') or ''))}'>{text}</span>"
        if col == "flight" and str(v) in links:
            text = f"<a href='{html.escape(links[str(v)])}'>{text}</a>"
        cells.append(f"<td class='{cls}'>{text}</td>")
    return f"<tr class='{html.escape(str(r['status']))}'>" + "".join(cells) + "</tr>"


def _trends_html(tab) -> list[str]:
    """The trends section: per vehicle a figure and a table of its identified flights."""
    tr = trends(tab)
    parts = ["<h2>Trends per vehicle</h2>",
             f"<p>Identified flights only (thrust model fit ≥ {MIN_FIT_PERCENT:g} %; a "
             "hover without excitation, such as a tether test, identifies nothing). "
             "Flights in order of log start time, then name.</p>"]
    if not tr:
        parts.append("<p>No vehicle has an identified flight.</p>")
    for name, t in tr.items():
        fig = plot_trends(t, name)
        parts.append(f"<h3>{html.escape(name)}</h3>")
        parts.append(f"<img alt='trends of {html.escape(name)}' src='{_png_data_uri(fig)}'>")
        parts.append("<table><tr><th class='t'>flight</th><th>start (UTC)</th><th>T_th</th>"
                     "<th>ζ</th><th>K [N]</th><th>T_d roll</th><th>T_d pitch</th>"
                     "<th>T_d thrust</th></tr>")
        for _, r in t.iterrows():
            parts.append("<tr>" + "".join(
                f"<td class='{'t' if col == 'flight' else ''}'>"
                f"{html.escape(_fmt(r[col], col))}</td>"
                for col in ("flight", "start_time_utc", *TREND_COLUMNS)) + "</tr>")
        parts.append("</table>")
    return parts


def fleet_junit_xml(result: "BatchResult", suite_name: str = "hexaid.batch") -> str:
    """The batch as JUnit XML: one test case per flight.

    Parameters
    ----------
    result : BatchResult
    suite_name : str

    Returns
    -------
    str
        A ``<failure>`` for a failed or inconclusive report, an ``<error>`` (with the one-line message) for
        a flight that could not be processed, an empty test case otherwise.
    """
    res = result.results
    n_fail = sum(r.status in ("fail", "inconclusive") for r in res)
    n_err = sum(r.status == "error" for r in res)
    ts = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    out = ["<?xml version='1.0' encoding='UTF-8'?>",
           f"<testsuites name={quoteattr(suite_name)} tests='{len(res)}' "
           f"failures='{n_fail}' errors='{n_err}'>",
           f"  <testsuite name={quoteattr(suite_name)} tests='{len(res)}' failures='{n_fail}' "
           f"errors='{n_err}' skipped='0' timestamp={quoteattr(ts)} "
           f"time='{result.elapsed_s:.3f}'>"]
    for r in res:
        case = (f"    <testcase classname={quoteattr(suite_name)} name={quoteattr(r.spec.id)} "
                f"time='{r.elapsed_s:.3f}'")
        if r.status in ("fail", "inconclusive"):
            msg = (f"report inconclusive: {r.row.get('verdict_reasons') or ''}"
                   if r.status == "inconclusive" else
                   "report failed: " + str(r.row.get("failures") or ""))
            out += [case + ">", f"      <failure message={quoteattr(msg)}>"
                    f"{escape(msg)}</failure>", "    </testcase>"]
        elif r.status == "error":
            out += [case + ">", f"      <error message={quoteattr(r.error)}>"
                    f"{escape(r.error)}</error>", "    </testcase>"]
        else:
            out.append(case + "/>")
    out += ["  </testsuite>", "</testsuites>"]
    return "\n".join(out) + "\n"


def flight_folder_name(flight_id: str) -> str:
    """A file-system-safe folder name for a flight.

    Parameters
    ----------
    flight_id : str

    Returns
    -------
    str
        ``/`` as ``__``, other unsafe characters as ``_`` (``a/b c`` -> ``a__b_c``).
    """
    name = flight_id.replace("/", "__").replace("\\", "__")
    name = re.sub(r"[^A-Za-z0-9._#-]+", "_", name).strip("._") or "flight"
    return name.replace("#", "-")


def write_summary(result: "BatchResult", out_dir: str | Path) -> dict[str, Path]:
    """Write the batch's files into ``out_dir`` (each file atomically).

    ``summary.csv`` (every column), ``summary.html``, ``junit.xml`` and, per flight with
    documents, ``flights/<name>/`` (``ident.json``, ``report.json``, ``junit.xml``, and
    ``report.html`` when rendered; the folder replaced atomically).  Other files in
    ``out_dir`` are left alone.

    Parameters
    ----------
    result : BatchResult
    out_dir : str or Path

    Returns
    -------
    dict[str, Path]
        ``"csv"``, ``"html"``, ``"junit"`` -> the paths written.

    Raises
    ------
    InputError
        ``out_dir`` exists and is not a folder.
    """
    from hexaid.batch.flight import write_documents
    from hexaid.io.atomic import atomic_write_text

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        from hexaid.errors import InputError

        raise InputError("exists and is not a folder (the batch writes a folder)", path=out)
    out.mkdir(parents=True, exist_ok=True)
    links: dict[str, str] = {}
    taken: set[str] = set()
    for r in result.results:
        if r.documents:
            name = flight_folder_name(r.spec.id)
            if name in taken:
                name = f"{name}-{r.spec.index}"
            taken.add(name)
            write_documents(r, out / "flights" / name)
            first = "report.html" if "report.html" in r.documents else (
                "report.json" if "report.json" in r.documents else next(iter(r.documents)))
            links[r.spec.id] = f"flights/{name}/{first}"
    table = result.to_pandas()
    paths = {
        "csv": atomic_write_text(out / "summary.csv",
                                 table.to_csv(index=False, float_format="%.10g")),
        "html": atomic_write_text(out / "summary.html", render_html(result, table, links)),
        "junit": atomic_write_text(out / "junit.xml", fleet_junit_xml(result)),
    }
    return paths
