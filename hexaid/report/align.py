"""Clock alignment of a load cell to the flight log.

The load cell has its own clock (DESIGN.md).  Its time relates to the log's by

    t_cell = clock_offset_s + (1 + drift_ppm·1e-6) · t_log,

so ``clock_offset_s`` is the load-cell time at log time 0.  :func:`align_clocks` finds both
from two records of the same physical quantity: the load cell's force (through the same
Q-filter as the log side) on its clock, and a record of the tether force on the log's clock.

For a tension cell the log side is :func:`implied_tension_n`, the tension that the measured
acceleration alone implies: ``a - g Z_e = -(u4/m) b_z + (T/m) u`` holds two unknown scalars
(the thrust ``u4`` along the body z axis ``b_z`` and the tension ``T`` along the tether's
unit vector ``u``) in three equations, so ``T`` follows by least squares from the IMU and the
attitude with no model at all.  It does not depend on the identified thrust model or the
delays: a poorly identified model (a tether flight without identification manoeuvres gave
T_th = 0.21 s against 0.05 s) made the ``force`` estimate ``m d̂_f`` lag and moved the
offset by 60-75 ms; the implied tension stays within about 1 ms.  A 3-axis cell (no fixed
direction), or a tether nearly along the thrust axis, uses the ``force`` estimate along the
tether (or its 3-D vector), which is as good when the model is.  The ``dob`` d̂ is never
used: it carries the delay-mismatch error and the phase of ``Q Λ_n⁻¹``.

Steps
-----
1. Coarse: the *masked normalised cross-correlation* (the Pearson correlation over the
   overlap of the two records, for every whole-sample lag, computed with FFTs) on a common
   uniform grid.  Lags where the records overlap by less than ``min_overlap_fraction`` of the
   shorter record are not considered.
2. Confidence: the height of the best peak, and the ratio of the best correlation outside the
   main lobe (the second-best peak) to it.  A low peak (no common pull, a flat record) or a
   ratio near 1 (periodic pulls, several equally good lags) is *ambiguous*: the result says so
   and carries no offset rather than a guess.
3. Sub-sample refinement: a parabola through the three samples at the peak, then a
   continuous maximisation of the correlation with the load-cell record interpolated by a
   cubic spline at ``offset + (1 + drift) t_log``.  This and the steps below run on the
   records or on their time derivatives (prewhitened), whichever gives the offset the
   smaller standard error (5b): gusts of wind put a slow drag into the implied tension
   that the load cell does not see, and moved the plain peak by 68-104 ms on simulated
   flights with 3 m/s wind and 1 m/s gusts, where the derivatives give 8-11 ms.  The
   acceptance thresholds and the reported peak stay those of the plain correlation.
4. Drift: when the pulls of the record span at least ``drift_min_span_s``, offset and drift
   are maximised together; the offset of each pull on its own is found as well and the
   straight line through them gives the drift's standard error.  Over a shorter span the
   drift is taken as 0 (a drift of 50 ppm moves the clock by 1.5 ms over 30 s, below what a
   few pulls resolve) and the offset is the mean offset over the flight.
5. Interval, the wider of two: (a) each pull's own offset at log time 0, with the final
   drift, is an independent measurement of the offset, so their scatter gives a Student-t
   95 % interval, ``± t(0.975, n - p) s / √n`` (``p`` = 1, or 2 with a fitted drift; a pull
   whose own offset runs into the edge of its ±50 ms search, or correlates below
   ``min_peak``, does not count); (b) the residual of the two records at the offset gives
   the standard error of a least-squares shift (coloured residual, Bartlett lag window),
   ``± 1.96 σ``, which needs no second pull.  The scatter (a) catches a record that fits
   each pull at a different offset (a model that lags); (b) the noise of a single pull.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from hexaid.errors import InputError
from hexaid.report.align_refine import (
    _drift_stderr_ppm,
    _final_offset,
    _Objective,
    _offset_interval,
    _offsets_at0,
    _pull_offsets,
    _pull_windows,
)
from hexaid.report.align_search import (
    _coarse_ncc,
    _parabola_frac,
    _peaks,
    _resample,
    masked_ncc,
    ncc_near_lags,
)

__all__ = ["Alignment", "masked_ncc", "ncc_near_lags", "align_clocks", "implied_tension_n",
           "DEFAULT_ALIGN_RATE_HZ", "MIN_TETHER_ANGLE_SIN"]

#: grid rate of the coarse cross-correlation [Hz] (the load cell's own rate when slower)
DEFAULT_ALIGN_RATE_HZ = 100.0
#: half-width [s] of the search of the prewhitened (time-derivative) correlation around the
#: coarse peak: a low-frequency disturbance in one record only (gusts of wind in the implied
#: tension, 2 s correlation) moves the plain correlation's peak by up to about 0.1 s
PREWHITEN_SEARCH_S = 0.3
#: least sine of the angle between the tether and the thrust axis for :func:`implied_tension_n`
MIN_TETHER_ANGLE_SIN = 0.3


def implied_tension_n(accel_minus_g_mps2: np.ndarray, body_z_ned: np.ndarray,
                      direction_ned: np.ndarray, mass_kg: float) -> tuple[np.ndarray, np.ndarray]:
    """The tether tension the measured acceleration implies, with no model.

    Solves ``a - g Z_e = -(u4/m) b_z + (T/m) u`` for the two scalars by least squares at
    every sample (the tension ``T`` along the tether's unit vector ``u``, the thrust ``u4``
    along the body z axis ``b_z``).  Other forces (drag) enter in proportion to their part
    along ``u`` that ``b_z`` does not explain.

    Parameters
    ----------
    accel_minus_g_mps2 : ndarray (N, 3) [m/s², NED]
        ``a - g Z_e = R(q) f``, the rotated IMU specific force.
    body_z_ned : ndarray (N, 3)
        The body z axis in earth axes (:func:`hexaid.core.rotations.quat_to_body_z`).
    direction_ned : ndarray (N, 3)
        Unit vectors of the tether force (vehicle towards the anchor).
    mass_kg : float [kg]

    Returns
    -------
    tension_n : ndarray (N,) [N]
    sin_angle : ndarray (N,) [-]
        Sine of the angle between ``u`` and ``b_z`` (0: parallel, ``T`` undetermined).

    Examples
    --------
    >>> import numpy as np
    >>> bz = np.array([[0.0, 0.0, 1.0]]); u = np.array([[0.6, 0.0, 0.8]])
    >>> a = -(20.0 / 2.0) * bz + (5.0 / 2.0) * u
    >>> T, s = implied_tension_n(a, bz, u, 2.0)
    >>> round(float(T[0]), 9), round(float(s[0]), 3)
    (5.0, 0.6)
    """
    A = np.asarray(accel_minus_g_mps2, float)
    bz = np.asarray(body_z_ned, float)
    u = np.asarray(direction_ned, float)
    c = np.einsum("ni,ni->n", bz, u)
    det = 1.0 - c * c
    with np.errstate(invalid="ignore", divide="ignore"):
        beta = (np.einsum("ni,ni->n", u, A) - c * np.einsum("ni,ni->n", bz, A)) / det
    return float(mass_kg) * beta, np.sqrt(np.clip(det, 0.0, 1.0))


@dataclass(frozen=True)
class Alignment:
    """The load cell's clock against the log's.

    Attributes
    ----------
    clock_offset_s : float or None [s]
        Load-cell time minus log time at log time 0; None when ambiguous.
    drift_ppm : float [ppm]
        ``t_cell = clock_offset_s + (1 + drift_ppm·1e-6) t_log``.
    method : str
        ``"cross-correlation"``, ``"given"`` (``--clock-offset``) ...
    drift_method : str
        ``"fitted"``, ``"fixed at 0 (...)"`` or ``"given"``.
    peak_correlation : float or None [-]
        Correlation at the refined offset (1 = identical shapes).
    second_peak_correlation : float or None [-]
        Best correlation outside the main lobe.
    peak_ratio : float or None [-]
        ``second_peak_correlation / peak_correlation`` (small = unambiguous).
    ambiguous : bool
        True when the offset could not be found with confidence (``reason`` says why).
    reason : str
        Why it is ambiguous (empty otherwise).
    drift_stderr_ppm : float or None [ppm]
        Standard error of the drift from the per-pull offsets (3 pulls or more).
    pull_offsets_s : list of (t_log_s, offset_s)
        The offset found from each pull on its own, at the pull's centre (log time).
    candidates_s : list of (offset_s, correlation)
        The best lags of the coarse search (main peak first).
    span_s : float [s]
        Log-time span of the pulls used for the drift.
    rate_hz : float [Hz]
        Grid rate of the coarse search.
    curve_offsets_s, curve_r : ndarray or None
        The coarse search: offset [s] and coverage-weighted correlation [-] at each lag.
    offset_ci95_s : (float, float) or None [s]
        95 % interval of ``clock_offset_s`` from the scatter of the per-pull offsets (None
        when fewer pulls than needed aligned on their own, or the offset was given).
    pulls_not_aligned : int
        Pulls whose own offset search failed (left out of the interval).
    signal : str
        The log-side record the alignment used.
    refined_on : str
        ``"records"`` or ``"time derivatives"``: what the offset was found on, whichever
        gave the smaller standard error (a slow disturbance in one record only, such as
        gusts of wind, biases the plain correlation; see :func:`_precise_records`).
    """

    clock_offset_s: float | None
    drift_ppm: float
    method: str
    drift_method: str
    peak_correlation: float | None = None
    second_peak_correlation: float | None = None
    peak_ratio: float | None = None
    ambiguous: bool = False
    reason: str = ""
    drift_stderr_ppm: float | None = None
    pull_offsets_s: list[tuple[float, float]] = field(default_factory=list)
    candidates_s: list[tuple[float, float]] = field(default_factory=list)
    span_s: float = 0.0
    rate_hz: float = 0.0
    curve_offsets_s: np.ndarray | None = field(default=None, repr=False)
    curve_r: np.ndarray | None = field(default=None, repr=False)
    offset_ci95_s: tuple[float, float] | None = None
    pulls_not_aligned: int = 0
    signal: str = ""
    refined_on: str = "records"

    @property
    def offset_ci95_half_s(self) -> float | None:
        """Half-width of :attr:`offset_ci95_s` [s] (None when unknown)."""
        if self.offset_ci95_s is None:
            return None
        return 0.5 * (self.offset_ci95_s[1] - self.offset_ci95_s[0])

    def cell_to_log_s(self, t_cell_s: np.ndarray) -> np.ndarray:
        """Load-cell times [s] on the log's clock (needs an offset)."""
        if self.clock_offset_s is None:
            raise InputError("the load cell's clock offset is unknown (ambiguous alignment)")
        return (np.asarray(t_cell_s, float) - self.clock_offset_s) / (1.0 + self.drift_ppm * 1e-6)

    def to_dict(self) -> dict:
        """JSON-ready dict (seconds, ppm)."""
        return {
            "clock_offset_s": self.clock_offset_s, "drift_ppm": self.drift_ppm,
            "method": self.method, "drift_method": self.drift_method,
            "peak_correlation": self.peak_correlation,
            "second_peak_correlation": self.second_peak_correlation,
            "peak_ratio": self.peak_ratio, "ambiguous": self.ambiguous, "reason": self.reason,
            "drift_stderr_ppm": self.drift_stderr_ppm,
            "pull_offsets_s": [list(p) for p in self.pull_offsets_s],
            "candidates_s": [list(c) for c in self.candidates_s],
            "span_s": self.span_s, "rate_hz": self.rate_hz,
            "offset_ci95_s": None if self.offset_ci95_s is None else list(self.offset_ci95_s),
            "offset_ci95_half_s": self.offset_ci95_half_s,
            "pulls_not_aligned": self.pulls_not_aligned, "signal": self.signal,
            "refined_on": self.refined_on,
        }


def align_clocks(
    t_log_s: np.ndarray,
    s_log: np.ndarray,
    t_cell_s: np.ndarray,
    s_cell: np.ndarray,
    pulls_cell_s: Sequence[tuple[float, float]] = (),
    clock_offset_s: float | None = None,
    drift_ppm: float | None = None,
    rate_hz: float = DEFAULT_ALIGN_RATE_HZ,
    min_peak: float = 0.8,
    max_peak_ratio: float = 0.9,
    drift_min_span_s: float = 60.0,
    min_overlap_fraction: float = 0.5,
) -> Alignment:
    """Find the load cell's clock offset (and drift) to the log.

    Parameters
    ----------
    t_log_s : ndarray (n,) [s, log clock]
        Times of the log-side record, increasing.
    s_log : ndarray (n,) or (n, 3) [N]
        Log side: ``m d̂_f`` (the ``force`` estimate) along the tether, or its 3-D vector.
    t_cell_s : ndarray (m,) [s, load-cell clock]
        Times of the load-cell record, increasing.
    s_cell : ndarray (m,) or (m, 3) [N]
        Load-cell side through the same Q-filter: tension, or the 3-D force (NED).
    pulls_cell_s : sequence of (start_s, end_s) [s, load-cell clock], optional
        The pulls found in the load-cell record (:func:`hexaid.report.pulls.detect_pulls`):
        the windows of the per-pull offsets (default: the record in thirds).
    clock_offset_s : float, optional [s]
        Given offset (``--clock-offset``): no search.
    drift_ppm : float, optional [ppm]
        Given drift (``--drift-ppm``): only the offset is searched (or none with both).
    rate_hz : float [Hz]
        Coarse-search grid rate (at most the load cell's rate).
    min_peak : float [-]
        A best correlation below this is ambiguous (no common pull).
    max_peak_ratio : float [-]
        A second-best peak above this fraction of the best is ambiguous.
    drift_min_span_s : float [s]
        Shortest span of the pulls over which the drift is fitted.
    min_overlap_fraction : float [-]
        Least overlap of the records, as a fraction of the shorter one.

    Returns
    -------
    Alignment

    Raises
    ------
    InputError
        A record is too short or not increasing, or holds no finite samples.
    """
    t_log = np.asarray(t_log_s, float)
    t_cell = np.asarray(t_cell_s, float)
    x = np.asarray(s_log, float)
    y = np.asarray(s_cell, float)
    _check_records(t_log, x, t_cell, y, drift_ppm)
    if clock_offset_s is not None:
        return _given(t_log, x, t_cell, y, clock_offset_s, drift_ppm)

    # ---- coarse: masked NCC on a common grid
    fs, gl, gc, lags, r = _coarse_ncc(t_log, x, t_cell, y, rate_hz, min_overlap_fraction)

    def off_of(k):
        return gc[0] - gl[0] + np.asarray(k, float) / fs

    curve = (off_of(lags), r)
    if not np.any(np.isfinite(r)):
        return _ambiguous("the records do not vary (a flat load cell or estimate): no pull "
                          "to align on", fs, drift_ppm, curve=(off_of(lags), r))
    i = int(np.nanargmax(r))
    r_pk = float(r[i])
    second, cands = _peaks(r, i, off_of(lags))
    # ---- sub-sample: parabola, then continuous
    o_par = float(off_of(lags[i] + _parabola_frac(r, i)))
    obj = _Objective(t_log, x, t_cell, y)
    ratio = second / r_pk if np.isfinite(second) and r_pk > 0 else None
    why = _ambiguity(r_pk, second, ratio, cands, min_peak, max_peak_ratio)
    if why is not None:
        return _ambiguous(why, fs, drift_ppm, r_pk, second, ratio, cands, curve)
    return _fine(obj, (t_log, x, t_cell, y), pulls_cell_s, o_par, drift_ppm, min_peak,
                 drift_min_span_s, fs, second, ratio, cands, curve)


def _ambiguity(r_pk: float, second: float, ratio: float | None, cands: list, min_peak: float,
               max_peak_ratio: float) -> str | None:
    """Why the coarse peak ``r_pk`` does not fix the offset (too low, or a second peak
    ``second`` too close to it), or None when it does."""
    if r_pk < min_peak:
        return (f"the best correlation of the load cell with the force estimate is "
                f"{r_pk:.2f} (< {min_peak:g}): no common pull to align on")
    if ratio is not None and ratio > max_peak_ratio:
        return (f"two offsets fit almost equally well ({cands[0][0]:.3f} s: "
                f"r={r_pk:.3f}; second peak r={second:.3f}, ratio {ratio:.2f} > "
                f"{max_peak_ratio:g}): periodic or repeated pulls")
    return None


def _fine(obj: _Objective, records: tuple, pulls_cell_s, o_par: float, drift_ppm: float | None,
          min_peak: float, drift_min_span_s: float, fs: float, second: float,
          ratio: float | None, cands: list, curve: tuple) -> Alignment:
    """The alignment from the coarse offset ``o_par`` [s, at the log record's middle]: on
    the ``records`` ``(t_log, x, t_cell, y)`` or their time derivatives, per-pull offsets
    (drift 0 within a pull), the final offset and drift (fitted when the pulls span
    ``drift_min_span_s`` [s] and no drift is given) and the offset's 95 % interval; the
    other arguments are carried into the :class:`Alignment`."""
    t_log, x, t_cell, y = records
    d_fixed = 0.0 if drift_ppm is None else float(drift_ppm) * 1e-6
    # a mapped offset at log time 0: the coarse search measured it at the record's middle
    t_mid = 0.5 * (t_log[0] + t_log[-1])
    # ---- the records, or their time derivatives: whichever gives the offset more precisely
    obj_a, o_par, judge = _precise_records(obj, t_log, x, t_cell, y, o_par, d_fixed, t_mid, fs)
    o0 = o_par - d_fixed * t_mid
    windows = _pull_windows(pulls_cell_s, o_par, t_log)
    per = _pull_offsets(obj_a, windows, o0, d_fixed, min_peak, judge=judge)
    span = (per[-1][0] - per[0][0]) if len(per) >= 2 else 0.0
    fit_drift = drift_ppm is None and span >= drift_min_span_s
    o_fin, d_fin, r_fin, drift_method = _final_offset(obj_a, per, o0, d_fixed, drift_ppm,
                                                      fit_drift, fs, span, drift_min_span_s)
    if judge is not None:
        r_fin = obj.r(o_fin, d_fin)
    ci = _offset_interval(_offsets_at0(obj_a, windows, o_fin, d_fin, min_peak, judge=judge),
                          o_fin, with_drift=fit_drift, sigma_s=obj_a.shift_sigma(o_fin, d_fin))
    return Alignment(clock_offset_s=o_fin, drift_ppm=d_fin * 1e6, method="cross-correlation",
                     drift_method=drift_method, peak_correlation=r_fin,
                     second_peak_correlation=second if np.isfinite(second) else None,
                     peak_ratio=ratio, drift_stderr_ppm=_drift_stderr_ppm(per), pull_offsets_s=per,
                     candidates_s=cands, span_s=span, rate_hz=fs, curve_offsets_s=curve[0],
                     curve_r=curve[1], offset_ci95_s=ci, pulls_not_aligned=len(windows) - len(per),
                     refined_on="records" if judge is None else "time derivatives")


def _precise_records(obj: _Objective, t_log: np.ndarray, x: np.ndarray, t_cell: np.ndarray,
                     y: np.ndarray, o_par: float, d_fixed: float, t_mid: float, fs: float):
    """The objective to find the offset on: ``(objective, coarse offset [s], judge)``.

    A disturbance in one record only that varies slowly (gusts of wind in the implied
    tension: their drag is in the IMU's acceleration, not in the cell) moves the plain
    correlation's peak by up to about 0.1 s; the records' time derivatives (prewhitened:
    the slow part weighs little) do not have that error, but amplify fast noise (a record
    without the Q-filter).  Each gives its own standard error of the offset
    (:meth:`_Objective.shift_sigma`, from the residual's colour); the smaller wins.  With
    the derivatives, ``judge`` is the plain objective, whose correlation the acceptance
    thresholds and the reported peak use; None otherwise.
    """
    dx, dy = np.gradient(x, t_log, axis=0), np.gradient(y, t_cell, axis=0)
    obj_w = _Objective(t_log, dx, t_cell, dy)
    o_w = _prewhitened_peak(t_log, dx, t_cell, dy, o_par, fs)
    sig_plain = obj.shift_sigma(o_par - d_fixed * t_mid, d_fixed)
    sig_w = obj_w.shift_sigma(o_w - d_fixed * t_mid, d_fixed)
    if math.isfinite(sig_w) and not sig_w >= sig_plain:    # also when sig_plain is NaN
        return obj_w, o_w, obj
    return obj, o_par, None


def _prewhitened_peak(t_log: np.ndarray, dx: np.ndarray, t_cell: np.ndarray, dy: np.ndarray,
                      o_par: float, fs: float, half_width_s: float = PREWHITEN_SEARCH_S) -> float:
    """The offset [s, at the record's middle] within ``±half_width_s`` of the coarse peak
    ``o_par`` where the time derivatives ``dx`` (log, at ``t_log``) and ``dy`` (cell, at
    ``t_cell``) correlate best: their :func:`masked_ncc` on the coarse search's grids of
    rate ``fs`` [Hz], then a parabola through the best three lags (the continuous
    refinement of :func:`_fine` finishes it).  ``o_par`` when no lag of the window has a
    correlation."""
    gl = np.arange(t_log[0], t_log[-1], 1.0 / fs)
    gc = np.arange(t_cell[0], t_cell[-1], 1.0 / fs)
    lags, r, _ = masked_ncc(_resample(t_log, dx, gl), _resample(t_cell, dy, gc), min_overlap=16)
    off = gc[0] - gl[0] + lags / fs
    sel = np.flatnonzero(np.abs(off - o_par) <= half_width_s + 1e-9)
    r_sel = r[sel]
    if sel.size == 0 or not np.any(np.isfinite(r_sel)):
        return float(o_par)
    i = int(np.nanargmax(r_sel))
    frac = _parabola_frac(r_sel, i)
    return float(off[sel[i]] + frac / fs)


def _check_records(t_log: np.ndarray, x: np.ndarray, t_cell: np.ndarray, y: np.ndarray,
                   drift_ppm: float | None) -> None:
    """Raise InputError unless both records have at least 16 samples at strictly increasing
    times [s] and the given drift [ppm] is finite."""
    for name, t, v in (("log", t_log, x), ("load-cell", t_cell, y)):
        if t.ndim != 1 or t.size < 16 or v.shape[0] != t.size:
            raise InputError(f"the {name} record for clock alignment has {t.size} samples "
                             f"(shape {v.shape}); need at least 16 with matching times")
        if np.any(np.diff(t) <= 0):
            raise InputError(f"the {name} record's times are not strictly increasing")
    if drift_ppm is not None and not math.isfinite(drift_ppm):
        raise InputError(f"drift_ppm={drift_ppm} must be finite")


def _given(t_log: np.ndarray, x: np.ndarray, t_cell: np.ndarray, y: np.ndarray,
           clock_offset_s: float, drift_ppm: float | None) -> Alignment:
    """The alignment at a given offset [s] (and drift [ppm], else 0): no search, the
    correlation there."""
    if not math.isfinite(clock_offset_s):
        raise InputError(f"clock_offset_s={clock_offset_s} must be finite")
    obj = _Objective(t_log, x, t_cell, y)
    d = 0.0 if drift_ppm is None else float(drift_ppm)
    r = obj.r(float(clock_offset_s), d * 1e-6)
    return Alignment(clock_offset_s=float(clock_offset_s), drift_ppm=d, method="given",
                     drift_method="given" if drift_ppm is not None else "fixed at 0 (offset given)",
                     peak_correlation=r if r > -1 else None)


def _ambiguous(reason: str, fs: float, drift_ppm: float | None, r_pk: float | None = None,
               second: float | None = None, ratio: float | None = None,
               cands: list | None = None, curve=None) -> Alignment:
    return Alignment(clock_offset_s=None, drift_ppm=0.0 if drift_ppm is None else drift_ppm,
                     method="cross-correlation", drift_method="not found",
                     peak_correlation=r_pk,
                     second_peak_correlation=second if second is not None and np.isfinite(second)
                     else None, peak_ratio=ratio, ambiguous=True, reason=reason,
                     candidates_s=cands or [], rate_hz=fs,
                     curve_offsets_s=None if curve is None else curve[0],
                     curve_r=None if curve is None else curve[1])
