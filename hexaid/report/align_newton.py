"""Newton steps for the clock alignment's refinement: the correlation of the log record
with the cell record's cubic spline, and its first and second derivatives in the offset
(and the drift), in closed form.

The correlation at mapped times ``tc = offset + (1 + drift) t`` is

    r = A / √(S C),   A = Σ x̃ b,   C = Σ (b - b̄)²,   S = Σ x̃²

over the log samples whose mapped times fall in the cell record (``x̃`` the log record
about its mean there, ``b`` the spline at ``tc``, columns pooled).  The spline's own
derivatives give ``∂b/∂offset = b'`` and ``∂b/∂drift = t b'`` (and ``b''``, ``t b''``,
``t² b''`` for the second), so a Newton step needs one evaluation of the spline and its
two derivatives where a derivative-free search (Brent, Nelder-Mead) evaluates the
correlation 15-130 times.  Newton's maximum is the same local maximum, found to rounding
instead of to the search's tolerance (1 µs for Brent's ``xatol``, 10 µs and 0.01 ppm for the
Nelder-Mead simplex).

Times are in seconds, drifts are fractions (1e-6 per ppm), forces in newtons.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

__all__ = ["SplineDerivatives", "correlation_derivatives", "newton_maximum"]


class SplineDerivatives:
    """A cubic spline's value and first two derivatives at many points at once.

    Parameters
    ----------
    breaks : ndarray (k + 1,) [s]
        The spline's breakpoints, increasing (``scipy.interpolate.CubicSpline.x``).
    coefs : ndarray (4, k, c)
        Its local power-basis coefficients, highest power first (``CubicSpline.c``).
    """

    def __init__(self, breaks: np.ndarray, coefs: np.ndarray):
        self.x = np.asarray(breaks, float)
        c = coefs.shape[2]
        # each coefficient of each column as its own contiguous array: gathering 1-D arrays
        # (np.take) is about 5 times faster than gathering rows of a 2-D one
        self.coefs = [[np.ascontiguousarray(coefs[j, :, col], dtype=float) for j in range(4)]
                      for col in range(c)]
        self.c = c
        h = np.diff(self.x)
        self.h = float(np.median(h))
        # breakpoints at one step (to rounding): the interval by arithmetic, not by search
        self.uniform = bool(np.max(np.abs(h - self.h)) <= 1e-9 * self.h)

    def interval(self, tc: np.ndarray) -> np.ndarray:
        """Index of the interval holding each of the times ``tc`` [s] (within the breaks)."""
        k = self.x.size - 2
        if self.uniform:
            i = _clip_index(np.floor((tc - self.x[0]) * (1.0 / self.h)).astype(np.intp), k)
            # a time within rounding of a break may land in the neighbouring interval; the
            # cubic pieces meet there with equal value and two derivatives, so it is exact
            # to rounding either way
            return i
        return _clip_index(np.searchsorted(self.x, tc, side="right") - 1, k)

    def values(self, tc: np.ndarray) -> np.ndarray:
        """The spline at the times ``tc`` (n,) [s], (n, c): ``CubicSpline(tc)`` (without
        extrapolation) bit for bit, by scipy's own arithmetic (:class:`scipy.interpolate.PPoly`:
        the interval ``x[i] <= t < x[i + 1]``, the last one at the end, and the powers of
        ``t - x[i]`` summed from the constant term up), NaN outside the breaks.

        PPoly searches each time's interval from the last one's; for the times of many
        offsets at once, each a step away from the last (:meth:`_Objective.r_many`), most
        searches ran the whole bisection (about 90 ns a point against 35 here, issue 18).
        On uniform breaks the interval comes by arithmetic, corrected by one where the
        time is within rounding of a break; on uneven ones by a search."""
        tc = np.asarray(tc, dtype=float)
        x, k = self.x, self.x.size - 2
        with np.errstate(invalid="ignore"):         # a NaN time: any interval (NaN below)
            i = self.interval(tc)
        if self.uniform:
            i -= tc < x[i]                      # within rounding of a break: PPoly's side
            i += (tc >= x[i + 1]) & (i < k)
            _clip_index(i, k)
        s = tc - x[i]
        s2 = s * s
        s3 = s2 * s
        cols = []
        for co in self.coefs:
            v = np.take(co[3], i)
            v += 0.0                                # PPoly's sum starts at 0.0 (no -0.0)
            for cj, p in ((co[2], s), (co[1], s2), (co[0], s3)):
                term = np.take(cj, i)
                term *= p
                v += term                           # (((0 + c3) + c2 s) + c1 s²) + c0 s³
            cols.append(v)
        out = cols[0][:, None] if self.c == 1 else np.column_stack(cols)
        outside = ~((tc >= x[0]) & (tc <= x[-1]))    # NaN times too
        if outside.any():
            out[outside] = np.nan
        return out

    def __call__(self, tc: np.ndarray, order: int = 2) -> tuple[np.ndarray, ...]:
        """``(b, b', b'')`` at the times ``tc`` (n,) [s], each (n, c); ``(b, b')`` with
        ``order`` 1."""
        i = self.interval(tc)
        dx = tc - self.x[i]
        cols = [self._column(co, i, dx, order) for co in self.coefs]
        if self.c == 1:
            return tuple(v[:, None] for v in cols[0])
        return tuple(np.column_stack([col[j] for col in cols]) for j in range(order + 1))

    @staticmethod
    def _column(co: list[np.ndarray], i: np.ndarray, dx: np.ndarray, order: int
                ) -> tuple[np.ndarray, ...]:
        """One column's value and ``order`` derivatives from its coefficients ``co`` at the
        intervals ``i`` and offsets ``dx`` [s] into them (Horner's rule, in place)."""
        c0, c1, c2, c3 = (np.take(cj, i) for cj in co)
        b = c0 * dx
        b += c1
        b *= dx
        b += c2
        b *= dx
        b += c3                                  # ((c0 dx + c1) dx + c2) dx + c3
        c1 *= 2.0
        b1 = 3.0 * c0
        b1 *= dx
        b1 += c1
        b1 *= dx
        b1 += c2                                 # (3 c0 dx + 2 c1) dx + c2
        if order < 2:
            return b, b1
        c0 *= 6.0
        c0 *= dx
        c0 += c1                                 # 6 c0 dx + 2 c1
        return b, b1, c0


def _clip_index(i: np.ndarray, k: int) -> np.ndarray:
    """``i`` (integers) clipped to ``0 .. k`` in place (``np.clip``'s checks cost more than
    the work on short arrays)."""
    np.minimum(i, k, out=i)
    np.maximum(i, 0, out=i)
    return i


def correlation_derivatives(xc: np.ndarray, saa: float, b: np.ndarray, d1: list[np.ndarray],
                            d2: dict[tuple[int, int], np.ndarray]
                            ) -> tuple[float, np.ndarray, np.ndarray]:
    """The correlation ``r = Σ xc b / √(saa Σ (b - b̄)²)`` with its gradient and Hessian.

    Parameters
    ----------
    xc : ndarray (n, c)
        The log record about its mean over the samples used.
    saa : float
        ``Σ xc²``.
    b : ndarray (n, c)
        The cell record's spline at the mapped times.
    d1 : list of ndarray (n, c)
        ``∂b/∂p_j`` for each parameter ``p_j``.
    d2 : dict of ndarray (n, c)
        ``∂²b/∂p_j∂p_k`` for ``j <= k``.

    Returns
    -------
    r : float
    grad : ndarray (p,)
    hess : ndarray (p, p)
        NaN when the records do not vary.
    """
    p = len(d1)
    bc = b - b.mean(axis=0)
    A = float(np.sum(xc * b))
    C = float(np.sum(bc * bc))
    if not (C > 0 and saa > 0):
        return float("nan"), np.full(p, np.nan), np.full((p, p), np.nan)
    Aj = np.array([float(np.sum(xc * d)) for d in d1])
    Cj = np.array([2.0 * float(np.sum(bc * d)) for d in d1])
    dc = [d - d.mean(axis=0) for d in d1]
    g = 1.0 / math.sqrt(saa * C)                 # r = A g; g' = -g/(2C), g'' = 3g/(4C²)
    r = A * g
    grad = g * (Aj - 0.5 * A * Cj / C)
    hess = np.empty((p, p))
    for j in range(p):
        for k in range(j, p):
            Ajk = float(np.sum(xc * d2[j, k]))
            Cjk = 2.0 * float(np.sum(dc[j] * d1[k])) + 2.0 * float(np.sum(bc * d2[j, k]))
            hess[j, k] = hess[k, j] = g * (Ajk - 0.5 * (Aj[j] * Cj[k] + Aj[k] * Cj[j]) / C
                                           + A * (0.75 * Cj[j] * Cj[k] / C ** 2 - 0.5 * Cjk / C))
    return r, grad, hess


def newton_maximum(derivs: Callable[[np.ndarray], tuple[float, np.ndarray, np.ndarray]],
                   p0, lo, hi, tol, max_move=np.inf, max_iter: int = 30) -> np.ndarray | None:
    """The local maximum of a smooth function from ``p0`` by Newton's steps in the box
    ``[lo, hi]``, or None when the steps do not settle (a Hessian not negative definite,
    ``max_iter`` steps, a non-finite value, a point farther than ``max_move`` from
    ``p0`` in any component): the caller then searches as before.

    ``derivs(p)`` gives ``(f, grad, hess)``; the steps stop when every component moves by
    less than ``tol`` (same units as ``p``).  A step that would leave the box is cut at its
    edge; a maximum on the edge (the gradient still pointing out after the cut) is
    returned there.
    """
    p0 = np.array(p0, float)
    p = p0.copy()
    for _ in range(max_iter):
        f, grad, hess = derivs(p)
        if not (np.isfinite(f) and np.all(np.isfinite(grad)) and np.all(np.isfinite(hess))):
            return None
        try:
            np.linalg.cholesky(-hess)
        except np.linalg.LinAlgError:
            return None
        step = -np.linalg.solve(hess, grad)
        new = np.clip(p + step, lo, hi)
        moved = np.abs(new - p)
        p = new
        if np.any(np.abs(p - p0) > max_move):
            return None
        if np.all(moved < tol):
            return p
    return None
