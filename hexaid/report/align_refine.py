"""The refinement of :func:`hexaid.report.align.align_clocks`: the continuous correlation of
the log record with the spline of the cell record at mapped times, each pull's own offset,
the drift fit and the offset's 95 % interval.

Times are in seconds (log clock unless named otherwise), offsets are the load-cell time at
log time 0 [s], drifts are fractions (1e-6 per ppm) unless named ``_ppm``.
"""

from __future__ import annotations

import functools
import math
from typing import Sequence

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import minimize, minimize_scalar

from hexaid.report.align_newton import SplineDerivatives, correlation_derivatives, newton_maximum
from hexaid.report.align_search import _near_products

#: half-width of each pull's own offset search [s]
_PULL_SEARCH_S = 0.05
#: least residual of :meth:`_Objective.separation`, as a share of the log record's rms
_SEPARATION_FLOOR = 0.01
#: grid step of the wider offset searches [s] (:func:`_refine_offset`)
_GRID_STEP_S = 0.0025
#: Newton's steps stop when the offset (and the drift times the record's time scale) move
#: by less than this [s]
_NEWTON_TOL_S = 1e-9
#: :func:`_best_on_grid` ranks a grid of offsets on every ``_THIN``-th log sample of a
#: smooth record, then correlates the ``_CANDIDATES`` best (and their neighbours) on every
#: sample; windows of fewer than ``_THIN_MIN`` thinned samples are correlated on every
#: sample throughout
_THIN = 4
_CANDIDATES = 4
_THIN_MIN = 256
#: least autocorrelation of the log record at a lag of ``_THIN`` samples for the thinned
#: ranking (:attr:`_Objective.smooth`)
_THIN_RHO = 0.95
#: spline points evaluated at once by :meth:`_Objective.r_many` (about 8 bytes each per
#: temporary array)
_BATCH_POINTS = 2_000_000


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
        self.spline_d = SplineDerivatives(self.spline.x, self.spline.c)
        #: time scale of the drift in :meth:`derivatives` [s]
        self.t_scale = max(float(np.max(np.abs(t_log))), 1.0)

    @functools.cached_property
    def smooth(self) -> bool:
        """Whether the log record changes little over :data:`_THIN` samples (their lag's
        autocorrelation at least :data:`_THIN_RHO`): a correlation over every
        ``_THIN``-th sample then ranks offsets as the full one does (the records through
        the low-pass Q; a whitened record, near white, does not qualify)."""
        x = self.x
        n = x.shape[0]
        sxx = float(np.sum(x * x))
        d = x[_THIN:] - x[:n - _THIN] if n > 4 * _THIN else None
        return bool(d is not None and sxx > 0 and 1.0 - 0.5 * float(np.sum(d * d)) / sxx >= _THIN_RHO)

    @functools.cached_property
    def step_s(self) -> float:
        """The log record's median time step [s]."""
        return float(np.median(np.diff(self.t)))

    def _window(self, window: tuple[float, float] | None) -> tuple[int, int]:
        """Indices ``[i0, i1)`` of the log samples in ``window`` [s, log clock] (all without)."""
        if window is None:
            return 0, self.t.size
        return (int(np.searchsorted(self.t, window[0], side="left")),
                int(np.searchsorted(self.t, window[1], side="right")))

    def _overlap(self, offset_s: float, drift: float, window: tuple[float, float] | None
                 ) -> tuple[int, int, np.ndarray]:
        """``(a0, a1, tc)``: the log samples ``[a0, a1)`` (in ``window``) whose mapped times
        ``tc`` = ``offset + (1 + drift) t`` fall within the cell record."""
        i0, i1 = self._window(window)
        tc = offset_s + (1.0 + drift) * self.t[i0:i1]          # increasing
        j0 = int(np.searchsorted(tc, self.cell_lo, side="left"))
        j1 = int(np.searchsorted(tc, self.cell_hi, side="right"))
        return i0 + j0, i0 + j1, tc[j0:j1]

    def _saa(self, a0: int, a1: int) -> tuple[np.ndarray, float]:
        """The log record's column sums and ``Σ (x - x̄)²`` over the samples ``[a0, a1)``."""
        sx = self.px[a1] - self.px[a0]
        return sx, float(self.pxx[a1] - self.pxx[a0] - np.sum(sx * sx) / (a1 - a0))

    def same_samples(self, offset_s: float, other_s: float, drift: float,
                     window: tuple[float, float] | None = None) -> bool:
        """Whether the offsets [s] correlate the same log samples (:meth:`_overlap`)."""
        return self._overlap(offset_s, drift, window)[:2] == self._overlap(other_s, drift, window)[:2]

    def r(self, offset_s: float, drift: float, window: tuple[float, float] | None = None
          ) -> float:
        """Pearson correlation over the log samples (in ``window`` [s, log clock]) whose
        mapped times ``offset + (1 + drift) t`` fall within the cell record."""
        a0, a1, tc = self._overlap(offset_s, drift, window)
        cnt = a1 - a0
        if cnt < 16:
            return -1.0
        b = self.spline_d.values(tc)
        b = b - b.mean(axis=0)
        saa = self._saa(a0, a1)[1]
        sab = float(np.sum(self.x[a0:a1] * b))                # Σ (x - x̄) b with Σ b = 0
        den = math.sqrt(max(saa, 0.0) * float(np.sum(b * b)))
        return sab / den if den > 0 else -1.0

    def r_many(self, offsets_s: np.ndarray, drift: float,
               window: tuple[float, float] | None = None, every: int = 1) -> np.ndarray:
        """:meth:`r` at each of the offsets [s] (increasing): one spline evaluation for all
        of them when every offset maps the whole window into the cell record and the
        points are few enough (:data:`_BATCH_POINTS`), else one offset at a time.

        ``every`` > 1 correlates over every ``every``-th log sample of the window only (a
        cheaper estimate of the same correlation, to rank offsets by: :func:`_best_on_grid`);
        it is ignored (every sample used) when the offsets are taken one at a time."""
        offsets_s = np.asarray(offsets_s, float)
        i0, i1 = self._window(window)
        ts = (1.0 + drift) * self.t[i0:i1:every]
        n = ts.size
        if (n < 16 or n * offsets_s.size > _BATCH_POINTS or offsets_s[0] + ts[0] < self.cell_lo
                or offsets_s[-1] + ts[-1] > self.cell_hi):
            return np.array([self.r(float(o), drift, window) for o in offsets_s])
        tc = offsets_s[:, None] + ts[None, :]                 # the times r maps, each row
        b = self.spline_d.values(tc.ravel()).reshape(offsets_s.size, n, -1)
        b -= b.mean(axis=1, keepdims=True)
        if every == 1:
            x, saa = self.x[i0:i1], self._saa(i0, i1)[1]
        else:
            x = self.x[i0:i1:every]
            x = x - x.mean(axis=0)
            saa = float(np.sum(x * x))
        sab = np.einsum("gkc,kc->g", b, x)
        den = np.sqrt(max(saa, 0.0) * np.einsum("gkc,gkc->g", b, b))
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(den > 0, sab / den, -1.0)

    def derivatives(self, offset_s: float, drift: float,
                    window: tuple[float, float] | None = None, with_drift: bool = False
                    ) -> tuple[float, np.ndarray, np.ndarray]:
        """:meth:`r` with its gradient and Hessian in the offset [s], and with
        ``with_drift`` in the drift times :attr:`t_scale` [s] as well
        (:func:`~hexaid.report.align_newton.correlation_derivatives`); NaN with fewer than
        16 samples."""
        a0, a1, tc = self._overlap(offset_s, drift, window)
        p = 2 if with_drift else 1
        if a1 - a0 < 16:
            return float("nan"), np.full(p, np.nan), np.full((p, p), np.nan)
        sx, saa = self._saa(a0, a1)
        xc = self.x[a0:a1] - sx / (a1 - a0)
        b, b1, b2 = self.spline_d(tc)
        if not with_drift:
            return correlation_derivatives(xc, saa, b, [b1], {(0, 0): b2})
        s = (self.t[a0:a1] / self.t_scale)[:, None]         # ∂tc/∂(drift t_scale)
        sb1, sb2 = s * b1, s * b2
        return correlation_derivatives(xc, saa, b, [b1, sb1],
                                       {(0, 0): b2, (0, 1): sb2, (1, 1): s * sb2})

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
        y, dy = self.spline_d(tc[j0:j1], order=1)     # the spline and its slope at once
        dy *= 1.0 + drift
        e = _regression_residual(y, self.x[j0:j1])
        var = _coloured_var(e, dy, self._lags(max_lag_s, j1 - j0))
        s2 = float(np.sum(dy * dy))
        return math.sqrt(max(var, 0.0)) / s2 if s2 > 0 else float("nan")

    def _lags(self, max_lag_s: float, n: int) -> int:
        """Lags [samples] of a coloured variance: ``max_lag_s`` [s], at most a quarter of
        the ``n`` samples."""
        return int(min(max_lag_s / self.step_s, n // 4))

    def separation(self, o_best: float, o_other: float, drift: float = 0.0,
                   max_lag_s: float = 3.0) -> float:
        """How many standard errors the fit at ``o_best`` is better than at ``o_other``.

        Over the log samples whose mapped times at both offsets [s] fall in the cell
        record, the log record ``x`` is fitted by ``α + β y`` at each offset; ``Obs =
        SSR_other - SSR_best``.  Were ``o_best`` the truth, ``x = f_best + e`` and ``Obs =
        |Δ|² + 2 e·Δ`` with ``Δ = f_best - f_other``, so ``Obs`` has the standard error
        ``2 √(Σ_k γ_e(k) R_Δ(k))`` (the residual's autocovariance against ``Δ``'s
        autocorrelation sum, Bartlett weights up to ``max_lag_s`` [s]: longer than the 1 s of
        :meth:`shift_sigma`, for a residual of gusts with seconds of correlation).  The result is
        ``Obs`` over that standard error (the residual taken as at least
        ``_SEPARATION_FLOOR`` of the log record's rms, white): near 0 when both offsets fit equally (periodic
        pulls, whose difference ``Δ`` is small), large when the second is a side lobe that
        fits clearly worse.  NaN when the records barely overlap at both or fit exactly.
        """
        t1 = o_best + (1.0 + drift) * self.t
        t2 = o_other + (1.0 + drift) * self.t
        lo, hi = self.cell_lo, self.cell_hi
        ok = np.flatnonzero((t1 >= lo) & (t1 <= hi) & (t2 >= lo) & (t2 <= hi))
        if ok.size < 64:
            return float("nan")
        x = self.x[ok]
        fits, ssr = [], []
        for tc in (t1[ok], t2[ok]):
            y = self.spline_d.values(tc)
            f = np.empty_like(x)
            for c in range(x.shape[1]):
                A = np.column_stack([np.ones(ok.size), y[:, c]])
                coef, *_ = np.linalg.lstsq(A, x[:, c], rcond=None)
                f[:, c] = A @ coef
            fits.append(f)
            ssr.append(float(np.sum((x - f) ** 2)))
        d = fits[0] - fits[1]
        var = _coloured_var(x - fits[0], d, self._lags(max_lag_s, ok.size))
        # a residual of at least 1 % of the record's rms (model error): noise-free records
        # would make any difference infinitely significant
        var += _SEPARATION_FLOOR ** 2 * float(np.mean(x * x)) * float(np.sum(d * d))
        if not var > 0:
            return float("nan")
        return (ssr[1] - ssr[0]) / (2.0 * math.sqrt(var))


def _regression_residual(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The residual (n, c) of each column of ``y`` (n, c) against ``α + β·x`` with ``x`` (n,
    p): least squares with an intercept, by the normal equations of the centred records
    (a p × p system: the records are centred, so it is as well conditioned as ``x``'s
    columns are among themselves; ``lstsq`` of the (n, p + 1) design matrix gave the same
    residual to rounding at 6 times the cost for an hour's flight)."""
    xc = x - x.mean(axis=0)
    yc = y - y.mean(axis=0)
    coef = np.linalg.lstsq(xc.T @ xc, xc.T @ yc, rcond=None)[0]
    yc -= xc @ coef
    return yc


def _coloured_var(e: np.ndarray, d: np.ndarray, L: int) -> float:
    """``Σ_k w_k γ_e(k) R_d(k)`` over lags ``|k| <= L`` (Bartlett weights ``w_k``): the
    variance of ``Σ e d`` for a residual ``e`` (n, c) of autocovariance ``γ_e`` and a
    record ``d`` (n, c) of autocorrelation sum ``R_d``, columns pooled (the lagged products
    by :func:`~hexaid.report.align_search._near_products`)."""
    n = e.shape[0]
    er, dr = np.ascontiguousarray(e.T), np.ascontiguousarray(d.T)
    ge = _near_products(er, er, L)[L:] / n
    rd = _near_products(dr, dr, L)[L:]
    w = 1.0 - np.arange(L + 1) / (L + 1)
    return float(ge[0] * rd[0] + 2.0 * np.sum(w[1:] * ge[1:] * rd[1:]))


def _refine_offset(obj: _Objective, o0: float, drift: float, half_width_s: float,
                   window: tuple[float, float] | None = None, correlate: bool = True,
                   threshold: float | None = None) -> tuple[float, float]:
    """The offset [s] within ``o0 ± half_width_s`` where ``obj`` correlates best (drift
    ``drift`` [-], over ``window`` [s, log clock]), with that correlation (NaN without
    ``correlate``, for a caller that takes another's: a whitened search's judge).  A search
    wider than ``_GRID_STEP_S`` first takes the best of a grid of that step (the whitened
    records' correlation has ripples a bounded scalar search can stop on), then refines
    around it.

    ``threshold``: the caller only compares the correlation with it (a pull's against
    ``min_peak``).  The correlation returned is then Newton's at its last point, a step of
    under :data:`_NEWTON_TOL_S` before the offset returned, when that lies farther from the
    threshold than the step can change it (:func:`_on_the_same_side`): on the same side as
    the correlation at the offset, without a correlation over the window more (issue 18)."""
    lo, hi = o0 - half_width_s, o0 + half_width_s
    start = o0
    if half_width_s > _GRID_STEP_S:
        grid = np.linspace(lo, hi, int(np.ceil(2 * half_width_s / _GRID_STEP_S)) + 1)
        k = _best_on_grid(obj, grid, drift, window)
        step = grid[1] - grid[0]
        lo, hi = max(lo, grid[k] - step), min(hi, grid[k] + step)
        start = float(grid[k])
    # Newton's steps from the best of the grid (the same maximum as the bounded search,
    # to rounding instead of to its xatol of 1 µs), the bounded search when they fail
    last: list = []             # the point and derivatives of Newton's last evaluation

    def derivs(p: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        last[:] = [float(p[0]), obj.derivatives(float(p[0]), drift, window)]
        return last[1]

    found = newton_maximum(derivs, [start], [lo], [hi], [_NEWTON_TOL_S])
    if found is not None:
        o = float(found[0])
        if not correlate:
            return o, float("nan")
        if (threshold is not None and _on_the_same_side(last[1], o - last[0], threshold)
                and obj.same_samples(o, last[0], drift, window)):
            return o, float(last[1][0])
        return o, obj.r(o, drift, window)
    res = minimize_scalar(lambda o: -obj.r(o, drift, window), method="bounded",
                          bounds=(lo, hi), options={"xatol": 1e-6})
    return float(res.x), float(-res.fun)


def _on_the_same_side(derivs: tuple[float, np.ndarray, np.ndarray], step_s: float,
                      threshold: float) -> bool:
    """Whether the correlation a step of ``step_s`` [s] from a point lies on the same side of
    ``threshold`` as its value there (``derivs``: ``(r, gradient, Hessian)`` there, from
    :meth:`_Objective.derivatives`): their distance exceeds the step's first- and
    second-order change (the latter doubled) and 1e-9 for the two formulas' rounding."""
    r, g, h = derivs
    change = abs(float(g[0]) * step_s) + abs(float(h[0, 0])) * step_s * step_s + 1e-9
    return abs(r - threshold) > change


def _best_on_grid(obj: _Objective, grid: np.ndarray, drift: float,
                  window: tuple[float, float] | None) -> int:
    """Index of the offset of ``grid`` [s] (increasing) where ``obj`` correlates best (drift
    ``drift`` [-], over ``window`` [s, log clock]), as ``argmax`` of
    :meth:`_Objective.r_many` over the whole grid (the first of equals).

    Coarse, then fine: the grid is ranked by the correlation over every
    :data:`_THIN`-th log sample (a quarter of the spline evaluations); its
    :data:`_CANDIDATES` best offsets, with their neighbours, are correlated over every
    sample, and from the best of those the full correlation is climbed to its local
    maximum on the grid.  That is the grid's best unless the thinned ranking missed a
    separate, higher peak (on a flat top it moved the pick by a step or two, which the
    climb takes back).  A record that is not :attr:`_Objective.smooth` (whitened: the
    thinned ranking missed the full grid's best on 9-19 of 48 windows of simulated gusty
    flights, against none of the records through Q), or a window of fewer than
    :data:`_THIN_MIN` thinned samples, is correlated over every sample at every offset."""
    i0, i1 = obj._window(window)
    if (i1 - i0) // _THIN < _THIN_MIN or grid.size <= 3 * _CANDIDATES or not obj.smooth:
        return int(np.argmax(obj.r_many(grid, drift, window)))
    rough = obj.r_many(grid, drift, window, every=_THIN)
    top = np.argsort(-rough, kind="stable")[:_CANDIDATES]
    cand = np.unique(np.clip(np.concatenate([top - 1, top, top + 1]), 0, grid.size - 1))
    full = dict(zip(cand.tolist(), obj.r_many(grid[cand], drift, window).tolist()))
    k = max(full, key=lambda j: (full[j], -j))
    while True:             # up the full correlation to the grid's local maximum
        for j in (k - 1, k + 1):
            if 0 <= j < grid.size and j not in full:
                full[j] = float(obj.r_many(grid[j:j + 1], drift, window)[0])
        up = max((j for j in (k - 1, k + 1) if 0 <= j < grid.size), key=lambda j: (full[j], -j))
        if full[up] > full[k] or (full[up] == full[k] and up < k):
            k = up
        else:
            return k


def _pull_windows(pulls_cell_s: Sequence[tuple[float, float]], o_par: float,
                  t_log: np.ndarray) -> list[tuple[float, float]]:
    """The pulls' windows (cell clock) on the log clock [s] at the coarse offset ``o_par``
    [s], clipped to the log record, those longer than 1 s; the record in thirds without."""
    windows = [(a - o_par, b - o_par) for a, b in pulls_cell_s]
    windows = [(max(a, t_log[0]), min(b, t_log[-1])) for a, b in windows if b - a > 1.0]
    if not windows:
        edges = np.linspace(t_log[0], t_log[-1], 4)
        windows = list(zip(edges[:-1], edges[1:]))
    return windows


def _pull_offsets(obj: _Objective, windows: list[tuple[float, float]], o0: float,
                  d_fixed: float, min_peak: float, judge: _Objective | None = None,
                  d_window: float = 0.0) -> list[tuple[float, float]]:
    """Each window's own offset as ``(middle [s], offset [s])`` (the offset of drift 0 that
    maps the middle alike), for the windows that correlate above ``min_peak`` within their
    ±``_PULL_SEARCH_S`` search (the correlation of ``judge`` at that offset when given, else
    of ``obj``).  Within a window the drift is ``d_window`` [-] (0 until a drift is known)."""
    per: list[tuple[float, float]] = []
    for w0, w1 in windows:
        tm = 0.5 * (w0 + w1)
        start = o0 + d_fixed * tm
        o_k, r_k = _refine_offset(obj, start - d_window * tm, d_window, _PULL_SEARCH_S, (w0, w1),
                                  correlate=judge is None, threshold=min_peak)
        if judge is not None:
            r_k = judge.r(o_k, d_window, (w0, w1))
        o_k += d_window * tm
        if r_k > min_peak and abs(o_k - start) < 0.95 * _PULL_SEARCH_S:
            per.append((tm, o_k))
    return per


def _drift_stderr_ppm(per: list[tuple[float, float]]) -> float | None:
    """Standard error [ppm] of the slope of a line through the per-pull offsets (None with
    fewer than three)."""
    if len(per) < 3:
        return None
    tk = np.array([p[0] for p in per])
    ok_ = np.array([p[1] for p in per])
    A = np.column_stack([np.ones_like(tk), tk])
    coef, *_ = np.linalg.lstsq(A, ok_, rcond=None)
    res = ok_ - A @ coef
    s2 = float(res @ res) / (len(per) - 2) if len(per) > 2 else float("nan")
    cov = s2 * np.linalg.inv(A.T @ A)
    return float(math.sqrt(max(cov[1, 1], 0.0)) * 1e6)


def _fit_offset_drift(obj: _Objective, per: list[tuple[float, float]], correlate: bool = True
                      ) -> tuple[float, float, float]:
    """Offset [s] and drift [-] that maximise the correlation, with the correlation:
    ``(offset, drift, r)`` (r NaN without ``correlate``, for a caller that takes another's:
    a whitened search's judge; the fit is the same).

    From the line through the per-pull offsets, by Newton's steps on the closed-form
    derivatives (:meth:`_Objective.derivatives`: about 4 evaluations of the spline over the
    record); by Nelder-Mead (about 130) when they do not settle within ``_PULL_SEARCH_S`` of the
    line (the offset, or the drift times :attr:`_Objective.t_scale`)."""
    tk = np.array([p[0] for p in per])
    slope, icpt = np.polyfit(tk, np.array([p[1] for p in per]), 1)
    ts = obj.t_scale
    found = newton_maximum(lambda p: obj.derivatives(float(p[0]), float(p[1]) / ts,
                                                     with_drift=True),
                           [icpt, slope * ts], [-np.inf, -np.inf], [np.inf, np.inf],
                           [_NEWTON_TOL_S, _NEWTON_TOL_S], max_move=_PULL_SEARCH_S)
    if found is not None:
        o, d = float(found[0]), float(found[1]) / ts
        return o, d, obj.r(o, d) if correlate else float("nan")

    def neg(p: np.ndarray) -> float:
        return -obj.r(p[0] * 1e-3, p[1] * 1e-6)

    # start from the line through the per-pull offsets (offset [ms], drift [ppm])
    x0 = np.array([icpt * 1e3, slope * 1e6])
    res = minimize(neg, x0=x0, method="Nelder-Mead",
                   options={"xatol": 1e-2, "fatol": 1e-10, "initial_simplex":
                            np.array([x0, x0 + [1.0, 0.0], x0 + [0.0, 5.0]]),
                            "maxiter": 2000})
    return float(res.x[0]) * 1e-3, float(res.x[1]) * 1e-6, float(-res.fun)


def _final_offset(obj: _Objective, per: list[tuple[float, float]], o0: float, d_fixed: float,
                  drift_ppm: float | None, fit_drift: bool, fs: float, span: float,
                  drift_min_span_s: float, correlate: bool = True
                  ) -> tuple[float, float, float, str]:
    """The final ``(offset [s], drift [-], r, drift_method)``: the drift given, fitted
    (:func:`_fit_offset_drift`) or fixed at 0 when the pulls span too little; r NaN without
    ``correlate`` (a caller that takes its judge's: one correlation over the whole record
    less for each whitened search, issue 18)."""
    if not fit_drift:       # the offset alone, continuous (the fit below starts from o0)
        o_ref, r_ref = _refine_offset(obj, o0, d_fixed, 1.5 / fs, correlate=correlate)
    if drift_ppm is not None:
        return o_ref, d_fixed, r_ref, "given"
    if fit_drift:
        return (*_fit_offset_drift(obj, per, correlate), "fitted")
    return o_ref, 0.0, r_ref, (f"fixed at 0 (the pulls span {span:.0f} s < {drift_min_span_s:g} s: "
                               "too short to resolve a drift)")


def _offsets_at0(obj: _Objective, windows: list[tuple[float, float]], o_fin: float,
                 d_fin: float, min_peak: float, judge: _Objective | None = None) -> list[float]:
    """Each pull's own offset at log time 0 [s] with the final drift (their scatter is the
    interval), for the pulls that correlate above ``min_peak`` within their search (the
    correlation of ``judge`` at that offset when given, else of ``obj``)."""
    at0 = []
    for w0, w1 in windows:
        o_k, r_k = _refine_offset(obj, o_fin, d_fin, _PULL_SEARCH_S, (w0, w1),
                                  correlate=judge is None, threshold=min_peak)
        if judge is not None:
            r_k = judge.r(o_k, d_fin, (w0, w1))
        if r_k > min_peak and abs(o_k - o_fin) < 0.95 * _PULL_SEARCH_S:
            at0.append(o_k)
    return at0


def _offset_interval(offsets_s: Sequence[float], offset_s: float, with_drift: bool,
                     sigma_s: float = float("nan")) -> tuple[float, float] | None:
    """95 % interval of the offset: the wider of the per-pull and the residual intervals.

    Each pull's offset at log time 0 (found with the final drift) is its own measurement
    of the offset; their scatter ``s`` about their mean, with ``n - p`` degrees of freedom
    (``p`` = 2 with a fitted drift, else 1), gives ``± t(0.975, n - p) s / √n``.  The
    residual of the records gives ``± 1.96 sigma_s`` (:meth:`_Objective.shift_sigma`).  None
    when neither is available.
    """
    from scipy.special import stdtrit  # scipy.stats' t.ppf, without importing scipy.stats

    halves = []
    if math.isfinite(sigma_s):
        halves.append(1.96 * sigma_s)
    p = 2 if with_drift else 1
    n = len(offsets_s)
    if n >= p + 1:
        ok = np.asarray(offsets_s, float)
        res = ok - ok.mean()
        s = math.sqrt(float(res @ res) / (n - p))
        halves.append(float(stdtrit(n - p, 0.975)) * s / math.sqrt(n))
    if not halves:
        return None
    half = max(halves)
    return (offset_s - half, offset_s + half)
