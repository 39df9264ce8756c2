"""PX4's multicopter attitude cascade as the simulator flies it (the ``px4`` profile).

The loop, per axis (roll, pitch, yaw), as PX4's ``mc_att_control`` and ``mc_rate_control``
run it:

1. attitude P on the quaternion error (PX4's ``AttitudeControl``):
   ``q_e = q⁻¹ ⊗ q_d``, ``e = 2 sign(q_e,w) q_e,xyz`` (body FRD, the small-angle
   equivalent of ``[φ_d - φ, θ_d - θ, ψ_d - ψ]``), rate setpoint ``ω_sp = P_att ⊙ e``
   clipped to ``MC_*RATE_MAX``;
2. rate PID (PX4's ``RateControl``, parallel gains times ``MC_*RATE_K``):
   ``τ_n = K P (ω_sp - ω_f) + ∫ K I (ω_sp - ω_f) - K D d(ω_d)/dt + FF ω_sp``,
   with ``ω_f`` the gyro through the ``IMU_GYRO_CUTOFF`` low-pass and ``ω_d`` the gyro
   through the ``IMU_DGYRO_CUTOFF`` low-pass (D on the measurement, never on the
   setpoint); the integrator grows by ``(1 - (e / 400°/s)²)`` of its input (PX4's
   anti-windup) and is clipped to ``MC_RR_INT_LIM`` / ``MC_PR_INT_LIM``; the
   normalised torque ``τ_n`` is clipped to ±1;
3. control effectiveness: angular acceleration ``ω̇ = B ⊙ τ_n - J⁻¹ (ω × J ω)``
   [rad/s² per unit normalised torque];
4. thrust: the normalised collective thrust (``MPC_THR_HOVER`` at hover) goes through
   the rotor lag (second order ``T_th``, ``ζ``) to ``u4 = K thr`` [N], with no thrust loop.

Both low-passes are second-order Butterworth filters (PX4's ``LowPassFilter2p``),
simulated in continuous time with the loop: the cascade is continuous, so a transport
delay of any length (not a multiple of the physics step) acts exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hexaid.core.frames import G_MPS2
from hexaid.core.rotations import body_z_of_quat, quat_of_euler

__all__ = ["RatePID", "Px4Params", "Px4Plant", "rk4_step"]

_SQRT2 = math.sqrt(2.0)
_I_FACTOR_RATE = math.radians(400.0)       # PX4 RateControl: integrator fades out at 400 °/s


@dataclass(frozen=True)
class RatePID:
    """One axis of PX4's rate controller (``MC_<AXIS>RATE_P/I/D/K/FF``).

    Attributes
    ----------
    P : float [unit torque / (rad/s)]
    I : float [unit torque / rad]
    D : float [unit torque / (rad/s²)]
    K : float  overall gain (PX4 multiplies P, I and D by it, not FF)
    FF : float [unit torque / (rad/s)]  feed-forward of the rate setpoint
    """

    P: float
    I: float
    D: float
    K: float = 1.0
    FF: float = 0.0


@dataclass(frozen=True)
class Px4Params:
    """PX4 multicopter attitude and rate controller settings, and the vehicle's control
    effectiveness (not a PX4 parameter: the airframe's physics).

    Attributes
    ----------
    roll_p, pitch_p, yaw_p : float [1/s]
        ``MC_ROLL_P``, ``MC_PITCH_P``, ``MC_YAW_P``.
    roll_rate, pitch_rate, yaw_rate : RatePID
    int_lim : tuple [unit torque]
        ``MC_RR_INT_LIM``, ``MC_PR_INT_LIM``, ``MC_YR_INT_LIM``.
    rate_max_dps : tuple [°/s]
        ``MC_ROLLRATE_MAX``, ``MC_PITCHRATE_MAX``, ``MC_YAWRATE_MAX``.
    gyro_cutoff_hz, dgyro_cutoff_hz : float [Hz]
        ``IMU_GYRO_CUTOFF``, ``IMU_DGYRO_CUTOFF``.
    effectiveness_radps2 : tuple [rad/s² per unit normalised torque]
        Roll, pitch, yaw control effectiveness.
    """

    roll_p: float = 6.5
    pitch_p: float = 6.5
    yaw_p: float = 2.8
    roll_rate: RatePID = RatePID(0.15, 0.2, 0.003)
    pitch_rate: RatePID = RatePID(0.15, 0.2, 0.003)
    yaw_rate: RatePID = RatePID(0.2, 0.1, 0.0)
    int_lim: tuple[float, float, float] = (0.3, 0.3, 0.3)
    rate_max_dps: tuple[float, float, float] = (220.0, 220.0, 200.0)
    gyro_cutoff_hz: float = 40.0
    dgyro_cutoff_hz: float = 30.0
    effectiveness_radps2: tuple[float, float, float] = (113.0, 108.0, 14.0)

    def log_params(self, hover_thrust: float, gyro_rate_hz: int = 1000) -> dict[str, float | int]:
        """The parameters as PX4 stores them (floats, and int32 where PX4 has an INT32).

        Parameters
        ----------
        hover_thrust : float
            ``MPC_THR_HOVER`` (normalised thrust at hover).
        gyro_rate_hz : int [Hz]
            ``IMU_GYRO_RATEMAX``.
        """
        out: dict[str, float | int] = {
            "MC_ROLL_P": self.roll_p, "MC_PITCH_P": self.pitch_p, "MC_YAW_P": self.yaw_p,
        }
        for axis, pid in (("ROLL", self.roll_rate), ("PITCH", self.pitch_rate),
                          ("YAW", self.yaw_rate)):
            for k in ("P", "I", "D", "K", "FF"):
                out[f"MC_{axis}RATE_{k}"] = float(getattr(pid, k))
        for name, lim in zip(("MC_RR_INT_LIM", "MC_PR_INT_LIM", "MC_YR_INT_LIM"), self.int_lim):
            out[name] = float(lim)
        for name, r in zip(("MC_ROLLRATE_MAX", "MC_PITCHRATE_MAX", "MC_YAWRATE_MAX"),
                           self.rate_max_dps):
            out[name] = float(r)
        out["IMU_GYRO_CUTOFF"] = float(self.gyro_cutoff_hz)
        out["IMU_DGYRO_CUTOFF"] = float(self.dgyro_cutoff_hz)
        out["IMU_GYRO_RATEMAX"] = int(gyro_rate_hz)
        out["MPC_THR_HOVER"] = float(hover_thrust)
        return {k: (float(v) if isinstance(v, float) else v) for k, v in out.items()}

    def as_dict(self) -> dict:
        """Plain-data form (``truth.json``)."""
        return {
            "MC_ROLL_P": self.roll_p, "MC_PITCH_P": self.pitch_p, "MC_YAW_P": self.yaw_p,
            "roll_rate": vars(self.roll_rate), "pitch_rate": vars(self.pitch_rate),
            "yaw_rate": vars(self.yaw_rate), "int_lim": list(self.int_lim),
            "rate_max_dps": list(self.rate_max_dps), "IMU_GYRO_CUTOFF": self.gyro_cutoff_hz,
            "IMU_DGYRO_CUTOFF": self.dgyro_cutoff_hz,
            "control_effectiveness_radps2": list(self.effectiveness_radps2),
        }


class Px4Plant:
    """Rigid body + PX4 cascade + rotor lag, integrated with RK4 (scalar code).

    State: ``p(3) v(3) q(4) ω(3) u4 u̇4`` [NED m, m/s, body→earth quaternion, rad/s, N,
    N/s], then per axis the gyro low-pass ``(y, ẏ)``, the D-term low-pass ``(y, ẏ)`` and
    the rate integrator.  The setpoint ``sp = (φ_d, θ_d, ψ_d, u4_d)`` [rad, N] is held
    over a step; ``u4_d`` is the collective thrust command in newtons of the nominal
    scale (normalised thrust × ``thrust_scale_n``).

    Attributes
    ----------
    F : tuple [N, NED]  external force on the translational dynamics
    gyro_offset : tuple [rad/s]  bias + noise (+ vibration) added to the gyro the filters
        see (held over a step)
    thrust_factor : float  thrust per unit command relative to nominal (battery sag,
        ground effect; held over a step)
    """

    def __init__(self, v, p0, u4_hover: float):
        self._init_body(v, v.px4, p0, u4_hover, 15)
        c = self.c
        self._wg = 2 * math.pi * c.gyro_cutoff_hz
        self._wd = 2 * math.pi * c.dgyro_cutoff_hz
        self._pids = (c.roll_rate, c.pitch_rate, c.yaw_rate)
        self._patt = (c.roll_p, c.pitch_p, c.yaw_p)
        self._rmax = tuple(math.radians(r) for r in c.rate_max_dps)
        self._sp_key = None
        # per axis: K P, K I, K D, FF
        self._pid_arrays = tuple((p.K * p.P, p.K * p.I, p.K * p.D, p.FF) for p in self._pids)
        self._T_th, self._zeta = v.T_th_s, v.zeta
        self._qd = (1.0, 0.0, 0.0, 0.0)

    def _init_body(self, v, params, p0, u4_hover: float, n_loop_states: int) -> None:
        """The state a cascade plant starts from: at rest at ``p0`` [m, NED], level, the
        thrust at ``u4_hover`` [N], then ``n_loop_states`` zeros (the loop's filters and
        integrators); no external force, gyro offset or thrust change yet."""
        self.v = v
        self.c = params
        self.m = v.mass_kg
        self.J = v.inertia_kg_m2
        self.x = [p0[0], p0[1], p0[2], 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                  u4_hover, 0.0] + [0.0] * n_loop_states
        self.F = (0.0, 0.0, 0.0)
        self.gyro_offset = (0.0, 0.0, 0.0)
        self.thrust_factor = 1.0

    def _q_setpoint(self, sp) -> tuple[float, float, float, float]:
        key = (sp[0], sp[1], sp[2])
        if key != self._sp_key:
            self._sp_key = key
            self._qd = quat_of_euler(*key)
        return self._qd

    def rate_setpoint(self, x, sp) -> tuple[float, float, float]:
        """PX4's attitude P: body rate setpoint [rad/s] for state ``x`` and setpoint ``sp``."""
        qw, qx, qy, qz = x[6], x[7], x[8], x[9]
        dw, dx, dy, dz = self._q_setpoint(sp)
        # q_e = conj(q) ⊗ q_d
        ew = qw * dw + qx * dx + qy * dy + qz * dz
        ex = qw * dx - qx * dw - qy * dz + qz * dy
        ey = qw * dy + qx * dz - qy * dw - qz * dx
        ez = qw * dz - qx * dy + qy * dx - qz * dw
        s = 2.0 if ew >= 0 else -2.0
        out = []
        for e, p, rmax in zip((ex, ey, ez), self._patt, self._rmax):
            r = p * s * e
            out.append(rmax if r > rmax else (-rmax if r < -rmax else r))
        return out[0], out[1], out[2]

    def _control(self, x, sp):
        """PX4's cascade at state ``x``: normalised torques ``(τ_r, τ_p, τ_y)`` and the
        derivatives of the 15 controller states (both low-passes and the integrators)."""
        (g0, g0d, g1, g1d, g2, g2d, d0, d0d, d1, d1d, d2, d2d, i0, i1, i2) = x[15:30]
        qw, qx, qy, qz, wx, wy, wz = x[6:13]
        # attitude P on the quaternion error q_e = conj(q) ⊗ q_d
        dw, dx, dy, dz = self._q_setpoint(sp)
        s = 2.0 if qw * dw + qx * dx + qy * dy + qz * dz >= 0 else -2.0
        pr, pp, py_ = self._patt
        mr, mp, my = self._rmax
        r0 = pr * s * (qw * dx - qx * dw - qy * dz + qz * dy)
        r1 = pp * s * (qw * dy + qx * dz - qy * dw - qz * dx)
        r2 = py_ * s * (qw * dz - qx * dy + qy * dx - qz * dw)
        r0 = mr if r0 > mr else (-mr if r0 < -mr else r0)
        r1 = mp if r1 > mp else (-mp if r1 < -mp else r1)
        r2 = my if r2 > my else (-my if r2 < -my else r2)
        # gyro (with its offset) through the two low-passes
        o0, o1, o2 = self.gyro_offset
        wg, wd = self._wg, self._wd
        wg2, wd2, kg, kd = wg * wg, wd * wd, _SQRT2 * wg, _SQRT2 * wd
        # rate PID (D on the D-term low-pass's derivative), normalised torque clipped to ±1
        a0, a1, a2 = self._pid_arrays
        e0, e1, e2 = r0 - g0, r1 - g1, r2 - g2
        t0 = a0[0] * e0 - a0[2] * d0d + i0 + a0[3] * r0
        t1 = a1[0] * e1 - a1[2] * d1d + i1 + a1[3] * r1
        t2 = a2[0] * e2 - a2[2] * d2d + i2 + a2[3] * r2
        t0 = 1.0 if t0 > 1.0 else (-1.0 if t0 < -1.0 else t0)
        t1 = 1.0 if t1 > 1.0 else (-1.0 if t1 < -1.0 else t1)
        t2 = 1.0 if t2 > 1.0 else (-1.0 if t2 < -1.0 else t2)
        f0, f1, f2 = e0 / _I_FACTOR_RATE, e1 / _I_FACTOR_RATE, e2 / _I_FACTOR_RATE
        wm0, wm1, wm2 = wx + o0, wy + o1, wz + o2
        return t0, t1, t2, [
            g0d, wg2 * (wm0 - g0) - kg * g0d, g1d, wg2 * (wm1 - g1) - kg * g1d,
            g2d, wg2 * (wm2 - g2) - kg * g2d,
            d0d, wd2 * (wm0 - d0) - kd * d0d, d1d, wd2 * (wm1 - d1) - kd * d1d,
            d2d, wd2 * (wm2 - d2) - kd * d2d,
            (1.0 - f0 * f0 if f0 * f0 < 1.0 else 0.0) * a0[1] * e0,
            (1.0 - f1 * f1 if f1 * f1 < 1.0 else 0.0) * a1[1] * e1,
            (1.0 - f2 * f2 if f2 * f2 < 1.0 else 0.0) * a2[1] * e2]

    def _body(self, x, thrust_n: float, torque_acc) -> list[float]:
        """Rigid-body derivatives (p, v, q, ω) for a thrust [N] along body -z and angular
        accelerations from the torques ``torque_acc`` [rad/s², before the gyroscopic term]."""
        qw, qx, qy, qz, wx, wy, wz = x[6:13]
        m = self.m
        Fx, Fy, Fz = self.F
        Jx, Jy, Jz = self.J
        r02, r12, r22 = body_z_of_quat(qw, qx, qy, qz)
        return [x[3], x[4], x[5],
                (-r02 * thrust_n + Fx) / m,
                (-r12 * thrust_n + Fy) / m,
                (-r22 * thrust_n + Fz) / m + G_MPS2,
                0.5 * (-qx * wx - qy * wy - qz * wz), 0.5 * (qw * wx + qy * wz - qz * wy),
                0.5 * (qw * wy - qx * wz + qz * wx), 0.5 * (qw * wz + qx * wy - qy * wx),
                torque_acc[0] - (wy * Jz * wz - wz * Jy * wy) / Jx,
                torque_acc[1] - (wz * Jx * wx - wx * Jz * wz) / Jy,
                torque_acc[2] - (wx * Jy * wy - wy * Jx * wx) / Jz]

    def deriv(self, x, sp):
        t0, t1, t2, ctrl = self._control(x, sp)
        B0, B1, B2 = self.c.effectiveness_radps2
        uc, ucd = x[13], x[14]
        T, zeta = self._T_th, self._zeta
        return (self._body(x, self.thrust_factor * uc, (B0 * t0, B1 * t1, B2 * t2))
                + [ucd, (sp[3] - 2 * zeta * T * ucd - uc) / (T * T)] + ctrl)

    def thrust(self) -> float:
        """The rotors' total thrust [N]."""
        return self.thrust_factor * self.x[13]

    def step(self, dt: float, sp) -> None:
        x = rk4_step(self.deriv, self.x, dt, sp)
        for i, lim in enumerate(self.c.int_lim):
            x[27 + i] = lim if x[27 + i] > lim else (-lim if x[27 + i] < -lim else x[27 + i])
        self.x = x

    def setpoint_jump(self, d_phi: float, d_theta: float, d_psi: float, d_u4: float) -> None:
        """PX4 differentiates the measurement only: a setpoint step gives no impulse."""

    def accel(self) -> tuple[float, float, float]:
        d = self.deriv(self.x, (0.0, 0.0, 0.0, self.x[13]))
        return d[3], d[4], d[5]

    def filtered_gyro(self) -> tuple[float, float, float]:
        """``vehicle_angular_velocity``: the gyro after the ``IMU_GYRO_CUTOFF`` low-pass [rad/s]."""
        return self.x[15], self.x[17], self.x[19]


def rk4_step(deriv, x: list, dt: float, sp) -> list:
    """One classical Runge-Kutta step of ``x' = deriv(x, sp)`` over ``dt`` [s], with the
    attitude quaternion (state entries 6-9, ``[w, x, y, z]`` body to NED) renormalised."""
    k1 = deriv(x, sp)
    x2 = [a + 0.5 * dt * b for a, b in zip(x, k1)]
    k2 = deriv(x2, sp)
    x3 = [a + 0.5 * dt * b for a, b in zip(x, k2)]
    k3 = deriv(x3, sp)
    x4 = [a + dt * b for a, b in zip(x, k3)]
    k4 = deriv(x4, sp)
    x = [a + dt / 6.0 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]
    n = math.sqrt(x[6] ** 2 + x[7] ** 2 + x[8] ** 2 + x[9] ** 2)
    x[6] /= n
    x[7] /= n
    x[8] /= n
    x[9] /= n
    return x
