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
   and carries no offset rather than a guess.  A second peak within the ratio is first put
   to a fit test (:meth:`_Objective.separation`): when the fit at the best offset is better
   by :data:`SIDE_LOBE_Z` standard errors it is a side lobe of the same pull pattern (the
   vehicle's ringing on an elastic tether repeats each pull's shape about 1.1 s later), it
   is listed in ``side_lobes_s`` and the next peak is tried.
3. Sub-sample refinement: a parabola through the three samples at the peak, then a
   continuous maximisation of the correlation with the load-cell record interpolated by a
   cubic spline at ``offset + (1 + drift) t_log``.  This and the steps below run on the
   records or on the records whitened by the colour of their residual
   (:mod:`hexaid.report.align_whiten`: an autoregressive noise model, i.e. generalised least
   squares), whichever gives the narrower 95 % interval (5): the records and a one-lag model
   first, a model of :func:`~hexaid.report.align_whiten.ar_order` lags only when neither
   meets ``max_ci95_half_s``.  The records alone, with no whitened search, when their
   interval is within :data:`RECORDS_SUFFICE_FRACTION` of ``max_ci95_half_s`` and holds
   the scatter of :data:`RECORDS_SUFFICE_PULLS` pulls (:func:`_records_suffice`).  Gusts
   of wind put a slow drag into the implied tension that the load cell does not see: it
   moved the plain peak by -105 to +80 ms on simulated flights with 3 m/s wind and 1 m/s
   gusts, where the 16-lag model gives -4.4 to +0.6 ms.
   The acceptance thresholds and the reported peak correlation stay those of the plain
   correlation (at the offset found); the ratio is that of the curve searched.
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

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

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
    _refine_offset,
)
from hexaid.report.align_search import (
    _coarse_ncc,
    _competing_peak,
    _lobe_s,
    _parabola_frac,
    _peaks,
    masked_ncc,
    ncc_near_lags,
)
from hexaid.report.align_whiten import ar_order, whitened_search

__all__ = ["Alignment", "masked_ncc", "ncc_near_lags", "align_clocks", "implied_tension_n",
           "DEFAULT_ALIGN_RATE_HZ", "MIN_TETHER_ANGLE_SIN"]

#: grid rate of the coarse cross-correlation [Hz] (the load cell's own rate when slower)
DEFAULT_ALIGN_RATE_HZ = 100.0
#: a peak within ``max_peak_ratio`` of the best is a side lobe, not a competing offset, when
#: the fit at the best offset is better than at it by this many standard errors
#: (:meth:`_Objective.separation`): the vehicle's ringing on an elastic tether repeats the
#: pull's shape about 1.1 s later, and periodic pulls whose shapes differ in nothing but
#: noise give z near 0
SIDE_LOBE_Z = 5.0
#: the alignment on the records is kept without trying the whitened records
#: (:func:`_records_suffice`) when its 95 % interval is at most this fraction of the one the
#: report asks for (``max_ci95_half_s``; 0.5 ms of the default 10 ms: a whitened alignment
#: would then lie within 1 ms, half the 2 ms by which the implied tension lags the force
#: through the IMU's 4 ms integration, docs/method.md) ...
RECORDS_SUFFICE_FRACTION = 0.05
#: ... and holds the scatter of at least this many pulls' own offsets
RECORDS_SUFFICE_PULLS = 3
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
        Best correlation outside the main lobe (and outside the side lobes), on the curve
        searched.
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
        The search the offset was found on (the records' or the whitened records'): offset
        [s] and coverage-weighted correlation [-] at each lag.
    offset_ci95_s : (float, float) or None [s]
        95 % interval of ``clock_offset_s`` from the scatter of the per-pull offsets (None
        when fewer pulls than needed aligned on their own, or the offset was given).
    pulls_not_aligned : int
        Pulls whose own offset search failed (left out of the interval).
    signal : str
        The log-side record the alignment used.
    refined_on : str
        ``"records"`` or ``"whitened records"``: what the offset was found on, whichever
        gave the narrower interval (a slow disturbance in one record only, such as gusts of
        wind, biases the plain correlation; see :mod:`hexaid.report.align_whiten`).
    whitening_order : int
        Lags of the noise model the records were whitened by (0: the records themselves).
    side_lobes_s : list of (offset_s, r, z)
        Peaks within ``max_peak_ratio`` of the best that the fit test ruled out by ``z``
        standard errors (:meth:`_Objective.separation`): side lobes, not competing offsets.
    interval_pulls : int
        Pulls whose own offsets at the final drift gave the scatter part of
        :attr:`offset_ci95_s` (0 when no more pulls aligned than the parameters fitted, 1,
        or 2 with a drift: the interval is then the residual's alone).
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
    whitening_order: int = 0
    side_lobes_s: list[tuple[float, float, float]] = field(default_factory=list)
    interval_pulls: int = 0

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
            "refined_on": self.refined_on, "whitening_order": self.whitening_order,
            "side_lobes_s": [list(p) for p in self.side_lobes_s],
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
    max_ci95_half_s: float = 0.01,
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
    max_ci95_half_s : float [s]
        The half-width of the offset's 95 % interval the report asks for: a noise model of
        more lags is tried only when the simple ones give a wider interval.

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
    fs, grids, lags, r = _coarse_ncc(t_log, x, t_cell, y, rate_hz, min_overlap_fraction)
    gl, gc = grids[0], grids[2]

    def off_of(k):
        return gc[0] - gl[0] + np.asarray(k, float) / fs

    curve = (off_of(lags), r)
    if not np.any(np.isfinite(r)):
        return _ambiguous("the records do not vary (a flat load cell or estimate): no pull "
                          "to align on", fs, drift_ppm, curve=(off_of(lags), r))
    i = int(np.nanargmax(r))
    r_pk = float(r[i])
    if r_pk < min_peak:
        second, cands = _peaks(r, i, off_of(lags))
        ratio = second / r_pk if np.isfinite(second) and r_pk > 0 else None
        return _ambiguous(_ambiguity(r_pk, second, ratio, cands, min_peak, max_peak_ratio),
                          fs, drift_ppm, r_pk, second, ratio, cands, curve)
    # ---- the records and the whitened records: whichever gives the narrower interval
    o_par = float(off_of(lags[i] + _parabola_frac(r, i)))
    obj = _Objective(t_log, x, t_cell, y)
    plain = _Search(obj, None, off_of(lags), r, i, o_par, 0)
    rules = _Rules(pulls_cell_s, drift_ppm, min_peak, max_peak_ratio, drift_min_span_s, fs,
                   t_log, (t_log, x, t_cell, y), min_overlap_fraction, grids)
    # the simplest noise model first: the records, and one lag (about the time derivatives)
    on_records = _aligned(plain, plain, rules)
    if _records_suffice(on_records, max_ci95_half_s):
        return on_records
    results = [on_records] + [_aligned(s, plain, rules) for s in _whitened(obj, rules, o_par, 1)]
    best = _narrowest(results)
    half = best.offset_ci95_half_s
    if best.ambiguous or half is None or not half <= max_ci95_half_s:
        # a slow disturbance in one record (wind): the noise model of ar_order lags
        order = ar_order(fs)
        if order > 1:
            results += [_aligned(s, plain, rules) for s in _whitened(obj, rules, o_par, order)]
            best = _narrowest(results)
    return best


@dataclass(frozen=True)
class _Search:
    """One correlation search: the objective the offset is refined on, the plain
    objective that judges it (None when that is the objective), the curve (offsets [s],
    coverage-weighted r), its best lag, offset [s] and the whitening filter's order (0:
    the records themselves)."""

    objective: _Objective
    judge: _Objective | None
    offsets_s: np.ndarray
    r: np.ndarray
    i: int
    offset_s: float
    order: int


@dataclass(frozen=True)
class _Rules:
    """What :func:`_aligned` takes from :func:`align_clocks`' arguments (same names), its
    grid (rate ``fs`` [Hz], log times ``t_log`` [s]), the records ``(t_log, x, t_cell,
    y)`` and the records on the coarse search's grids (``grids``:
    :func:`~hexaid.report.align_search._on_grids`)."""

    pulls_cell_s: Sequence[tuple[float, float]]
    drift_ppm: float | None
    min_peak: float
    max_peak_ratio: float
    drift_min_span_s: float
    fs: float
    t_log: np.ndarray
    records: tuple
    min_overlap_fraction: float
    grids: tuple | None = None


def _whitened(obj: _Objective, rules: _Rules, o_par: float, order: int) -> list[_Search]:
    """The search on the records whitened by a noise model of ``order`` lags
    (:func:`~hexaid.report.align_whiten.whitened_search` from the plain peak ``o_par`` [s]),
    judged by the plain objective ``obj``; empty when the whitened records do not
    correlate."""
    t_log, x, t_cell, y = rules.records
    w = whitened_search(t_log, x, t_cell, y, rules.fs, o_par, rules.min_overlap_fraction,
                        order=order, grids=rules.grids)
    if w is None:
        return []
    return [_Search(_Objective(w.t_log_s, w.x, w.t_cell_s, w.y), obj, w.offsets_s, w.r, w.i,
                    w.offset_s, order)]


def _records_suffice(al: Alignment, max_ci95_half_s: float) -> bool:
    """Whether the alignment on the records themselves ``al`` is kept without the whitened
    searches: unambiguous, its interval no wider than :data:`RECORDS_SUFFICE_FRACTION` of
    ``max_ci95_half_s`` [s], and that interval holding the scatter of at least
    :data:`RECORDS_SUFFICE_PULLS` pulls' own offsets (``interval_pulls``).

    A slow disturbance in one record (gusts) biases each pull's offset by its own amount, so
    it widens that scatter; an interval this narrow leaves a whitened alignment, chosen only
    when its interval is narrower still, at most the sum of the two half-widths (under
    ``2 RECORDS_SUFFICE_FRACTION max_ci95_half_s``) from this offset, if both hold the
    truth.  The whitened searches are about 60 % of the alignment's CPU on an hour's flight."""
    half = al.offset_ci95_half_s
    return (not al.ambiguous and half is not None
            and half <= RECORDS_SUFFICE_FRACTION * max_ci95_half_s
            and al.interval_pulls >= RECORDS_SUFFICE_PULLS)


def _narrowest(results: list[Alignment]) -> Alignment:
    """The unambiguous alignment with the narrowest 95 % interval (the first of equals:
    the records before the whitened records); the first (the records') when all are
    ambiguous."""
    found = [a for a in results if not a.ambiguous]
    if not found:
        return results[0]
    return min(found, key=lambda a: (a.offset_ci95_half_s is None,
                                     a.offset_ci95_half_s or 0.0))


def _aligned(s: _Search, plain: _Search, rules: _Rules, again: bool = True,
             d_window: float = 0.0) -> Alignment:
    """The alignment on the search ``s``: its ambiguity (the plain correlation at its peak
    against ``min_peak``; its curve's second peak, side lobes passed over, against
    ``max_peak_ratio``), else :func:`_fine`.

    A whitened search's noise model comes from the residual at drift 0: with a drift found
    (or given) the residual held the misregistration it causes (16 ms at the ends of an
    80 s flight at 400 ppm), so the search is made ``again`` from the residual at the
    found offset and drift, and aligned once more."""
    d_fixed = 0.0 if rules.drift_ppm is None else float(rules.drift_ppm) * 1e-6
    t_mid = 0.5 * (rules.t_log[0] + rules.t_log[-1])
    r_best = float(s.r[s.i])
    best_fit: list[float] = []      # the best offset at its own best fit, refined once

    def side_lobe(o2: float, r2: float) -> float | None:
        """z of the fit test when the peak at ``o2`` is within ``max_peak_ratio`` and the
        fit rules it out; None when it competes (or is low enough not to matter)."""
        if not r2 > rules.max_peak_ratio * r_best:
            return None
        # each offset at its own best fit (the coarse lags are 1/fs apart)
        if not best_fit:
            best_fit.append(_refine_offset(s.objective, s.offset_s - d_fixed * t_mid, d_fixed,
                                           1.5 / rules.fs, correlate=False)[0])
        o2 = _refine_offset(s.objective, o2 - d_fixed * t_mid, d_fixed, 1.5 / rules.fs,
                            correlate=False)[0]
        z = s.objective.separation(best_fit[0], o2, d_fixed)
        return z if z >= SIDE_LOBE_Z else None

    main = None if s.judge is None else _lobe_s(plain.r, plain.offsets_s, s.offset_s)
    second, side = _competing_peak(s.r, s.i, s.offsets_s, side_lobe, main)
    cands = _peaks(s.r, s.i, s.offsets_s)[1]
    ratio = second / r_best if np.isfinite(second) and r_best > 0 else None
    # the plain correlation at the searched peak: the acceptance threshold's measure
    r_pk = r_best if s.judge is None else float(
        np.interp(s.offset_s, plain.offsets_s, np.nan_to_num(plain.r, nan=-1.0)))
    why = _ambiguity(r_pk, second, ratio, cands, rules.min_peak, rules.max_peak_ratio, r_best)
    curve = (s.offsets_s, s.r)
    if why is not None:
        return _ambiguous(why, rules.fs, rules.drift_ppm, r_pk, second, ratio, cands, curve, side)
    # the search made again needs only this one's offset and drift: the interval (each
    # pull's offset at the final drift and the residual's standard error, about a third
    # of the cost) is made only for the alignment returned
    al, with_interval = _fine(s, rules, second, ratio, cands, side, d_window)
    if not (again and s.order and al.drift_ppm):
        return with_interval()
    t_log, x, t_cell, y = rules.records
    d = al.drift_ppm * 1e-6
    w = whitened_search(t_log, x, t_cell, y, rules.fs, al.clock_offset_s + d * t_mid,
                        rules.min_overlap_fraction, order=s.order, drift=d, grids=rules.grids)
    if w is None:
        return with_interval()
    return _aligned(_Search(_Objective(w.t_log_s, w.x, w.t_cell_s, w.y), s.judge, w.offsets_s,
                            w.r, w.i, w.offset_s, s.order), plain, rules, again=False, d_window=d)


def _ambiguity(r_pk: float, second: float, ratio: float | None, cands: list, min_peak: float,
               max_peak_ratio: float, r_best: float | None = None) -> str | None:
    """Why the peak does not fix the offset, or None when it does: its plain correlation
    ``r_pk`` is too low, or the second peak ``second`` of the searched curve is too close
    to that curve's best ``r_best`` (default ``r_pk``)."""
    if r_pk < min_peak:
        return (f"the best correlation of the load cell with the force estimate is "
                f"{r_pk:.2f} (< {min_peak:g}): no common pull to align on")
    if ratio is not None and ratio > max_peak_ratio:
        return (f"two offsets fit almost equally well ({cands[0][0]:.3f} s: "
                f"r={r_pk if r_best is None else r_best:.3f}; second peak r={second:.3f}, "
                f"ratio {ratio:.2f} > {max_peak_ratio:g}): periodic or repeated pulls")
    return None


def _fine(s: _Search, rules: _Rules, second: float, ratio: float | None, cands: list,
          side: list, d_window: float = 0.0) -> tuple[Alignment, Callable[[], Alignment]]:
    """The alignment from the search ``s`` (its offset [s] at drift 0, its objective and
    judge): per-pull offsets (drift 0 within a pull), the final offset and drift (fitted
    when the pulls span ``drift_min_span_s`` [s] and no drift is given) and the offset's
    95 % interval.  The judge's correlation, when there is one, is the one the thresholds
    and the report use.  The other arguments are carried into the :class:`Alignment`.

    Returns the alignment without its interval (``offset_ci95_s`` None) and, with a judge,
    without its correlation (``peak_correlation`` NaN: a search made again needs neither,
    and the judge's correlation is one over the whole record), and a function (no
    arguments) that returns it with both."""
    t_log, fs, drift_ppm = rules.t_log, rules.fs, rules.drift_ppm
    obj_a, judge, min_peak = s.objective, s.judge, rules.min_peak
    d_fixed = 0.0 if drift_ppm is None else float(drift_ppm) * 1e-6
    # a mapped offset at log time 0: the search measured it at the record's middle
    t_mid = 0.5 * (t_log[0] + t_log[-1])
    o0 = s.offset_s - d_fixed * t_mid
    windows = _pull_windows(rules.pulls_cell_s, s.offset_s, t_log)
    per = _pull_offsets(obj_a, windows, o0, d_fixed, min_peak, judge=judge, d_window=d_window)
    span = (per[-1][0] - per[0][0]) if len(per) >= 2 else 0.0
    fit_drift = drift_ppm is None and span >= rules.drift_min_span_s
    o_fin, d_fin, r_fin, drift_method = _final_offset(obj_a, per, o0, d_fixed, drift_ppm,
                                                      fit_drift, fs, span, rules.drift_min_span_s,
                                                      correlate=judge is None)
    al = Alignment(clock_offset_s=o_fin, drift_ppm=d_fin * 1e6, method="cross-correlation",
                   drift_method=drift_method, peak_correlation=r_fin,
                   second_peak_correlation=second if np.isfinite(second) else None,
                   peak_ratio=ratio, drift_stderr_ppm=_drift_stderr_ppm(per), pull_offsets_s=per,
                   candidates_s=cands, span_s=span, rate_hz=fs, curve_offsets_s=s.offsets_s,
                   curve_r=s.r, pulls_not_aligned=len(windows) - len(per),
                   refined_on="records" if judge is None else "whitened records",
                   whitening_order=s.order, side_lobes_s=side)

    def with_interval() -> Alignment:
        at0 = _offsets_at0(obj_a, windows, o_fin, d_fin, min_peak, judge=judge)
        ci = _offset_interval(at0, o_fin, with_drift=fit_drift,
                              sigma_s=obj_a.shift_sigma(o_fin, d_fin))
        r = r_fin if judge is None else judge.r(o_fin, d_fin)
        n = len(at0) if len(at0) > (2 if fit_drift else 1) else 0
        return dataclasses.replace(al, offset_ci95_s=ci, peak_correlation=r, interval_pulls=n)

    return al, with_interval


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
               cands: list | None = None, curve=None, side: list | None = None) -> Alignment:
    return Alignment(clock_offset_s=None, drift_ppm=0.0 if drift_ppm is None else drift_ppm,
                     method="cross-correlation", drift_method="not found",
                     peak_correlation=r_pk,
                     second_peak_correlation=second if second is not None and np.isfinite(second)
                     else None, peak_ratio=ratio, ambiguous=True, reason=reason,
                     candidates_s=cands or [], rate_hz=fs,
                     curve_offsets_s=None if curve is None else curve[0],
                     curve_r=None if curve is None else curve[1], side_lobes_s=side or [])
