"""Causal discrete-time filters of the DOB, as the vehicle runs them online.

``Q Λ_n⁻¹`` (proper) is discretised with Tustin's method, ``Q`` on the command path with
an exact zero-order hold (strictly proper, so the online loop has no algebraic loop:
the command of step k enters the ``Q r_d`` filter after d̂_k is computed).  Filters start
in the steady state of their first input (no start-up transient from zero state).

The offline replay (:mod:`hexaid.dob.replay`) offers this causal form as
``discretisation="online"`` to reproduce a logged online d̂ sample for sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexaid.core.models import (
    Coeffs,
    TFLike,
    check_q_lambda_proper,
    coefficients,
    nominal_attitude,
    nominal_attitude_coeffs,
    nominal_thrust,
    nominal_thrust_coeffs,
    qfilter_coeffs,
)
from hexaid.core.rotations import euler_of_quat, rotmat_of_quat

__all__ = ["DiscreteFilter", "discretise", "OnlineDob", "nominal_models", "nominal_model_coeffs",
           "q_over_lambda"]


@dataclass
class DiscreteFilter:
    """A SISO discrete state-space filter ``x+ = A x + B u``, ``y = C x + D u``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: float
    x: np.ndarray

    def reset_steady(self, u0: float) -> None:
        """Set the state to the steady state for a constant input ``u0``."""
        n = self.A.shape[0]
        if n == 0:
            return
        self.x = np.linalg.solve(np.eye(n) - self.A, self.B * u0)

    def output(self, u: float = 0.0) -> float:
        """``C x + D u`` without advancing the state."""
        return float(self.C @ self.x) + self.D * u

    def step(self, u: float) -> float:
        """Output for input ``u``, then advance the state."""
        y = float(self.C @ self.x) + self.D * u
        self.x = self.A @ self.x + self.B * u
        return y


def discretise(sys: TFLike, fs_hz: float, method: str) -> DiscreteFilter:
    """Discretise a proper SISO transfer function at ``fs_hz`` [Hz].

    ``method`` is ``"bilinear"`` (Tustin) or ``"zoh"``; returns a :class:`DiscreteFilter`.
    """
    from scipy import signal

    num, den = coefficients(sys)
    A, B, C, D = signal.tf2ss(num, den)
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, D), 1.0 / fs_hz, method=method)
    return DiscreteFilter(Ad, Bd[:, 0].copy(), Cd[0].copy(), float(Dd[0, 0]),
                          np.zeros(Ad.shape[0]))


def nominal_models(roll_pid, pitch_pid=None, inertia=None, T_th_s=None, zeta=None,
                   thrust_pid=None):
    """``(Λ_n,roll, Λ_n,pitch, Λ_n,t)`` as transfer functions (eq. 14, 15).

    Parameters
    ----------
    roll_pid : PID or Vehicle
        The roll angle PID, or a :class:`~hexaid.io.vehicle.Vehicle` (then the other
        arguments come from it: its gains, inertia [kg m²], ``T_th`` [s] and ``zeta``).
    pitch_pid : PID
    inertia : sequence of 3 float [kg m²]
    T_th_s : float [s]
    zeta : float
    thrust_pid : PID or None

    Raises
    ------
    InputError
        A Vehicle that lacks the attitude gains, ``T_th`` or ``zeta``.
    """
    from hexaid.io.vehicle import Vehicle

    if isinstance(roll_pid, Vehicle):
        v = roll_pid
        lacks = [k for k, x in (("attitude.roll", v.roll), ("attitude.pitch", v.pitch),
                                ("thrust.T_th", v.T_th_s), ("thrust.zeta", v.zeta)) if x is None]
        if lacks:
            from hexaid.errors import InputError

            raise InputError(f"the vehicle lacks {', '.join(lacks)} for the nominal models "
                             "(identify them: hexaid ident --save-vehicle)", path=v.source)
        roll_pid, pitch_pid, inertia = v.roll, v.pitch, v.inertia_kg_m2
        T_th_s, zeta, thrust_pid = v.T_th_s, v.zeta, v.thrust_pid
    return (nominal_attitude(roll_pid, inertia[0]), nominal_attitude(pitch_pid, inertia[1]),
            nominal_thrust(T_th_s, zeta, thrust_pid))


def nominal_model_coeffs(roll_pid, pitch_pid, inertia, T_th_s, zeta, thrust_pid
                         ) -> tuple[Coeffs, Coeffs, Coeffs]:
    """:func:`nominal_models` as ``(num, den)`` pairs."""
    return (nominal_attitude_coeffs(roll_pid, inertia[0]),
            nominal_attitude_coeffs(pitch_pid, inertia[1]),
            nominal_thrust_coeffs(T_th_s, zeta, thrust_pid))


def q_over_lambda(Q: TFLike, nominal: TFLike) -> Coeffs:
    """``Q Λ_n⁻¹`` as ``(num, den)`` (no cancellation: the same transfer function)."""
    qn, qd = coefficients(Q)
    ln, ld = coefficients(nominal)
    num, den = np.polymul(qn, ld), np.polymul(qd, ln)
    return num / den[0], den / den[0]


class OnlineDob:
    """The online acceleration DOB of Fig. 4 in DESIGN.md's ``dob`` form.

    ``r̂ = G⁻¹(q̂, Q u4_d)(R(q̂) f̂)``, ``d̂ = G(q̂, Q u4_d)(Q Λ_n⁻¹ r̂ - Q r_d)`` with the
    sign-corrected small-angle G of :mod:`hexaid.core.frames`.
    """

    def __init__(self, f_inv: list[DiscreteFilter], f_cmd: list[DiscreteFilter], mass_kg: float):
        self.f_inv = f_inv      # Q Λ_n⁻¹ per channel (roll, pitch, thrust)
        self.f_cmd = f_cmd      # Q per channel
        self.m = mass_kg

    @classmethod
    def create(cls, vehicle, tau_s: float, q_a, fs_hz: float, u4_hover_n: float) -> "OnlineDob":
        """Build the filters for a :class:`hexaid.sim.core.SimVehicle` at trim."""
        import control

        Q = _tf(qfilter_coeffs(tau_s, q_a))
        models = nominal_models(vehicle.roll, vehicle.pitch, vehicle.inertia_kg_m2,
                                vehicle.T_th_s, vehicle.zeta, vehicle.thrust_pid)
        f_inv, f_cmd = [], []
        for name, lam, r0 in zip(("roll", "pitch", "thrust"), models, (0.0, 0.0, u4_hover_n)):
            check_q_lambda_proper(Q, lam, name)
            fi = discretise(control.minreal(Q / lam, verbose=False), fs_hz, "bilinear")
            fc = discretise(Q, fs_hz, "zoh")
            fi.reset_steady(r0)
            fc.reset_steady(r0)
            f_inv.append(fi)
            f_cmd.append(fc)
        return cls(f_inv, f_cmd, vehicle.mass_kg)

    def estimate(self, q_meas, f_meas) -> tuple[float, float, float]:
        """d̂ [m/s², NED] from the attitude estimate and IMU specific force of this step."""
        # R(q) f  (= a - g Z_e)
        f0, f1, f2 = f_meas
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rotmat_of_quat(q_meas)
        a0 = r00 * f0 + r01 * f1 + r02 * f2
        a1 = r10 * f0 + r11 * f1 + r12 * f2
        a2 = r20 * f0 + r21 * f1 + r22 * f2
        phi, theta, psi = euler_of_quat(*q_meas)
        cmd = [f.output() for f in self.f_cmd]          # Q r_d (strictly proper: past r_d)
        u = cmd[2]                                       # Q u4_d, G's thrust gain [N]
        m = self.m
        sp, cp = math.sin(psi), math.cos(psi)
        k = m / u
        cc = math.cos(phi) * math.cos(theta)
        r_hat = (k * (-sp * a0 + cp * a1), k * (-cp * a0 - sp * a1), -m * a2 / cc)
        y1 = [f.step(r) for f, r in zip(self.f_inv, r_hat)]
        e0, e1, e2 = y1[0] - cmd[0], y1[1] - cmd[1], y1[2] - cmd[2]
        g = u / m
        return (g * (-sp * e0 - cp * e1), g * (cp * e0 - sp * e1), -cc * e2 / m)

    def update_command(self, phi_d: float, theta_d: float, u4_d_n: float) -> None:
        """Feed this step's command r_d into the ``Q r_d`` filters."""
        for f, r in zip(self.f_cmd, (phi_d, theta_d, u4_d_n)):
            f.step(r)


def _tf(c: Coeffs):
    import control

    return control.tf(list(c[0]), list(c[1]))
