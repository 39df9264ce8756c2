"""The paper's inner loops as the simulator flies them (the ``paper`` profile).

Per axis, the angle PID -> torque with inertia J (eq. 14 structure, derivative on the
error: on the measured angle rate while the held setpoint is constant, plus the impulse
of :meth:`PaperPlant.setpoint_jump` when it steps), and the thrust PID through the
second-order rotor lag ``T_th``, ``ζ`` (eq. 15 structure), on the nonlinear rigid body of
eq. 2 (full rotation, NED/FRD) with an external force on the translational dynamics;
integrated with RK4 at the physics rate.
"""

from __future__ import annotations

import math

from hexaid.core.frames import G_MPS2
from hexaid.core.rotations import body_z_of_quat, euler_of_quat, wrap_angle
from hexaid.sim.px4_loop import rk4_step

__all__ = ["PaperPlant"]


class PaperPlant:
    """Rigid body + the paper's inner loops, integrated with RK4 (scalar code: fast in
    CPython).

    Parameters
    ----------
    v : SimVehicle
        The true vehicle (:class:`hexaid.sim.core.SimVehicle`; ``px4`` and ``ardupilot``
        unset).
    p0 : sequence of 3 floats [m, NED]
        Initial position; the vehicle starts level, at rest, in trimmed hover.
    u4_hover : float [N]
        Hover thrust (the thrust PID's integral state starts at trim).
    """

    def __init__(self, v, p0, u4_hover: float):
        self.v = v
        self.m = v.mass_kg
        self.J = v.inertia_kg_m2
        # state: p(3) v(3) q(4) w(3) uc ucd int_t int_r int_p int_y
        self.x = [p0[0], p0[1], p0[2], 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                  u4_hover, 0.0, 0.0, 0.0, 0.0, 0.0]
        # integral states chosen for trim: thrust PID output must equal u4_hover
        if v.thrust_pid.I != 0:
            self.x[15] = u4_hover / v.thrust_pid.I
        self.F = (0.0, 0.0, 0.0)

    def deriv(self, x, sp):
        v = self.v
        phi_d, theta_d, psi_d, u4d = sp
        qw, qx, qy, qz = x[6], x[7], x[8], x[9]
        wx, wy, wz = x[10], x[11], x[12]
        uc, ucd = x[13], x[14]
        r02, r12, r22 = body_z_of_quat(qw, qx, qy, qz)
        m = self.m
        Fx, Fy, Fz = self.F
        ax = (-r02 * uc + Fx) / m
        ay = (-r12 * uc + Fy) / m
        az = (-r22 * uc + Fz) / m + G_MPS2
        phi, theta, psi = euler_of_quat(qw, qx, qy, qz)
        sphi, cphi = math.sin(phi), math.cos(phi)
        cth = math.cos(theta)
        tth = math.tan(theta)
        phid = wx + (wy * sphi + wz * cphi) * tth
        thed = wy * cphi - wz * sphi
        psid = (wy * sphi + wz * cphi) / cth
        er, ep, ey = phi_d - phi, theta_d - theta, wrap_angle(psi_d - psi)
        tr = v.roll.P * er + v.roll.I * x[16] - v.roll.D * phid
        tp = v.pitch.P * ep + v.pitch.I * x[17] - v.pitch.D * thed
        ty = v.yaw.P * ey + v.yaw.I * x[18] - v.yaw.D * psid
        Jx, Jy, Jz = self.J
        dwx = (tr - (wy * Jz * wz - wz * Jy * wy)) / Jx
        dwy = (tp - (wz * Jx * wx - wx * Jz * wz)) / Jy
        dwz = (ty - (wx * Jy * wy - wy * Jx * wx)) / Jz
        dqw = 0.5 * (-qx * wx - qy * wy - qz * wz)
        dqx = 0.5 * (qw * wx + qy * wz - qz * wy)
        dqy = 0.5 * (qw * wy - qx * wz + qz * wx)
        dqz = 0.5 * (qw * wz + qx * wy - qy * wx)
        et = u4d - uc
        tp_ = v.thrust_pid
        cmd = tp_.P * et + tp_.I * x[15] - tp_.D * ucd
        T = v.T_th_s
        ucdd = (cmd - 2 * v.zeta * T * ucd - uc) / (T * T)
        self.last_demands = (tr, tp, ty, cmd)
        return [x[3], x[4], x[5], ax, ay, az, dqw, dqx, dqy, dqz, dwx, dwy, dwz,
                ucd, ucdd, et, er, ep, ey]

    def step(self, dt: float, sp) -> None:
        x = rk4_step(self.deriv, self.x, dt, sp)
        self.x = x

    def setpoint_jump(self, d_phi: float, d_theta: float, d_psi: float, d_u4: float) -> None:
        """Impulse of the derivative-on-error terms when the held setpoint steps."""
        v, x = self.v, self.x
        x[10] += v.roll.D * d_phi / self.J[0]
        x[11] += v.pitch.D * d_theta / self.J[1]
        x[12] += v.yaw.D * d_psi / self.J[2]
        x[14] += v.thrust_pid.D * d_u4 / (v.T_th_s ** 2)

    def accel(self) -> tuple[float, float, float]:
        d = self.deriv(self.x, (0.0, 0.0, 0.0, 0.0))
        return d[3], d[4], d[5]

    def thrust(self) -> float:
        """The rotors' total thrust [N]."""
        return self.x[13]
