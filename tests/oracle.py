"""Independent oracles for the tests: frames from ``scipy.spatial.transform.Rotation``, the
paper's continuous filters written out from its equations, discretised and simulated with
``scipy.signal`` alone.  Nothing here imports hexaid's estimator or geometry code, so an
error there cannot cancel in a comparison."""

from __future__ import annotations

import numpy as np
from scipy import signal
from scipy.spatial.transform import Rotation

G = 9.80665


def rotation(q_wxyz: np.ndarray) -> Rotation:
    """Body-to-earth rotations of quaternions ``[w, x, y, z]`` (scipy wants x, y, z, w)."""
    q = np.atleast_2d(np.asarray(q_wxyz, dtype=float))
    return Rotation.from_quat(q[:, [1, 2, 3, 0]])


def euler_zyx(q_wxyz: np.ndarray) -> np.ndarray:
    """``[φ, θ, ψ]`` (ZYX, intrinsic yaw-pitch-roll) of quaternions ``[w, x, y, z]``."""
    return rotation(q_wxyz).as_euler("ZYX")[:, ::-1]


def accel_minus_g(q_wxyz: np.ndarray, f_body: np.ndarray) -> np.ndarray:
    """``a - g Z_e = R(q) f`` [m/s², NED] for body specific forces ``f`` [FRD]."""
    return rotation(q_wxyz).apply(np.atleast_2d(f_body))


def g_small_angle(euler: np.ndarray, u4_n: np.ndarray, m: float) -> np.ndarray:
    """DESIGN.md's G (eq. 7, sign-corrected for NED/FRD): ``a - g Z_e ≈ G [φ, θ, u4]``,
    lateral rows ``ẍ = -(u4/m)(θ cψ + φ sψ)``, ``ÿ = -(u4/m)(θ sψ - φ cψ)``, vertical row
    ``-cos φ cos θ u4 / m``; shape (N, 3, 3)."""
    e = np.atleast_2d(euler)
    k = np.asarray(u4_n, dtype=float) / m
    s, c = np.sin(e[:, 2]), np.cos(e[:, 2])
    out = np.zeros((e.shape[0], 3, 3))
    out[:, 0, 0], out[:, 0, 1] = -k * s, -k * c
    out[:, 1, 0], out[:, 1, 1] = k * c, -k * s
    out[:, 2, 2] = -np.cos(e[:, 0]) * np.cos(e[:, 1]) / m
    return out


def q_filter(tau: float) -> tuple[np.ndarray, np.ndarray]:
    """eq. 11 with the paper's ``a = [1, 2]``: ``Q = 1 / ((τs)² + 2 τs + 1)``."""
    return np.array([1.0]), np.array([tau * tau, 2 * tau, 1.0])


def lambda_attitude(P: float, I: float, D: float, J: float) -> tuple[np.ndarray, np.ndarray]:
    """eq. 14: angle PID on the error -> torque -> inertia, ``φ/φ_d``."""
    return np.array([D, P, I]), np.array([J, D, P, I])


def lambda_thrust(P: float, I: float, D: float, T: float, zeta: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """eq. 15: thrust PID around the rotor lag ``1/(T²s² + 2ζTs + 1)``, ``u4/u4_d``."""
    C = np.array([D, P, I])
    den = np.polyadd(np.polymul([1.0, 0.0], [T * T, 2 * zeta * T, 1.0]), C)
    return C, den


def q_over_lambda(Q, lam) -> tuple[np.ndarray, np.ndarray]:
    """``Q Λ⁻¹`` as polynomials (leading zeros dropped)."""
    num, den = np.polymul(Q[0], lam[1]), np.polymul(Q[1], lam[0])
    return np.trim_zeros(num, "f"), np.trim_zeros(den, "f")


def _steady_lfilter(b, a, x):
    b = np.atleast_1d(np.squeeze(b))
    zi = signal.lfilter_zi(b, a) * x[0]
    return signal.lfilter(b, a, x, zi=zi)[0]


def online_dob(t_quat, f_body, r_d, m, tau, lams, fs):
    """The ``dob`` estimate as the online DOB computes it (DESIGN.md), from
    ``scipy.signal.cont2discrete``: ``Q Λ_n⁻¹`` by Tustin on ``r̂``, ``Q`` by ZOH on ``r_d``
    (its output before the step's command enters, i.e. one sample late)."""
    Q = q_filter(tau)
    bq, aq, _ = signal.cont2discrete(Q, 1.0 / fs, method="zoh")
    q_rd = np.column_stack([_steady_lfilter(bq, aq, r_d[:, k]) for k in range(3)])
    q_rd = np.vstack([q_rd[:1], q_rd[:-1]])
    u = q_rd[:, 2]
    eul = euler_zyx(t_quat)
    a = accel_minus_g(t_quat, f_body)
    r_hat = np.einsum("nij,nj->ni", np.linalg.inv(g_small_angle(eul, u, m)), a)
    y = np.empty_like(r_hat)
    for k in range(3):
        b, a_, _ = signal.cont2discrete(q_over_lambda(Q, lams[k]), 1.0 / fs, method="bilinear")
        y[:, k] = _steady_lfilter(b, a_, r_hat[:, k])
    return np.einsum("nij,nj->ni", g_small_angle(eul, u, m), y - q_rd)


def lsim_fine(sys, x: np.ndarray, fs: float, up: int = 8) -> np.ndarray:
    """Continuous response of ``sys`` to the samples ``x`` (linearly interpolated) by
    ``scipy.signal.lsim`` on a grid ``up`` times finer, from the steady state of ``x[0]``,
    returned at the sample instants."""
    t = np.arange(x.size) / fs
    tf = np.arange((x.size - 1) * up + 1) / (fs * up)
    xf = np.interp(tf, t, x)
    ss = signal.StateSpace(*signal.tf2ss(*sys))
    x0 = -np.linalg.solve(ss.A, ss.B[:, 0] * xf[0]) if ss.A.size else None
    _, y, _ = signal.lsim(ss, xf, tf, X0=x0)
    return y[::up]


def exact_dob(t_quat, f_body, r_d, m, tau, lams, fs):
    """The ``dob`` estimate with continuous filters, by a direct time-domain simulation
    (:func:`lsim_fine`) of ``Q Λ_n⁻¹`` on ``r̂`` and ``Q`` on ``r_d``."""
    Q = q_filter(tau)
    q_rd = np.column_stack([lsim_fine(Q, r_d[:, k], fs) for k in range(3)])
    u = q_rd[:, 2]
    eul = euler_zyx(t_quat)
    a = accel_minus_g(t_quat, f_body)
    r_hat = np.einsum("nij,nj->ni", np.linalg.inv(g_small_angle(eul, u, m)), a)
    y = np.column_stack([lsim_fine(q_over_lambda(Q, lams[k]), r_hat[:, k], fs) for k in range(3)])
    return np.einsum("nij,nj->ni", g_small_angle(eul, u, m), y - q_rd)


#: position gains that leave the attitude loops alone (no outer loop), for step tests
QUIET = {"xy": (0.0, 0.0, 0.0), "z": (0.0, 0.0, 0.0)}


def step_excitation(axis: int, amp: float, t_step: float):
    """An excitation of the simulator: ``amp`` [rad] on ``axis`` (0 roll, 1 pitch, 2 yaw)
    from ``t_step`` [s] on."""
    def exc(t):
        e = [0.0, 0.0, 0.0]
        if t >= t_step:
            e[axis] = amp
        return tuple(e)
    return exc
