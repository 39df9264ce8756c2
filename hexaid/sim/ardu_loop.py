"""ArduCopter's attitude cascade as the simulator flies it (the ``ardupilot`` profile).

What ArduCopter 4.x runs per axis (``AC_AttitudeControl`` + ``AC_PID``), as simulated here:

1. input shaping (``input_euler_angle_roll_pitch_euler_rate_yaw`` with
   ``ATC_RATE_FF_ENAB = 1``), at the 400 Hz loop rate (:class:`InputShaper`): the target
   angle ``φ_t`` moves towards the demanded ``φ_des`` at the rate
   ``φ̇_t = sqrt_controller(φ_des - φ_t, 1 / ATC_INPUT_TC, ATC_ACCEL_R_MAX)``, the change of
   ``φ̇_t`` per loop limited by ``ATC_ACCEL_R_MAX``; ``φ_t`` then advances by ``φ̇_t dt``.
   ``φ_t`` is what ``ATT.DesRoll`` logs (``get_att_target_euler_cd``);
2. angle P (``attitude_controller_run_quat``, ``update_ang_vel_target_from_att_error``): the
   rate target ``ω_t = sqrt_controller(e, ATC_ANG_RLL_P, ATC_ACCEL_R_MAX / 2) + ω_ff``, with
   ``e`` the body-frame attitude error (``2 sign(q_e,w) q_e,xyz``, ``q_e = q⁻¹ q_t``) and
   ``ω_ff = q_e v_t q_e⁻¹`` the target's own angular velocity (the rate feed-forward):
   ``v_t = euler_rate_to_ang_vel(φ_t, θ_t; φ̇_t, θ̇_t, 0)`` in the target frame, rotated
   into the body frame by ``q_e`` (``rotation_target_to_body``).  ArduCopter splits ``e``
   into the thrust vector's correction and the heading's (``thrust_heading_rotation_angles``,
   axis-angle); the error here is the same body-frame rotation, its split and the
   axis-angle's ``2 sin(|e|/2)`` against ``|e|`` left out (differences third order in
   the error, or second in the error times the heading error).  The sqrt controller is
   linear, ``P e``, for errors below ``(ATC_ACCEL_R_MAX / 2) / P²`` (0.47 rad with the
   defaults) and is simulated in full;
   ``ω_t`` is what ``RATE.RDes`` logs;
3. rate PID (``rate_controller_run`` -> ``AC_PID::update_all``): the target through the
   first-order ``FLTT`` low-pass, ``x_T``; the error ``x_T - ω_g`` (``ω_g`` the gyro through
   the second-order ``INS_GYRO_FILTER`` low-pass) through the first-order ``FLTE``
   low-pass, ``e_f``; the derivative of ``e_f`` through the first-order ``FLTD`` low-pass,
   ``d``; the integrator of ``I e_f`` clipped to ``IMAX``; the output
   ``τ = P e_f + ∫ I e_f + D d + FF x_T`` (D on the error), clipped to ±1;
4. control effectiveness: ``ω̇ = B ⊙ τ - J⁻¹ (ω × J ω)`` [rad/s² per unit torque];
5. thrust: the throttle out (``CTUN.ThO`` = ``RATE.AOut`` = ``motors->get_throttle()``: the
   position controller's throttle after the angle boost and the motors' throttle filter,
   :class:`ThrottleFilter`) through the rotor lag (second order ``T_th``, ``ζ``) to
   ``u4 = K ThO`` [N]; ``MOT_THST_EXPO``'s thrust linearisation is taken as exact (thrust
   proportional to throttle out).

The cascade is simulated in continuous time with the loop (RK4, :func:`rk4_step`), the
target ``(φ_t, θ_t, ψ_t, φ̇_t, θ̇_t)`` held between the 400 Hz loop instants and arriving a
transport delay after it was logged (any delay, off the physics grid).  Not simulated:
the harmonic notch, ``ATC_RAT_*_SMAX`` slew limiting, ``MOT_THST_EXPO`` curvature.
The logged accelerometer goes through ``INS_ACCEL_FILTER`` (:mod:`hexaid.sim.ardu_log`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hexaid.sim.px4_loop import Px4Plant, rk4_step

__all__ = ["AcRatePID", "ArduParams", "ArduPlant", "InputShaper", "ThrottleFilter",
           "sqrt_controller"]

_SQRT2 = math.sqrt(2.0)
_CDEG = math.pi / 18000.0          # centidegrees -> rad


@dataclass(frozen=True)
class AcRatePID:
    """One axis of ArduCopter's rate PID (``ATC_RAT_<AXIS>_*``).

    Attributes
    ----------
    P : float [unit torque / (rad/s)]
    I : float [unit torque / rad]
    D : float [unit torque / (rad/s²)]
    FF : float [unit torque / (rad/s)]  feed-forward of the filtered target
    IMAX : float [unit torque]  integrator limit
    FLTT, FLTE, FLTD : float [Hz]
        First-order low-passes on the target, the error and the D term (0: none; the
        simulator needs ``FLTT`` > 0).
    """

    P: float
    I: float
    D: float
    FF: float = 0.0
    IMAX: float = 0.5
    FLTT: float = 20.0
    FLTE: float = 0.0
    FLTD: float = 20.0


@dataclass(frozen=True)
class ArduParams:
    """ArduCopter attitude controller settings (4.x defaults) and the vehicle's control
    effectiveness (the airframe's physics, not a parameter).

    Attributes
    ----------
    ang_p : tuple  ``ATC_ANG_RLL_P``, ``ATC_ANG_PIT_P``, ``ATC_ANG_YAW_P`` [1/s]
    roll_rate, pitch_rate, yaw_rate : AcRatePID
    gyro_filter_hz : float [Hz]  ``INS_GYRO_FILTER`` (second order)
    accel_filter_hz : float [Hz]  ``INS_ACCEL_FILTER`` (second order, on the logged
        accelerometer; the loops here do not use it)
    input_tc_s : float [s]  ``ATC_INPUT_TC``
    accel_max_cdss : tuple [cdeg/s²]  ``ATC_ACCEL_R_MAX``, ``ATC_ACCEL_P_MAX``
    rate_ff : bool  ``ATC_RATE_FF_ENAB``
    loop_rate_hz : int [Hz]  ``SCHED_LOOP_RATE``
    throttle_filter_hz : float [Hz]
        The motors' throttle filter cut-off the position controller sets
        (``POSCONTROL_THROTTLE_CUTOFF_FREQ_HZ``, not a parameter).
    effectiveness_radps2 : tuple [rad/s² per unit torque]
    """

    ang_p: tuple[float, float, float] = (4.5, 4.5, 4.5)
    roll_rate: AcRatePID = AcRatePID(0.135, 0.135, 0.0036)
    pitch_rate: AcRatePID = AcRatePID(0.135, 0.135, 0.0036)
    yaw_rate: AcRatePID = AcRatePID(0.18, 0.018, 0.0, FLTE=2.5, FLTD=0.0)
    gyro_filter_hz: float = 20.0
    accel_filter_hz: float = 20.0
    input_tc_s: float = 0.15
    accel_max_cdss: tuple[float, float] = (110000.0, 110000.0)
    rate_ff: bool = True
    loop_rate_hz: int = 400
    throttle_filter_hz: float = 2.0
    effectiveness_radps2: tuple[float, float, float] = (130.0, 125.0, 12.0)

    @property
    def accel_max_radss(self) -> tuple[float, float]:
        """``ATC_ACCEL_R_MAX``, ``ATC_ACCEL_P_MAX`` [rad/s²]."""
        return self.accel_max_cdss[0] * _CDEG, self.accel_max_cdss[1] * _CDEG

    def log_params(self, hover_throttle: float, log_bitmask: int) -> dict[str, float]:
        """The parameters as ArduCopter logs them in ``PARM`` (all floats).

        Parameters
        ----------
        hover_throttle : float  ``MOT_THST_HOVER`` (throttle out at hover, 0..1)
        log_bitmask : int  ``LOG_BITMASK``
        """
        out: dict[str, float] = {}
        for ax, p, pid in (("RLL", self.ang_p[0], self.roll_rate), ("PIT", self.ang_p[1],
                                                                   self.pitch_rate),
                           ("YAW", self.ang_p[2], self.yaw_rate)):
            out[f"ATC_ANG_{ax}_P"] = p
            for k in ("P", "I", "D", "FF", "IMAX", "FLTT", "FLTE", "FLTD"):
                out[f"ATC_RAT_{ax}_{k}"] = getattr(pid, k)
        out.update({
            "ATC_ACCEL_R_MAX": self.accel_max_cdss[0], "ATC_ACCEL_P_MAX": self.accel_max_cdss[1],
            "ATC_INPUT_TC": self.input_tc_s, "ATC_RATE_FF_ENAB": 1.0 if self.rate_ff else 0.0,
            "INS_GYRO_FILTER": self.gyro_filter_hz, "INS_ACCEL_FILTER": self.accel_filter_hz,
            "SCHED_LOOP_RATE": float(self.loop_rate_hz), "MOT_THST_HOVER": hover_throttle,
            "MOT_HOVER_LEARN": 2.0, "MOT_THST_EXPO": 0.0, "LOG_BITMASK": float(log_bitmask),
            "FRAME_CLASS": 2.0,     # hexa
        })
        return {k: float(v) for k, v in out.items()}

    def as_dict(self) -> dict:
        """Plain-data form (``truth.json``)."""
        return {"ang_p": list(self.ang_p), "roll_rate": vars(self.roll_rate),
                "pitch_rate": vars(self.pitch_rate), "yaw_rate": vars(self.yaw_rate),
                "INS_GYRO_FILTER": self.gyro_filter_hz, "INS_ACCEL_FILTER": self.accel_filter_hz,
                "ATC_INPUT_TC": self.input_tc_s,
                "ATC_ACCEL_MAX_cdss": list(self.accel_max_cdss),
                "ATC_RATE_FF_ENAB": int(self.rate_ff), "SCHED_LOOP_RATE": self.loop_rate_hz,
                "throttle_filter_hz": self.throttle_filter_hz,
                "control_effectiveness_radps2": list(self.effectiveness_radps2)}


def sqrt_controller(error: float, p: float, second_ord_lim: float) -> float:
    """ArduPilot's ``sqrt_controller`` without its per-step clamp: ``p error`` within
    ``second_ord_lim / p²`` of zero, a square root beyond (constant deceleration
    ``second_ord_lim``)."""
    if second_ord_lim <= 0 or p <= 0:
        return error * p
    lin = second_ord_lim / (p * p)
    if error > lin:
        return math.sqrt(2.0 * second_ord_lim * (error - 0.5 * lin))
    if error < -lin:
        return -math.sqrt(2.0 * second_ord_lim * (-error - 0.5 * lin))
    return error * p


class InputShaper:
    """ArduCopter's roll/pitch input shaping (``input_shaping_angle``) at the loop rate.

    ``step(des)`` takes the demanded angles ``(φ_des, θ_des)`` [rad] and returns the target
    ``(φ_t, θ_t)`` and its rate ``(φ̇_t, θ̇_t)`` [rad, rad/s] used by this loop; the target
    then advances by ``φ̇_t dt`` for the next loop, as ArduCopter rotates its attitude
    target by the target angular velocity at the end of each attitude-controller run.
    """

    def __init__(self, c: ArduParams, dt_s: float):
        self.c, self.dt = c, float(dt_s)
        self.angle = [0.0, 0.0]
        self.rate = [0.0, 0.0]

    def step(self, des: tuple[float, float]):
        c, dt = self.c, self.dt
        target = tuple(self.angle)
        acc = c.accel_max_radss
        for i in range(2):
            if not c.rate_ff:            # no shaping: the target is the demand, no feed-forward
                self.angle[i], self.rate[i] = des[i], 0.0
                continue
            want = sqrt_controller(des[i] - self.angle[i], 1.0 / max(c.input_tc_s, 0.01), acc[i])
            lim = acc[i] * dt
            r = self.rate[i]
            self.rate[i] = min(max(want, r - lim), r + lim) if acc[i] > 0 else want
        if not c.rate_ff:
            return (des[0], des[1]), (0.0, 0.0)
        out_rate = (self.rate[0], self.rate[1])
        self.angle = [target[0] + out_rate[0] * dt, target[1] + out_rate[1] * dt]
        return target, out_rate


class ThrottleFilter:
    """The motors' first-order throttle filter (``LowPassFilterFloat`` at the loop rate,
    ``α = dt / (dt + 1 / (2π f_c))``); ``f_c`` 0: none."""

    def __init__(self, cutoff_hz: float, dt_s: float, x0: float):
        self.alpha = 1.0 if not cutoff_hz > 0 else dt_s / (dt_s + 1.0 / (2 * math.pi * cutoff_hz))
        self.x = float(x0)

    def step(self, u: float) -> float:
        self.x += self.alpha * (u - self.x)
        return self.x


class ArduPlant(Px4Plant):
    """Rigid body + ArduCopter cascade + rotor lag, integrated with RK4 (scalar code).

    State: ``p(3) v(3) q(4) ω(3) u4 u̇4`` as :class:`~hexaid.sim.px4_loop.Px4Plant`, then
    per axis the gyro low-pass ``(y, ẏ)`` (6), the ``FLTT`` target low-pass (3), the
    ``FLTE`` error low-pass (3), the ``FLTD`` D-term low-pass (3) and the integrator (3).
    The setpoint ``sp = (φ_t, θ_t, ψ_t, u4_d, φ̇_t, θ̇_t)`` [rad, N, rad/s] is held over a step.
    """

    def __init__(self, v, p0, u4_hover: float):
        self._init_body(v, v.ardupilot, p0, u4_hover, 18)
        c: ArduParams = self.c
        self._pids = (c.roll_rate, c.pitch_rate, c.yaw_rate)
        for pid in self._pids:
            if not pid.FLTT > 0:
                raise ValueError("the ardupilot profile needs ATC_RAT_*_FLTT > 0")
        w = 2 * math.pi
        self._wg = w * c.gyro_filter_hz
        self._wt = tuple(w * p.FLTT for p in self._pids)
        self._we = tuple(w * p.FLTE for p in self._pids)
        self._wd = tuple(w * p.FLTD for p in self._pids)
        acc = c.accel_max_radss
        # the stability controller's deceleration limit: half the axis limit, in 40-720 °/s²
        self._acc_ctrl = tuple(min(max(a / 2.0, math.radians(40.0)), math.radians(720.0))
                               for a in (acc[0], acc[1], math.radians(270.0)))
        self._sp_key = None
        self._qd = (1.0, 0.0, 0.0, 0.0)
        self._T_th, self._zeta = v.T_th_s, v.zeta

    def rate_setpoint(self, x, sp) -> tuple[float, float, float]:
        """The rate target ``ω_t`` [rad/s, body FRD] (``RATE.RDes``) at state ``x``."""
        qw, qx, qy, qz = x[6], x[7], x[8], x[9]
        dw, dx, dy, dz = self._q_setpoint(sp)
        # q_e = q⁻¹ q_t: the rotation from the target frame to the body frame
        ew = qw * dw + qx * dx + qy * dy + qz * dz
        ex = qw * dx - qx * dw - qy * dz + qz * dy
        ey = qw * dy + qx * dz - qy * dw - qz * dx
        ez = qw * dz - qx * dy + qy * dx - qz * dw
        s = 2.0 if ew >= 0 else -2.0
        p = self.c.ang_p
        r = [sqrt_controller(s * e, p[i], self._acc_ctrl[i]) for i, e in enumerate((ex, ey, ez))]
        if len(sp) > 4:
            # the target's angular velocity in the target frame (euler_rate_to_ang_vel at
            # the target's angles, ψ̇_t = 0) ...
            phid, thed = sp[4], sp[5]
            vx, vy, vz = phid, math.cos(sp[0]) * thed, -math.sin(sp[0]) * thed
            # ... rotated into the body frame by q_e (v_b = q_e v q_e⁻¹, as
            # attitude_controller_run_quat's rotation_target_to_body * _ang_vel_target)
            tx, ty, tz = 2.0 * (ey * vz - ez * vy), 2.0 * (ez * vx - ex * vz), 2.0 * (ex * vy - ey * vx)
            r[0] += vx + ew * tx + ey * tz - ez * ty
            r[1] += vy + ew * ty + ez * tx - ex * tz
            r[2] += vz + ew * tz + ex * ty - ey * tx
        return r[0], r[1], r[2]

    def _control(self, x, sp):
        """ArduCopter's rate PID at state ``x``: normalised torques and the derivatives of
        the 18 controller states."""
        wt = self.rate_setpoint(x, sp)
        o = self.gyro_offset
        wg2, kg = self._wg * self._wg, _SQRT2 * self._wg
        torques, dgyro, dctrl = [], [], [[], [], [], []]
        for i in range(3):
            pid = self._pids[i]
            g, gd = x[15 + 2 * i], x[16 + 2 * i]
            xt, xe, xd, integ = x[21 + i], x[24 + i], x[27 + i], x[30 + i]
            dgyro += [gd, wg2 * (x[10 + i] + o[i] - g) - kg * gd]
            dxt = self._wt[i] * (wt[i] - xt)
            raw = xt - g                        # target (FLTT) minus filtered gyro
            draw = dxt - gd
            if self._we[i] > 0:
                dxe = self._we[i] * (raw - xe)
                ef, def_ = xe, dxe
            else:
                dxe, ef, def_ = 0.0, raw, draw
            if self._wd[i] > 0:
                dxd = self._wd[i] * (def_ - xd)
                d_term = xd
            else:
                dxd, d_term = 0.0, def_
            t = pid.P * ef + integ + pid.D * d_term + pid.FF * xt
            torques.append(1.0 if t > 1.0 else (-1.0 if t < -1.0 else t))
            dctrl[0].append(dxt)
            dctrl[1].append(dxe)
            dctrl[2].append(dxd)
            dctrl[3].append(pid.I * ef)
        return torques[0], torques[1], torques[2], dgyro + dctrl[0] + dctrl[1] + dctrl[2] + dctrl[3]

    def step(self, dt: float, sp) -> None:
        x = rk4_step(self.deriv, self.x, dt, sp)
        for i, pid in enumerate(self._pids):
            lim = pid.IMAX
            x[30 + i] = lim if x[30 + i] > lim else (-lim if x[30 + i] < -lim else x[30 + i])
        self.x = x

    def filtered_gyro(self) -> tuple[float, float, float]:
        """The gyro after ``INS_GYRO_FILTER`` [rad/s] (what ``IMU.Gyr*`` and ``RATE.R/P/Y``
        log)."""
        return self.x[15], self.x[17], self.x[19]
