"""What the report's figures draw, thinned to the figures' resolution (numpy only).

:func:`figure_data` reduces a report (or the draft :func:`~hexaid.report.build.build_report`
gives its ``on_figures``) to the curves its figures draw, each thinned by
:func:`hexaid.plotting.envelope` (every peak kept; a few thousand points instead of an
hour's 900 000 samples), and the few numbers they print: some 100 kB, against the
series' 150 MB.  :func:`hexaid.report.figures.figures_from_data` draws them.  The
command line sends them to the process that has imported matplotlib (issue 18), so this
one never imports it; drawing from them here gives the same figures.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hexaid.plotting import envelope, pair_envelopes
from hexaid.report.metrics import AXIS_NAMES

__all__ = ["FIGURE_KEYS", "figure_data", "figure_keys"]

#: the report's figures in display order (``tau`` only with a τ range)
FIGURE_KEYS = ("disturbance", "alignment", "commands", "tau")

def figure_keys(report, only: tuple[str, ...] | None = None) -> tuple[str, ...]:
    """The keys of :data:`FIGURE_KEYS` (of ``only``) that ``report`` has: ``tau`` with a τ
    range."""
    return tuple(k for k in FIGURE_KEYS if (only is None or k in only)
                 and (k != "tau" or report.tau_range is not None))


def figure_data(report, only: tuple[str, ...] | None = None) -> dict[str, Any]:
    """The data of the report's figures (those of ``only``): ``{"pulls_s": pull onsets [s,
    log clock], "tau_s": the flown τ [s], key: that figure's data}``.

    ``report`` is a :class:`~hexaid.report.build.Report` or an object with its ``series``,
    ``pulls``, ``alignment``, ``tau_s`` and ``tau_range``.  Plain data (tuples, floats,
    small arrays): it pickles in well under a millisecond.
    """
    out: dict[str, Any] = {"pulls_s": tuple(float(p.onset_s) for p in report.pulls),
                           "tau_s": float(report.tau_s)}
    for key in figure_keys(report, only):
        out[key] = _BUILDERS[key](report)
    return out


def _disturbance(report) -> tuple:
    """``((panel label, (curve (t_s, y) × 4)), ...)``: along the tether (when the cell
    measures tension) and per NED axis, the dob d̂, the force estimate, Q·d and raw d."""
    s = report.series
    panels = []
    if s.direction_ned is not None:
        panels.append(("along tether", s.along))
    for k, name in enumerate(AXIS_NAMES):
        panels.append((name, lambda x, k=k: x[:, k]))
    return tuple((label, tuple(envelope(s.t_s, pick(x))
                               for x in (s.d_dob_mps2, s.d_force_mps2, s.q_d_mps2, s.d_mps2)))
                 for label, pick in panels)


def _alignment(report) -> dict[str, Any]:
    """The correlation curve against the offset (thinned), the offset found and the second
    peak (None for a given offset)."""
    al = report.alignment
    if al.curve_offsets_s is None:
        return {"curve": None}
    return {"curve": envelope(np.asarray(al.curve_offsets_s), np.asarray(al.curve_r)),
            "clock_offset_s": al.clock_offset_s, "peak_correlation": al.peak_correlation,
            "second": tuple(tuple(map(float, c)) for c in al.candidates_s[1:2]),
            "signal": al.signal}


def _commands(report) -> tuple | None:
    """Per NED axis ``((t_s, before), (t_s, after))``: the acceleration command before and
    after compensation (thinned), or None without an acceleration setpoint."""
    s = report.series
    return pair_envelopes(s.t_s, s.accel_cmd_mps2, s.accel_cmd_dob_mps2)


def _tau(report) -> dict:
    return dict(report.tau_range)


_BUILDERS = {"disturbance": _disturbance, "alignment": _alignment, "commands": _commands,
             "tau": _tau}
