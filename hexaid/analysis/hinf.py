"""``‖Q Δ‖∞`` evaluated exactly, for ``Δ = e^{-s T_d} - 1`` and the Q-filter of eq. 11.

Q depends on ``τ s`` only, so everything is computed in normalised frequency ``x = ω τ``
with ``r = T_d / τ`` (:class:`NormQ`, :mod:`hexaid.analysis.tau` explains the scaling).
The peak of ``|Q Δ(jx)|`` is found by a frequency search with local refinement and
certified by a branch-and-bound on a rigorous derivative bound: the true supremum is at
most the reported peak plus ``error_bound``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from numpy.polynomial import polynomial as npoly
from scipy.optimize import minimize_scalar

from hexaid.errors import InputError

__all__ = ["HinfPeak", "hinf_q_delta", "NormQ", "norm_q", "abs2_poly", "positive_roots",
           "hinf_norm", "below_for_certain", "positive"]


# --------------------------------------------------------------------------- Q in x = ωτ
@dataclass(frozen=True)
class NormQ:
    """``Q̃(σ) = N(σ) / D(σ)`` with ``σ = τ s`` (τ = 1); coefficients ascending."""

    num: np.ndarray      # b_0 .. b_k
    den: np.ndarray      # a_0 .. a_{l-1}, 1
    zeros: np.ndarray
    poles: np.ndarray

    @property
    def order(self) -> int:
        return len(self.den) - 1

    def q(self, x: np.ndarray) -> np.ndarray:
        s = 1j * np.asarray(x, dtype=float)
        return npoly.polyval(s, self.num) / npoly.polyval(s, self.den)

    def tail_q(self, x_lo: float) -> float:
        """Upper bound of ``|Q̃(jx)|`` for all ``x >= x_lo`` (needs ``x_lo > max|p|``)."""
        pz = np.abs(self.zeros)
        pp = np.abs(self.poles)
        return float(abs(self.num[-1]) * np.prod(x_lo + pz) / np.prod(x_lo - pp))


def norm_q(a: Sequence[float], b: Sequence[float] | None) -> NormQ:
    """Validate eq. 11's coefficients (through :func:`qfilter`) and require a stable Q."""
    from hexaid.core.models import qfilter_coeffs

    try:
        a_f = [float(v) for v in a]
        b_f = None if b is None else [float(v) for v in b]
    except (TypeError, ValueError):
        raise InputError(f"Q-filter coefficients a={a!r}, b={b!r} must be numbers") from None
    if not all(math.isfinite(v) for v in a_f + (b_f or [])):
        raise InputError(f"Q-filter coefficients a={a_f}, b={b_f} must be finite")
    num, den = qfilter_coeffs(1.0, a_f, b_f)       # validates b_0 = a_0, k < l
    num = np.asarray(num, dtype=float)[::-1]
    den = np.asarray(den, dtype=float)[::-1]
    num = np.trim_zeros(num, "b")
    if num.size == 0 or num[0] == 0:
        raise InputError(f"Q-filter a_0={a_f[0]} must be non-zero (Q(0) = 1)")
    poles = npoly.polyroots(den) if den.size > 1 else np.zeros(0, complex)
    if poles.size and np.max(poles.real) >= 0:
        raise InputError(
            f"Q-filter a={a_f} is not stable (pole at σ={_fmt_c(poles[np.argmax(poles.real)])}"
            " in τs units); the DOB needs a stable Q"
        )
    zeros = npoly.polyroots(num) if num.size > 1 else np.zeros(0, complex)
    return NormQ(num=num, den=den, zeros=np.asarray(zeros, complex),
                  poles=np.asarray(poles, complex))


def _fmt_c(z: complex) -> str:
    return f"{z.real:.4g}{z.imag:+.4g}j"


def abs2_poly(c: np.ndarray) -> np.ndarray:
    """Coefficients (ascending, in x) of ``|P(jx)|²`` for the real polynomial ``P``."""
    cj = np.asarray(c, complex) * (1j ** np.arange(len(c)))
    return np.real(npoly.polymul(cj, np.conj(cj)))


def positive_roots(c: np.ndarray) -> np.ndarray:
    """Sorted positive real roots of the real polynomial ``c`` (ascending), Newton-polished."""
    c = np.trim_zeros(np.asarray(c, float), "b")
    if c.size < 2:
        return np.zeros(0)
    roots = npoly.polyroots(c)
    scale = np.maximum(1.0, np.abs(roots))
    cand = np.sort(roots[(np.abs(roots.imag) <= 1e-6 * scale) & (roots.real > 0)].real)
    dc = npoly.polyder(c)
    out = []
    for x in cand:
        for _ in range(4):
            d = npoly.polyval(x, dc)
            if d == 0:
                break
            step = npoly.polyval(x, c) / d
            if not math.isfinite(step) or abs(step) > 1e-3 * max(1.0, abs(x)):
                break
            x -= step
        out.append(x)
    return np.asarray(out)


# --------------------------------------------------------------------------- ‖Q Δ‖∞
@dataclass(frozen=True)
class HinfPeak:
    """``‖Q Δ‖∞`` for one τ and T_d.

    Attributes
    ----------
    peak : float [-]
        The largest ``|Q(jω) Δ(jω)|`` found (an attained value, so a lower bound of the sup).
    omega_peak_rad_s : float [rad/s]
        Where it is attained.
    error_bound : float [-]
        Certified: ``sup_ω |Q Δ(jω)| <= peak + error_bound`` (up to floating-point rounding).
    tau_s : float [s]
    T_d_s : float [s]
    """

    peak: float
    omega_peak_rad_s: float
    error_bound: float
    tau_s: float
    T_d_s: float


def _loo(m: np.ndarray, drop: int) -> np.ndarray:
    """Row sums of the products of ``m`` with ``drop`` (1 or 2, ordered) factors left out."""
    n = m.shape[1]
    if n < drop:
        return np.zeros(m.shape[0])
    out = np.zeros(m.shape[0])
    for i in range(n):
        if drop == 1:
            out += np.prod(np.delete(m, i, axis=1), axis=1)
            continue
        for k in range(n):
            if k != i:
                out += np.prod(np.delete(m, [i, k], axis=1), axis=1)
    return out


def _interval_bounds(q: NormQ, r: float, xa: np.ndarray, xb: np.ndarray,
                     fa: np.ndarray, fb: np.ndarray) -> np.ndarray:
    """Rigorous upper bound of ``f(x) = |g(x)|``, ``g = Q̃(jx) Δ``, on each ``[xa, xb]``.

    With ``Q̃ = c ∏(σ - z) / ∏(σ - p)`` and the segment ``{jx : xa <= x <= xb}``:
    ``|jx - z|`` is convex in x (its max is at an end); the min distance of a pole to the
    segment is exact.  That bounds ``|Q̃|``, ``|Q̃'|``, ``|Q̃''|`` (through ``N``, ``D`` and
    their derivatives, products of root distances), and with ``|Δ| <= min(2, r xb)``,
    ``|dΔ/dx| = r``, ``|d²Δ/dx²| = r²`` it bounds ``|g'| <= Λ`` and ``|g''| <= Γ``.  Two
    bounds follow and the smaller is returned:
    ``f <= (fa + fb)/2 + Λ h/2`` (Lipschitz) and, since ``(f²)'' <= M = 2Γ|g| + 2Λ²``,
    ``f² <= max(fa², fb²) + M h²/8`` (curvature), ``h = xb - xa``.
    """
    xa = xa[:, None]
    xb = xb[:, None]
    z, p = q.zeros[None, :], q.poles[None, :]
    dz = np.maximum(np.abs(1j * xa - z), np.abs(1j * xb - z))          # max |jx - z|
    dpmax = np.maximum(np.abs(1j * xa - p), np.abs(1j * xb - p))
    dist_im = np.maximum(0.0, np.maximum(xa - p.imag, p.imag - xb))
    dpmin = np.hypot(p.real, dist_im)                                  # min |jx - p|
    cn = abs(q.num[-1])
    n0, n1, n2 = cn * np.prod(dz, axis=1), cn * _loo(dz, 1), cn * _loo(dz, 2)
    d0, d1, d2 = np.prod(dpmin, axis=1), _loo(dpmax, 1), _loo(dpmax, 2)
    q0 = n0 / d0
    q1 = n1 / d0 + n0 * d1 / d0**2
    q2 = n2 / d0 + 2 * n1 * d1 / d0**2 + n0 * d2 / d0**2 + 2 * n0 * d1**2 / d0**3
    xb1 = xb[:, 0]
    h = xb1 - xa[:, 0]
    dmax = np.minimum(2.0, r * xb1)
    g0 = q0 * dmax
    g1 = q1 * dmax + q0 * r
    g2 = q2 * dmax + 2 * q1 * r + q0 * r * r
    lip = 0.5 * (fa + fb) + 0.5 * g1 * h
    curv = np.sqrt(np.maximum(fa, fb) ** 2 + (2 * g2 * g0 + 2 * g1**2) * h * h / 8.0)
    return np.minimum(np.minimum(lip, curv), g0)


def below_for_certain(q: NormQ, r: float, level: float, margin: float = 1e-6) -> bool:
    """Whether ``sup_x |Q̃(jx)| 2|sin(r x/2)| < level`` (:func:`hinf_norm`'s function) is
    certain from a coarse grid: the rigorous bounds of its branch and bound
    (:func:`_interval_bounds`) on 513 nodes up to an ``X`` above which the tail bound
    ``2 |Q̃(jx)|`` is below the level as well, all below ``level - margin``.

    About a tenth of :func:`hinf_norm`'s cost, for a caller that needs only the side of the
    level (:func:`hexaid.analysis.tau.tau_min_small_gain`'s scan, issue 18): True is then
    certain (so :func:`hinf_norm`'s peak, an attained value, is below the level too);
    False says nothing.  Only for a strictly proper Q (else the tail never falls)."""
    if len(q.num) >= len(q.den):
        return False
    pmax = float(np.max(np.abs(q.poles))) if q.poles.size else 1.0
    x_tail = 2.0 * pmax
    while 2.0 * q.tail_q(x_tail) >= level - margin:
        x_tail *= 2.0
        if x_tail > 1e6 * pmax:
            return False
    x = np.unique(np.concatenate([[0.0], np.geomspace(1e-6 * x_tail, x_tail, 256),
                                  np.linspace(0.0, x_tail, 257)]))
    fx = np.abs(q.q(x)) * 2.0 * np.abs(np.sin(0.5 * r * x))
    ub = _interval_bounds(q, r, x[:-1], x[1:], fx[:-1], fx[1:])
    return bool(np.max(ub) < level - margin)


def hinf_norm(q: NormQ, r: float, tol: float = 1e-9) -> tuple[float, float, float]:
    """(peak, x_peak, error_bound) of ``sup_x |Q̃(jx)| 2|sin(r x/2)|``, ``x = ωτ``, ``r = T_d/τ``."""

    def f(x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, float)
        return np.abs(q.q(x)) * 2.0 * np.abs(np.sin(0.5 * r * x))

    pmax = float(np.max(np.abs(q.poles))) if q.poles.size else 1.0
    x_hi = max(4.0 * pmax, 20.0 / r, 10.0)
    period = 2.0 * np.pi / r
    # dense grid: log-spaced (resolves Q) + linear (resolves the lobes of Δ)
    n_lin = int(min(200_000, 16 * x_hi / period + 2))
    x = np.unique(np.concatenate([
        [0.0], np.geomspace(1e-6 * min(1.0, period), x_hi, 1200), np.linspace(0, x_hi, n_lin)]))
    fx = f(x)
    i0 = int(np.argmax(fx))
    best, xbest = float(fx[i0]), float(x[i0])
    # tail: for x >= X, f <= 2 |Q̃| <= 2 tail_q(X); extend X until the tail is below best
    x_tail = max(x_hi, 2.0 * pmax)
    while 2.0 * q.tail_q(x_tail) > best + tol:
        x_new = 2.0 * x_tail
        if x_new > 1e12:
            raise InputError("‖QΔ‖∞: the Q-filter does not roll off (is it proper?)")
        seg = np.geomspace(x_tail, x_new, 200)[1:]
        seg = np.unique(np.concatenate([seg, np.arange(x_tail, x_new, period / 8)[1:]])
                        ) if (x_new - x_tail) / period < 50_000 else seg
        x, fx = np.concatenate([x, seg]), np.concatenate([fx, f(seg)])
        x_tail = x_new
    order = np.argsort(x)
    x, fx = x[order], fx[order]
    if fx.max() > best:
        i0 = int(np.argmax(fx))
        best, xbest = float(fx[i0]), float(x[i0])
    tail = 2.0 * q.tail_q(x_tail)
    # bounded scalar refinement on the highest local maxima of the grid
    inner = np.arange(1, len(x) - 1)
    is_max = (fx[inner] >= fx[inner - 1]) & (fx[inner] >= fx[inner + 1])
    peaks = inner[is_max]
    for i in peaks[np.argsort(fx[peaks])[::-1][:8]]:
        res = minimize_scalar(lambda v: -float(f(np.array([v]))[0]), bounds=(x[i - 1], x[i + 1]),
                              method="bounded", options={"xatol": 1e-13 * max(1.0, x[i])})
        if -res.fun > best:
            best, xbest = float(-res.fun), float(res.x)
    # branch and bound: certify that no interval can exceed best + tol
    xa, xb, fa, fb = x[:-1], x[1:], fx[:-1], fx[1:]
    worst = tail
    for _ in range(80):
        ub = _interval_bounds(q, r, xa, xb, fa, fb)
        open_ = ub > best + tol
        if not open_.any():
            worst = max(worst, float(ub.max(initial=0.0)))
            break
        worst = max(worst, float(ub[~open_].max(initial=0.0)))
        xa, xb, fa, fb = xa[open_], xb[open_], fa[open_], fb[open_]
        k = 8
        tt = np.linspace(0.0, 1.0, k + 1)
        nodes = xa[:, None] + (xb - xa)[:, None] * tt[None, :]
        fn = np.empty_like(nodes)
        fn[:, 0], fn[:, -1] = fa, fb
        fn[:, 1:-1] = f(nodes[:, 1:-1])
        j = np.unravel_index(int(np.argmax(fn)), fn.shape)
        if fn[j] > best:
            best, xbest = float(fn[j]), float(nodes[j])
        xa, xb = nodes[:, :-1].ravel(), nodes[:, 1:].ravel()
        fa, fb = fn[:, :-1].ravel(), fn[:, 1:].ravel()
    else:  # did not converge: report the honest (larger) bound
        worst = max(worst, float(_interval_bounds(q, r, xa, xb, fa, fb).max()))
    return best, xbest, max(0.0, worst - best)


def hinf_q_delta(tau_s: float, T_d_s: float, a: Sequence[float] = (1.0, 2.0),
                 b: Sequence[float] | None = None, tol: float = 1e-9) -> HinfPeak:
    """``‖Q Δ‖∞`` for ``Δ = e^{-s T_d} - 1`` and the Q-filter of eq. 11, evaluated exactly.

    Parameters
    ----------
    tau_s : float [s]
        Q-filter time constant τ.
    T_d_s : float [s]
        Unmodelled delay T_d.
    a, b : sequence of float
        Q-filter coefficients, as :func:`hexaid.core.models.qfilter`.
    tol : float [-]
        Target of the certified error bound (the search refines until no frequency
        interval can exceed the peak by more than ``tol``).

    Returns
    -------
    HinfPeak
        ``peak <= sup |QΔ| <= peak + error_bound``.

    Examples
    --------
    >>> h = hinf_q_delta(0.25, 0.1)
    >>> round(h.peak, 4), h.error_bound < 1e-8
    (0.1987, True)
    """
    tau_s, T_d_s = positive(tau_s, "tau_s"), positive(T_d_s, "T_d_s")
    q = norm_q(a, b)
    peak, x_pk, err = hinf_norm(q, T_d_s / tau_s, tol)
    return HinfPeak(peak=peak, omega_peak_rad_s=x_pk / tau_s, error_bound=err,
                    tau_s=tau_s, T_d_s=T_d_s)


def positive(v: Any, name: str) -> float:
    """``v`` as a positive finite float, else an :class:`InputError` naming ``name``."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise InputError(f"{name}={v!r} is not a number") from None
    if not (math.isfinite(f) and f > 0):
        raise InputError(f"{name}={v!r} must be a positive finite number")
    return f
