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
   cubic spline at ``offset + (1 + drift) t_log``.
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
from scipy import fft as sfft
from scipy import signal as _signal
from scipy.interpolate import CubicSpline
from scipy.optimize import minimize, minimize_scalar

from hexaid.errors import InputError

__all__ = ["Alignment", "masked_ncc", "align_clocks", "implied_tension_n", "DEFAULT_ALIGN_RATE_HZ",
           "MIN_TETHER_ANGLE_SIN"]

#: grid rate of the coarse cross-correlation [Hz] (the load cell's own rate when slower)
DEFAULT_ALIGN_RATE_HZ = 100.0
#: least sine of the angle between the tether and the thrust axis for :func:`implied_tension_n`
MIN_TETHER_ANGLE_SIN = 0.3
#: half-width of each pull's own offset search [s]
_PULL_SEARCH_S = 0.05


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
        }


# --------------------------------------------------------------------------- coarse search
def _xcorr_full(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """``c[p] = Σ_i a[i] b[i + p - (len(a) - 1)]`` for every overlap (FFT)."""
    return _signal.fftconvolve(b, a[::-1], mode="full")


def _as_columns(a: np.ndarray) -> np.ndarray:
    """A record as float columns: (n,) -> (n, 1)."""
    a = np.asarray(a, float)
    return a[:, None] if a.ndim == 1 else a


def masked_ncc(x: np.ndarray, y: np.ndarray, min_overlap: int = 2
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pearson correlation of ``x[i]`` with ``y[i + k]`` over their overlap, for every lag k.

    Parameters
    ----------
    x : ndarray (n,) or (n, c)
        First record (the log side); NaN marks missing samples.  Columns are pooled (the
        correlation of the stacked vectors).
    y : ndarray (m,) or (m, c)
        Second record on the same grid step (the load-cell side), NaN = missing.
    min_overlap : int
        Lags with fewer valid overlapping samples get NaN.

    Returns
    -------
    lags : ndarray (n + m - 1,) of int
        ``k`` from ``-(n - 1)`` to ``m - 1``: ``y`` index minus ``x`` index.
    r : ndarray [-]
        The correlation at each lag (NaN where undefined).
    coverage : ndarray [-]
        ``sqrt`` of the share of ``x``'s variance (about its mean over the whole record)
        that lies in the overlap: 1 when ``y`` covers all of ``x``'s variation.  ``r ·
        coverage`` is the correlation with the part of ``x`` outside the overlap counted as
        unexplained, so a lag that leaves pulls of the log out scores lower.
    """
    x, y = _as_columns(x), _as_columns(y)
    if x.shape[1] != y.shape[1]:
        raise InputError(f"records have {x.shape[1]} and {y.shape[1]} columns")
    mx = np.all(np.isfinite(x), axis=1).astype(float)
    my = np.all(np.isfinite(y), axis=1).astype(float)
    # centre for numerical stability (the statistic does not depend on it)
    x = np.where(mx[:, None] > 0, x - np.nanmean(x[mx > 0], axis=0), 0.0)
    y = np.where(my[:, None] > 0, y - np.nanmean(y[my > 0], axis=0), 0.0)
    cnt = np.rint(_xcorr_full(my, mx))
    sxy = sum(_xcorr_full(y[:, c], x[:, c]) for c in range(x.shape[1]))
    sx = [_xcorr_full(my, x[:, c]) for c in range(x.shape[1])]
    sy = [_xcorr_full(y[:, c], mx) for c in range(x.shape[1])]
    sxx = sum(_xcorr_full(my, x[:, c] ** 2) for c in range(x.shape[1]))
    syy = sum(_xcorr_full(y[:, c] ** 2, mx) for c in range(x.shape[1]))
    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.maximum(cnt, 1.0)
        cov = sxy - sum(a * b for a, b in zip(sx, sy)) / n
        vx = sxx - sum(a * a for a in sx) / n
        vy = syy - sum(b * b for b in sy) / n
        r = cov / np.sqrt(vx * vy)
    tol = 1e-9 * max(float(np.max(sxx, initial=0.0)), float(np.max(syy, initial=0.0)), 1e-300)
    bad = (cnt < min_overlap) | (vx <= tol) | (vy <= tol)
    r[bad] = np.nan
    vx_total = float(np.sum((x[mx > 0] - x[mx > 0].mean(axis=0)) ** 2))
    cover = np.sqrt(np.clip(vx / vx_total, 0.0, 1.0)) if vx_total > 0 else np.zeros_like(vx)
    cover[bad] = np.nan
    lags = np.arange(-(x.shape[0] - 1), y.shape[0])
    return lags, np.clip(r, -1.0, 1.0), cover


def ncc_near_lags(x: np.ndarray, y: np.ndarray, max_lag: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`masked_ncc` of two complete records of equal length at lags ``|k| <= max_lag``.

    With no missing sample the overlap of lag ``k`` is ``n - |k|`` samples, so its sums of
    ``x``, ``x²``, ``y``, ``y²`` are differences of prefix sums and only ``Σ x[i] y[i+k]``
    needs a transform (one correlation per column, of length ``n + max_lag`` instead of
    the ``2 n`` of every lag).

    Parameters
    ----------
    x, y : ndarray (n,) or (n, c)
        The records, finite, same grid; columns are pooled.
    max_lag : int [samples]

    Returns
    -------
    lags : ndarray (2 max_lag + 1,) of int
        ``-max_lag .. max_lag`` (``y`` index minus ``x`` index).
    r : ndarray
        The correlation at each lag (NaN where a record does not vary over the overlap).
    """
    x, y = _as_columns(x), _as_columns(y)
    if x.shape != y.shape:
        raise InputError(f"records of shapes {x.shape} and {y.shape}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise InputError("ncc_near_lags needs complete records (use masked_ncc)")
    n = x.shape[0]
    K = int(min(max_lag, n - 1))
    # columns as contiguous rows (sums and transforms along a strided axis are slower)
    xr = np.ascontiguousarray(x.T)
    yr = np.ascontiguousarray(y.T)
    xr -= xr.mean(axis=1, keepdims=True)
    yr -= yr.mean(axis=1, keepdims=True)
    xx, yy = xr * xr, yr * yr
    k = np.arange(-K, K + 1)
    # x over [max(0,-k), min(n, n-k)), y over [max(0,k), min(n, n+k)): every bound is
    # within K of an end, so the prefix sums are needed there only
    xa, xb = np.maximum(0, -k), np.minimum(n, n - k)
    ya, yb = np.maximum(0, k), np.minimum(n, n + k)
    sx = _prefix(xr, K, xb) - _prefix(xr, K, xa)                 # (c, 2K+1)
    sy = _prefix(yr, K, yb) - _prefix(yr, K, ya)
    sxx = (_prefix(xx, K, xb) - _prefix(xx, K, xa)).sum(axis=0)
    syy = (_prefix(yy, K, yb) - _prefix(yy, K, ya)).sum(axis=0)
    L = sfft.next_fast_len(n + K, real=True)
    X = sfft.rfft(xr, L, axis=-1, workers=-1)
    Y = sfft.rfft(yr, L, axis=-1, workers=-1)
    c = sfft.irfft(np.conj(X) * Y, L, axis=-1, workers=-1).sum(axis=0)
    sxy = c[k % L]                                   # Σ x[i] y[i+k]
    cnt = (n - np.abs(k)).astype(float)
    Pxx_total, Pyy_total = float(np.sum(xx)), float(np.sum(yy))
    with np.errstate(invalid="ignore", divide="ignore"):
        cov = sxy - np.sum(sx * sy, axis=0) / cnt
        vx = sxx - np.sum(sx * sx, axis=0) / cnt
        vy = syy - np.sum(sy * sy, axis=0) / cnt
        r = cov / np.sqrt(vx * vy)
    tol = 1e-9 * max(Pxx_total, Pyy_total, 1e-300)
    r[(vx <= tol) | (vy <= tol)] = np.nan
    return k, np.clip(r, -1.0, 1.0)


def _prefix(a: np.ndarray, K: int, j: np.ndarray) -> np.ndarray:
    """``Σ_{i<j} a[:, i]`` (each row) at indices ``j`` within ``K`` of either end, (rows, len(j))."""
    n = a.shape[1]
    zero = np.zeros((a.shape[0], 1))
    head = np.hstack([zero, np.cumsum(a[:, :K], axis=1)])              # j = 0 .. K
    tail = np.hstack([zero, np.cumsum(a[:, ::-1][:, :K], axis=1)])     # sums of the last m
    total = a.sum(axis=1, keepdims=True)
    return np.where(j <= K, head[:, np.minimum(j, K)], total - tail[:, np.clip(n - j, 0, K)])


def _main_lobe(r: np.ndarray, i: int) -> tuple[int, int]:
    """Indices [lo, hi] of the main lobe around the peak ``i``: until r rises again."""
    rr = np.where(np.isfinite(r), r, -np.inf)
    lo = i
    while lo > 0 and rr[lo - 1] <= rr[lo] + 1e-9:
        lo -= 1
    hi = i
    while hi < rr.size - 1 and rr[hi + 1] <= rr[hi] + 1e-9:
        hi += 1
    return lo, hi


def _resample(t: np.ndarray, x: np.ndarray, grid: np.ndarray) -> np.ndarray:
    x2 = x if x.ndim == 2 else x[:, None]
    out = np.column_stack([np.interp(grid, t, x2[:, c], left=np.nan, right=np.nan)
                           for c in range(x2.shape[1])])
    return out


# --------------------------------------------------------------------------- refinement
class _Objective:
    """Correlation of the log record with the spline of the cell record at mapped times."""

    def __init__(self, t_log: np.ndarray, s_log: np.ndarray, t_cell: np.ndarray,
                 s_cell: np.ndarray):
        self.t = t_log
        x = s_log if s_log.ndim == 2 else s_log[:, None]
        self.x = x - x.mean(axis=0)           # r does not depend on it; the sums below do
        zero = np.zeros((1, self.x.shape[1]))
        self.px = np.vstack([zero, np.cumsum(self.x, axis=0)])              # Σ x before i
        self.pxx = np.concatenate([[0.0], np.cumsum(np.sum(self.x ** 2, axis=1))])
        self.cell_lo, self.cell_hi = float(t_cell[0]), float(t_cell[-1])
        self.spline = CubicSpline(t_cell, s_cell if s_cell.ndim == 2 else s_cell[:, None],
                                  axis=0, extrapolate=False)

    def r(self, offset_s: float, drift: float, window: tuple[float, float] | None = None
          ) -> float:
        """Pearson correlation over the log samples (in ``window`` [s, log clock]) whose
        mapped times ``offset + (1 + drift) t`` fall within the cell record."""
        i0, i1 = 0, self.t.size
        if window is not None:
            i0 = int(np.searchsorted(self.t, window[0], side="left"))
            i1 = int(np.searchsorted(self.t, window[1], side="right"))
        tc = offset_s + (1.0 + drift) * self.t[i0:i1]          # increasing
        j0 = int(np.searchsorted(tc, self.cell_lo, side="left"))
        j1 = int(np.searchsorted(tc, self.cell_hi, side="right"))
        a0, a1 = i0 + j0, i0 + j1
        cnt = a1 - a0
        if cnt < 16:
            return -1.0
        b = self.spline(tc[j0:j1])
        b = b - b.mean(axis=0)
        sx = self.px[a1] - self.px[a0]
        saa = float(self.pxx[a1] - self.pxx[a0] - np.sum(sx * sx) / cnt)
        sab = float(np.sum(self.x[a0:a1] * b))                # Σ (x - x̄) b with Σ b = 0
        den = math.sqrt(max(saa, 0.0) * float(np.sum(b * b)))
        return sab / den if den > 0 else -1.0


    def shift_sigma(self, offset_s: float, drift: float, max_lag_s: float = 1.0) -> float:
        """Standard error [s] of the offset from the residual of the two records.

        Linearised, the least-squares shift of the cell record ``y`` onto the log record is
        ``Σ ẏ e / Σ ẏ²`` (``e`` = residual of ``y`` against ``α + β x``), so its variance is
        ``Σ_k γ_e(k) R_ẏ(k) / (Σ ẏ²)²`` with the residual's autocovariance ``γ_e`` and the
        derivative's autocorrelation sum ``R_ẏ`` over lags up to ``max_lag_s`` (Bartlett
        weights): the residual is coloured (both records went through Q).  NaN when the
        records barely overlap.
        """
        tc = offset_s + (1.0 + drift) * self.t
        j0 = int(np.searchsorted(tc, self.cell_lo, side="left"))
        j1 = int(np.searchsorted(tc, self.cell_hi, side="right"))
        if j1 - j0 < 64:
            return float("nan")
        x = self.x[j0:j1]
        y = self.spline(tc[j0:j1])
        dy = self.spline(tc[j0:j1], 1) * (1.0 + drift)
        X = np.column_stack([np.ones(x.shape[0]), x.reshape(x.shape[0], -1)])
        e = np.empty_like(y)
        for c in range(y.shape[1]):
            coef, *_ = np.linalg.lstsq(X, y[:, c], rcond=None)
            e[:, c] = y[:, c] - X @ coef
        dt = float(np.median(np.diff(self.t)))
        L = int(min(max_lag_s / dt, (j1 - j0) // 4))
        n = e.shape[0]
        nfft = sfft.next_fast_len(n + L + 1, real=True)
        E = sfft.rfft(e, nfft, axis=0)
        D = sfft.rfft(dy, nfft, axis=0)
        ge = sfft.irfft(np.abs(E) ** 2, nfft, axis=0)[:L + 1].sum(axis=1) / n
        rd = sfft.irfft(np.abs(D) ** 2, nfft, axis=0)[:L + 1].sum(axis=1)
        w = 1.0 - np.arange(L + 1) / (L + 1)
        var = float(ge[0] * rd[0] + 2.0 * np.sum(w[1:] * ge[1:] * rd[1:]))
        s2 = float(np.sum(dy * dy))
        return math.sqrt(max(var, 0.0)) / s2 if s2 > 0 else float("nan")


def _refine_offset(obj: _Objective, o0: float, drift: float, half_width_s: float,
                   window: tuple[float, float] | None = None) -> tuple[float, float]:
    res = minimize_scalar(lambda o: -obj.r(o, drift, window), method="bounded",
                          bounds=(o0 - half_width_s, o0 + half_width_s),
                          options={"xatol": 1e-6})
    return float(res.x), float(-res.fun)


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
    for name, t, v in (("log", t_log, x), ("load-cell", t_cell, y)):
        if t.ndim != 1 or t.size < 16 or v.shape[0] != t.size:
            raise InputError(f"the {name} record for clock alignment has {t.size} samples "
                             f"(shape {v.shape}); need at least 16 with matching times")
        if np.any(np.diff(t) <= 0):
            raise InputError(f"the {name} record's times are not strictly increasing")
    if drift_ppm is not None and not math.isfinite(drift_ppm):
        raise InputError(f"drift_ppm={drift_ppm} must be finite")
    if clock_offset_s is not None:
        if not math.isfinite(clock_offset_s):
            raise InputError(f"clock_offset_s={clock_offset_s} must be finite")
        obj = _Objective(t_log, x, t_cell, y)
        d = 0.0 if drift_ppm is None else float(drift_ppm)
        r = obj.r(float(clock_offset_s), d * 1e-6)
        return Alignment(clock_offset_s=float(clock_offset_s), drift_ppm=d, method="given",
                         drift_method="given" if drift_ppm is not None else "fixed at 0 (offset given)",
                         peak_correlation=r if r > -1 else None)

    # ---- coarse: masked NCC on a common grid
    fs = float(min(rate_hz, 1.0 / np.median(np.diff(t_cell))))
    gl = np.arange(t_log[0], t_log[-1], 1.0 / fs)
    gc = np.arange(t_cell[0], t_cell[-1], 1.0 / fs)
    xs, ys = _resample(t_log, x, gl), _resample(t_cell, y, gc)
    min_ov = int(min_overlap_fraction * min(gl.size, gc.size))
    lags, r_ov, cover = masked_ncc(xs, ys, min_overlap=max(min_ov, 16))
    r = r_ov * cover

    def off_of(k):
        return gc[0] - gl[0] + np.asarray(k, float) / fs

    curve = (off_of(lags), r)
    if not np.any(np.isfinite(r)):
        return _ambiguous("the records do not vary (a flat load cell or estimate): no pull "
                          "to align on", fs, drift_ppm, curve=(off_of(lags), r))
    i = int(np.nanargmax(r))
    r_pk = float(r[i])

    lo, hi = _main_lobe(r, i)
    outside = np.concatenate([r[:lo], r[hi + 1:]])
    second = float(np.nanmax(outside)) if np.any(np.isfinite(outside)) else float("nan")
    peaks, _ = _signal.find_peaks(np.nan_to_num(r, nan=-1.0))
    best = sorted(peaks, key=lambda p: -r[p])[:5]
    cands = [(float(off_of(lags[p])), float(r[p])) for p in best]
    # ---- sub-sample: parabola, then continuous
    frac = 0.0
    if 0 < i < r.size - 1 and np.isfinite(r[i - 1]) and np.isfinite(r[i + 1]):
        den = r[i - 1] - 2 * r[i] + r[i + 1]
        if den < 0:
            frac = float(np.clip(0.5 * (r[i - 1] - r[i + 1]) / den, -0.5, 0.5))
    o_par = float(off_of(lags[i] + frac))
    obj = _Objective(t_log, x, t_cell, y)
    ratio = second / r_pk if np.isfinite(second) and r_pk > 0 else None
    if r_pk < min_peak:
        return _ambiguous(f"the best correlation of the load cell with the force estimate is "
                          f"{r_pk:.2f} (< {min_peak:g}): no common pull to align on", fs,
                          drift_ppm, r_pk, second, ratio, cands, curve)
    if ratio is not None and ratio > max_peak_ratio:
        return _ambiguous(f"two offsets fit almost equally well ({cands[0][0]:.3f} s: "
                          f"r={r_pk:.3f}; second peak r={second:.3f}, ratio {ratio:.2f} > "
                          f"{max_peak_ratio:g}): periodic or repeated pulls", fs, drift_ppm,
                          r_pk, second, ratio, cands, curve)
    d_fixed = 0.0 if drift_ppm is None else float(drift_ppm) * 1e-6
    # a mapped offset at log time 0: the coarse search measured it at the record's middle
    t_mid = 0.5 * (t_log[0] + t_log[-1])
    o0 = o_par - d_fixed * t_mid
    # ---- per-pull offsets (drift 0 within a pull)
    windows = [(a - o_par, b - o_par) for a, b in pulls_cell_s]
    windows = [(max(a, t_log[0]), min(b, t_log[-1])) for a, b in windows if b - a > 1.0]
    if not windows:
        edges = np.linspace(t_log[0], t_log[-1], 4)
        windows = list(zip(edges[:-1], edges[1:]))
    per: list[tuple[float, float]] = []
    for w0, w1 in windows:
        start = o0 + d_fixed * 0.5 * (w0 + w1)
        o_k, r_k = _refine_offset(obj, start, 0.0, _PULL_SEARCH_S, (w0, w1))
        if r_k > min_peak and abs(o_k - start) < 0.95 * _PULL_SEARCH_S:
            per.append((0.5 * (w0 + w1), o_k))
    not_aligned = len(windows) - len(per)
    span = (per[-1][0] - per[0][0]) if len(per) >= 2 else 0.0
    stderr = None
    if len(per) >= 3:
        tk = np.array([p[0] for p in per])
        ok_ = np.array([p[1] for p in per])
        A = np.column_stack([np.ones_like(tk), tk])
        coef, *_ = np.linalg.lstsq(A, ok_, rcond=None)
        res = ok_ - A @ coef
        s2 = float(res @ res) / (len(per) - 2) if len(per) > 2 else float("nan")
        cov = s2 * np.linalg.inv(A.T @ A)
        stderr = float(math.sqrt(max(cov[1, 1], 0.0)) * 1e6)
    fit_drift = drift_ppm is None and span >= drift_min_span_s
    if not fit_drift:       # the offset alone, continuous (the fit below starts from o0)
        o_ref, r_ref = _refine_offset(obj, o0, d_fixed, 1.5 / fs)
    if drift_ppm is not None:
        drift_method = "given"
        o_fin, d_fin, r_fin = o_ref, d_fixed, r_ref
    elif fit_drift:
        def neg(p: np.ndarray) -> float:
            return -obj.r(p[0] * 1e-3, p[1] * 1e-6)

        # start from the line through the per-pull offsets (offset [ms], drift [ppm])
        tk = np.array([p[0] for p in per])
        slope, icpt = np.polyfit(tk, np.array([p[1] for p in per]), 1)
        x0 = np.array([icpt * 1e3, slope * 1e6])
        res = minimize(neg, x0=x0, method="Nelder-Mead",
                       options={"xatol": 1e-2, "fatol": 1e-10, "initial_simplex":
                                np.array([x0, x0 + [1.0, 0.0], x0 + [0.0, 5.0]]),
                                "maxiter": 2000})
        o_fin, d_fin, r_fin = float(res.x[0]) * 1e-3, float(res.x[1]) * 1e-6, float(-res.fun)
        drift_method = "fitted"
    else:
        o_fin, d_fin, r_fin = o_ref, 0.0, r_ref
        drift_method = (f"fixed at 0 (the pulls span {span:.0f} s < {drift_min_span_s:g} s: too "
                        "short to resolve a drift)")
    # each pull's own offset at log time 0 with the final drift: their scatter is the interval
    at0 = []
    for w0, w1 in windows:
        o_k, r_k = _refine_offset(obj, o_fin, d_fin, _PULL_SEARCH_S, (w0, w1))
        if r_k > min_peak and abs(o_k - o_fin) < 0.95 * _PULL_SEARCH_S:
            at0.append(o_k)
    ci = _offset_interval(at0, o_fin, with_drift=fit_drift,
                          sigma_s=obj.shift_sigma(o_fin, d_fin))
    return Alignment(clock_offset_s=o_fin, drift_ppm=d_fin * 1e6, method="cross-correlation",
                     drift_method=drift_method, peak_correlation=r_fin,
                     second_peak_correlation=second if np.isfinite(second) else None,
                     peak_ratio=ratio, drift_stderr_ppm=stderr, pull_offsets_s=per,
                     candidates_s=cands, span_s=span, rate_hz=fs, curve_offsets_s=curve[0],
                     curve_r=curve[1], offset_ci95_s=ci, pulls_not_aligned=not_aligned)


def _offset_interval(offsets_s: Sequence[float], offset_s: float, with_drift: bool,
                     sigma_s: float = float("nan")) -> tuple[float, float] | None:
    """95 % interval of the offset: the wider of the per-pull and the residual intervals.

    Each pull's offset at log time 0 (found with the final drift) is its own measurement
    of the offset; their scatter ``s`` about their mean, with ``n - p`` degrees of freedom
    (``p`` = 2 with a fitted drift, else 1), gives ``± t(0.975, n - p) s / √n``.  The
    residual of the records gives ``± 1.96 sigma_s`` (:meth:`_Objective.shift_sigma`).  None
    when neither is available.
    """
    from scipy.stats import t as student_t

    halves = []
    if math.isfinite(sigma_s):
        halves.append(1.96 * sigma_s)
    p = 2 if with_drift else 1
    n = len(offsets_s)
    if n >= p + 1:
        ok = np.asarray(offsets_s, float)
        res = ok - ok.mean()
        s = math.sqrt(float(res @ res) / (n - p))
        halves.append(float(student_t.ppf(0.975, n - p)) * s / math.sqrt(n))
    if not halves:
        return None
    half = max(halves)
    return (offset_s - half, offset_s + half)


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
