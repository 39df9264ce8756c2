"""The admissible range of the Q-filter time constant τ (section V of the paper).

Three bounds on τ for the delay uncertainty ``Δ(s) = e^{-s T_d} - 1`` (eq. 22) and a
Q-filter of eq. 11 (any order and coefficients, :func:`hexaid.core.models.qfilter`):

``tau_min_small_gain``
    The least τ above which ``‖Q Δ‖∞ < 1`` (eq. 24), with ``‖Q Δ‖∞`` evaluated exactly:
    a frequency search with local refinement, certified by a branch-and-bound on a
    rigorous derivative bound of ``|Q Δ(jω)|`` (the true supremum is at most the reported
    peak plus ``error_bound``).  No Padé approximation anywhere.
``tau_min_exact``
    The exact stability boundary of the characteristic equation ``1 + Q Δ = 0``, i.e.
    of the loop ``L = Q e^{-s T_d} / (1 - Q)``: the τ at which L's phase margin, measured
    at the worst of *all* its gain crossings, reaches zero.
``tau_max``
    The rejection side: the largest τ with ``|1 - Q(jω)| <= ε`` over ``0 <= ω <= 2π f_band``.

Scaling.  Q depends on ``τ s`` only, so with ``x = ω τ`` every quantity depends on
``r = T_d / τ`` alone: ``‖Q Δ‖∞`` is a function of ``τ / T_d``, and both lower bounds are a
constant (depending on the Q coefficients only) times ``T_d``.  The code computes those
constants once in normalised frequency and scales them; the upper bound ``tau_max`` does
not depend on ``T_d`` at all.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Sequence

import numpy as np
from numpy.polynomial import polynomial as npoly
from scipy.optimize import brentq, minimize_scalar

from hexaid.errors import InputError

__all__ = [
    "HinfPeak",
    "TauCheck",
    "TauRange",
    "hinf_q_delta",
    "tau_min_small_gain",
    "tau_min_exact",
    "tau_max_rejection",
    "loop_crossings",
    "count_rhp_roots",
    "tau_range",
    "DEFAULT_EPSILON",
    "DEFAULT_BAND_HZ",
]

#: default rejection tolerance: ``|1 - Q(jω)| <= 0.5`` (disturbance at least halved) [-]
DEFAULT_EPSILON = 0.5
#: default disturbance band edge [Hz]
DEFAULT_BAND_HZ = 1.0


# --------------------------------------------------------------------------- Q in x = ωτ
@dataclass(frozen=True)
class _NormQ:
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


def _norm_q(a: Sequence[float], b: Sequence[float] | None) -> _NormQ:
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
    return _NormQ(num=num, den=den, zeros=np.asarray(zeros, complex),
                  poles=np.asarray(poles, complex))


def _fmt_c(z: complex) -> str:
    return f"{z.real:.4g}{z.imag:+.4g}j"


def _abs2_poly(c: np.ndarray) -> np.ndarray:
    """Coefficients (ascending, in x) of ``|P(jx)|²`` for the real polynomial ``P``."""
    cj = np.asarray(c, complex) * (1j ** np.arange(len(c)))
    return np.real(npoly.polymul(cj, np.conj(cj)))


def _positive_roots(c: np.ndarray) -> np.ndarray:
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


def _interval_bounds(q: _NormQ, r: float, xa: np.ndarray, xb: np.ndarray,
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


def _hinf_norm(q: _NormQ, r: float, tol: float = 1e-9) -> tuple[float, float, float]:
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
    tau_s, T_d_s = _positive(tau_s, "tau_s"), _positive(T_d_s, "T_d_s")
    q = _norm_q(a, b)
    peak, x_pk, err = _hinf_norm(q, T_d_s / tau_s, tol)
    return HinfPeak(peak=peak, omega_peak_rad_s=x_pk / tau_s, error_bound=err,
                    tau_s=tau_s, T_d_s=T_d_s)


def _positive(v: Any, name: str) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise InputError(f"{name}={v!r} is not a number") from None
    if not (math.isfinite(f) and f > 0):
        raise InputError(f"{name}={v!r} must be a positive finite number")
    return f


def _small_gain_ratio(q: _NormQ) -> float:
    """``c = τ / T_d`` above which ``‖Q Δ‖∞ < 1``: the largest root of ``‖QΔ‖∞(c) = 1``.

    ``‖QΔ‖∞ -> 2‖Q‖∞ >= 2`` as ``c -> 0`` and ``-> 0`` as ``c -> ∞``; the scan walks down
    from large c in steps of 10^0.1 and the first sign change is refined by Brent's method.
    """

    def g(c: float) -> float:
        return _hinf_norm(q, 1.0 / c)[0] - 1.0

    c_hi = 1e3
    if g(c_hi) >= 0:
        raise InputError("‖QΔ‖∞ >= 1 even for τ = 1000 T_d: the Q-filter has too much gain")
    for c in np.logspace(3, -4, 71)[1:]:
        gc = g(float(c))
        if gc >= 0:
            return float(brentq(g, float(c), c_hi, xtol=1e-14, rtol=1e-12))
        c_hi = float(c)
    raise InputError("no τ >= 1e-4 T_d gives ‖QΔ‖∞ >= 1; cannot bracket the small-gain bound")


def tau_min_small_gain(T_d_s: float, a: Sequence[float] = (1.0, 2.0),
                       b: Sequence[float] | None = None) -> float:
    """The least τ [s] such that ``‖Q Δ‖∞ < 1`` for every larger τ (eq. 24).

    Root-finding in τ on the exact ``‖Q Δ‖∞`` of :func:`hinf_q_delta`.  Since ``‖QΔ‖∞``
    depends on ``τ / T_d`` only, the result is ``c(a, b) · T_d``.

    Examples
    --------
    >>> round(tau_min_small_gain(0.1), 5)
    0.04182
    """
    return _small_gain_ratio(_norm_q(a, b)) * _positive(T_d_s, "T_d_s")


@dataclass(frozen=True)
class _Crossings:
    x: np.ndarray            # gain crossings of L̃ = Q̃/(1-Q̃), x = ωτ
    phase_rad: np.ndarray    # arg L̃(jx) without delay, in (-π, π]
    r_crit: np.ndarray       # smallest T_d/τ > 0 at which that crossing hits -1


def _crossings(q: _NormQ) -> _Crossings:
    """All gain crossings of ``L̃ = Q̃ / (1 - Q̃)``: roots of ``|N|² - |D - N|² = 0`` in x.

    ``|L|`` does not depend on the delay; at crossing ``x_k`` the delayed phase is
    ``φ_k - r x_k``, which meets ``-π`` first at ``r_k = ((φ_k + π) mod 2π) / x_k``.
    """
    dmn = npoly.polysub(q.den, np.pad(q.num, (0, len(q.den) - len(q.num))))
    xs = _positive_roots(npoly.polysub(_abs2_poly(q.num), _abs2_poly(dmn)))
    s = 1j * xs
    lval = npoly.polyval(s, q.num) / npoly.polyval(s, dmn)
    phase = np.angle(lval)
    r = np.mod(phase + np.pi, 2 * np.pi) / xs
    return _Crossings(x=xs, phase_rad=phase, r_crit=r)


def loop_crossings(tau_s: float, T_d_s: float, a: Sequence[float] = (1.0, 2.0),
                   b: Sequence[float] | None = None) -> list[dict[str, float]]:
    """Gain crossings of ``L(s) = Q e^{-s T_d} / (1 - Q)`` and their phase margins.

    Returns
    -------
    list of dict
        One per crossing ``|L(jω)| = 1``: ``omega_rad_s`` [rad/s], ``phase_deg`` [deg]
        (of L with the delay, wrapped to (-180, 180]), ``phase_margin_deg`` [deg]
        (``phase + 180``, wrapped to (-180, 180]), ``delay_margin_s`` [s] (the extra delay
        that brings this crossing to -1).
    """
    tau_s, T_d_s = _positive(tau_s, "tau_s"), _positive(T_d_s, "T_d_s")
    cr = _crossings(_norm_q(a, b))
    r = T_d_s / tau_s
    out = []
    for x, ph0 in zip(cr.x, cr.phase_rad, strict=True):
        ph = float(np.angle(np.exp(1j * (ph0 - r * x))))
        pm = float(np.angle(np.exp(1j * (ph + np.pi))))
        out.append({"omega_rad_s": float(x / tau_s), "phase_deg": math.degrees(ph),
                    "phase_margin_deg": math.degrees(pm),
                    "delay_margin_s": float(np.mod(ph + np.pi, 2 * np.pi) * tau_s / x)})
    return out


def _exact_ratio(q: _NormQ) -> tuple[float, float]:
    """(c, x_c): stability boundary ``τ = c T_d`` and the crossing ``x_c = ω_c τ`` there."""
    cr = _crossings(q)
    if cr.x.size == 0:
        raise InputError("1 - Q and Q have no gain crossing: cannot locate the boundary")
    k = int(np.argmin(cr.r_crit))
    return 1.0 / float(cr.r_crit[k]), float(cr.x[k])


def tau_min_exact(T_d_s: float, a: Sequence[float] = (1.0, 2.0),
                  b: Sequence[float] | None = None) -> float:
    """The exact stability boundary [s] of ``1 + Q(s) Δ(s) = 0``.

    The closed loop is stable for every τ above it and has a root on the imaginary axis at
    it.  Its characteristic function is the retarded quasi-polynomial
    ``P(s) = D - N + N e^{-s T_d}`` (``Q = N / D``), i.e. ``1 + L`` with
    ``L = Q e^{-s T_d} / (1 - Q)``.  ``|L(jω)|`` does not depend on the delay, so all gain
    crossings ``ω_k τ = x_k`` are the positive roots of the polynomial
    ``|N(jx)|² - |D(jx) - N(jx)|²``; the phase at ``x_k`` falls linearly with
    ``r = T_d / τ`` and meets -180° first at ``r_k = ((φ_k + π) mod 2π) / x_k``.  For
    ``r < min r_k`` no root is on the imaginary axis, and at ``r = 0`` (no delay) ``P = D``
    is stable, so by continuity of the roots the loop is stable for every
    ``τ > T_d / min r_k``.  Counting the RHP poles of L (RHP zeros of 1 - Q, plus the
    integrator that ``b_0 = a_0`` always gives) is not needed on this path;
    :func:`count_rhp_roots` gives the independent Nyquist (argument-principle) count.

    Examples
    --------
    >>> round(tau_min_exact(0.1), 5)
    0.03646
    """
    return _exact_ratio(_norm_q(a, b))[0] * _positive(T_d_s, "T_d_s")


def count_rhp_roots(tau_s: float, T_d_s: float, a: Sequence[float] = (1.0, 2.0),
                    b: Sequence[float] | None = None) -> int:
    """Number of closed-loop roots with ``Re s > 0`` of ``1 + Q Δ = 0`` (argument principle).

    With ``Q = N / D`` of order l the characteristic function ``P = D - N + N e^{-s T_d}``
    behaves like ``D`` on the large right half circle, so ``Z = l/2 - Δarg P(jω)|_0^∞ / π``.
    The phase is unwrapped on a grid fine enough for both Q and the delay; beyond the grid
    end X the remaining phase is added exactly (``arg D`` from its poles, ``arg(P/D)``
    returns to 0 since ``|P/D - 1| < 1`` there).  Equivalent to the Nyquist criterion for
    L = Q e^{-sT_d}/(1-Q) with its RHP poles counted, but without indenting the integrator.

    Raises
    ------
    InputError
        A root lies (numerically) on the imaginary axis: τ is at the boundary.
    """
    tau_s, T_d_s = _positive(tau_s, "tau_s"), _positive(T_d_s, "T_d_s")
    q = _norm_q(a, b)
    r = T_d_s / tau_s
    pmax = float(np.max(np.abs(q.poles)))
    x_end = 2.0 * pmax + 1.0
    while q.tail_q(x_end) > 0.05:
        x_end *= 2.0
    dmn = npoly.polysub(q.den, np.pad(q.num, (0, len(q.den) - len(q.num))))
    n = int(min(2_000_000, max(20_000, 64 * r * x_end / (2 * np.pi))))
    for _ in range(4):
        x = np.linspace(0.0, x_end, n)
        s = 1j * x
        nv = npoly.polyval(s, q.num)
        p = npoly.polyval(s, dmn) + nv * np.exp(-1j * r * x)
        ph = np.unwrap(np.angle(p))
        if np.max(np.abs(np.diff(ph)), initial=0.0) < 0.3:
            break
        n *= 4
    else:
        raise InputError(f"τ={tau_s} s is at (or numerically on) the stability boundary")
    sx = 1j * x_end
    d_end = npoly.polyval(sx, q.den)
    darg = (ph[-1] - ph[0]) - float(np.angle(p[-1] / d_end)) \
        + float(np.sum(np.pi / 2 - np.angle(sx - q.poles)))
    z = q.order / 2.0 - darg / np.pi
    if abs(z - round(z)) > 0.2:
        raise InputError(f"τ={tau_s} s: root count {z:.2f} is not an integer (a root on the axis)")
    return int(round(z))


# --------------------------------------------------------------------------- rejection
def _rejection_x(q: _NormQ, epsilon: float) -> float:
    """First ``x`` where ``|1 - Q̃(jx)|`` rises above ε (inf if never)."""
    dmn = npoly.polysub(q.den, np.pad(q.num, (0, len(q.den) - len(q.num))))
    poly = npoly.polysub(_abs2_poly(dmn), epsilon**2 * _abs2_poly(q.den))
    for x in _positive_roots(poly):
        if npoly.polyval(x * (1 + 1e-7) + 1e-12, poly) > 0:   # crosses, not just touches
            return float(x)
    return math.inf


def tau_max_rejection(epsilon: float = DEFAULT_EPSILON, band_hz: float = DEFAULT_BAND_HZ,
                      a: Sequence[float] = (1.0, 2.0), b: Sequence[float] | None = None
                      ) -> float:
    """The largest τ [s] with ``|1 - Q(jω)| <= ε`` for all ``0 <= ω <= 2π band_hz``.

    ``|1 - Q|`` depends on ``ωτ``; the edge ``x* = ω τ`` is the first positive root of the
    polynomial ``|D - N|² - ε² |D|²`` in x (exact), and ``τ_max = x* / (2π band_hz)``.
    ``inf`` when ``|1 - Q|`` never exceeds ε.

    Parameters
    ----------
    epsilon : float [-]
        Allowed residual of the disturbance (0.5: rejected at least by half).
    band_hz : float [Hz]
        Disturbance band edge.

    Examples
    --------
    >>> round(tau_max_rejection(0.5, 1.0), 6)
    0.042219
    """
    epsilon = _positive(epsilon, "epsilon")
    band_hz = _positive(band_hz, "band_hz")
    return _rejection_x(_norm_q(a, b), epsilon) / (2.0 * np.pi * band_hz)


# --------------------------------------------------------------------------- result
@dataclass(frozen=True)
class TauCheck:
    """One τ judged against the bounds (e.g. the vehicle's ``[dob] tau``).

    Attributes
    ----------
    tau_s : float [s]
    hinf : HinfPeak
        ``‖Q Δ‖∞`` at this τ.
    small_gain_ok : bool
        ``peak + error_bound < 1`` (eq. 24 certified).
    stable_exact : bool
        τ above the exact boundary (the closed loop with the delay is stable).
    rejection_max : float [-]
        ``max |1 - Q(jω)|`` over the band.
    rejection_ok : bool
        ``rejection_max <= ε``.
    """

    tau_s: float
    hinf: HinfPeak
    small_gain_ok: bool
    stable_exact: bool
    rejection_max: float
    rejection_ok: bool


@dataclass(frozen=True)
class TauRange:
    """The admissible Q-filter time constants for one delay T_d.

    Attributes
    ----------
    T_d_s : float [s]
        Unmodelled delay of eq. 25.
    a, b : tuple of float
        Q-filter coefficients of eq. 11.
    tau_min_small_gain_s : float [s]
        Eq. 24 evaluated exactly: ``‖QΔ‖∞ < 1`` for every τ above it.
    tau_min_exact_s : float [s]
        Exact stability boundary of ``1 + QΔ = 0``.
    tau_max_s : float [s]
        Rejection side: ``|1 - Q| <= epsilon`` over ``[0, band_hz]`` for τ up to it (inf:
        any τ).
    conservatism : float [-]
        ``tau_min_small_gain_s / tau_min_exact_s`` (>= 1).
    small_gain_ratio, exact_ratio : float [-]
        The bounds divided by T_d (they scale linearly with it).
    hinf : HinfPeak
        ``‖QΔ‖∞`` at ``tau_min_small_gain_s`` (peak = 1 up to the root-finding tolerance).
    omega_crossing_rad_s : float [rad/s]
        Gain crossing of ``L = Q e^{-sT_d}/(1-Q)`` where it meets -1 at the exact boundary.
    epsilon : float [-]
    band_hz : float [Hz]
    T_d_ci95_s : tuple (lo, hi) or None [s]
    tau_min_small_gain_ci95_s, tau_min_exact_ci95_s, tau_max_ci95_s : tuple or None [s]
        The T_d interval mapped through each bound (monotone in T_d; tau_max does not
        depend on T_d).
    empty : bool
        No τ is both certified by eq. 24 and within the rejection bound
        (``tau_max_s <= tau_min_small_gain_s``).
    empty_exact : bool
        Same with the exact boundary (``tau_max_s <= tau_min_exact_s``).
    check : TauCheck or None
        The τ given to :func:`tau_range`, judged.
    """

    T_d_s: float
    a: tuple[float, ...]
    b: tuple[float, ...]
    tau_min_small_gain_s: float
    tau_min_exact_s: float
    tau_max_s: float
    conservatism: float
    small_gain_ratio: float
    exact_ratio: float
    hinf: HinfPeak
    omega_crossing_rad_s: float
    epsilon: float
    band_hz: float
    T_d_ci95_s: tuple[float, float] | None
    tau_min_small_gain_ci95_s: tuple[float, float] | None
    tau_min_exact_ci95_s: tuple[float, float] | None
    tau_max_ci95_s: tuple[float, float] | None
    empty: bool
    empty_exact: bool
    check: TauCheck | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict; the DESIGN.md keys ``tau_min_small_gain``, ``tau_min_exact``,
        ``tau_max``, ``T_d`` are in seconds (``tau_max`` is None when unbounded)."""
        d: dict[str, Any] = {
            "tau_min_small_gain": self.tau_min_small_gain_s,
            "tau_min_exact": self.tau_min_exact_s,
            "tau_max": self.tau_max_s if math.isfinite(self.tau_max_s) else None,
            "T_d": self.T_d_s,
            "units": "s",
            "a": list(self.a),
            "b": list(self.b),
            "conservatism": self.conservatism,
            "small_gain_ratio": self.small_gain_ratio,
            "exact_ratio": self.exact_ratio,
            "hinf": asdict(self.hinf),
            "omega_crossing_rad_s": self.omega_crossing_rad_s,
            "epsilon": self.epsilon,
            "band_hz": self.band_hz,
            "admissible": None if self.empty else
            [self.tau_min_small_gain_s, self.tau_max_s if math.isfinite(self.tau_max_s)
             else None],
            "empty": self.empty,
            "empty_exact": self.empty_exact,
            "ci95": {
                "T_d": _lst(self.T_d_ci95_s),
                "tau_min_small_gain": _lst(self.tau_min_small_gain_ci95_s),
                "tau_min_exact": _lst(self.tau_min_exact_ci95_s),
                "tau_max": _lst(self.tau_max_ci95_s),
            },
        }
        if self.check is not None:
            c = asdict(self.check)
            d["check"] = c
        return d


def _lst(t: tuple[float, float] | None) -> list[float | None] | None:
    if t is None:
        return None
    return [v if math.isfinite(v) else None for v in t]


def tau_range(T_d_s: float, a: Sequence[float] = (1.0, 2.0), b: Sequence[float] | None = None,
              epsilon: float = DEFAULT_EPSILON, band_hz: float = DEFAULT_BAND_HZ,
              T_d_ci95: tuple[float, float] | None = None, tau_s: float | None = None
              ) -> TauRange:
    """All τ bounds for one delay: small gain (eq. 24), exact boundary, rejection side.

    Parameters
    ----------
    T_d_s : float [s]
        Unmodelled delay (eq. 25).
    a, b : sequence of float
        Q-filter coefficients of eq. 11 (default the paper's ``a = [1, 2]``).
    epsilon : float [-]
        Rejection tolerance ``|1 - Q| <= ε`` (default 0.5).
    band_hz : float [Hz]
        Disturbance band edge (default 1 Hz); see
        :func:`hexaid.analysis.spectrum.disturbance_band_hz` to take it from a signal.
    T_d_ci95 : (lo, hi) [s], optional
        Interval of T_d (identification); mapped onto each bound.
    tau_s : float [s], optional
        A τ to judge against the bounds (:class:`TauCheck` in ``.check``).

    Returns
    -------
    TauRange

    Examples
    --------
    >>> r = tau_range(0.1)
    >>> round(r.tau_min_small_gain_s, 4), round(r.tau_min_exact_s, 4), r.empty
    (0.0418, 0.0365, False)
    """
    T_d_s = _positive(T_d_s, "T_d_s")
    epsilon = _positive(epsilon, "epsilon")
    band_hz = _positive(band_hz, "band_hz")
    q = _norm_q(a, b)
    c_sg = _small_gain_ratio(q)
    c_ex, x_c = _exact_ratio(q)
    x_rej = _rejection_x(q, epsilon)
    w_band = 2.0 * np.pi * band_hz
    tau_sg, tau_ex, tau_mx = c_sg * T_d_s, c_ex * T_d_s, x_rej / w_band
    pk, x_pk, err = _hinf_norm(q, 1.0 / c_sg)
    hinf = HinfPeak(peak=pk, omega_peak_rad_s=x_pk / tau_sg, error_bound=err, tau_s=tau_sg,
                    T_d_s=T_d_s)
    ci = sg_ci = ex_ci = mx_ci = None
    if T_d_ci95 is not None:
        try:
            lo, hi = (float(v) for v in T_d_ci95)
        except (TypeError, ValueError):
            raise InputError(f"T_d_ci95={T_d_ci95!r} must be two numbers (lo, hi)") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo <= hi):
            raise InputError(f"T_d_ci95=({lo}, {hi}) must satisfy 0 <= lo <= hi")
        ci, sg_ci, ex_ci, mx_ci = (lo, hi), (c_sg * lo, c_sg * hi), (c_ex * lo, c_ex * hi), \
            (tau_mx, tau_mx)
    check = None
    if tau_s is not None:
        tau_s = _positive(tau_s, "tau_s")
        h = _hinf_norm(q, T_d_s / tau_s)
        xs = np.linspace(0.0, w_band * tau_s, 4001)
        rej = float(np.max(np.abs(1.0 - q.q(xs))))
        check = TauCheck(
            tau_s=tau_s,
            hinf=HinfPeak(peak=h[0], omega_peak_rad_s=h[1] / tau_s, error_bound=h[2],
                          tau_s=tau_s, T_d_s=T_d_s),
            small_gain_ok=bool(h[0] + h[2] < 1.0), stable_exact=bool(tau_s > tau_ex),
            rejection_max=rej, rejection_ok=bool(tau_s <= tau_mx))
    return TauRange(
        T_d_s=T_d_s, a=tuple(float(v) for v in q.den[:-1]), b=tuple(float(v) for v in q.num),
        tau_min_small_gain_s=tau_sg, tau_min_exact_s=tau_ex, tau_max_s=tau_mx,
        conservatism=tau_sg / tau_ex, small_gain_ratio=c_sg, exact_ratio=c_ex, hinf=hinf,
        omega_crossing_rad_s=x_c / tau_ex, epsilon=epsilon, band_hz=band_hz,
        T_d_ci95_s=ci, tau_min_small_gain_ci95_s=sg_ci, tau_min_exact_ci95_s=ex_ci,
        tau_max_ci95_s=mx_ci, empty=bool(tau_mx <= tau_sg), empty_exact=bool(tau_mx <= tau_ex),
        check=check)
