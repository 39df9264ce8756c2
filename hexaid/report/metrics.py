"""Agreement of an estimated disturbance with the load cell's: RMSE, correlation, lag ...

Every metric compares an estimate ``x`` (the ``dob`` or ``force`` d̂) with a reference ``y``
(Q·d of the load cell) on one uniform grid, over the samples where both are valid.  A
comparison is made of a scalar series (the component along the tether, or one NED axis) or
of a 3-D vector series (a 3-axis load cell): the vector forms pool the components.

=====================  =====================================================================
metric                 definition
=====================  =====================================================================
``rmse_mps2``          ``sqrt(mean |x - y|²)`` [m/s²]; ``rmse_n`` = mass × it [N]
``nrmse``              ``rmse / std(y)`` [-]: 0 is perfect, 1 is no better than y's mean
``correlation``        Pearson correlation of x and y (pooled over components) [-]
``bias_mps2``          ``mean(x - y)`` [m/s²] (signed; for a vector its norm); ``bias_n``
``gain``               least-squares slope of x on y (mean removed) [-]: 1 when x has y's
                       scale; a wrong mass in the vehicle file moves it by the mass ratio
``lag_s``              lag of x behind y at the cross-correlation peak, sub-sample [s]
``peak_error_mps2``    ``max |x - y|`` [m/s²]; ``peak_error_n``
``convergence_s``      per pull: time from its onset until ``|x - y|`` stays within the band
                       ``max(band_fraction · pull height, band_floor_mps2)`` for ``hold_s``
                       (or to the end of the pull); infinite (JSON null) when it never does;
                       the worst pull at top level, every pull in ``convergence_per_pull_s``
``rise_s``             per pull: time from its onset until x first reaches ``rise_fraction``
                       of the pull's level in the *raw* reference (d, not Q·d; the median
                       over the middle half of the pull): the estimate's response time,
                       set mostly by τ; worst pull, and ``rise_per_pull_s``
=====================  =====================================================================

Convergence is judged against Q·d, the quantity the estimate targets: it measures how soon
after a pull's onset the estimate agrees with what it should read.  The response time to
the raw pull is ``rise_s``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Sequence

import numpy as np

from hexaid.core.memo import kept
from hexaid.core.rotations import norm_last

__all__ = ["ConvergenceSettings", "Metrics", "compare", "lag_s", "AXIS_NAMES"]

AXIS_NAMES = ("north", "east", "down")


@dataclass(frozen=True)
class ConvergenceSettings:
    """How convergence after a pull onset is judged.

    Attributes
    ----------
    band_fraction : float [-]
        Band half-width as a fraction of the pull's height in the reference.
    band_floor_mps2 : float [m/s²]
        Smallest band half-width (the noise floor).
    hold_s : float [s]
        The error must stay within the band this long.
    rise_fraction : float [-]
        ``rise_s`` is the time to reach this fraction of the pull's level.
    """

    band_fraction: float = 0.15
    band_floor_mps2: float = 0.15
    hold_s: float = 1.0
    rise_fraction: float = 0.9


@dataclass(frozen=True)
class Metrics:
    """One comparison of an estimate with a reference (module docstring for definitions).

    Attributes
    ----------
    rmse_mps2, rmse_n, nrmse, correlation, bias_mps2, bias_n, gain, lag_s,
    peak_error_mps2, peak_error_n : float  [units in the names; NaN when undefined]
    convergence_s : float or None [s]
        Worst over the pulls (inf when a pull never converged; None without pulls).
    convergence_per_pull_s : list of float [s]
    rise_s : float or None [s]
        Worst over the pulls (inf: never reached; None without pulls or raw reference).
    rise_per_pull_s : list of float [s]
    reference_std_mps2 : float [m/s²]
        Spread of the reference (how much signal the comparison had).
    samples : int
    """

    rmse_mps2: float
    rmse_n: float
    nrmse: float
    correlation: float
    bias_mps2: float
    bias_n: float
    gain: float
    lag_s: float
    peak_error_mps2: float
    peak_error_n: float
    convergence_s: float | None
    convergence_per_pull_s: list[float] = field(default_factory=list)
    rise_s: float | None = None
    rise_per_pull_s: list[float] = field(default_factory=list)
    reference_std_mps2: float = float("nan")
    samples: int = 0

    def to_dict(self) -> dict:
        """JSON-ready dict (the keys are the attribute names)."""
        return asdict(self)


def lag_s(x: np.ndarray, y: np.ndarray, fs_hz: float, max_lag_s: float = 2.0,
          sides: dict | None = None) -> float:
    """Lag [s] of ``x`` behind ``y`` (positive: x later) at the cross-correlation peak.

    Parameters
    ----------
    x, y : ndarray (N,) or (N, c)
        Same uniform grid, no NaN; columns are pooled.
    fs_hz : float [Hz]
    max_lag_s : float [s]
        Largest lag searched, both signs.
    sides : dict, optional
        Kept parts of complete records for later calls (``ncc_near_lags``' ``sides``).
    """
    from hexaid.report.align import masked_ncc, ncc_near_lags

    x = np.asarray(x, float)
    y = np.asarray(y, float)
    n = x.shape[0]
    kmax = int(min(max_lag_s * fs_hz, n // 2))
    # the Pearson correlation over each lag's overlap: no triangular bias towards lag 0
    if x.shape == y.shape and np.all(np.isfinite(x)) and np.all(np.isfinite(y)):
        lags, r = ncc_near_lags(x, y, kmax, sides=sides)
    else:
        lags, r, _ = masked_ncc(x, y, min_overlap=max(n - kmax, 2))
    sel = np.abs(lags) <= kmax
    lags, vals = lags[sel], np.nan_to_num(r[sel], nan=-np.inf)
    i = int(np.argmax(vals))
    frac = 0.0
    if 0 < i < vals.size - 1 and np.isfinite(vals[i - 1]) and np.isfinite(vals[i + 1]):
        a, b, c = vals[i - 1], vals[i], vals[i + 1]
        den = a - 2 * b + c
        if den < 0:
            frac = 0.5 * (a - c) / den
    # x[i] pairs with y[i + k]: x lagging y by d matches at k = -d
    return float(-(lags[i] + frac) / fs_hz)


def _span(t: np.ndarray, lo: float, hi: float) -> slice:
    """The samples with ``lo <= t <= hi`` of the increasing ``t``."""
    return slice(int(np.searchsorted(t, lo, side="left")), int(np.searchsorted(t, hi, side="right")))


def _first_settled(inside: np.ndarray, need: int) -> int | None:
    """Start of the first run of ``need`` True values, else of a run of True that lasts to
    the end of ``inside``, else None."""
    d = np.diff(np.concatenate([[0], inside.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    if not starts.size:
        return None
    long_ = np.flatnonzero(ends - starts >= need)
    if long_.size:
        return int(starts[long_[0]])
    return int(starts[-1]) if ends[-1] == inside.size else None


def _convergence(t: np.ndarray, err: np.ndarray, ref: np.ndarray,
                 pulls: Sequence[tuple[float, float]], cs: ConvergenceSettings,
                 dt: float | None = None, sides: dict | None = None) -> list[float]:
    """Per pull (onset_s, end_s): time until ``err`` stays within the band for hold_s
    (``dt`` the median step of ``t`` [s] when known; ``ref``'s base level kept in
    ``sides``, :func:`~hexaid.report.align_search.kept_of`)."""
    from hexaid.report.align_search import kept_of

    out = []
    dt = float(np.median(np.diff(t))) if dt is None else dt
    base = kept_of(sides, ref, ("p10",), lambda: float(np.percentile(ref, 10)))
    need = max(int(round(cs.hold_s / dt)), 1)
    for onset, end in pulls:
        sel = _span(t, onset, end)
        if sel.stop - sel.start < 2:
            continue
        height = float(np.max(ref[sel]) - base)
        band = max(cs.band_fraction * abs(height), cs.band_floor_mps2)
        found = _first_settled(err[sel] <= band, need)
        out.append(float(t[sel.start + found] - onset) if found is not None else math.inf)
    return out


def _rise(t: np.ndarray, x: np.ndarray, raw: np.ndarray,
          pulls: Sequence[tuple[float, float]], fraction: float) -> list[float]:
    out = []
    for onset, end in pulls:
        mid = _span(t, onset + 0.25 * (end - onset), onset + 0.75 * (end - onset))
        sel = _span(t, onset, end)
        if mid.stop - mid.start < 2:
            continue
        pre = slice(int(np.searchsorted(t, onset - 1.0, side="left")),
                    int(np.searchsorted(t, onset, side="left")))          # onset-1 <= t < onset
        base = float(np.median(raw[pre])) if pre.stop > pre.start else 0.0
        level = float(np.median(raw[mid])) - base
        if level == 0:
            continue
        hit = np.flatnonzero((x[sel] - base) * np.sign(level) >= fraction * abs(level))
        out.append(float(t[sel.start + hit[0]] - onset) if hit.size else math.inf)
    return out


def _ok_span(ok: np.ndarray) -> slice | None:
    """The ``ok`` rows as a slice when they are one unbroken run, else None."""
    idx = np.flatnonzero(ok)
    if idx.size and idx[-1] - idx[0] + 1 == idx.size:
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return None


def _where_ok(ok: np.ndarray, *arrays: np.ndarray, span: slice | None = None) -> list[np.ndarray]:
    """The rows of each array where ``ok``: views when the ``ok`` rows are one unbroken run
    (a record NaN only before and after the span the load cell covers; ``span``, that run
    when known: :func:`_ok_span`), copies otherwise (the same values)."""
    span = _ok_span(ok) if span is None else span
    if span is not None:
        return [a[span] for a in arrays]
    return [a[ok] for a in arrays]


def _median_step(t: np.ndarray, steps: dict | None, key) -> float:
    """``median(diff(t))`` [s], kept in ``steps`` under ``key`` when ``steps`` is given (and
    ``key`` is not None)."""
    return kept(None if key is None else steps, key, lambda: float(np.median(np.diff(t))))


def compare(t_s: np.ndarray, est: np.ndarray, ref: np.ndarray, mass_kg: float,
            pulls_s: Sequence[tuple[float, float]] = (),
            convergence: ConvergenceSettings = ConvergenceSettings(),
            max_lag_s: float = 2.0, raw: np.ndarray | None = None,
            steps: dict | None = None, sides: dict | None = None) -> Metrics:
    """Compare ``est`` with ``ref`` over the samples where both are finite.

    Parameters
    ----------
    t_s : ndarray (N,) [s]
        Uniform grid.
    est, ref : ndarray (N,) or (N, 3) [m/s²]
        Estimate and reference (scalar along the tether / one axis, or vectors).
    mass_kg : float [kg]
        For the newton forms.
    pulls_s : sequence of (onset_s, end_s) [s, same clock as t_s]
        The pulls, for the convergence time.
    convergence : ConvergenceSettings
    max_lag_s : float [s]
    raw : ndarray (N,), optional [m/s²]
        The raw reference (d, before Q) along the same direction, for ``rise_s`` (scalar
        comparisons only).
    steps : dict, optional
        Shared by calls on the same ``t_s``: the median steps of ``t_s`` and of its spans
        are computed once (the same values; ``np.median`` of a long grid's steps costs
        about 8 ms).
    sides : dict, optional
        Shared by calls with the same ``est`` or ``ref`` (unchanged meanwhile): each
        record's part of the lag search (:func:`lag_s`) and the reference's base level are
        made once (the same values).

    Returns
    -------
    Metrics
    """
    t = np.asarray(t_s, float)
    x = np.asarray(est, float)
    y = np.asarray(ref, float)
    vec = x.ndim == 2
    x2 = x if vec else x[:, None]
    y2 = y if vec else y[:, None]
    ok = np.all(np.isfinite(x2), axis=1) & np.all(np.isfinite(y2), axis=1)
    nan = float("nan")
    if ok.sum() < 16:
        return Metrics(nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, None, [], None, [],
                       nan, int(ok.sum()))
    span = _ok_span(ok)
    xs, ys, ts = _where_ok(ok, x2, y2, t, span=span)
    e = xs - ys
    en = norm_last(e)
    rmse = float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))
    yc = ys - ys.mean(axis=0)
    xc = xs - xs.mean(axis=0)
    std_y = float(np.sqrt(np.mean(np.sum(yc ** 2, axis=1))))
    syy = float(np.sum(yc * yc))
    sxx = float(np.sum(xc * xc))
    sxy = float(np.sum(xc * yc))
    corr = sxy / math.sqrt(sxx * syy) if sxx > 0 and syy > 0 else nan
    gain = sxy / syy if syy > 0 else nan
    mean_e = e.mean(axis=0)
    bias = float(np.linalg.norm(mean_e)) if vec else float(mean_e[0])
    fs = 1.0 / _median_step(t, steps, (0, t.size))
    lag = lag_s(xs, ys, fs, max_lag_s, sides) if syy > 0 else nan
    ref_scalar = norm_last(ys) if vec else ys[:, 0]
    conv = _convergence(ts, en, ref_scalar, pulls_s, convergence,
                        _median_step(ts, steps, None if span is None else (span.start, span.stop)),
                        sides)
    rise: list[float] = []
    if raw is not None and not vec:
        (rw,) = _where_ok(ok, np.asarray(raw, float))
        rise = _rise(*_where_ok(np.isfinite(rw), ts, xs[:, 0], rw), pulls_s,
                     convergence.rise_fraction)
    return Metrics(
        rmse_mps2=rmse, rmse_n=rmse * mass_kg, nrmse=rmse / std_y if std_y > 0 else nan,
        correlation=corr, bias_mps2=bias, bias_n=bias * mass_kg, gain=gain, lag_s=lag,
        peak_error_mps2=float(en.max()), peak_error_n=float(en.max()) * mass_kg,
        convergence_s=max(conv) if conv else None, convergence_per_pull_s=conv,
        rise_s=max(rise) if rise else None, rise_per_pull_s=rise,
        reference_std_mps2=std_y, samples=int(ok.sum()))
