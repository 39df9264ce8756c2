"""Fit overlays of an identification: command, nominal and measured response, residuals.

Functions return :class:`matplotlib.figure.Figure` objects (no pyplot state); the caller
saves them (``fig.savefig(path)``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from hexaid.ident.result import Identification, Trace

__all__ = ["plot_channel", "plot_all", "save_plots", "fitted_spans_s", "window_text"]


def _window(trace: Trace, max_s: float) -> slice:
    """The span of at most ``max_s`` within the chosen segments where the command varies
    most (a readable overlay)."""
    if not trace.ranges:
        return slice(0, trace.t_s.size)
    fs = 1.0 / float(np.median(np.diff(trace.t_s)))
    w = max(int(max_s * fs), 2)
    best, best_var = None, -1.0
    for a, b in trace.ranges:
        for s in range(a, max(b - w, a) + 1, max(w // 4, 1)):
            e = min(s + w, b)
            v = float(np.nanvar(trace.command[s:e]))
            if v > best_var:
                best, best_var = slice(s, e), v
    return best or slice(0, trace.t_s.size)


#: display scale and unit per trace unit
_DISPLAY = {"rad": (180.0 / np.pi, "deg"), "rad/s": (180.0 / np.pi, "deg/s")}


def fitted_spans_s(trace: Trace) -> list[tuple[float, float]]:
    """The segments the fit used as time spans ``[t0, t1]`` [s] (last sample included)."""
    t = trace.t_s
    return [(float(t[a]), float(t[b - 1])) for a, b in trace.ranges if b > a]


def window_text(trace: Trace, sl: slice) -> str:
    """``shown 3.0-23.0 s of the fitted segments 1.0-39.0 s (38.0 s)``: the window drawn and
    the segments the fit used [s]."""
    t = trace.t_s[sl]
    spans = fitted_spans_s(trace)
    fitted = ", ".join(f"{a:.1f}-{b:.1f}" for a, b in spans) or "none"
    total = sum(b - a for a, b in spans)
    return (f"shown {t[0]:.1f}-{t[-1]:.1f} s of the fitted segment{'s' if len(spans) != 1 else ''} "
            f"{fitted} s ({total:.1f} s)")


def plot_channel(ident: Identification, channel: str, max_s: float = 20.0) -> Figure:
    """Command, nominal response (Λ_n), delayed-model prediction and measured response of
    one channel, with the residual below.

    The window shown (at most ``max_s`` of the fitted segments, where the command varies
    most) and the segments the fit used are said in the title and shaded; both model curves
    carry the fitted offset, so they sit on the measured response.

    Parameters
    ----------
    ident : Identification
    channel : {"roll", "pitch", "thrust"}
    max_s : float [s]
        Longest span shown.

    Returns
    -------
    matplotlib.figure.Figure
        Lines labelled ``command r_d (ZOH)``, ``nominal Λ_n ...``, ``e^(-s T_d) Λ_n ...``,
        ``measured ...`` (in degrees for angles), the fitted segments as shaded spans.
    """
    if channel not in ident.traces:
        raise KeyError(f"no trace for channel {channel!r}")
    tr = ident.traces[channel]
    c = ident.channels[channel]
    sl = _window(tr, max_s)
    scale, unit = _DISPLAY.get(tr.units, (1.0, tr.units))
    fig = Figure(figsize=(10, 6), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1])
    t = tr.t_s[sl]
    off = f", offset {tr.offset * scale:+.3g} {unit}" if tr.offset else ""
    ax1.step(t, tr.command[sl] * scale, where="post", color="0.5", lw=1, label="command r_d (ZOH)")
    ax1.plot(t, tr.nominal[sl] * scale, lw=1.2,
             label=f"nominal Λ_n (T_n = {c.T_n_s * 1e3:.1f} ms{off})")
    ax1.plot(t, tr.predicted[sl] * scale, lw=1.2, ls="--",
             label=f"e^(-s T_d) Λ_n, T_d = {c.T_d_direct_s * 1e3:.1f} ms (fit {c.fit_percent:.1f} %)")
    ax1.plot(t, tr.measured[sl] * scale, lw=0.8, alpha=0.8,
             label=f"measured (T_p = {c.T_p_s * 1e3:.1f} ms)")
    for k, (a, b) in enumerate(fitted_spans_s(tr)):
        if b >= t[0] and a <= t[-1]:
            for ax in (ax1, ax2):
                ax.axvspan(max(a, t[0]), min(b, t[-1]), color="C2", alpha=0.07, lw=0,
                           label="fitted segment" if ax is ax1 and k == 0 else None)
    ax1.set_xlim(t[0], t[-1])
    ax1.set_ylabel(f"{channel} [{unit}]")
    ax1.set_title(f"{channel}: T_d = T_p - T_n = {c.T_d_s * 1e3:.1f} ms "
                  f"(95 % {c.ci95['T_d'][0] * 1e3:.1f}..{c.ci95['T_d'][1] * 1e3:.1f} ms)\n"
                  f"{window_text(tr, sl)}", fontsize=10)
    ax1.legend(loc="best", fontsize=8)
    ax1.grid(True, alpha=0.3)
    ax2.plot(t, tr.residual[sl] * scale, lw=0.7, color="C3")
    ax2.set_ylabel(f"residual [{unit}]")
    ax2.set_xlabel("t [s since the log's start]")
    ax2.grid(True, alpha=0.3)
    return fig


def plot_all(ident: Identification, max_s: float = 20.0) -> dict[str, Figure]:
    """:func:`plot_channel` for each channel that has a trace."""
    return {ch: plot_channel(ident, ch, max_s) for ch in ("roll", "pitch", "thrust")
            if ch in ident.traces}


def save_plots(ident: Identification, out_dir: str | Path, dpi: int = 100) -> list[Path]:
    """Write ``ident_<channel>.png`` for every channel into ``out_dir``; returns the paths."""
    from hexaid.io.atomic import atomic_write_bytes

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for ch, fig in plot_all(ident).items():
        import io

        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi)
        paths.append(atomic_write_bytes(out / f"ident_{ch}.png", buf.getvalue()))
    return paths
