"""The Bode figure of the paper's Fig. 7: ``|Δ⁻¹(jω)|`` against ``|Q(jω)|`` for several τ."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from matplotlib.figure import Figure

from hexaid.analysis.tau import TauRange, tau_range
from hexaid.errors import InputError
from hexaid.plotting import decade_labels, fixed_margins

__all__ = ["plot_fig7"]


def _q_mag(omega: np.ndarray, tau_s: float, a: Sequence[float], b: Sequence[float]) -> np.ndarray:
    s = 1j * omega * tau_s
    num = np.polynomial.polynomial.polyval(s, np.asarray(b, float))
    den = np.polynomial.polynomial.polyval(s, np.append(np.asarray(a, float), 1.0))
    return np.abs(num / den)


def plot_fig7(T_d_s: float, taus_s: Sequence[float] = (0.05, 0.1, 0.25, 0.5),
              a: Sequence[float] = (1.0, 2.0), b: Sequence[float] | None = None,
              result: TauRange | None = None, omega_rad_s: np.ndarray | None = None,
              figsize_in: tuple[float, float] = (6.4, 5.6)) -> Figure:
    """Fig. 7 of the paper, recomputed: ``|Δ⁻¹|`` and ``|Q|`` for several τ, bounds marked.

    The upper axes show ``|Δ⁻¹(jω)| = 1 / |e^{-jωT_d} - 1|`` (it dips to 1/2 = -6 dB at
    ``ω = π/T_d`` and rises to infinity at multiples of ``2π/T_d``) and ``|Q(jω)|`` for
    each τ; the lower axes show ``|Q Δ(jω)|`` with the 0 dB line of eq. 24 (``|Q| < |Δ⁻¹|``
    pointwise is ``|QΔ| < 1``).  ``τ_min,small-gain`` and ``τ_min,exact`` are drawn dashed.

    Parameters
    ----------
    T_d_s : float [s]
    taus_s : sequence of float [s]
        The τ of the solid Q curves (the paper's 0.05 ... 0.5 by default).
    a, b : sequence of float
        Q-filter coefficients of eq. 11.
    result : TauRange, optional
        Bounds to mark; computed with :func:`tau_range` when not given.
    omega_rad_s : array, optional [rad/s]
        Frequency grid (default 0.1 ... 1000 rad/s, log-spaced).
    figsize_in : (width, height) [in]

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot; save it with ``fig.savefig(path)``.
    """
    if result is None:
        result = tau_range(T_d_s, a=a, b=b)
    if abs(result.T_d_s - float(T_d_s)) > 1e-12 * max(1.0, abs(T_d_s)):
        raise InputError(f"result is for T_d={result.T_d_s} s, not {T_d_s} s")
    a_c, b_c = result.a, result.b
    if any(not t > 0 for t in taus_s):
        raise InputError(f"taus_s={list(taus_s)} must all be positive")
    w = np.geomspace(0.1, 1000.0, 4000) if omega_rad_s is None else np.asarray(omega_rad_s, float)
    delta = np.abs(np.exp(-1j * w * result.T_d_s) - 1.0)
    with np.errstate(divide="ignore"):
        inv_db = np.clip(-20 * np.log10(delta), None, 60.0)

    fig = Figure(figsize=figsize_in, layout=fixed_margins(left_in=0.75, top_in=0.32))
    ax, ax2 = fig.subplots(2, 1, sharex=True)
    ax.semilogx(w, inv_db, color="tab:blue", lw=2.0, label="|Δ⁻¹|")  # text, not mathtext (no parser)
    curves = [(float(t), f"τ = {t:g} s", "-") for t in taus_s]
    curves += [(result.tau_min_small_gain_s,
                f"τ_min small gain = {result.tau_min_small_gain_s:.4g} s", "--"),
               (result.tau_min_exact_s, f"τ_min exact = {result.tau_min_exact_s:.4g} s", ":")]
    colors = ["tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink",
              "tab:olive", "tab:cyan"]
    for i, (t, label, ls) in enumerate(curves):
        qm = _q_mag(w, t, a_c, b_c)
        col = "black" if ls != "-" else colors[i % len(colors)]
        ax.semilogx(w, 20 * np.log10(qm), ls=ls, color=col, lw=1.2, label=label)
        with np.errstate(divide="ignore"):
            ax2.semilogx(w, 20 * np.log10(qm * delta), ls=ls, color=col, lw=1.2)
    ax2.axhline(0.0, color="tab:blue", lw=1.0)
    ax.set_ylim(-60, 40)
    ax2.set_ylim(-60, 10)
    ax.set_ylabel("magnitude [dB]")
    ax2.set_ylabel("|QΔ| [dB]")
    ax2.set_xlabel("ω [rad/s]")
    # y given: at the axes' top, where matplotlib's placement puts it (nothing above the
    # axes), without measuring both axes' tick labels for it at each draw (issue 18)
    ax.set_title(f"Fig. 7 recomputed: T_d = {result.T_d_s:g} s, a = {list(a_c)}", y=1.0)
    ax.legend(fontsize=7, loc="lower left")
    for axis in (ax, ax2):
        axis.grid(True, which="both", alpha=0.3)
    decade_labels(ax2.xaxis)        # shared with ax
    return fig
