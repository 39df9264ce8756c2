"""The simulator's own linear models and its own lag definition (``truth.json``'s T_n, T_p).

Nothing here comes from the estimators (``hexaid.ident``, ``hexaid.dob``): the truth of
a simulated flight must not move when an estimator changes.

Linear models (small angles about hover, delay-free, continuous time), per channel
``r_d -> r``:

- ``paper`` loops: roll/pitch ``(D s² + P s + I) / (J s³ + D s² + P s + I)`` (angle PID
  on the error -> torque -> inertia), thrust ``C L / (1 + C L)`` with
  ``C = (D s² + P s + I) / s`` and the rotor lag ``L = 1 / (T² s² + 2 ζ T s + 1)``;
- ``px4`` cascade: rate loop ``ω / ω_sp = B (C + FF) / (s + B C L_g + B K D s L_d)`` with
  ``C = K (P s + I) / s``, the gyro and D-term low-passes ``L_g``, ``L_d`` (second-order
  Butterworth), then the angle loop ``φ / φ_d = P_att H_r / (s + P_att H_r)``; thrust the
  rotor lag alone (open loop);
- ``ardupilot`` cascade (:mod:`hexaid.sim.ardu_loop`): ``ω = (B / s) τ`` with
  ``τ = C e_f + FF L_T ω_t``, ``e_f = L_E (L_T ω_t - L_g ω)``, ``C = P + I / s + D s L_D``
  (``L_T``, ``L_E``, ``L_D`` first-order ``FLTT``, ``FLTE``, ``FLTD``; ``L_g`` the
  second-order ``INS_GYRO_FILTER``), the rate target ``ω_t = P_a (φ_t - φ) + s φ_t`` with
  the rate feed-forward (``P_a (φ_t - φ)`` without it), from the shaped target ``φ_t``;
  thrust the rotor lag alone (from the throttle out);
- with per-motor dynamics (``realism.motors``) the rotor lag is the motors' first-order
  ``1 / (T_m s + 1)`` (small signal), and it sits in the torque path too: the torques
  reach the body through the same motors (``J s² φ = L τ``, or ``B L`` in the cascade).

Lag definition (:func:`lag_s`): both signals on a 1 kHz grid (the command as the zero-order
hold of its logged samples, the response computed exactly for that held input, or the
true response interpolated linearly), mean removed; the lag is the maximum over 0-0.5 s
of the cross-correlation ``Σ u[n] y[n+L]`` (no unbiasing: dividing by ``N - L`` tilts a
broad peak towards long lags), refined to 1 µs on a cubic spline
through the 17 lags around the peak.  For a plant ``e^{-s T_d} Λ`` it gives ``T_p = T_n + T_d``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["channel_models", "response_zoh", "lag_s", "LAG_RATE_HZ", "LAG_MAX_S"]

LAG_RATE_HZ = 1000.0
LAG_MAX_S = 0.5

Tf = tuple[np.ndarray, np.ndarray]     # (numerator, denominator), highest power first


def _add(a: Tf, b: Tf) -> Tf:
    return np.polyadd(np.polymul(a[0], b[1]), np.polymul(b[0], a[1])), np.polymul(a[1], b[1])


def _mul(a: Tf, b: Tf) -> Tf:
    return np.polymul(a[0], b[0]), np.polymul(a[1], b[1])


def _feedback(g: Tf) -> Tf:
    """``G / (1 + G)``."""
    return g[0], np.polyadd(g[1], g[0])


def _butter2(fc_hz: float) -> Tf:
    w = 2 * math.pi * fc_hz
    return np.array([w * w]), np.array([1.0, math.sqrt(2.0) * w, w * w])


def _px4_angle(p_att: float, rate, B: float, gyro_hz: float, dgyro_hz: float,
               torque_lag: Tf | None = None) -> Tf:
    if torque_lag is None:
        torque_lag = (np.array([1.0]), np.array([1.0]))
    Lg, Ld = _butter2(gyro_hz), _butter2(dgyro_hz)
    C = (np.array([rate.K * rate.P, rate.K * rate.I]), np.array([1.0, 0.0]))
    CF = _add(C, (np.array([rate.FF]), np.array([1.0])))
    BL = _mul((np.array([B]), np.array([1.0])), torque_lag)          # rad/s² per unit torque
    # s + B L C Lg + B L K D s Ld  (over a common denominator)
    s_ = (np.array([1.0, 0.0]), np.array([1.0]))
    den = _add(_add(s_, _mul(BL, _mul(C, Lg))),
               _mul(_mul(BL, (np.array([rate.K * rate.D, 0.0]), np.array([1.0]))), Ld))
    BCF = _mul(BL, CF)
    H = (np.polymul(BCF[0], den[1]), np.polymul(BCF[1], den[0]))        # ω / ω_sp
    open_loop = (p_att * H[0], np.polymul(H[1], [1.0, 0.0]))            # P_att H / s
    num, dd = _feedback(open_loop)
    num, dd = _trim(num), _trim(dd)
    while abs(num[-1]) <= 1e-12 * np.abs(num).max() and abs(dd[-1]) <= 1e-12 * np.abs(dd).max():
        num, dd = num[:-1], dd[:-1]          # a common factor s
    return num, dd


def _lp1(fc_hz: float) -> Tf:
    if not fc_hz > 0:
        return np.array([1.0]), np.array([1.0])
    w = 2 * math.pi * fc_hz
    return np.array([w]), np.array([1.0, w])


def _ardu_angle(p_att: float, pid, B: float, gyro_hz: float, rate_ff: bool) -> Tf:
    """``φ / φ_t`` of the ardupilot profile (module docstring), by block algebra."""
    s_ = (np.array([1.0, 0.0]), np.array([1.0]))
    LT, LE, LD, Lg = _lp1(pid.FLTT), _lp1(pid.FLTE), _lp1(pid.FLTD), _butter2(gyro_hz)
    C = _add(_add((np.array([pid.P]), np.array([1.0])), (np.array([pid.I]), np.array([1.0, 0.0]))),
             _mul((np.array([pid.D, 0.0]), np.array([1.0])), LD))
    CE = _mul(C, LE)
    plant = (np.array([B]), np.array([1.0, 0.0]))                      # ω = B/s τ
    # ω = plant [ (CE + FF) L_T ω_t - CE L_g ω ]  ->  ω / ω_t = plant A / (1 + plant CE L_g)
    A = _mul(_add(CE, (np.array([pid.FF]), np.array([1.0]))), LT)
    loop = _mul(plant, _mul(CE, Lg))
    one_plus = (np.polyadd(loop[1], loop[0]), loop[1])
    H = _mul(_mul(plant, A), (one_plus[1], one_plus[0]))                # ω / ω_t
    # φ = H/s ω_t, ω_t = F_a φ_t - P_a φ, F_a = P_a (+ s): φ/φ_t = H F_a / (s + P_a H)
    Fa = (np.array([1.0, p_att]) if rate_ff else np.array([p_att]), np.array([1.0]))
    num = _mul(H, Fa)
    den = _add(s_, _mul((np.array([p_att]), np.array([1.0])), H))
    n_, d_ = np.polymul(num[0], den[1]), np.polymul(num[1], den[0])
    # the coefficients span 11 orders of magnitude: trim exact zeros only (the factors s of
    # the integrators are exact zeros of the products)
    n_, d_ = np.trim_zeros(n_, "f"), np.trim_zeros(d_, "f")
    while n_[-1] == 0.0 and d_[-1] == 0.0:
        n_, d_ = n_[:-1], d_[:-1]          # a common factor s
    return n_ / d_[0], d_ / d_[0]


def _trim(p: np.ndarray) -> np.ndarray:
    p = np.atleast_1d(np.asarray(p, dtype=float))
    nz = np.flatnonzero(np.abs(p) > 1e-12 * np.abs(p).max())
    return p[nz[0]:] if nz.size else np.zeros(1)


def channel_models(v) -> dict[str, Tf]:
    """Delay-free linear models ``r_d -> r`` of a :class:`~hexaid.sim.core.SimVehicle`.

    Returns
    -------
    dict
        ``roll``, ``pitch``, ``thrust`` -> ``(num, den)`` in ``s`` (unit DC gain).
    """
    lag = (np.array([1.0]), np.array([v.T_th_s ** 2, 2 * v.zeta * v.T_th_s, 1.0]))
    one = (np.array([1.0]), np.array([1.0]))
    torque_lag = one
    if v.realism is not None and v.realism.motors:
        lag = torque_lag = (np.array([1.0]), np.array([v.realism.motor_T_s, 1.0]))
    if getattr(v, "ardupilot", None) is not None:
        c = v.ardupilot
        B = c.effectiveness_radps2
        return {"roll": _ardu_angle(c.ang_p[0], c.roll_rate, B[0], c.gyro_filter_hz, c.rate_ff),
                "pitch": _ardu_angle(c.ang_p[1], c.pitch_rate, B[1], c.gyro_filter_hz, c.rate_ff),
                "thrust": lag}
    if v.px4 is not None:
        c = v.px4
        B = c.effectiveness_radps2
        return {
            "roll": _px4_angle(c.roll_p, c.roll_rate, B[0], c.gyro_cutoff_hz, c.dgyro_cutoff_hz,
                               torque_lag),
            "pitch": _px4_angle(c.pitch_p, c.pitch_rate, B[1], c.gyro_cutoff_hz, c.dgyro_cutoff_hz,
                                torque_lag),
            "thrust": lag,
        }
    out = {}
    for name, pid, J in (("roll", v.roll, v.inertia_kg_m2[0]), ("pitch", v.pitch, v.inertia_kg_m2[1])):
        num = np.array([pid.D, pid.P, pid.I])
        # J s² φ = L τ, τ = (D s² + P s + I)/s (φ_d - φ): φ/φ_d = C L / (J s² + C L)
        body = np.polymul([J, 0.0, 0.0, 0.0], torque_lag[1])
        out[name] = (_trim(np.polymul(num, torque_lag[0])),
                     np.polyadd(body, np.polymul(num, torque_lag[0])))
    tp = v.thrust_pid
    C = (np.array([tp.D, tp.P, tp.I]), np.array([1.0, 0.0]))
    num, den = _feedback(_mul(C, lag))
    out["thrust"] = (_trim(num), _trim(den))
    return out


def response_zoh(model: Tf, u: np.ndarray, fs_hz: float, rate_hz: float = LAG_RATE_HZ
                 ) -> np.ndarray:
    """Exact response on a ``rate_hz`` grid to the zero-order hold of samples ``u`` at
    ``fs_hz`` (``rate_hz`` a multiple of ``fs_hz``), starting from the steady state of
    ``u[0]``."""
    from scipy import signal

    up = int(round(rate_hz / fs_hz))
    uu = np.repeat(np.asarray(u, dtype=float), up)
    ss = signal.StateSpace(*signal.tf2ss(*model))
    d = ss.to_discrete(1.0 / rate_hz, method="zoh")
    # steady state for u[0]: x = (I - A)^-1 B u0
    x0 = np.linalg.solve(np.eye(d.A.shape[0]) - d.A, d.B[:, 0] * uu[0])
    _, y, _ = signal.dlsim(d, uu, x0=x0)
    return y[:, 0]


def lag_s(u: np.ndarray, y: np.ndarray, rate_hz: float = LAG_RATE_HZ,
          max_lag_s: float = LAG_MAX_S) -> float:
    """Lag [s] of ``y`` behind ``u`` (same grid, ``rate_hz``): the simulator's definition
    (module docstring)."""
    u = np.asarray(u, dtype=float) - np.mean(u)
    y = np.asarray(y, dtype=float) - np.mean(y)
    n = u.size
    L = min(int(round(max_lag_s * rate_hz)), n - 2)
    nfft = 1 << int(np.ceil(np.log2(2 * n)))
    c = np.fft.irfft(np.conj(np.fft.rfft(u, nfft)) * np.fft.rfft(y, nfft), nfft)[:L + 1]
    k = int(np.argmax(c))
    if not 0 < k < L:
        return k / rate_hz
    from scipy.interpolate import CubicSpline

    lo, hi = max(k - 8, 0), min(k + 9, L + 1)
    spline = CubicSpline(np.arange(lo, hi), c[lo:hi])
    fine = np.linspace(k - 1.0, k + 1.0, 2001)
    return float(fine[int(np.argmax(spline(fine)))]) / rate_hz
