"""Nominal attitude models of an autopilot's cascade: angle P -> rate PID -> rigid body.

Per axis, small angles, decoupled (the rate loop of one axis does not see the others),
the normalised torque ``τ`` accelerates the body through the control effectiveness ``b``
[rad/s² per unit torque]: ``ω = (b / s) τ``, ``φ = ω / s``.  With the loop of
:class:`hexaid.ident.autopilot.RateLoop`:

PX4
    ``τ = A(s) ω_sp - B(s) ω`` with ``A = K (P + I/s) + FF`` and
    ``B = K (P + I/s) F_g + K D s F_D`` (``F_g`` the gyro low-pass, ``F_D`` the D
    term's: the D low-pass on the gyro, or after ``F_g`` on older PX4).
ArduCopter
    ``τ = (C + FF) F_T ω_t - C F_g ω`` with ``C = F_E (P + I/s + D s F_Dd)``
    (``AC_PID::update_all``: the error through ``FLTE`` feeds all three terms, the
    integrator too; FF acts on the ``FLTT``-filtered target).

The rate loop ``T_r = ω / ω_sp = b A / (s + b B)`` (:func:`rate_loop_coeffs`, which
returns ``F_g T_r`` for a loop whose logged gyro is the filtered one: ArduCopter's
``IMU.Gyr*`` and ``RATE.R/P`` are after ``INS_GYRO_FILTER``) and the
angle loop ``φ / φ_d = T_r F_a / (s + P_a T_r)`` with ``F_a = P_a`` (+ ``s`` with
ArduCopter's rate feed-forward) (:func:`cascade_coeffs`) are formed as polynomials with
the integrator's ``s`` cancelled by hand, so that neither has a pole at 0.

With a rotor lag ``L`` (``rotor``: the motors' thrust behind their command, e.g. the
thrust model's ``1 / (T² s² + 2ζ T s + 1)``) the torque reaches the body through the
motors, ``ω = (b L / s) τ``: ``b`` becomes ``b L`` in both loops.
"""

from __future__ import annotations

import math

import numpy as np

from hexaid.core.models import Coeffs

__all__ = ["rate_loop_coeffs", "cascade_coeffs", "lowpass"]


def lowpass(cutoff_hz: float, order: int) -> Coeffs:
    """``(num, den)`` of a unit-gain low-pass: second-order Butterworth or first order;
    ``([1], [1])`` for a cut-off of 0 (no filter)."""
    if not cutoff_hz > 0:
        return np.array([1.0]), np.array([1.0])
    w = 2.0 * math.pi * float(cutoff_hz)
    if order == 1:
        return np.array([w]), np.array([1.0, w])
    return np.array([w * w]), np.array([1.0, math.sqrt(2.0) * w, w * w])


def _mul(*ps) -> np.ndarray:
    out = np.array([1.0])
    for p in ps:
        out = np.polymul(out, p)
    return out


def _add(*ps) -> np.ndarray:
    out = np.array([0.0])
    for p in ps:
        out = np.polyadd(out, p)
    return out


S = np.array([1.0, 0.0])          # s
S2 = np.array([1.0, 0.0, 0.0])    # s²


def _rate_loop(loop, b: float, rotor: Coeffs | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Rate loop as ``(num, den)``; with ``rotor = (n_L, d_L)`` the plant is
    ``b n_L / (s d_L)``: every term with ``b`` gets ``n_L``, the others ``d_L``."""
    b = float(b)
    n_l, d_l = ((np.asarray(c, dtype=np.float64) for c in rotor) if rotor is not None
                else (np.array([1.0]), np.array([1.0])))
    ng, dg = lowpass(loop.gyro_cutoff_hz, 2)
    if loop.autopilot == "px4":
        nd, dd = lowpass(loop.d_cutoff_hz if loop.D else 0.0, 2)
        if loop.D and not loop.d_cutoff_on_gyro:  # older PX4: D after the gyro low-pass
            nd, dd = np.polymul(nd, ng), np.polymul(dd, dg)
        K = loop.K
        pi = np.array([K * loop.P, K * loop.I])                  # K P s + K I
        num = b * _mul(_add(pi, [loop.FF, 0.0]), dg, dd, n_l)
        den = _add(_mul(S2, dg, dd, d_l), b * _mul(pi, ng, dd, n_l),
                   b * K * loop.D * _mul(S2, nd, dg, n_l))
        return num, den
    nt, dt = lowpass(loop.target_cutoff_hz, 1)
    ne, de = lowpass(loop.error_cutoff_hz, 1)
    nd, dd = lowpass(loop.d_cutoff_hz if loop.D else 0.0, 1)
    cd = np.polymul(de, dd)
    cn = np.polymul(ne, _add(loop.P * np.polymul(dd, S), loop.I * dd, loop.D * np.polymul(S2, nd)))
    num = b * _mul(_add(cn, loop.FF * np.polymul(S, cd)), nt, dg, n_l)
    den = np.polymul(dt, _add(_mul(S2, cd, dg, d_l), b * _mul(cn, ng, n_l)))
    return num, den


def _normalised(num: np.ndarray, den: np.ndarray) -> Coeffs:
    num = np.trim_zeros(np.asarray(num, dtype=np.float64), "f")
    den = np.trim_zeros(np.asarray(den, dtype=np.float64), "f")
    return (num if num.size else np.zeros(1)) / den[0], den / den[0]


def rate_loop_coeffs(loop, effectiveness_radps2: float, rotor: Coeffs | None = None) -> Coeffs:
    """``(num, den)`` of the closed rate loop ``ω / ω_sp`` for control effectiveness ``b``
    [rad/s² per unit torque], through the rotor lag ``rotor`` when given (module
    docstring): the body rate before the gyro low-pass, or after it where the log's gyro is
    the filtered one (``loop.logged_gyro_filtered``, ArduCopter)."""
    num, den = _rate_loop(loop, effectiveness_radps2, rotor)
    if getattr(loop, "logged_gyro_filtered", False):
        ng, dg = lowpass(loop.gyro_cutoff_hz, 2)
        num, den = np.polymul(num, ng), np.polymul(den, dg)
    return _normalised(num, den)


def cascade_coeffs(loop, effectiveness_radps2: float, rotor: Coeffs | None = None) -> Coeffs:
    """``(num, den)`` of the closed angle loop ``φ / φ_d`` of the cascade (module
    docstring) for control effectiveness ``b`` [rad/s² per unit torque], through the
    rotor lag ``rotor`` when given."""
    nr, dr = _rate_loop(loop, effectiveness_radps2, rotor)
    fa = np.array([loop.rate_ff, loop.angle_p]) if loop.rate_ff else np.array([loop.angle_p])
    return _normalised(np.polymul(nr, fa), _add(np.polymul(S, dr), loop.angle_p * nr))
