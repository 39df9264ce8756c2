"""Output-error least squares with a parameter covariance that does not assume white residuals.

The models are simulated on the logged command and compared with the measured response
(output error); :func:`scipy.optimize.least_squares` minimises the residual.  The
covariance is the sandwich ``(JᵀJ)⁻¹ S (JᵀJ)⁻¹`` with ``S`` the Newey-West (Bartlett
kernel) estimate of ``Σ_l Σ_t g_t g_{t+l}ᵀ``, ``g_t = J_t r_t``, over ``±L`` lags within
each segment: the plain ``σ² (JᵀJ)⁻¹`` would be too narrow when the residuals are
coloured (unmodelled dynamics, the estimator's filtering).  ``L`` grows with the
residuals' correlation length.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from scipy import optimize

__all__ = ["FitResult", "EvalBudget", "output_error_fit", "hac_covariance", "filtered_covariance",
           "filtered_parts", "fit_percent", "Z95", "coarse_ranges", "coarse_starts", "COARSE_S"]

#: two-sided 95 % normal quantile
Z95 = 1.959963984540054

#: [s] chosen data beyond which a fit searches its starts on a subset of this length first
#: (:func:`coarse_ranges`) and then polishes the best one on all the data
COARSE_S = 60.0


def fit_percent(y: np.ndarray, y_hat: np.ndarray) -> float:
    """MATLAB ``compare`` fit [%]: ``100 (1 - ‖y - ŷ‖ / ‖y - mean(y)‖)``."""
    y = np.asarray(y, dtype=np.float64)
    den = float(np.linalg.norm(y - y.mean()))
    if den == 0:
        return float("nan")
    return float(100.0 * (1.0 - np.linalg.norm(y - y_hat) / den))


def coarse_ranges(ranges: list[tuple[int, int]], n_max: int) -> list[tuple[int, int]] | None:
    """Whole ranges of ``ranges`` holding about ``n_max`` samples, spread over all of them
    (time order; a range longer than ``n_max`` is cut to it), or None when ``ranges`` hold
    no more than ``n_max`` samples (the fit then searches its starts on all of them)."""
    total = sum(b - a for a, b in ranges)
    if total <= n_max:
        return None
    share = n_max / total
    out, credit = [], 0.0
    for a, b in ranges:
        credit += (b - a) * share
        if credit >= 0.5 * (b - a):
            out.append((a, min(b, a + n_max)))
            credit -= b - a
    return out or [(ranges[0][0], min(ranges[0][1], ranges[0][0] + n_max))]


def _bartlett_lag(r: np.ndarray, lengths: Sequence[int]) -> int:
    """Lag window L: Newey-West's rule, or twice the residuals' correlation length."""
    n = int(sum(lengths))
    nw = int(np.ceil(4.0 * (n / 100.0) ** (2.0 / 9.0)))
    r = r - r.mean()
    var = float(r @ r)
    if var == 0:
        return nw
    lim = 2.0 / np.sqrt(n)
    maxlag = int(min(max(lengths) // 4, 2000))
    if _short_correlation(r, var, lim, nw // 2):
        return int(min(nw, maxlag))
    corr_len = maxlag
    # autocorrelation by FFT over the concatenated residual (segments short relative to n);
    # lags up to maxlag only: a transform of r.size + maxlag samples holds them without
    # wrapping around (half the 2 r.size of the whole autocorrelation on a long log)
    nfft = 1 << int(np.ceil(np.log2(r.size + maxlag + 1)))
    spec = np.fft.rfft(r, nfft)
    acf = np.fft.irfft(spec * np.conj(spec), nfft)[: maxlag + 1] / var
    below = np.flatnonzero(np.abs(acf[1:]) < lim)
    if below.size:
        corr_len = int(below[0]) + 1
    return int(min(max(nw, 2 * corr_len), maxlag))


#: an autocorrelation this close to the limit (absolute, of 1 at lag 0) is left to the
#: transform: far beyond both sums' rounding (about 1e-15 each)
_ACF_MARGIN = 1e-9


def _short_correlation(r: np.ndarray, var: float, lim: float, k_max: int) -> bool:
    """Whether the autocorrelation of the centred ``r`` (``var = r @ r``) falls below
    ``lim`` within lags ``1..k_max``: :func:`_bartlett_lag`'s window is then Newey-West's
    rule whatever the lag (twice it is at most the rule's ``2 k_max``), known from at
    most ``k_max`` dot products instead of a transform of the whole residual (about 7 ms
    on 76 000 samples; ``k_max`` is 9 there).  A lag within :data:`_ACF_MARGIN` of the
    limit says False (the transform decides, as before), so the answer is the
    transform's."""
    m = r.size
    for k in range(1, min(int(k_max), m - 1) + 1):
        a = abs(float(r[:m - k] @ r[k:]) / var)
        if abs(a - lim) <= _ACF_MARGIN:
            return False
        if a < lim:
            return True
    return False


def _weighted_lag_sum(g: np.ndarray, lengths: Sequence[int], L: int) -> np.ndarray:
    """``Σ_{l=1..L} (1 - l/(L+1)) (G_l + G_lᵀ)``, ``G_l = Σ_t g_{t+l} g_tᵀ`` within each
    segment, by FFT: the segments are laid end to end with ``L`` zeros between them (so
    that no lag crosses a boundary) and ``G_l + G_lᵀ`` is the inverse transform of
    ``2 Re(F_i conj(F_j))`` at lag ``l``."""
    p = g.shape[1]
    if L < 1 or g.shape[0] < 2:
        return np.zeros((p, p))
    lengths = [int(n) for n in lengths]
    total = sum(lengths) + L * len(lengths)
    padded = np.zeros((total, p))
    src = dst = 0
    for n in lengths:
        padded[dst:dst + n] = g[src:src + n]
        src += n
        dst += n + L
    nfft = 1 << int(np.ceil(np.log2(total + L + 1)))
    F = np.fft.rfft(padded, nfft, axis=0)
    iu, ju = np.triu_indices(p)
    spec = 2.0 * np.real(F[:, iu] * np.conj(F[:, ju]))
    both = np.fft.irfft(spec, nfft, axis=0)[1:L + 1]       # lags 1..L of G_l + G_lᵀ
    w = 1.0 - np.arange(1, L + 1) / (L + 1.0)
    upper = w @ both
    out = np.zeros((p, p))
    out[iu, ju] = upper
    out[ju, iu] = upper
    return out


def hac_covariance(J: np.ndarray, r: np.ndarray, lengths: Sequence[int],
                   lag: int | None = None, W: np.ndarray | None = None, min_lag: int = 0,
                   white_var: float | None = None) -> tuple[np.ndarray, int]:
    """Newey-West sandwich covariance of least-squares parameters.

    Parameters
    ----------
    J : ndarray (n, p)
        Jacobian of the residuals at the solution.
    r : ndarray (n,)
        Residuals (concatenated segments).
    lengths : sequence of int
        Lengths of the contiguous segments making up ``r`` (no lag crosses a boundary).
    lag : int, optional
        Bartlett window ``L``; default from the residual autocorrelation.
    W : ndarray (n, p), optional
        The weights of the estimating equations ``Σ_t W_t r_t = 0`` the optimum solves
        (default ``J``, plain least squares).  A fit of the filtered residual ``H r``
        solves them with ``W = Hᵀ H J`` (:func:`filtered_covariance`): the sandwich is
        then ``(WᵀJ)⁻¹ S (JᵀW)⁻¹`` with ``S`` the long-run covariance of ``W_t r_t``,
        whose correlation is that of the unfiltered residual, not of the filter's memory.
    min_lag : int
        The least Bartlett window of the default rule (capped, as it, at a quarter of the
        longest segment): :func:`filtered_covariance`'s band edge.
    white_var : float, optional
        The residual's variance in the white-noise floor (default ``rᵀr / (n - p)``, and
        the floor then applies when every variance is below it); given, the floor holds
        for each parameter's σ (its row and column scaled).

    Returns
    -------
    cov : ndarray (p, p)
    lag : int
    """
    J = np.asarray(J, dtype=np.float64)
    r = np.asarray(r, dtype=np.float64)
    W = J if W is None else np.asarray(W, dtype=np.float64)
    if lag is None:
        cap = int(min(max(int(n) for n in lengths) // 4, 2000))
        L = max(_bartlett_lag(r, lengths), min(int(min_lag), cap))
    else:
        L = int(lag)
    g = W * r[:, None]
    S = g.T @ g + _weighted_lag_sum(g, lengths, L)
    A = W.T @ J
    A = 0.5 * (A + A.T)
    Ainv = np.linalg.pinv(A)
    cov = Ainv @ S @ Ainv
    # never narrower than the white-noise covariance
    dof = max(r.size - J.shape[1], 1)
    var = float(r @ r) / dof if white_var is None else float(white_var)
    cov_white = Ainv @ (W.T @ W) @ Ainv * var
    if white_var is not None:
        # the band's level given (filtered_covariance): each parameter's σ at least its
        # white-noise σ, its row and column scaled (the correlations kept)
        d = np.sqrt(np.maximum(1.0, np.diag(cov_white) / np.maximum(np.diag(cov), 1e-300)))
        cov = cov * np.outer(d, d)
    elif np.all(np.diag(cov) < np.diag(cov_white)):
        cov = cov_white
    return cov, L


@dataclass(frozen=True)
class FitResult:
    """An output-error fit.

    Attributes
    ----------
    x : ndarray (p,)
        Parameters at the optimum.
    cov : ndarray (p, p)
        Newey-West covariance.
    std : ndarray (p,)
    residuals : ndarray (n,)
    lengths : tuple of int
        Segment lengths of ``residuals``.
    cost : float
        ``½ Σ r²``.
    lag : int
        Bartlett window used [samples].
    success : bool
    nfev : int
    """

    x: np.ndarray
    cov: np.ndarray
    std: np.ndarray
    residuals: np.ndarray
    lengths: tuple[int, ...]
    cost: float
    lag: int
    success: bool
    nfev: int


@dataclass
class EvalBudget:
    """The model evaluations the fits of one estimate may spend, shared by those fits.

    On data no model explains (a corrupt log, a channel of noise) a least-squares search
    wanders until its iteration cap, and the finite-difference Jacobians it needs are not
    counted toward :func:`scipy.optimize.least_squares`' ``max_nfev``: eleven such fits of
    the thrust model once made 8454 simulations.  A budget counts every evaluation
    (Jacobian columns included) and stops the search when it is spent; the fit then
    returns the best point it evaluated, with ``success`` False.

    Attributes
    ----------
    limit : int
        Evaluations allowed in all.
    used : int
        Evaluations made so far.
    """

    limit: int
    used: int = 0

    @property
    def spent(self) -> bool:
        """True when no evaluation is left."""
        return self.used >= self.limit


class _BudgetSpent(Exception):
    """Raised inside the optimiser's residual when the :class:`EvalBudget` is spent."""


def _jacobian(fun: Callable[[np.ndarray], np.ndarray], x: np.ndarray, steps: np.ndarray,
              lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Central differences (one-sided at a bound)."""
    cols = []
    for i in range(x.size):
        h = steps[i]
        xp, xm = x.copy(), x.copy()
        xp[i] = min(x[i] + h, hi[i])
        xm[i] = max(x[i] - h, lo[i])
        cols.append((fun(xp) - fun(xm)) / (xp[i] - xm[i]))
    return np.stack(cols, axis=1)


@dataclass
class _Optimum:
    """The best point of a multi-start search: its parameters, residuals and cost."""

    x: np.ndarray
    fun: np.ndarray
    cost: float
    success: bool
    nfev: int


def _counted(fun: Callable[[np.ndarray], np.ndarray], budget: EvalBudget, seen: list):
    """``fun`` charged to ``budget``, remembering the best point evaluated in ``seen``."""

    def counted(x: np.ndarray) -> np.ndarray:
        if budget.spent:
            raise _BudgetSpent
        budget.used += 1
        r = fun(x)
        cost = 0.5 * float(r @ r)
        if not seen or cost < seen[0].cost:
            seen[:] = [_Optimum(np.array(x, dtype=np.float64), r, cost, False, budget.used)]
        return r

    return counted


#: scipy.optimize.least_squares's messages for a start it cannot begin from
_START_REFUSED = ("not finite in the initial point", "outside of provided bounds")


def _search(fun, x0s, lo, hi, sc, max_nfev: int, budget: EvalBudget | None) -> _Optimum:
    """The best least-squares optimum over the starts ``x0s`` (within ``budget``)."""
    best: _Optimum | None = None
    seen: list[_Optimum] = []
    target = fun if budget is None else _counted(fun, budget, seen)
    starts = [np.clip(np.asarray(x0, dtype=np.float64), lo + 1e-12 * sc, hi - 1e-12 * sc)
              for x0 in x0s]
    for x0 in starts:
        try:
            res = optimize.least_squares(target, x0, bounds=(lo, hi), x_scale=sc, method="trf",
                                         max_nfev=max_nfev, xtol=1e-10, ftol=1e-10,
                                         diff_step=1e-4)
        except ValueError as exc:
            # a start scipy refuses (its residuals not finite); any other ValueError is a
            # bug, not data that cannot be fitted, and propagates
            if not any(m in str(exc) for m in _START_REFUSED):
                raise
            continue
        except _BudgetSpent:
            if seen and (best is None or seen[0].cost < best.cost):
                best = seen[0]
            break
        if best is None or res.cost < best.cost:
            best = _Optimum(res.x, np.asarray(res.fun), float(res.cost), bool(res.success),
                            int(res.nfev))
    if best is None and budget is not None and budget.spent and starts:
        # spent before this fit began: the best start as it is, not searched
        evaluated = [(x0, fun(x0)) for x0 in starts]
        x0, r = min(evaluated, key=lambda e: float(e[1] @ e[1]))
        best = _Optimum(x0, r, 0.5 * float(r @ r), False, 0)
    if best is None:
        raise ValueError("output-error fit failed from every start")
    return best


def output_error_fit(fun: Callable[[np.ndarray], np.ndarray], x0s: Sequence[Sequence[float]],
                     lower: Sequence[float], upper: Sequence[float], x_scale: Sequence[float],
                     lengths: Sequence[int], max_nfev: int = 200,
                     covariance: bool = True, budget: EvalBudget | None = None) -> FitResult:
    """Least squares from several starts; the best optimum with its HAC covariance.

    Parameters
    ----------
    fun : callable
        ``x -> residuals`` (measured minus simulated, concatenated segments).
    x0s : sequence of start vectors
    lower, upper : sequence of float
        Bounds.
    x_scale : sequence of float
        Typical magnitude of each parameter (scaling and difference steps).
    lengths : sequence of int
        Segment lengths of the residual vector.
    max_nfev : int
        Evaluations per start.
    covariance : bool
        False: only the optimum (``cov`` and ``std`` NaN, ``residuals`` those of the
        optimiser), for a fit whose result is only a start of another.
    budget : EvalBudget, optional
        Evaluations the search may spend (shared with other fits); when it runs out the
        best point evaluated is returned with ``success`` False.  The covariance's own
        ``2p + 1`` evaluations are not charged.
    """
    lo = np.asarray(lower, dtype=np.float64)
    hi = np.asarray(upper, dtype=np.float64)
    sc = np.asarray(x_scale, dtype=np.float64)
    best = _search(fun, x0s, lo, hi, sc, max_nfev, budget)
    x = best.x
    if not covariance:
        nan = np.full((x.size, x.size), np.nan)
        return FitResult(x=x, cov=nan, std=np.diag(nan).copy(), residuals=best.fun,
                         lengths=tuple(int(n) for n in lengths), cost=best.cost, lag=0,
                         success=best.success, nfev=best.nfev)
    J = _jacobian(fun, x, 1e-4 * sc, lo, hi)
    r = fun(x)
    cov, L = hac_covariance(J, r, lengths)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return FitResult(x=x, cov=cov, std=std, residuals=r, lengths=tuple(int(n) for n in lengths),
                     cost=float(0.5 * r @ r), lag=L, success=best.success, nfev=best.nfev)


def filtered_covariance(raw: Callable[[np.ndarray], np.ndarray], x: np.ndarray,
                        filt: Callable[[np.ndarray], np.ndarray], lengths: Sequence[int],
                        x_scale, lower, upper, free: Sequence[int],
                        adjoint: Callable[[np.ndarray], np.ndarray] | None = None,
                        band_edge_hz: float | None = None, fs_hz: float | None = None,
                        white_share: float | None = None
                        ) -> tuple[np.ndarray, int, np.ndarray]:
    """HAC covariance of the parameters ``free`` of a fit that minimised ``‖filt(raw(x))‖²``.

    ``filt`` is a linear filter ``H`` of the packed residual, such as
    :func:`hexaid.ident.thrust.lowpass_packed`, and ``adjoint`` its transpose ``Hᵀ``
    (:func:`hexaid.ident.thrust.lowpass_packed_adjoint`; default ``filt`` itself, right only
    for a filter whose matrix is symmetric).  The optimum solves ``Σ_t W_t r_t = 0`` with
    ``r = raw(x)`` the unfiltered residual and ``W = Hᵀ H J``; the covariance is
    :func:`hac_covariance` of those equations, its Bartlett window taken from the
    unfiltered residual.  The plain Newey-West estimate on the filtered residual is too
    narrow: the filter's memory (a 1 Hz high-pass: about a second) is longer than the
    window that residual's autocorrelation gives.  A zero-phase filter padded at the ends
    (scipy's ``filtfilt``) is not symmetric near them: ``H`` in place of ``Hᵀ`` left out
    the end samples' weight and gave the thrust model's intervals 10-30 % too narrow.

    Only the residual in the filter's band enters the estimating equations (``Wᵀr =
    (HJ)ᵀ(Hr)``), so two parts of the covariance look at the band alone
    (docs/method.md, "Interval coverage", session 10):

    - the Bartlett window is at least the period of the band's lower edge
      (``band_edge_hz``, at ``fs_hz``): the window's estimate of the equations' long-run
      variance is their spectrum near zero smoothed over about ``±fs/L``, and a shorter
      window reaches below the band, where the residual's slow part (the wind's and a
      sagging battery's drift, the position loop's slow motion) counts as if the fit had
      seen it;
    - the white-noise floor takes the residual's level in the band, ``‖Hr‖² / ((n - k) ·
      white_share)`` (``white_share``: the share of white noise's power the filter passes,
      :func:`hexaid.ident.thrust.band_power_share`), not ``rᵀr / (n - k)``, which holds what
      the band leaves out (a rotor-frequency vibration above it, a drift below it); and it
      holds for each parameter's σ, since over the longer window the lag products' noise
      can take one variance below the white level while others stay above it.

    For a white residual the floor is the same in expectation, and the window only
    longer.

    Parameters
    ----------
    raw : callable
        ``x -> residuals`` before the filter (concatenated segments).
    x : ndarray (p,)
        The optimum.
    filt : callable
        The filter of a packed residual vector.
    adjoint : callable, optional
        Its transpose (default ``filt``).
    lengths : sequence of int
        Segment lengths of the residual.
    x_scale, lower, upper : sequence of float
        As in :func:`output_error_fit` (difference steps ``1e-4 x_scale``, bounds).
    free : sequence of int
        The parameters the filtered residual determines (a band without the mean leaves
        out an additive offset).
    band_edge_hz, fs_hz : float, optional [Hz]
        The band's lower edge and the grid's rate (the least Bartlett window
        ``ceil(fs_hz / band_edge_hz)``; none without them).
    white_share : float, optional
        The share of white noise's power ``filt`` passes (the floor's level in the band;
        default the whole residual's variance).

    Returns
    -------
    cov : ndarray (k, k)
        For the parameters ``free``, in that order.
    lag : int
        Bartlett window used [samples].
    J : ndarray (n, k)
        The unfiltered residual's Jacobian in the parameters ``free``.
    """
    cov, lag, J, _ = filtered_parts(raw, x, filt, lengths, x_scale, lower, upper, free, adjoint,
                                    band_edge_hz, fs_hz, white_share)
    return cov, lag, J


def filtered_parts(raw: Callable[[np.ndarray], np.ndarray], x: np.ndarray,
                   filt: Callable[[np.ndarray], np.ndarray], lengths: Sequence[int],
                   x_scale, lower, upper, free: Sequence[int],
                   adjoint: Callable[[np.ndarray], np.ndarray] | None = None,
                   band_edge_hz: float | None = None, fs_hz: float | None = None,
                   white_share: float | None = None
                   ) -> tuple[np.ndarray, int, np.ndarray, np.ndarray]:
    """:func:`filtered_covariance` (the same arguments and values) and the filtered
    Jacobian ``H J`` (n, k) it forms on the way, for a caller that needs it too (the
    thrust fit's curvature, :func:`hexaid.ident.thrust_fit._filtered_result`), which
    would otherwise filter the columns again."""
    x = np.asarray(x, dtype=np.float64)
    sc = np.asarray(x_scale, dtype=np.float64)
    J = _jacobian(raw, x, 1e-4 * sc, np.asarray(lower, dtype=np.float64),
                  np.asarray(upper, dtype=np.float64))[:, list(free)]
    back = filt if adjoint is None else adjoint
    HJ = np.stack([filt(J[:, i]) for i in range(J.shape[1])], axis=1)
    W = np.stack([back(HJ[:, i]) for i in range(J.shape[1])], axis=1)
    r = raw(x)
    min_lag = int(np.ceil(fs_hz / band_edge_hz)) if band_edge_hz and fs_hz else 0
    white_var = None
    if white_share:
        e = filt(r)
        white_var = float(e @ e) / (max(r.size - len(free), 1) * float(white_share))
    cov, lag = hac_covariance(J, r, lengths, W=W, min_lag=min_lag, white_var=white_var)
    return cov, lag, J, HJ


def coarse_starts(make_fun: Callable, x0s: Sequence[Sequence[float]], lower, upper, x_scale,
                  ranges: list[tuple[int, int]], n_max: int,
                  budget: EvalBudget | None = None) -> list[list[float]]:
    """The starts of a fit on ``ranges``: ``x0s`` as they are, or, when the ranges hold
    more than ``n_max`` samples, the one optimum of ``x0s`` on a spread subset of them
    (:func:`coarse_ranges`), to be polished on all the data.

    ``make_fun(ranges) -> (fun, lengths)`` builds the residual of a set of ranges;
    ``budget`` is passed to :func:`output_error_fit`.
    """
    coarse = coarse_ranges(ranges, n_max)
    if coarse is None:
        return [list(x) for x in x0s]
    fun, lengths = make_fun(coarse)
    return [list(output_error_fit(fun, x0s, lower, upper, x_scale, lengths,
                                  covariance=False, budget=budget).x)]
