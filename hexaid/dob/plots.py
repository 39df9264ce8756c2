"""Figures of a replay: d̂ per axis (Fig. 9/12 bottom) and the command before and after
compensation (Fig. 9/12 top).  Functions return :class:`matplotlib.figure.Figure`."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from hexaid.dob.replay import Replay
from hexaid.plotting import envelope, fixed_margins, pair_envelopes

__all__ = ["plot_d_hat", "plot_commands", "plot_command_pair", "draw_command_pair"]

AXES = ("north", "east", "down")


def plot_d_hat(rep: Replay, reference: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
               title: str | None = None, flight=None) -> Figure:
    """d̂ [m/s², NED] per axis for every replayed τ, with optional reference curves.

    ``reference`` maps a label to ``(t_s, values (N, 3))`` (e.g. the load cell through Q).
    With the ``flight`` whose log holds the vehicle's own online d̂ (channel ``dob_d_hat``),
    that is drawn too (dotted), for comparison with the replay.  The legend sits above the
    first panel, where it covers no data.
    """
    reference = dict(reference or {})
    if flight is not None and flight.has("dob_d_hat"):
        ch = flight.channel("dob_d_hat")
        reference["d̂ logged online"] = (np.asarray(ch.t_s), np.asarray(ch.values))
    fig = Figure(figsize=(9, 6.8), constrained_layout=True)
    axs = fig.subplots(3, 1, sharex=True)
    for k, ax in enumerate(axs):
        for i, tau in enumerate(rep.tau_s):
            ax.plot(*envelope(rep.t_s, rep.d_hat_mps2[i, :, k]), lw=1.0,
                    label=f"d̂ ({rep.mode}, τ={tau:g} s)")
        for label, (t, vals) in reference.items():
            ax.plot(*envelope(t, vals[:, k]), lw=1.0,
                    ls=":" if label == "d̂ logged online" else "--", label=label)
        ax.set_ylabel(f"{AXES[k]} [m/s²]")
        ax.grid(True, alpha=0.3)
    axs[0].legend(loc="lower left", bbox_to_anchor=(0.0, 1.02), fontsize=8, ncol=3,
                  borderaxespad=0.0, frameon=False)
    axs[-1].set_xlabel("t [s]")
    fig.suptitle(title or "Estimated disturbance d̂ (earth frame, NED)")
    return fig


def plot_command_pair(t_s: np.ndarray, before: np.ndarray | None, after: np.ndarray | None,
                      tau_s: float, title: str, xlabel: str = "t [s]",
                      axis_names: tuple[str, ...] = AXES) -> Figure:
    """Acceleration command before (dashed) and after (solid) compensation, per NED axis.

    ``before`` and ``after`` are (N, 3) [m/s²]; None draws a note that the log has no
    acceleration setpoint.  Shared by the replay and report figures
    (:func:`draw_command_pair` of their envelopes).
    """
    return draw_command_pair(pair_envelopes(t_s, before, after), tau_s, title, xlabel,
                             axis_names)


def draw_command_pair(curves: tuple | None, tau_s: float, title: str, xlabel: str = "t [s]",
                      axis_names: tuple[str, ...] = AXES) -> Figure:
    """:func:`plot_command_pair` of the curves :func:`hexaid.plotting.pair_envelopes` gives:
    per axis ``((t_s, before), (t_s, after))`` [s, m/s²]; None draws the note that the log
    has no acceleration setpoint."""
    fig = Figure(figsize=(9.5, 6.0), layout=fixed_margins(top_in=0.62, gap_in=0.12))
    axs = fig.subplots(3, 1, sharex=True)
    if curves is None:
        axs[0].text(0.5, 0.5, "the log has no acceleration setpoint", ha="center",
                    transform=axs[0].transAxes)
        return fig
    for k, (ax, (b, a)) in enumerate(zip(axs, curves)):
        ax.plot(*b, ls="--", lw=1.0, label="ẍ_d (before DOB)")
        ax.plot(*a, lw=1.0, label=f"ẍ_d − d̂ (after, τ = {tau_s:g} s)")
        ax.set_ylabel(f"{axis_names[k]} [m/s²]")
        ax.grid(True, alpha=0.3)
    axs[0].legend(loc="lower left", bbox_to_anchor=(0.0, 1.02), fontsize=8, ncol=2,
                  borderaxespad=0.0, frameon=False)
    axs[-1].set_xlabel(xlabel)
    fig.suptitle(title)
    return fig


def plot_commands(rep: Replay, title: str | None = None) -> Figure:
    """Acceleration command before (dashed) and after (solid) compensation, per axis."""
    after = None if rep.accel_cmd_dob_mps2 is None else rep.accel_cmd_dob_mps2[0]
    return plot_command_pair(rep.t_s, rep.accel_cmd_mps2, after, rep.tau_s[0],
                             title or "Acceleration command before and after compensation")
