"""The admissible range of the Q-filter time constant τ (section V of the paper).

Three bounds on τ for the delay uncertainty ``Δ(s) = e^{-s T_d} - 1`` (eq. 22) and a
Q-filter of eq. 11 (any order and coefficients, :func:`hexaid.core.models.qfilter`):

``tau_min_small_gain``
    The least τ above which ``‖Q Δ‖∞ < 1`` (eq. 24), with ``‖Q Δ‖∞`` evaluated exactly
    (:mod:`hexaid.analysis.hinf`: a frequency search with local refinement, certified by a
    branch-and-bound on a rigorous derivative bound of ``|Q Δ(jω)|``).  No Padé
    approximation anywhere.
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
from scipy.optimize import brentq

from hexaid.analysis.hinf import (
    HinfPeak,
    NormQ,
    abs2_poly,
    below_for_certain,
    hinf_norm,
    hinf_q_delta,
    norm_q,
    positive,
    positive_roots,
)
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


#: :func:`_small_gain_ratio` of the normalised Q-filters met last in this process, by their
#: coefficients (the ratio depends on them alone: the report computes it while the
#: identification runs, and its τ step then finds it here); at most
#: :data:`_SMALL_GAIN_RATIOS_KEPT`, the oldest dropped first
_SMALL_GAIN_RATIOS: dict[tuple, float] = {}
_SMALL_GAIN_RATIOS_KEPT = 64


def _small_gain_ratio(q: NormQ) -> float:
    """``c = τ / T_d`` above which ``‖Q Δ‖∞ < 1``: the largest root of ``‖QΔ‖∞(c) = 1``.

    ``‖QΔ‖∞ -> 2‖Q‖∞ >= 2`` as ``c -> 0`` and ``-> 0`` as ``c -> ∞``; the scan walks down
    from large c in steps of 10^0.1 and the first sign change is refined by Brent's method.
    Computed once per Q-filter (:data:`_SMALL_GAIN_RATIOS`).
    """
    key = (tuple(q.num.tolist()), tuple(q.den.tolist()))
    if key not in _SMALL_GAIN_RATIOS:
        while len(_SMALL_GAIN_RATIOS) >= _SMALL_GAIN_RATIOS_KEPT:
            del _SMALL_GAIN_RATIOS[next(iter(_SMALL_GAIN_RATIOS))]
        _SMALL_GAIN_RATIOS[key] = _small_gain_ratio_of(q)
    return _SMALL_GAIN_RATIOS[key]


def _small_gain_ratio_of(q: NormQ) -> float:
    """:func:`_small_gain_ratio`, computed."""

    def g(c: float) -> float:
        return hinf_norm(q, 1.0 / c)[0] - 1.0

    def below(c: float) -> bool:
        # g(c) < 0 for certain: the scan needs no more (brentq evaluates its ends itself)
        return below_for_certain(q, 1.0 / c, 1.0)

    c_hi = 1e3
    if not below(c_hi) and g(c_hi) >= 0:
        raise InputError("‖QΔ‖∞ >= 1 even for τ = 1000 T_d: the Q-filter has too much gain")
    for c in np.logspace(3, -4, 71)[1:]:
        if below(float(c)):
            c_hi = float(c)
            continue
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
    return _small_gain_ratio(norm_q(a, b)) * positive(T_d_s, "T_d_s")


@dataclass(frozen=True)
class _Crossings:
    x: np.ndarray            # gain crossings of L̃ = Q̃/(1-Q̃), x = ωτ
    phase_rad: np.ndarray    # arg L̃(jx) without delay, in (-π, π]
    r_crit: np.ndarray       # smallest T_d/τ > 0 at which that crossing hits -1


def _crossings(q: NormQ) -> _Crossings:
    """All gain crossings of ``L̃ = Q̃ / (1 - Q̃)``: roots of ``|N|² - |D - N|² = 0`` in x.

    ``|L|`` does not depend on the delay; at crossing ``x_k`` the delayed phase is
    ``φ_k - r x_k``, which meets ``-π`` first at ``r_k = ((φ_k + π) mod 2π) / x_k``.
    """
    dmn = npoly.polysub(q.den, np.pad(q.num, (0, len(q.den) - len(q.num))))
    xs = positive_roots(npoly.polysub(abs2_poly(q.num), abs2_poly(dmn)))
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
    tau_s, T_d_s = positive(tau_s, "tau_s"), positive(T_d_s, "T_d_s")
    cr = _crossings(norm_q(a, b))
    r = T_d_s / tau_s
    out = []
    for x, ph0 in zip(cr.x, cr.phase_rad, strict=True):
        ph = float(np.angle(np.exp(1j * (ph0 - r * x))))
        pm = float(np.angle(np.exp(1j * (ph + np.pi))))
        out.append({"omega_rad_s": float(x / tau_s), "phase_deg": math.degrees(ph),
                    "phase_margin_deg": math.degrees(pm),
                    "delay_margin_s": float(np.mod(ph + np.pi, 2 * np.pi) * tau_s / x)})
    return out


def _exact_ratio(q: NormQ) -> tuple[float, float]:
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
    return _exact_ratio(norm_q(a, b))[0] * positive(T_d_s, "T_d_s")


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
    tau_s, T_d_s = positive(tau_s, "tau_s"), positive(T_d_s, "T_d_s")
    q = norm_q(a, b)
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
def _rejection_x(q: NormQ, epsilon: float) -> float:
    """First ``x`` where ``|1 - Q̃(jx)|`` rises above ε (inf if never)."""
    dmn = npoly.polysub(q.den, np.pad(q.num, (0, len(q.den) - len(q.num))))
    poly = npoly.polysub(abs2_poly(dmn), epsilon**2 * abs2_poly(q.den))
    for x in positive_roots(poly):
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
    epsilon = positive(epsilon, "epsilon")
    band_hz = positive(band_hz, "band_hz")
    return _rejection_x(norm_q(a, b), epsilon) / (2.0 * np.pi * band_hz)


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
    T_d_s = positive(T_d_s, "T_d_s")
    epsilon = positive(epsilon, "epsilon")
    band_hz = positive(band_hz, "band_hz")
    q = norm_q(a, b)
    c_sg = _small_gain_ratio(q)
    c_ex, x_c = _exact_ratio(q)
    x_rej = _rejection_x(q, epsilon)
    w_band = 2.0 * np.pi * band_hz
    tau_sg, tau_ex, tau_mx = c_sg * T_d_s, c_ex * T_d_s, x_rej / w_band
    pk, x_pk, err = hinf_norm(q, 1.0 / c_sg)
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
        tau_s = positive(tau_s, "tau_s")
        h = hinf_norm(q, T_d_s / tau_s)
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
