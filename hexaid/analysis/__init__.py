"""hexaid.analysis: the admissible Q-filter time constant τ for Δ = e^{-s T_d} - 1.

:func:`tau_range` gives the small-gain bound (eq. 24, exact ``‖QΔ‖∞``), the exact stability
boundary of ``1 + QΔ = 0``, the rejection-side bound and their T_d intervals;
:func:`plot_fig7` redraws the paper's Fig. 7.  The figure module (matplotlib) is imported
on first use.
"""

from __future__ import annotations

from typing import Any

from hexaid.analysis.delay import TauDelay, delay_for_tau
from hexaid.analysis.spectrum import disturbance_band_hz
from hexaid.analysis.tau import (
    DEFAULT_BAND_HZ,
    DEFAULT_EPSILON,
    HinfPeak,
    TauCheck,
    TauRange,
    count_rhp_roots,
    hinf_q_delta,
    loop_crossings,
    tau_max_rejection,
    tau_min_exact,
    tau_min_small_gain,
    tau_range,
)

__all__ = [
    "DEFAULT_BAND_HZ",
    "DEFAULT_EPSILON",
    "HinfPeak",
    "TauCheck",
    "TauRange",
    "count_rhp_roots",
    "delay_for_tau",
    "TauDelay",
    "disturbance_band_hz",
    "hinf_q_delta",
    "loop_crossings",
    "plot_fig7",
    "tau_max_rejection",
    "tau_min_exact",
    "tau_min_small_gain",
    "tau_range",
]


def __getattr__(name: str) -> Any:
    if name == "plot_fig7":
        from hexaid.analysis.bode import plot_fig7

        return plot_fig7
    raise AttributeError(f"module 'hexaid.analysis' has no attribute {name!r}")
