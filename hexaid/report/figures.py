"""Figures of the acceptance report (matplotlib Figures, no pyplot state).

* :func:`plot_disturbance` — d̂ against the load cell along the tether and per NED axis
  (the paper's Fig. 12 bottom): the ``dob`` d̂, the ``force`` estimate, Q·d and the raw d.
* :func:`plot_alignment` — the clock-alignment correlation against the offset.
* the command before and after compensation (Fig. 12 top) is
  :func:`hexaid.dob.plots.draw_command_pair`; the τ Bode figure (Fig. 7) is
  :func:`hexaid.analysis.plot_fig7`.

Each is drawn from :func:`hexaid.report.figdata.figure_data` (the curves thinned, plain
data): :func:`figures_from_data` draws them wherever that data was sent.
"""

from __future__ import annotations

from typing import Any

from matplotlib.figure import Figure

from hexaid.plotting import fixed_margins, ticks_in_view
from hexaid.report.build import Report
from hexaid.report.figdata import FIGURE_KEYS, figure_data
from hexaid.report.metrics import AXIS_NAMES

__all__ = ["plot_disturbance", "plot_alignment", "plot_commands_from_series", "report_figures",
           "figures_from_data", "FIGURE_KEYS"]


def _pulls(ax, pulls_s) -> None:
    """A dotted vertical line at each pull's onset [s] (one artist for all of them)."""
    if pulls_s:
        from matplotlib.collections import LineCollection

        segs = [[(t, 0.0), (t, 1.0)] for t in pulls_s]
        ax.add_collection(LineCollection(segs, colors="0.6", linewidths=0.8, linestyles=":",
                                         transform=ax.get_xaxis_transform()), autolim=False)


#: the curves of each panel of the disturbance figure: label and style
_DISTURBANCE_CURVES = (("d̂ dob (paper's DOB)", dict(lw=1.1, color="C0")),
                       ("d̂ force (residual)", dict(lw=0.9, color="C2")),
                       ("Q·d load cell", dict(lw=1.1, ls="--", color="C3")),
                       ("d load cell (raw)", dict(lw=0.6, color="0.55", alpha=0.8)))


def _disturbance_figure(panels: tuple, pulls_s) -> Figure:
    rows = len(panels)
    # the suptitle and the legend above the first panel: 0.62 in
    fig = Figure(figsize=(9.5, 2.1 * rows + 0.6), layout=fixed_margins(top_in=0.62, gap_in=0.12))
    axs = fig.subplots(rows, 1, sharex=True)
    for ax, (label, curves) in zip(axs, panels):
        for (lab, kw), (t, y) in zip(_DISTURBANCE_CURVES, curves):
            ax.plot(t, y, label=lab, **kw)
        _pulls(ax, pulls_s)
        ax.set_ylabel(f"{label} [m/s²]")
        ax.grid(True, alpha=0.3)
    # above the first panel: a legend inside would cover the pulls
    axs[0].legend(loc="lower left", bbox_to_anchor=(0.0, 1.02), fontsize=7, ncol=4,
                  borderaxespad=0.0, frameon=False)
    axs[-1].set_xlabel("t [s, log clock]")
    fig.suptitle("Estimated disturbance against the load cell (cf. the paper's Fig. 12 bottom)")
    return fig


def _alignment_figure(data: dict) -> Figure:
    fig = Figure(figsize=(9.5, 3.2), layout=fixed_margins(top_in=0.35))
    ax = fig.subplots()
    if data["curve"] is None:
        ax.text(0.5, 0.5, "clock offset given (no search)", ha="center", va="center",
                transform=ax.transAxes)
        ax.set_axis_off()
        return fig
    ax.plot(*data["curve"], lw=0.9)
    if data["clock_offset_s"] is not None:
        ax.axvline(data["clock_offset_s"], color="C3", ls="--",
                   label=f"offset {data['clock_offset_s']:.4f} s "
                   f"(r = {data['peak_correlation']:.4f})")
    for o, r in data["second"]:
        ax.plot([o], [r], "v", color="C1", label=f"second peak {o:.2f} s (r = {r:.3f})")
    ax.set_xlabel("load-cell time minus log time [s]")
    ax.set_ylabel("correlation × coverage [-]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
    ax.set_title("Clock alignment: the load cell against "
                 + ("the tension the acceleration implies" if "implies" in data["signal"]
                    else "the force estimate"), y=1.0)   # as fig. 7's (analysis.bode)
    return fig


def _commands_figure(curves: tuple | None, tau_s: float, pulls_s) -> Figure:
    from hexaid.dob.plots import draw_command_pair

    fig = draw_command_pair(
        curves, tau_s, "Acceleration command before and after compensation (cf. Fig. 12 top)",
        xlabel="t [s, log clock]", axis_names=tuple(AXIS_NAMES))
    if curves is not None:
        for ax in fig.axes:
            _pulls(ax, pulls_s)
    return fig


def _tau_figure(tr: dict, flown: float) -> Figure:
    from types import SimpleNamespace

    from hexaid.analysis import plot_fig7

    # the bounds the report computed (those of tau_range(T_d, a, b)): not again
    res = SimpleNamespace(T_d_s=tr["T_d"], a=tuple(tr["a"]), b=tuple(tr["b"]),
                          tau_min_small_gain_s=tr["tau_min_small_gain"],
                          tau_min_exact_s=tr["tau_min_exact"])
    tau_max = tr.get("tau_max")
    taus = sorted({0.05, 0.1, 0.5, flown} | ({float(tau_max)} if tau_max else set()))
    fig = plot_fig7(tr["T_d"], taus_s=taus, a=tr["a"], b=tr["b"], result=res)
    _mark_taus(fig, taus, flown, tau_max)
    return fig


def figures_from_data(data: dict[str, Any]) -> dict[str, Figure]:
    """The figures of :func:`hexaid.report.figdata.figure_data` (those it holds), ``{key:
    Figure}`` in display order."""
    pulls_s, tau_s = data["pulls_s"], data["tau_s"]
    draw = {"disturbance": lambda d: _disturbance_figure(d, pulls_s),
            "alignment": _alignment_figure,
            "commands": lambda d: _commands_figure(d, tau_s, pulls_s),
            "tau": lambda d: _tau_figure(d, tau_s)}
    figs = {k: draw[k](data[k]) for k in FIGURE_KEYS if k in data}
    for fig in figs.values():
        ticks_in_view(fig)      # the same figures, without ticks out of view (issue 18)
    return figs


def plot_disturbance(report: Report) -> Figure:
    """d̂ (dob, force) against Q·d and d of the load cell, along the tether and per axis."""
    return figures_from_data(figure_data(report, ("disturbance",)))["disturbance"]


def plot_alignment(report: Report) -> Figure:
    """Correlation of the load cell with the log's tether-force record against the offset."""
    return figures_from_data(figure_data(report, ("alignment",)))["alignment"]


def plot_commands_from_series(report: Report) -> Figure:
    """Acceleration command before and after compensation (the paper's Fig. 12 top)."""
    return figures_from_data(figure_data(report, ("commands",)))["commands"]


def report_figures(report: Report, only: tuple[str, ...] | None = None) -> dict[str, Figure]:
    """Every figure of the report (or those of ``only``): ``{key: Figure}`` in display order."""
    return figures_from_data(figure_data(report, only))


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
