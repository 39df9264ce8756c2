"""Figures of the acceptance report (matplotlib Figures, no pyplot state).

* :func:`plot_disturbance` — d̂ against the load cell along the tether and per NED axis
  (the paper's Fig. 12 bottom): the ``dob`` d̂, the ``force`` estimate, Q·d and the raw d.
* :func:`plot_alignment` — the clock-alignment correlation against the offset.
* the command before and after compensation (Fig. 12 top) is
  :func:`hexaid.dob.plots.plot_commands`; the τ Bode figure (Fig. 7) is
  :func:`hexaid.analysis.plot_fig7`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from hexaid.plotting import envelope, fixed_margins
from hexaid.report.build import Report
from hexaid.report.metrics import AXIS_NAMES

__all__ = ["plot_disturbance", "plot_alignment", "plot_commands_from_series", "report_figures",
           "FIGURE_KEYS"]


def _pulls(ax, report: Report) -> None:
    """A dotted vertical line at each pull's onset (one artist for all of them)."""
    if report.pulls:
        from matplotlib.collections import LineCollection

        segs = [[(p.onset_s, 0.0), (p.onset_s, 1.0)] for p in report.pulls]
        ax.add_collection(LineCollection(segs, colors="0.6", linewidths=0.8, linestyles=":",
                                         transform=ax.get_xaxis_transform()), autolim=False)


def plot_disturbance(report: Report) -> Figure:
    """d̂ (dob, force) against Q·d and d of the load cell, along the tether and per axis."""
    s = report.series
    along = s.direction_ned is not None
    rows = 4 if along else 3
    # the suptitle and the legend above the first panel: 0.62 in
    fig = Figure(figsize=(9.5, 2.1 * rows + 0.6), layout=fixed_margins(top_in=0.62, gap_in=0.12))
    axs = fig.subplots(rows, 1, sharex=True)
    curves = [("d̂ dob (paper's DOB)", s.d_dob_mps2, dict(lw=1.1, color="C0")),
              ("d̂ force (residual)", s.d_force_mps2, dict(lw=0.9, color="C2")),
              ("Q·d load cell", s.q_d_mps2, dict(lw=1.1, ls="--", color="C3")),
              ("d load cell (raw)", s.d_mps2, dict(lw=0.6, color="0.55", alpha=0.8))]
    panels = []
    if along:
        panels.append(("along tether", lambda x: s.along(x)))
    for k, name in enumerate(AXIS_NAMES):
        panels.append((name, lambda x, k=k: x[:, k]))
    for ax, (label, pick) in zip(axs, panels):
        for lab, x, kw in curves:
            ax.plot(*envelope(s.t_s, pick(x)), label=lab, **kw)
        _pulls(ax, report)
        ax.set_ylabel(f"{label} [m/s²]")
        ax.grid(True, alpha=0.3)
    # above the first panel: a legend inside would cover the pulls
    axs[0].legend(loc="lower left", bbox_to_anchor=(0.0, 1.02), fontsize=7, ncol=4,
                  borderaxespad=0.0, frameon=False)
    axs[-1].set_xlabel("t [s, log clock]")
    fig.suptitle("Estimated disturbance against the load cell (cf. the paper's Fig. 12 bottom)")
    return fig


def plot_alignment(report: Report) -> Figure:
    """Correlation of the load cell with the log's tether-force record against the offset."""
    al = report.alignment
    fig = Figure(figsize=(9.5, 3.2), layout=fixed_margins(top_in=0.35))
    ax = fig.subplots()
    if al.curve_offsets_s is None:
        ax.text(0.5, 0.5, "clock offset given (no search)", ha="center", va="center",
                transform=ax.transAxes)
        ax.set_axis_off()
        return fig
    ax.plot(*envelope(np.asarray(al.curve_offsets_s), np.asarray(al.curve_r)), lw=0.9)
    if al.clock_offset_s is not None:
        ax.axvline(al.clock_offset_s, color="C3", ls="--",
                   label=f"offset {al.clock_offset_s:.4f} s (r = {al.peak_correlation:.4f})")
    for o, r in al.candidates_s[1:2]:
        ax.plot([o], [r], "v", color="C1", label=f"second peak {o:.2f} s (r = {r:.3f})")
    ax.set_xlabel("load-cell time minus log time [s]")
    ax.set_ylabel("correlation × coverage [-]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
    ax.set_title("Clock alignment: the load cell against "
                 + ("the tension the acceleration implies" if "implies" in al.signal
                    else "the force estimate"))
    return fig


def plot_commands_from_series(report: Report) -> Figure:
    """Acceleration command before and after compensation (the paper's Fig. 12 top)."""
    from hexaid.dob.plots import plot_command_pair

    s = report.series
    fig = plot_command_pair(
        s.t_s, s.accel_cmd_mps2, s.accel_cmd_dob_mps2, report.tau_s,
        "Acceleration command before and after compensation (cf. Fig. 12 top)",
        xlabel="t [s, log clock]", axis_names=tuple(AXIS_NAMES))
    if s.accel_cmd_mps2 is not None:
        for ax in fig.axes:
            _pulls(ax, report)
    return fig


#: the report's figures in display order (``tau`` only with a τ range)
FIGURE_KEYS = ("disturbance", "alignment", "commands", "tau")


def report_figures(report: Report, only: tuple[str, ...] | None = None) -> dict[str, Figure]:
    """Every figure of the report (or those of ``only``): ``{key: Figure}`` in display order."""
    builders = {"disturbance": plot_disturbance, "alignment": plot_alignment,
                "commands": plot_commands_from_series}
    figs = {k: f(report) for k, f in builders.items() if only is None or k in only}
    if report.tau_range is not None and (only is None or "tau" in only):
        from types import SimpleNamespace

        from hexaid.analysis import plot_fig7

        tr = report.tau_range
        # the bounds the report computed (those of tau_range(T_d, a, b)): not again
        res = SimpleNamespace(T_d_s=tr["T_d"], a=tuple(tr["a"]), b=tuple(tr["b"]),
                              tau_min_small_gain_s=tr["tau_min_small_gain"],
                              tau_min_exact_s=tr["tau_min_exact"])
        flown = float(report.tau_s)
        tau_max = tr.get("tau_max")
        taus = sorted({0.05, 0.1, 0.5, flown} | ({float(tau_max)} if tau_max else set()))
        fig = plot_fig7(tr["T_d"], taus_s=taus, a=tr["a"], b=tr["b"], result=res)
        _mark_taus(fig, taus, flown, tau_max)
        figs["tau"] = fig
    return figs


def _mark_taus(fig: Figure, taus: list[float], flown: float, tau_max: float | None) -> None:
    """Fig. 7 with the flown τ drawn thick and τ_max (rejection side) named in its legend.

    :func:`hexaid.analysis.plot_fig7` draws one Q curve per τ of ``taus`` in that order,
    after the ``|Δ⁻¹|`` line of the upper axes (the lower axes hold the same curves).
    """
    top, bottom = fig.axes[0], fig.axes[1]
    for i, t in enumerate(taus):
        names = []
        if t == flown:
            names.append(f"flown τ = {t:g} s")
        if tau_max is not None and t == float(tau_max):
            names.append(f"τ_max (rejection) = {t:.3g} s")
        if not names:
            continue
        for line in (top.lines[1 + i], bottom.lines[i]):
            line.set_linewidth(3.0 if t == flown else 2.0)
        top.lines[1 + i].set_label(", ".join(names))
    top.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0.0)
