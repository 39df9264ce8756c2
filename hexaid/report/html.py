"""``report.html``: one self-contained page (inline CSS, figures as base64 PNG, the
d̂-against-load-cell figure interactive on an inline canvas: :mod:`hexaid.report.interactive`).

The page needs nothing beside itself: no network, no files.  The verdict and its reasons
come first.  A small inline script marks ``<body data-images="ok">`` once every figure has
decoded (``"broken"`` otherwise), the number of resources the page fetched
(``data-resources``, 0) and where the verdict block ends against the window height
(``data-verdict-bottom``, ``data-viewport-height``), so a headless browser can check it.
"""

from __future__ import annotations

import base64
import html
import io
import math
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

if TYPE_CHECKING:      # a page of PNG bytes drawn elsewhere needs no matplotlib (issue 18)
    from matplotlib.figure import Figure

from hexaid.report.build import DEPARTURES, Report
from hexaid.report.metrics import Metrics

__all__ = ["figure_png", "render_html"]

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:2em auto;max-width:1100px;
color:#222;line-height:1.4;padding:0 1em}
h1{margin-bottom:.2em} h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}
.verdict{display:inline-block;padding:.3em .9em;border-radius:4px;font-weight:bold;color:#fff}
.pass{background:#2e7d32} .fail{background:#c62828} .inconclusive{background:#b26a00}
.skip{color:#777} .reasons{border-left:4px solid #b26a00;background:#fff6e5;padding:.4em 1em;margin:.6em 0}
.reasons.fail{border-color:#c62828;background:#fdecea;color:#222}
table{border-collapse:collapse;margin:.6em 0;font-size:.92em}
td,th{border:1px solid #ccc;padding:.25em .6em;text-align:left;vertical-align:top}
th{background:#f3f3f3} td.num{text-align:right;font-variant-numeric:tabular-nums}
tr.failed td{background:#fdecea} figure{margin:1em 0} img{max-width:100%;border:1px solid #ddd}
figcaption{font-size:.9em;color:#555} .warn li{color:#8a5a00} code{background:#f5f5f5;padding:0 .2em}
"""

_SCRIPT = """
<script>
(function(){
  function check(){
    var imgs=document.images, ok=imgs.length>0, b=document.body;
    for(var i=0;i<imgs.length;i++){ if(!(imgs[i].complete && imgs[i].naturalWidth>0)) ok=false; }
    b.setAttribute('data-images', ok ? 'ok' : 'broken');
    b.setAttribute('data-image-count', String(imgs.length));
    var res=(window.performance && performance.getEntriesByType) ?
      performance.getEntriesByType('resource').length : -1;
    b.setAttribute('data-resources', String(res));
    var top=document.getElementById('verdict-block');
    if(top){ b.setAttribute('data-verdict-bottom', String(Math.ceil(top.getBoundingClientRect().bottom)));
             b.setAttribute('data-viewport-height', String(window.innerHeight)); }
  }
  if(document.readyState==='complete'){check();} else {window.addEventListener('load', check);}
})();
</script>
"""


def figure_png(fig: Figure, dpi: int = 100) -> bytes:
    """The figure as PNG bytes (RGB, zlib level 3) of ``dpi`` [dots per inch].

    A figure with a layout engine (constrained layout, :func:`hexaid.plotting.fixed_margins`)
    is laid out once here and then drawn once: ``savefig`` would draw it twice, the first
    time only to run the layout (matplotlib's ``print_figure`` does so whenever the figure
    has a layout engine, even the placeholder ``set_layout_engine("none")`` leaves): 10-15 %
    less CPU (issue 18).  The layout engine is taken off ``fig`` afterwards (its positions
    stay).

    The pixels are those ``savefig`` writes.  The file leaves out their alpha channel when
    every alpha is 255 (the report's figures, unless a matplotlib rc makes them
    transparent) and is compressed at zlib level 3 instead of matplotlib's 6: the four
    figures of the 60-minute benchmark flight's report encode in 0.08 instead of 0.15
    CPU-s, their files 7 % smaller to 2 % larger."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image, PngImagePlugin

    dpi0 = fig.dpi
    fig.set_dpi(dpi)
    try:
        engine = fig.get_layout_engine()
        if engine is not None:
            engine.execute(fig)
            # no engine at all (None; "none" leaves a placeholder), whatever the user's rc
            # would otherwise install in its place
            with matplotlib.rc_context({"figure.autolayout": False,
                                        "figure.constrained_layout.use": False}):
                fig.set_layout_engine(None)
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        rgba = np.asarray(canvas.buffer_rgba())      # (height, width, 4) uint8
        image = Image.fromarray(rgba, "RGBA")
        if rgba[..., 3].min() == 255:                # opaque (not with a transparent rc)
            image = image.convert("RGB")
    finally:
        fig.set_dpi(dpi0)                            # the caller's figure as it was, even on an error
    info = PngImagePlugin.PngInfo()
    info.add_text("Software", f"Matplotlib version{matplotlib.__version__}, "
                  "https://matplotlib.org/")
    buf = io.BytesIO()
    image.save(buf, format="png", compress_level=3, pnginfo=info, dpi=(dpi, dpi))
    return buf.getvalue()


def _e(x: Any) -> str:
    return html.escape(str(x))


def _n(v: Any, digits: int = 4) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    try:
        f = float(v)
    except (TypeError, ValueError):
        return _e(v)
    if math.isnan(f):
        return "—"
    if math.isinf(f):
        return "never"
    return f"{f:.{digits}g}"


def _img(png: bytes, alt: str, caption: str) -> str:
    b64 = base64.b64encode(png).decode("ascii")
    return (f'<figure><img alt="{_e(alt)}" src="data:image/png;base64,{b64}">'
            f"<figcaption>{_e(caption)}</figcaption></figure>")


_ROWS = (("rmse_mps2", "RMSE [m/s²]"), ("rmse_n", "RMSE [N]"), ("nrmse", "NRMSE [-]"),
         ("correlation", "correlation [-]"), ("bias_mps2", "bias [m/s²]"), ("bias_n", "bias [N]"),
         ("gain", "gain [-]"), ("lag_s", "lag [s]"), ("peak_error_mps2", "peak error [m/s²]"),
         ("peak_error_n", "peak error [N]"), ("convergence_s", "convergence (worst pull) [s]"),
         ("rise_s", "rise to 90 % of the raw pull (worst) [s]"),
         ("reference_std_mps2", "spread of the reference [m/s²]"), ("samples", "samples"))


def _metrics_table(cols: Mapping[str, Metrics | None]) -> str:
    head = "".join(f"<th>{_e(k)}</th>" for k in cols)
    rows = []
    for key, label in _ROWS:
        cells = "".join(f'<td class="num">{_n(getattr(m, key, None) if m else None)}</td>'
                        for m in cols.values())
        rows.append(f"<tr><td>{_e(label)}</td>{cells}</tr>")
    return f"<table><tr><th>metric</th>{head}</tr>{''.join(rows)}</table>"


def _criteria_table(report: Report) -> str:
    rows = []
    for r in report.results:
        state = "skipped" if r.skipped else ("pass" if r.passed else "FAIL")
        cls = ' class="failed"' if state == "FAIL" else ""
        rows.append(f"<tr{cls}><td><code>{_e(r.name)}</code></td>"
                    f"<td>{_e(r.criterion.describe())}</td><td class=\"num\">{_n(r.value)}</td>"
                    f"<td>{_e(state)}</td><td>{_e(r.message)}</td></tr>")
    return ("<table><tr><th>criterion</th><th>requirement</th><th>value</th><th>result</th>"
            f"<th>detail</th></tr>{''.join(rows)}</table>")


def _ident_section(report: Report) -> str:
    vu = report.vehicle_used
    parts = []
    idd = report.identification
    if idd is None:
        parts.append("<p>The vehicle file gives every value the replay needs (thrust model "
                     "<code>T_th</code>, <code>zeta</code>, thrust scale and delays): nothing was "
                     "identified from this flight.</p>")
    else:
        parts.append(f"<p>The vehicle file lacks <code>{_e(', '.join(idd['identified']))}</code>: "
                     "they were <b>identified from this flight</b>. How well the flight supports "
                     "that:</p>")
        fit_rows = "".join(f"<tr><td>{_e(k)}</td><td class=\"num\">{_n(v, 3)} %</td></tr>"
                           for k, v in idd["fit_percent"].items())
        parts.append(f"<table><tr><th>model</th><th>fit</th></tr>{fit_rows}</table>")
        th = idd.get("thrust", {})
        parts.append(f"<p>Thrust model: K = {_n(th.get('K'))} N, T_th = {_n(th.get('T_th'))} s, "
                     f"ζ = {_n(th.get('zeta'))}.</p>")
        ch_rows = []
        for name, c in idd.get("channels", {}).items():
            ci = (c.get("ci95") or {}).get("T_d")
            ci_s = "—" if not ci else f"{_n(ci[0])} .. {_n(ci[1])}"
            ch_rows.append(f"<tr><td>{_e(name)}</td><td class=\"num\">{_n(c.get('T_n'))}</td>"
                           f"<td class=\"num\">{_n(c.get('T_p'))}</td><td class=\"num\">"
                           f"{_n(c.get('T_d'))}</td><td>{ci_s}</td></tr>")
        parts.append("<table><tr><th>channel</th><th>T_n [s]</th><th>T_p [s]</th><th>T_d [s]</th>"
                     f"<th>T_d 95 % [s]</th></tr>{''.join(ch_rows)}</table>")
        if idd["warnings"]:
            parts.append("<ul class=\"warn\">" + "".join(f"<li>{_e(w)}</li>"
                                                        for w in idd["warnings"]) + "</ul>")
    delays = ", ".join(f"{k} {_n(v)} s" for k, v in vu["delays_s"].items()) or "none"
    parts.append(f"<p>The replay used: T_th = {_n(vu['T_th_s'])} s, ζ = {_n(vu['zeta'])}, "
                 f"thrust scale {_n(vu['thrust_scale_n'])} N/unit "
                 f"({_e(vu['thrust_scale_source'])}), delays {_e(delays)}; "
                 f"mass {_n(vu['mass_kg'])} kg, τ = {_n(vu['tau_s'])} s, Q a = "
                 f"{_e(vu['q_a'])}.</p>")
    return "".join(parts)


def _tau_section(report: Report, figs: Mapping[str, bytes]) -> str:
    tr = report.tau_range
    if tr is None:
        return "<p>No delay T_d is known, so no τ range.</p>"
    ci = (tr.get("ci95") or {})

    def with_ci(key: str) -> str:
        c = ci.get(key)
        return "" if not c else f" (95 %: {_n(c[0])} .. {_n(c[1])})"

    chk = tr.get("check") or {}
    out = [f"<p>T_d = {_n(tr['T_d'])} s{with_ci('T_d')} — {_e(tr.get('T_d_source', ''))}. "
           f"Disturbance band {_n(tr['band_hz'])} Hz ({_e(tr.get('band_source', ''))}), "
           f"rejection tolerance ε = {_n(tr['epsilon'])}.</p>",
           "<table>"
           f"<tr><td>τ_min, small gain (eq. 24, ‖QΔ‖∞ &lt; 1, exact)</td><td class=\"num\">"
           f"{_n(tr['tau_min_small_gain'])} s{with_ci('tau_min_small_gain')}</td></tr>"
           f"<tr><td>τ_min, exact stability boundary</td><td class=\"num\">"
           f"{_n(tr['tau_min_exact'])} s{with_ci('tau_min_exact')}</td></tr>"
           f"<tr><td>τ_max, |1 − Q| ≤ ε over the band</td><td class=\"num\">"
           f"{_n(tr['tau_max'])} s</td></tr>"
           f"<tr><td>the vehicle's τ = {_n(report.tau_s)} s</td><td>‖QΔ‖∞ = "
           f"{_n((chk.get('hinf') or {}).get('peak'))}; small gain "
           f"{_n(chk.get('small_gain_ok'))}, stable {_n(chk.get('stable_exact'))}, rejection "
           f"within ε {_n(chk.get('rejection_ok'))}</td></tr></table>"]
    if "tau" in figs:
        out.append(_img(figs["tau"], "tau Bode figure",
                        "|Δ⁻¹(jω)| against |Q(jω)| for several τ (the paper's Fig. 7, "
                        "recomputed for this T_d), bounds dashed"))
    return "".join(out)


def render_html(report: Report, figures: Mapping[str, Figure | bytes],
                interactive: str | None = None) -> str:
    """The report page as a string.

    Parameters
    ----------
    report : Report
    figures : mapping key -> Figure or PNG bytes
        ``disturbance``, ``alignment``, ``commands``, ``tau`` (those present are shown).
    interactive : str, optional
        The interactive figure (:func:`hexaid.report.interactive.interactive_disturbance` of
        ``report``) when made already: the command line makes it while the figures are
        drawn (issue 18).
    """
    figs = {k: (v if isinstance(v, bytes) else figure_png(v)) for k, v in figures.items()}
    al = report.alignment
    label = report.verdict.upper()
    verdict = f'<span class="verdict {_e(report.verdict)}" id="verdict">{_e(label)}</span>'
    off = "not found" if al.clock_offset_s is None else f"{al.clock_offset_s:.4f} s"
    half = al.offset_ci95_half_s
    ci = "" if half is None else f" ± {1e3 * half:.1f} ms (95 %)"
    body = [f'<div id="verdict-block"><h1>hexaid acceptance report {verdict}</h1>'
            f'{_summary_html(report)}</div>',
            "<table>"
            f"<tr><td>log</td><td>{_e(report.log)}</td></tr>"
            f"<tr><td>load cell</td><td>{_e(report.loadcell_path)}</td></tr>"
            f"<tr><td>vehicle file</td><td>{_e(report.vehicle_path)}</td></tr>"
            f"<tr><td>tether</td><td>{_e(report.geometry.describe())}</td></tr>"
            f"<tr><td>clock offset (load cell − log at log time 0)</td><td>{_e(off)}{_e(ci)}</td></tr>"
            f"<tr><td>clock drift</td><td>{_n(al.drift_ppm)} ppm ({_e(al.drift_method)})</td></tr>"
            "</table>",
            "<h2>Criteria</h2>", _criteria_table(report),
            "<h2>Clock alignment</h2>"]
    body += _alignment_html(report, figs, off, ci)
    body += _disturbance_html(report, figs, interactive)
    body.append("<h2>Command before and after compensation</h2>")
    if "commands" in figs:
        body.append(_img(figs["commands"], "acceleration command",
                         "ẍ_d before (dashed) and after (solid) the DOB (cf. Fig. 12 top)"))
    body += ["<h2>Identification</h2>", _ident_section(report),
             "<h2>Admissible τ range</h2>", _tau_section(report, figs),
             "<h2>Data quality</h2>"]
    if report.warnings:
        body.append("<ul class=\"warn\">" + "".join(f"<li>{_e(w)}</li>" for w in report.warnings)
                    + "</ul>")
    else:
        body.append("<p>No data-quality warnings.</p>")
    if report.notes:
        body.append("<p>Notes:</p><ul>" + "".join(f"<li>{_e(n)}</li>" for n in report.notes)
                    + "</ul>")
    body.append("<h2>Where hexaid departs from the paper</h2><ul>"
                + "".join(f"<li>{_e(d)}</li>" for d in DEPARTURES) + "</ul>")
    title = f"hexaid report — {label}"
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{_e(title)}</title><style>{_CSS}</style></head>"
            f"<body data-images=\"pending\">{''.join(body)}{_SCRIPT}</body></html>\n")


def _summary_html(report: Report) -> str:
    """The verdict's explanation: every criterion met, the failed criteria, or why the
    comparison is inconclusive."""
    fails = report.failures
    if report.verdict == "pass":
        return "<p>every criterion met</p>"
    if report.verdict == "fail":
        return ('<div class="reasons fail" id="reasons"><p>Failed criteria:</p><ul>'
                + "".join(f"<li>{_e(r.message)}</li>" for r in fails) + "</ul></div>")
    return ('<div class="reasons" id="reasons"><p>Inconclusive: the comparison cannot be '
            "trusted, whatever the criteria say, because</p><ul>"
            + "".join(f"<li>{_e(r)}</li>" for r in report.reasons) + "</ul>"
            + ("<p>Failed criteria besides: " + _e(", ".join(r.name for r in fails
                                                              if r.criterion.section
                                                              != "alignment"))
               + "</p>" if any(r.criterion.section != "alignment" for r in fails) else "")
            + "</div>")


def _alignment_html(report: Report, figs: Mapping[str, bytes], off: str, ci: str) -> list[str]:
    """The clock-alignment section: how the offset ``off`` (± ``ci``) was found, and its
    figure."""
    al = report.alignment
    body = []
    if al.method == "given":
        body.append(f"<p>Offset given on the command line ({_e(off)}); drift "
                    f"{_n(al.drift_ppm)} ppm ({_e(al.drift_method)}).</p>")
    else:
        body.append(f"<p>Found by cross-correlating the load cell (through Q) with the "
                    f"log's record of the tether force: {_e(al.signal or 'the force estimate')}. "
                    f"Peak correlation {_n(al.peak_correlation)}, "
                    f"second-best peak {_n(al.second_peak_correlation)} (ratio "
                    f"{_n(al.peak_ratio)}), drift standard error from the per-pull offsets "
                    f"{_n(al.drift_stderr_ppm)} ppm; offset 95 % interval from "
                    f"{len(al.pull_offsets_s)} per-pull offsets: "
                    f"{_e(ci.strip() or 'unknown (too few pulls aligned on their own)')}.</p>")
        if al.ambiguous:
            body.append(f"<p><b>Ambiguous: {_e(al.reason)}.</b> No offset is assumed; pass "
                        "<code>--clock-offset S</code> if you know it.</p>")
    if "alignment" in figs:
        body.append(_img(figs["alignment"], "clock alignment",
                         "correlation (× coverage of the log) against the clock offset"))
    return body


def _disturbance_html(report: Report, figs: Mapping[str, bytes],
                      interactive: str | None = None) -> list[str]:
    """The section comparing d̂ with the load cell: the metrics tables, the interactive
    plot (``interactive`` when made already) and the figure."""
    from hexaid.report.interactive import interactive_disturbance

    body = ["<h2>Estimated disturbance against the load cell</h2>"]
    if report.dob is not None:
        where = ("along the tether" if report.geometry.kind != "3-axis" else "over the 3-D vector")
        body.append(f"<p>{len(report.pulls)} pull(s) found in the load cell. Metrics {where}, "
                    "on the replay grid after the first "
                    f"{_n(report.criteria.settings.get('skip_start_s', 2.0))} s:</p>")
        body.append(_metrics_table({"dob d̂ vs Q·d": report.dob, "force vs Q·d": report.force,
                                    "dob d̂ vs raw d": report.dob_vs_raw}))
        body.append("<p>Per NED axis (an axis the tether barely loads has little signal: see "
                    "its spread):</p>")
        cols: dict[str, Metrics | None] = {}
        for ax in report.dob_axes:
            cols[f"dob {ax}"] = report.dob_axes[ax]
        for ax in report.force_axes:
            cols[f"force {ax}"] = report.force_axes[ax]
        body.append(_metrics_table(cols))
    body.append(interactive_disturbance(report) if interactive is None else interactive)
    if "disturbance" in figs:
        body.append(_img(figs["disturbance"], "disturbance against the load cell",
                         "d̂ of the dob and force estimates, Q·d and raw d of the load cell "
                         "(dotted: pull onsets)"))
    return body
