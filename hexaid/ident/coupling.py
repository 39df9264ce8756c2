"""The rigid body's coupling of the attitude axes, taken out of the measured roll and pitch.

Eq. 14 treats each Euler angle as a single axis, ``J φ̈ = τ``.  The rigid body
(eq. 2, body FRD) is ``J_x ṗ = τ_x + (J_y - J_z) q r`` in body rates ``(p, q, r)``, and the
angle is its ZYX Euler angle, ``φ̇ = p + (q sin φ + r cos φ) tan θ``, ``θ̇ = q cos φ - r sin φ``.
So besides the torque of its own loop each angle feels two terms that the other axes
drive (docs/method.md, "Session 11: roll's early T_d is the rigid body's coupling"):

- the Euler rates' excess over the body rate, ``k_φ = (q sin φ + r cos φ) tan θ``,
  ``k_θ = q (cos φ - 1) - r sin φ`` [rad/s];
- the gyroscopic torque, ``g_x = (J_y - J_z) q r``, ``g_y = (J_z - J_x) r p`` [N m].

Both are products of the other axes' angles and rates: negligible in a gentle hover, but a
vehicle that swings in pitch (a tether's pull, gusts, a lightly damped outer loop) while
its roll is excited has roll responses that eq. 14 explains only with a few % more torque
(the fit's delay a few ms short).  With eq. 14's angle PID (derivative on the Euler rate)
and the rotor lag ``L = n_L / d_L`` in the torque path, the loop is linear in them:

    ``φ = Λ_n e^{-s T_d} φ_d + H_k k + H_g g``,
    ``H_k = J s² d_L / D(s)``,  ``H_g = s d_L / (σ D(s))``,
    ``D(s) = J s³ d_L + n_L (D s² + P s + I)``

(``J`` the model's inertia, the filed one over the torque scale ``σ``; ``D(s)`` is eq. 14's
denominator).  Both are measured: the log's gyro gives ``p, q, r`` and its attitude
``φ, θ``, the vehicle file the inertia.  Their response is subtracted from the measured
angle before the delays are found; no delay is applied to it (the terms act on the body
when they are measured).

An autopilot's cascade (PX4's ``AttitudeControl``, ArduCopter's ``attitude_controller_run_quat``)
acts on the *body-frame* rotation error ``e = 2 sign(q_e,w) q_e,xyz``, ``q_e = q⁻¹ ⊗ q_d``,
not on the Euler errors: ``k`` does not enter its loop (docs/method.md, "Session 12").  Its
angle P and rate loop ``T_r`` are linear in ``e``, which obeys ``ė = ω_d,b - ω`` to first order
(``ω_d,b = q_e v_d q_e⁻¹``, the setpoint's angular velocity ``v_d`` in its own frame, rotated
into the body frame: ArduCopter's rate feed-forward), so that ``e = S ω_d,b`` with
``S = (1 - f T_r) / (s + P_a T_r) = (1 - M) / s`` (``M`` the cascade's angle loop, ``f``
the rate feed-forward's 1 or 0).  The identification compares the Euler angles
(``φ = φ_d - δ``, ``δ`` the Euler difference, ``M`` driven by ``φ_d``), so the measured angle
holds, beyond ``M φ_d``, ``c = -(δ - e) - S (ω_d,b - φ̇_d)`` (:func:`body_frame_terms`,
:func:`body_frame_response`): for roll ``δ - e ≈ sin θ (ψ_d - ψ)`` and ``ω_d,b - φ̇_d ≈
-θ̇ cos θ (ψ_d - ψ)`` (a yaw tracking error under a pitch swing).  Both come from the logged
attitude and its setpoint alone, taken ``T_d`` apart as the loop sees them.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hexaid.core.pid import PID
from hexaid.core.rotations import (
    euler_to_quat,
    quat_conjugate,
    quat_multiply,
    rotate_body_to_earth,
    wrap_angle,
)
from hexaid.ident.lti import simulate_runs
from hexaid.ident.signals import IdentSignals

__all__ = ["euler_rate_excess", "gyroscopic_torque", "coupling_terms", "coupling_response",
           "decoupled", "body_frame_terms", "body_frame_response", "COUPLING_RULE",
           "BODY_FRAME_RULE"]

COUPLING_RULE = ("the rigid body's coupling of the axes (the ZYX Euler rate's excess over the body "
                 "rate, (q sin φ + r cos φ) tan θ for roll and q (cos φ - 1) - r sin φ for pitch, and "
                 "the gyroscopic torque (J_y - J_z) q r, (J_z - J_x) r p), from the log's gyro, "
                 "attitude and the vehicle file's inertia, is passed through eq. 14's loop and "
                 "subtracted from the measured angle before the delays are found")

BODY_FRAME_RULE = (
    "the autopilot's angle P acts on the body-frame rotation error e from the attitude to the setpoint "
    "(T_d earlier), not on the Euler difference δ, and e follows the setpoint's angular velocity rotated "
    "into the body frame, not its Euler rate: -(δ - e) - S (ω_d,b - Euler rate), S = (1 - M) / s through "
    "the cascade M fitted without it, from the log's attitude and setpoint (yaw included), is "
    "subtracted from the measured angle before the effectiveness and the delays are fitted again")

_AXIS = {"roll": 0, "pitch": 1}


def euler_rate_excess(phi: np.ndarray, theta: np.ndarray, gyro: np.ndarray) -> np.ndarray:
    """The ZYX Euler angles' rates minus the body rates about the same axes.

    Parameters
    ----------
    phi, theta : ndarray (N,) [rad]  roll and pitch (ZYX Euler)
    gyro : ndarray (N, 3) [rad/s, body FRD]  ``p, q, r``

    Returns
    -------
    ndarray (N, 2) [rad/s]
        ``φ̇ - p = (q sin φ + r cos φ) tan θ`` and ``θ̇ - q = q (cos φ - 1) - r sin φ``.
    """
    q, r = gyro[:, 1], gyro[:, 2]
    sphi, cphi = np.sin(phi), np.cos(phi)
    return np.column_stack([(q * sphi + r * cphi) * np.tan(theta), q * (cphi - 1.0) - r * sphi])


def gyroscopic_torque(gyro: np.ndarray, inertia_kg_m2) -> np.ndarray:
    """The gyroscopic torques about the body's x and y axes.

    Parameters
    ----------
    gyro : ndarray (N, 3) [rad/s, body FRD]  ``p, q, r``
    inertia_kg_m2 : sequence of 3 floats [kg m²]  ``J_x, J_y, J_z``

    Returns
    -------
    ndarray (N, 2) [N m]
        ``(J_y - J_z) q r`` and ``(J_z - J_x) r p``.
    """
    Jx, Jy, Jz = (float(v) for v in inertia_kg_m2)
    p, q, r = gyro[:, 0], gyro[:, 1], gyro[:, 2]
    return np.column_stack([(Jy - Jz) * q * r, (Jz - Jx) * r * p])


def coupling_terms(sig: IdentSignals, axis: str, inertia_kg_m2,
                   runs) -> tuple[np.ndarray, np.ndarray] | None:
    """The coupling terms of ``axis`` on the samples of the grid's runs.

    Parameters
    ----------
    sig : IdentSignals  (with ``gyro``)
    axis : {"roll", "pitch"}
    inertia_kg_m2 : sequence of 3 floats [kg m²]  the vehicle's ``J_x, J_y, J_z``
    runs : the grid's simulation runs (:attr:`hexaid.ident.segments.Segments.runs`)

    Returns
    -------
    (k, g) : two ndarrays (N,) [rad/s], [N m], or None
        :func:`euler_rate_excess`'s and :func:`gyroscopic_torque`'s column of ``axis`` in
        every run and 0 outside them (where :func:`coupling_response` does not read them: on
        an hour's flight the runs hold a tenth of the samples); None when the log has no
        gyro or attitude.
    """
    if sig.gyro is None or sig.phi is None or len(inertia_kg_m2) < 3:
        return None
    col = _AXIS[axis]
    n = sig.gyro.shape[0]
    inside = np.zeros(n, dtype=bool)
    for i0, i1, _ in runs:
        inside[i0:i1] = True
    idx = np.flatnonzero(inside)
    k, g = np.zeros(n), np.zeros(n)
    gyro = sig.gyro[idx]
    k[idx] = euler_rate_excess(sig.phi[idx], sig.theta[idx], gyro)[:, col]
    g[idx] = gyroscopic_torque(gyro, inertia_kg_m2)[:, col]
    return k, g


def coupling_response(sig: IdentSignals, axis: str, pid: PID, J_model_kg_m2: float,
                      inertia_kg_m2, rotor, runs, torque_scale: float = 1.0,
                      terms: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray | None:
    """The part of the measured angle of ``axis`` that the coupling terms drive through
    eq. 14's loop (``H_k k + H_g g``, module docstring).

    Parameters
    ----------
    sig : IdentSignals  (with ``gyro``)
    axis : {"roll", "pitch"}
    pid : PID  the axis's angle PID -> torque [N m/rad, N m/(rad s), N m s/rad]
    J_model_kg_m2 : float [kg m²]  the model's inertia (the filed one over ``torque_scale``)
    inertia_kg_m2 : sequence of 3 floats [kg m²]  the vehicle's ``J_x, J_y, J_z``
    rotor : (num, den) or None  the rotor lag in the torque path
    runs : the grid's simulation runs (:attr:`hexaid.ident.segments.Segments.runs`)
    torque_scale : float  the motors' torque per unit demand relative to eq. 14's
    terms : (k, g), optional  :func:`coupling_terms` of the same ``sig``, ``axis``, inertia
        and runs, when the caller has them (the response for several torque paths)

    Returns
    -------
    ndarray (N,) [rad] or None
        0 outside the runs; None when the log has no gyro or attitude.
    """
    if terms is None:
        terms = coupling_terms(sig, axis, inertia_kg_m2, runs)
    if terms is None:
        return None
    k, g = terms
    nl, dl = (np.array([1.0]), np.array([1.0])) if rotor is None else (np.asarray(rotor[0], float),
                                                                       np.asarray(rotor[1], float))
    J = float(J_model_kg_m2)
    den = np.polyadd(np.polymul([J, 0.0, 0.0, 0.0], dl), np.polymul([pid.D, pid.P, pid.I], nl))
    # the two responses in the runs only (the rest of each array is never read: simulate_runs
    # writes its runs into a given array), summed and cleaned there: the values of
    # nan_to_num(sum of both, NaN outside the runs) without four passes over the whole grid
    n = k.size
    yk = simulate_runs(np.polymul([J, 0.0, 0.0], dl), den, k, sig.fs_hz, runs, out=np.empty(n))
    yg = simulate_runs(np.polymul([1.0 / torque_scale, 0.0], dl), den, g, sig.fs_hz, runs, out=np.empty(n))
    y = np.zeros(n)
    for i0, i1, _ in runs:
        y[i0:i1] = np.nan_to_num(yk[i0:i1] + yg[i0:i1], nan=0.0)
    return y


def decoupled(sig: IdentSignals, axis: str, response: np.ndarray | None) -> IdentSignals:
    """``sig`` with the measured angle of ``axis`` less ``response`` (the coupling's part,
    :func:`coupling_response`); ``sig`` itself when that is None."""
    if response is None:
        return sig
    name = "phi" if axis == "roll" else "theta"
    return dataclasses.replace(sig, **{name: getattr(sig, name) - response})


def body_frame_terms(sig: IdentSignals, axis: str, delay_s: float,
                     runs) -> tuple[np.ndarray, np.ndarray] | None:
    """What separates an autopilot's body-frame attitude loop from the Euler angle of
    ``axis`` (module docstring), on the samples of the grid's runs (0 outside).

    Parameters
    ----------
    sig : IdentSignals  (with ``psi`` and ``psi_d``)
    axis : {"roll", "pitch"}
    delay_s : float [s]
        The channel's delay: the setpoint the loop acts on at ``t`` is the logged one at
        ``t - delay_s`` (interpolated on the grid).
    runs : the grid's simulation runs (:attr:`hexaid.ident.segments.Segments.runs`)

    Returns
    -------
    (kin, w) : two ndarrays (N,) [rad], [rad/s], or None
        ``kin = δ - e``, the Euler difference (setpoint minus attitude, ``axis``'s angle)
        less the body-frame rotation error's component (``e = 2 sign(q_e,w) q_e,xyz``,
        ``q_e = q⁻¹ ⊗ q_d``); ``w = ω_d,b - ṙ``, the setpoint's angular velocity (from its
        ZYX Euler rates, by differences on the grid) rotated into the body frame by ``q_e``,
        less the setpoint angle's own rate.  None when the log has no yaw of the attitude
        or its setpoint.
    """
    if sig.psi is None or sig.psi_d is None or sig.phi is None:
        return None
    col = _AXIS[axis]
    t, h = sig.t_s, 1.0 / sig.fs_hz
    n = t.size
    kin, w = np.zeros(n), np.zeros(n)
    for i0, i1, _ in runs:
        if i1 - i0 < 3:
            continue
        tt = t[i0:i1] - delay_s
        sp = np.column_stack([np.interp(tt, t, a) for a in (sig.phi_d, sig.theta_d, sig.psi_d)])
        att = np.column_stack([sig.phi[i0:i1], sig.theta[i0:i1], sig.psi[i0:i1]])
        qe = quat_multiply(quat_conjugate(euler_to_quat(att)), euler_to_quat(sp))
        e = np.where(qe[:, :1] >= 0.0, 2.0, -2.0) * qe[:, 1:]
        kin[i0:i1] = wrap_angle(sp[:, col] - att[:, col]) - e[:, col]
        rate = np.gradient(sp, h, axis=0)
        sphi, cphi = np.sin(sp[:, 0]), np.cos(sp[:, 0])
        sth, cth = np.sin(sp[:, 1]), np.cos(sp[:, 1])
        # the ZYX Euler rates' angular velocity in the setpoint's frame
        v = np.column_stack([rate[:, 0] - sth * rate[:, 2],
                             cphi * rate[:, 1] + sphi * cth * rate[:, 2],
                             -sphi * rate[:, 1] + cphi * cth * rate[:, 2]])
        w[i0:i1] = rotate_body_to_earth(qe, v)[:, col] - rate[:, col]
    return kin, w


def body_frame_response(sig: IdentSignals, coeffs, terms: tuple[np.ndarray, np.ndarray],
                        runs) -> np.ndarray | None:
    """The part of the measured angle that the cascade's body-frame loop adds to its Euler
    angle model ``M`` (module docstring): ``-(δ - e) - S w``, ``S = (1 - M) / s``.

    Parameters
    ----------
    sig : IdentSignals
    coeffs : (num, den)  the cascade's angle loop ``M`` (unit gain at 0)
    terms : (kin, w)  :func:`body_frame_terms`
    runs : the grid's simulation runs

    Returns
    -------
    ndarray (N,) [rad] or None
        0 outside the runs; None when ``M``'s gain at 0 is not 1 (``S`` would have a pole at 0).
    """
    num, den = (np.asarray(c, dtype=np.float64) for c in coeffs)
    one_less = np.polysub(den, num)
    if not abs(one_less[-1]) <= 1e-9 * float(np.max(np.abs(den))):
        return None
    kin, w = terms
    y = simulate_runs(one_less[:-1], den, w, sig.fs_hz, runs)
    return -kin - np.nan_to_num(y, nan=0.0)
