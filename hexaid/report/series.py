"""The aligned time series behind the report's figures (:class:`ReportSeries`)."""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from hexaid.core.memo import kept

__all__ = ["ReportSeries", "along"]


@dataclass(frozen=True)
class ReportSeries:
    """The aligned time series behind the figures (replay grid, log clock).

    Attributes
    ----------
    t_s : ndarray (N,) [s]
    d_dob_mps2, d_force_mps2 : ndarray (N, 3) [m/s², NED]
    q_d_mps2 : ndarray (N, 3) [m/s², NED]  Q·d of the load cell (NaN where not covered)
    d_mps2 : ndarray (N, 3) [m/s², NED]  the raw load-cell disturbance
    direction_ned : ndarray (N, 3) or None  tether unit vector (None for a 3-axis cell)
    accel_cmd_mps2 : ndarray (N, 3) or None  command before compensation
    accel_cmd_dob_mps2 : ndarray (N, 3) or None  ẍ_d - d̂
    valid : ndarray (N,) of bool  samples the metrics use
    align_offsets_s, align_corr : ndarray or None  the coarse correlation curve
    """

    t_s: np.ndarray
    d_dob_mps2: np.ndarray
    d_force_mps2: np.ndarray
    q_d_mps2: np.ndarray
    d_mps2: np.ndarray
    direction_ned: np.ndarray | None
    accel_cmd_mps2: np.ndarray | None
    accel_cmd_dob_mps2: np.ndarray | None
    valid: np.ndarray
    align_offsets_s: np.ndarray | None = None
    align_corr: np.ndarray | None = None

    def along(self, x: np.ndarray) -> np.ndarray:
        """``x`` (N, 3) along the tether (N,), or ``x`` itself for a 3-axis cell.

        The series' own records (``d_dob_mps2``, ``d_force_mps2``, ``q_d_mps2``,
        ``d_mps2``) are taken along the tether once for the series (kept until it goes:
        :data:`_ALONG`; the figures' data, the metrics and the page's interactive figure
        each read them, issue 18); the result must not be changed."""
        if self.direction_ned is None or not any(
                x is a for a in (self.d_dob_mps2, self.d_force_mps2, self.q_d_mps2, self.d_mps2)):
            return along(x, self.direction_ned)
        memo = _ALONG.get(id(self))
        if memo is None:
            memo = _ALONG[id(self)] = {}
            weakref.finalize(self, _ALONG.pop, id(self), None)
        return kept(memo, id(x), lambda: along(x, self.direction_ned))


#: :meth:`ReportSeries.along` of each series' own records, by the series' id (its records,
#: frozen in it, by theirs), dropped with the series
_ALONG: dict[int, dict[int, np.ndarray]] = {}


def along(x: np.ndarray, direction_ned: np.ndarray | None) -> np.ndarray:
    """``x`` (N, 3) along the unit vectors ``direction_ned`` (N, 3): (N,); ``x`` itself
    without them (a 3-axis cell)."""
    if direction_ned is None:
        return x
    return np.einsum("ni,ni->n", x, direction_ned)
