"""The noise model of the clock alignment: prewhitening both records by the colour of their
residual (generalised least squares) before they are correlated.

The log-side record of a tether flight holds what the load cell does not see: in the
tension the acceleration implies, the drag of the wind (gusts with seconds of
correlation) along the tether.  That part is slow and random, and the plain correlation
lets it weigh as much as the pulls: on simulated flights with 3 m/s wind and 1 m/s gusts
it moved the peak by 15-200 ms, and the vehicle's ringing on the elastic tether (about
1.1 s period) made side lobes within 10 % of the peak.  Least squares with a coloured
residual is efficient only after the residual is whitened: an autoregressive model of the
residual at the coarse offset gives the prediction-error filter ``a`` (``e[n] - Σ a_k
e[n-k]`` is white), and the same filter applied to both records turns the correlation
into the generalised-least-squares fit.  The side lobes of the ringing drop to 0.3-0.5 of
the peak there, and the offsets to within 4.5 ms of the truth (docs/method.md).

Records are on uniform grids of one rate [Hz]; forces in newtons; offsets [s] are load-cell
time minus log time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hexaid.report.align_search import _on_grids, _parabola_frac, masked_ncc

__all__ = ["WHITEN_SPAN_S", "ar_order", "prediction_error_filter", "whiten", "grid_residual",
           "WhitenedSearch", "whitened_search"]

#: span of the autoregressive noise model [s]: 16 coefficients at the 100 Hz grid, enough to
#: follow the low-pass Q and the drag's colour (a longer model changes the offsets of the
#: simulated windy flights by under 1 ms)
WHITEN_SPAN_S = 0.16


def ar_order(fs_hz: float, span_s: float = WHITEN_SPAN_S) -> int:
    """Order of the autoregressive noise model at the grid rate ``fs_hz`` [Hz]: ``span_s``
    [s] of lags, at least 1 and at most 32."""
    return int(np.clip(round(span_s * fs_hz), 1, 32))


def prediction_error_filter(e: np.ndarray, order: int) -> np.ndarray:
    """The least-squares autoregressive prediction-error filter of a residual.

    Each sample of the residual is predicted from the ``order`` before it (columns pooled)
    by least squares (the covariance method: sharper than Yule-Walker for the near-unit-root
    colour of a slow disturbance, which a Yule-Walker model of the same order whitened too
    little: +20 ms on the simulated windy flights against -1 ms).

    Parameters
    ----------
    e : ndarray (n,) or (n, c)
        The residual on a uniform grid (finite); columns share one model.
    order : int
        Number of lags ``p``.

    Returns
    -------
    a : ndarray (p + 1,)
        ``a[0] = 1``; ``Σ_k a[k] e[n - k]`` is the part of ``e[n]`` its past does not
        predict.  ``[1.0]`` when the residual is too short or does not vary.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> w = rng.standard_normal(20000)
    >>> e = np.zeros_like(w)
    >>> for n in range(1, w.size):
    ...     e[n] = 0.9 * e[n - 1] + w[n]
    >>> np.round(prediction_error_filter(e, 1), 2)
    array([ 1. , -0.9])
    """
    e = np.asarray(e, float)
    e = e[:, None] if e.ndim == 1 else e
    n = e.shape[0]
    if n <= 4 * order + 4:
        return np.array([1.0])
    e = e - e.mean(axis=0)
    # rows: e[n-1..n-p] -> e[n], every column stacked
    X = np.concatenate([np.column_stack([e[order - k - 1:n - k - 1, c] for k in range(order)])
                        for c in range(e.shape[1])])
    target = np.concatenate([e[order:, c] for c in range(e.shape[1])])
    if not np.any(target):
        return np.array([1.0])
    coef, *_ = np.linalg.lstsq(X, target, rcond=None)
    return np.concatenate([[1.0], -coef])


def whiten(x: np.ndarray, a: np.ndarray) -> np.ndarray:
    """The record ``x`` [N] (uniform grid, NaN = missing) through the FIR filter ``a``:
    ``Σ_k a[k] x[n - k]``, NaN where any of its inputs is missing or before the record."""
    x = np.asarray(x, float)
    x2 = x[:, None] if x.ndim == 1 else x
    ok = np.all(np.isfinite(x2), axis=1)
    filled = np.where(ok[:, None], x2, 0.0)
    n, p = x2.shape[0], a.size - 1
    out = np.column_stack([np.convolve(filled[:, c], a)[:n] for c in range(x2.shape[1])])
    bad = np.convolve((~ok).astype(float), np.ones(p + 1))[:n] > 0.5
    bad[:min(p, n)] = True
    out[bad] = np.nan
    return out[:, 0] if x.ndim == 1 else out


def grid_residual(g_log: np.ndarray, xs: np.ndarray, g_cell: np.ndarray, ys: np.ndarray,
                  offset_s: float, drift: float = 0.0) -> np.ndarray:
    """The residual of the log record ``xs`` (on the grid ``g_log`` [s]) against
    ``α + β y`` of the cell record ``ys`` (grid ``g_cell`` [s, cell clock]) read at
    ``g + offset_s + drift (g - g_mid)`` (``offset_s`` [s] the offset at the middle
    ``g_mid`` of the log grid, ``drift`` [-]), each column with its own ``α, β``, over the
    samples where both are known: (k, c), empty when they barely overlap."""
    xs2 = xs[:, None] if xs.ndim == 1 else xs
    ys2 = ys[:, None] if ys.ndim == 1 else ys
    tc = g_log + offset_s + drift * (g_log - 0.5 * (g_log[0] + g_log[-1]))
    yo = np.column_stack([np.interp(tc, g_cell, ys2[:, c], left=np.nan, right=np.nan)
                          for c in range(ys2.shape[1])])
    ok = np.all(np.isfinite(yo), axis=1) & np.all(np.isfinite(xs2), axis=1)
    idx = np.flatnonzero(ok)
    if idx.size < 16:
        return np.zeros((0, xs2.shape[1]))
    e = np.empty((idx.size, xs2.shape[1]))
    for c in range(xs2.shape[1]):
        A = np.column_stack([np.ones(idx.size), yo[idx, c]])
        coef, *_ = np.linalg.lstsq(A, xs2[idx, c], rcond=None)
        e[:, c] = xs2[idx, c] - A @ coef
    return e


@dataclass(frozen=True)
class WhitenedSearch:
    """The correlation search on the whitened records (:func:`whitened_search`).

    Attributes
    ----------
    a : ndarray (p + 1,)  the prediction-error filter of the residual at the search's offset
    t_log_s, x : ndarray  the whitened log record on its grid [s, log clock] (finite part)
    t_cell_s, y : ndarray  the whitened cell record on its grid [s, cell clock]
    offsets_s, r : ndarray  offset [s] and coverage-weighted correlation of every lag
    i : int  the best lag
    offset_s : float [s]  the best offset (parabola through the three lags there)
    """

    a: np.ndarray
    t_log_s: np.ndarray
    x: np.ndarray
    t_cell_s: np.ndarray
    y: np.ndarray
    offsets_s: np.ndarray
    r: np.ndarray
    i: int
    offset_s: float


def whitened_search(t_log: np.ndarray, x: np.ndarray, t_cell: np.ndarray, y: np.ndarray,
                    fs: float, offset_s: float, min_overlap_fraction: float, iters: int = 2,
                    order: int | None = None, drift: float = 0.0, grids: tuple | None = None
                    ) -> WhitenedSearch | None:
    """The masked NCC of the two records whitened by the colour of their residual.

    Both records go on grids of rate ``fs`` [Hz] (log clock, cell clock).  The residual of
    the log record against the cell record at ``offset_s`` [s] (at the log grid's middle)
    and ``drift`` [-] (:func:`grid_residual`)
    gives the prediction-error filter (:func:`prediction_error_filter`, of ``order`` lags,
    default :func:`ar_order`); both records through it are correlated at every lag (the coverage
    weighting of the plain search) and the best lag gives the next offset; ``iters``
    rounds.  None when the whitened records do not correlate at any lag.  ``grids``: the
    records on those grids when made already (:func:`~hexaid.report.align_search._on_grids`
    of the same records and ``fs``; never changed here).
    """
    gl, xs, gc, ys = _on_grids(t_log, x, t_cell, y, fs) if grids is None else grids
    order = ar_order(fs) if order is None else int(order)
    min_ov = max(int(min_overlap_fraction * min(gl.size, gc.size)), 16)
    o = float(offset_s)
    found = None
    for _ in range(iters):
        a = prediction_error_filter(grid_residual(gl, xs, gc, ys, o, drift), order)
        xw, yw = whiten(xs, a), whiten(ys, a)
        lags, r, cover = masked_ncc(xw, yw, min_overlap=min_ov)
        rc = r * cover
        if not np.any(np.isfinite(rc)):
            return None
        off = gc[0] - gl[0] + lags / fs
        i = int(np.nanargmax(rc))
        o = float(off[i] + _parabola_frac(rc, i) / fs)
        found = (a, xw, yw, off, rc, i)
    a, xw, yw, off, rc, i = found
    okx, oky = np.all(np.isfinite(xw), axis=1), np.all(np.isfinite(yw), axis=1)
    return WhitenedSearch(a=a, t_log_s=gl[okx], x=xw[okx], t_cell_s=gc[oky], y=yw[oky],
                          offsets_s=off, r=rc, i=i, offset_s=o)
