"""Is the thrust gain stationary?  A K(t) trend over the flight (battery sag).

The thrust model is fitted once over the flight; a battery that sags lowers the thrust per
unit command as the flight goes on, and one K then averages a drift (worse: the offset,
which shares the hover level with K, absorbs part of it, and the single K is biased).
With the fitted lag, delay and offset held, each time window's steady gain is the mean
measured thrust over the mean of the model's unit-gain response (the vehicle's own
accelerations average out over a window; a constant error in the offset scales every
window alike, so the relative trend holds even when the single fit is biased); a
weighted line through the windows' gains gives the trend and its 95 % interval.  A
window's standard error is the spread of the gains of its ten blocks.  (Fitting each
window's gain from the thrust's variations instead leaves windows without thrust
excitation undetermined, and it inherits the single fit's biased lag.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hexaid.ident.fit import Z95
from hexaid.ident.lti import simulate_runs
from hexaid.ident.ranges import range_indices

__all__ = ["GainTrend", "gain_trend", "torque_scale", "DRIFT_LIMIT"]

#: a change of K over the flight above this fraction, with a slope whose 95 % interval
#: excludes zero, makes the flight non-stationary
DRIFT_LIMIT = 0.02


@dataclass(frozen=True)
class GainTrend:
    """K(t) over the flight.

    Attributes
    ----------
    t_s : ndarray [s]  window centres
    K : ndarray  the windows' gains (unit of the thrust model's K)
    K_std : ndarray  their standard errors
    slope_per_s : float  the weighted line's slope [K per s]
    slope_ci95 : (float, float)
    K_start, K_end : float  the line at the first and last chosen sample
    change_percent : float  ``100 (K_end / K_start - 1)``
    stationary : bool
        False when the slope's 95 % interval excludes zero and the change exceeds
        :data:`DRIFT_LIMIT`.
    """

    t_s: np.ndarray
    K: np.ndarray
    K_std: np.ndarray
    slope_per_s: float
    slope_ci95: tuple[float, float]
    K_start: float
    K_end: float
    change_percent: float
    stationary: bool

    def to_dict(self) -> dict:
        return {"t_s": self.t_s.tolist(), "K": self.K.tolist(), "K_std": self.K_std.tolist(),
                "slope_per_s": self.slope_per_s, "slope_ci95": list(self.slope_ci95),
                "K_start": self.K_start, "K_end": self.K_end,
                "change_percent": self.change_percent, "stationary": self.stationary}


def gain_trend(t_s: np.ndarray, u: np.ndarray, y: np.ndarray, fs_hz: float, runs,
               ranges, num, den, delay_s: float, offset: float, n_windows: int = 6
               ) -> GainTrend | None:
    """The thrust gain per time window and its linear trend.

    Parameters
    ----------
    t_s : ndarray (N,) [s]  the identification grid
    u : ndarray (N,)  thrust setpoint
    y : ndarray (N,)  measured thrust
    fs_hz : float [Hz]
    runs, ranges :  the grid's simulation runs and the fitted index ranges
    num, den :  the unit-gain thrust model
    delay_s : float [s]  its fitted delay
    offset : float  its fitted offset (unit of ``y``)
    n_windows : int

    Returns
    -------
    GainTrend or None
        None when the chosen data are too short for ``n_windows`` windows of 3 s.
    """
    idx = range_indices(ranges)
    if idx.size < n_windows * 3 * fs_hz:
        return None
    s = simulate_runs(num, den, u, fs_hz, runs, max(delay_s, 0.0))[idx]
    yy = y[idx] - offset
    ok = np.isfinite(s) & np.isfinite(yy)
    idx, s, yy = idx[ok], s[ok], yy[ok]
    tw, Kw, Sw = [], [], []
    for chunk in np.array_split(np.arange(idx.size), n_windows):
        if abs(np.mean(s[chunk])) < 1e-9:
            continue
        # the window's steady gain: the mean thrust over the mean model response (the
        # vehicle's accelerations average out; the fitted offset is taken off first)
        kb = [np.mean(yy[b]) / np.mean(s[b]) for b in np.array_split(chunk, 10) if b.size]
        tw.append(float(np.mean(t_s[idx[chunk]])))
        Kw.append(float(np.mean(yy[chunk]) / np.mean(s[chunk])))
        Sw.append(float(np.std(kb, ddof=1) / np.sqrt(len(kb))))
    if len(tw) < 3:
        return None
    t, K, S = np.array(tw), np.array(Kw), np.maximum(np.array(Sw), 1e-12)
    S = np.where(np.isfinite(S), S, 1e12)
    w = 1.0 / S ** 2
    tm = np.sum(w * t) / np.sum(w)
    slope = float(np.sum(w * (t - tm) * (K - np.sum(w * K) / np.sum(w))) / np.sum(w * (t - tm) ** 2))
    mean = float(np.sum(w * K) / np.sum(w))
    resid = K - (mean + slope * (t - tm))
    # scale the weights' error by the scatter about the line when that is the larger
    chi2 = float(np.sum(w * resid ** 2) / max(t.size - 2, 1))
    sd = float(np.sqrt(max(chi2, 1.0) / np.sum(w * (t - tm) ** 2)))
    t0, t1 = float(t_s[idx[0]]), float(t_s[idx[-1]])
    k0, k1 = mean + slope * (t0 - tm), mean + slope * (t1 - tm)
    ci = (slope - Z95 * sd, slope + Z95 * sd)
    change = 100.0 * (k1 / k0 - 1.0)
    drifting = (ci[0] > 0 or ci[1] < 0) and abs(change) > 100 * DRIFT_LIMIT
    return GainTrend(t_s=t, K=K, K_std=S, slope_per_s=slope, slope_ci95=ci, K_start=k0,
                     K_end=k1, change_percent=change, stationary=not drifting)


def torque_scale(hover: np.ndarray | None, ranges, response: np.ndarray,
                 ref_fraction: float = 0.05, reference_ranges=None) -> dict | None:
    """The motors' thrust (and torque) per unit command while an attitude axis is
    excited, relative to the start of the flight, from the log's hover thrust estimate;
    None when the log has none or when it moves by no more than :data:`DRIFT_LIMIT`.

    The hover thrust estimate ``h(t)`` [normalised command] is the command that holds the
    vehicle up: the thrust per unit command is ``g / h(t)``.  The torques come from the
    same motors and battery, so a sagging battery lowers the torque per unit demand as
    it lowers the thrust, while a thrust PID (eq. 15) hides the sag from the thrust
    setpoint.  Eq. 14's fixed inertia and gains describe the vehicle at the start of the
    flight (the reference is the median estimate over the first ``ref_fraction`` of the
    flight from take-off, ``reference_ranges``: not of the chosen samples, whose first
    segment may come long after take-off, and which segments the selection keeps must not
    move the reference); the attitude model's torque is then ``s τ``, ``s`` the mean of
    ``h_ref / h(t)`` weighted as the delay fit weighs the samples: by the squared rate of
    the axis's response (the output error's sensitivity to the delay is ``-ẏ`` of the
    model's response), so an axis excited late in the flight gets the late, lower torque.
    That response is the nominal model's to the command, not the measured angle: the
    measured angle's rate at the log rate holds its noise (0.001 rad of attitude noise
    gives a squared difference of 2e-6 rad² per sample at 250 Hz, as much as a 0.06 rad
    multisine at 1-3 Hz), which spreads the weights evenly over every chosen second and
    took the excitation's torque 3 % too low on the realism flights (session 11).  The model stays
    linear time-invariant: a drift within the flight is averaged, and its range reported.

    Parameters
    ----------
    hover : ndarray (N,) or None [normalised]
        The hover thrust estimate on the grid.
    ranges : list of (int, int)
        The chosen samples.
    response : ndarray (N,) [rad]
        The axis's nominal model's response to its command on the grid (NaN outside the
        simulated runs is allowed).
    ref_fraction : float
        Share of the reference samples, from the first, that gives the reference.
    reference_ranges : list of (int, int), optional
        The samples the reference is taken from: take-off to landing (default ``ranges``).

    Returns
    -------
    dict or None
        ``scale`` (the weighted mean of ``h_ref / h``), ``min``, ``max``, ``h_ref``.
    """
    if hover is None or not ranges:
        return None
    idx = range_indices(ranges)
    h = np.asarray(hover, dtype=np.float64)[idx]
    y = np.asarray(response, dtype=np.float64)
    w = np.concatenate([np.diff(y[a:b], prepend=y[a]) ** 2 for a, b in ranges])
    ok = np.isfinite(h) & (h > 0.02) & np.isfinite(w)
    if ok.sum() < 0.5 * idx.size:
        return None
    href = _reference_hover(np.asarray(hover, dtype=np.float64),
                            ranges if reference_ranges is None else reference_ranges, ref_fraction)
    h_ref = href if href is not None else float(np.median(h[ok][: max(int(ref_fraction * ok.sum()), 1)]))
    ratio = h_ref / h[ok]
    w = w[ok]
    s = float(np.average(ratio, weights=w)) if w.sum() > 0 else float(np.mean(ratio))
    if abs(s - 1.0) <= DRIFT_LIMIT:
        return None
    return {"scale": s, "min": float(np.min(ratio)), "max": float(np.max(ratio)), "h_ref": h_ref}


def _reference_hover(hover: np.ndarray, ranges, fraction: float) -> float | None:
    """The median hover estimate over the first ``fraction`` of the valid samples of
    ``ranges`` (None when they hold none)."""
    if not ranges:
        return None
    h = np.concatenate([hover[max(a, 0):b] for a, b in ranges])
    h = h[np.isfinite(h) & (h > 0.02)]
    if h.size == 0:
        return None
    return float(np.median(h[: max(int(fraction * h.size), 1)]))
