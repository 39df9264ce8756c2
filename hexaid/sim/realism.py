"""Realism factors of the simulator, each a switch (:class:`Realism`), all on in the
``realistic`` profile: what real vehicles have and the estimators' model classes do not.

- ``motors``: per-motor first-order speed dynamics through a mixer (``hexa`` or ``quad``,
  X layout): PX4's allocation turns the normalised thrust and torques into per-motor
  commands ``u_i`` (clipped to 0-1), each motor's speed follows
  ``ω̇_i = (ω_max √u_i - ω_i) / T_m,i`` and pushes ``k_i ω_i²`` (so the static thrust is
  linear in ``u_i`` and the small-signal lag is first order ``T_m``); ``k_i`` and
  ``T_m,i`` spread from motor to motor;
- transport delays that are not multiples of the physics step (:mod:`hexaid.sim.profiles`);
- ``vibration``: gyro and accelerometer vibration at the rotor frequency; the rate loop
  sees the gyro through its ``IMU_GYRO_CUTOFF`` low-pass, the log holds what PX4's IMU
  integrator gives (the mean over each 4 ms logging interval);
- ``ekf``: the logged attitude estimate lags the truth (first order) and carries a
  slowly varying error;
- ``wind``: a mean wind with gusts (first-order filtered noise) and a quadratic drag
  ``-½ ρ C_d A |v - w| (v - w)``;
- ``battery_sag``: thrust per unit command falling linearly over the flight;
- ``ground_effect``: the flight takes off from 0.2 m and the thrust rises near the ground
  as ``1 / (1 - (R / 4h)²)`` (Cheeseman-Bennett), ``h`` the height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexaid.core.frames import G_MPS2
from hexaid.core.rotations import body_z_of_quat
from hexaid.sim.px4_loop import Px4Plant

__all__ = ["Realism", "MotorPx4Plant", "MotorPlant", "motor_layout", "Wind", "ekf_error", "ground_effect",
           "vibration"]


@dataclass(frozen=True)
class Realism:
    """Switches and sizes of the realism factors (all off by default).

    Attributes
    ----------
    motors : str or None
        ``"hexa"`` or ``"quad"``: per-motor dynamics through a mixer; None: the lumped
        rotor lag.
    motor_T_s : float [s]  motor speed time constant
    motor_spread : float  1-sigma relative spread of the motors' thrust constant and T_m
    arm_m : float [m]  motor distance from the centre
    yaw_moment_m : float [m]  reaction torque per newton of thrust
    vibration_accel_mps2, vibration_gyro_radps : float  amplitudes at the rotor frequency
    vibration_hz : float [Hz]  rotor frequency at hover
    ekf_lag_s : float [s]  first-order lag of the attitude estimate (0: off)
    ekf_error_rad : float [rad]  amplitude of its slowly varying roll/pitch error
    wind_mps : tuple [m/s, NED]  mean wind (None: no wind, no drag)
    gust_mps : float [m/s]  gust rms per axis
    gust_time_s : float [s]  gust correlation time
    drag_n_per_mps2 : float [N/(m/s)²]  ½ ρ C_d A
    battery_sag : float  fraction of thrust per unit command lost by the end (0.1 = 10 %)
    ground_effect : bool  take off from 0.2 m with ground effect
    rotor_radius_m : float [m]
    """

    motors: str | None = None
    motor_T_s: float = 0.04
    motor_spread: float = 0.03
    arm_m: float = 0.275
    yaw_moment_m: float = 0.016
    vibration_accel_mps2: float = 0.0
    vibration_gyro_radps: float = 0.0
    vibration_hz: float = 108.0
    ekf_lag_s: float = 0.0
    ekf_error_rad: float = 0.0
    wind_mps: tuple[float, float, float] | None = None
    gust_mps: float = 1.0
    gust_time_s: float = 2.0
    drag_n_per_mps2: float = 0.12
    battery_sag: float = 0.0
    ground_effect: bool = False
    rotor_radius_m: float = 0.12

    def factors(self) -> list[str]:
        """Names of the factors that are on."""
        out = []
        if self.motors:
            out.append(f"motors ({self.motors})")
        if self.vibration_accel_mps2 or self.vibration_gyro_radps:
            out.append("vibration")
        if self.ekf_lag_s or self.ekf_error_rad:
            out.append("ekf")
        if self.wind_mps is not None:
            out.append("wind")
        if self.battery_sag:
            out.append("battery_sag")
        if self.ground_effect:
            out.append("ground_effect")
        return out


def motor_layout(kind: str, arm_m: float, yaw_moment_m: float) -> np.ndarray:
    """Effectiveness rows of an X layout: ``A`` (4, n) maps motor thrusts [N] to
    ``[total thrust, roll, pitch, yaw torque]`` [N, N m] (body FRD, thrust along -z:
    a motor at ``(x, y)`` gives roll ``-y T`` and pitch ``x T``)."""
    if kind == "hexa":
        ang = np.radians(30.0 + 60.0 * np.arange(6))
        spin = np.array([1, -1, 1, -1, 1, -1], dtype=float)
    elif kind == "quad":
        ang = np.radians(45.0 + 90.0 * np.arange(4))
        spin = np.array([1, -1, 1, -1], dtype=float)
    else:
        raise ValueError(f"motors={kind!r} must be 'hexa' or 'quad'")
    x, y = arm_m * np.cos(ang), arm_m * np.sin(ang)
    return np.vstack([np.ones_like(x), -y, x, spin * yaw_moment_m])


class _Motors:
    """Per-motor dynamics through an allocation (mixin of the plants below): turns demands
    ``[thrust (N), roll, pitch, yaw torque (N m)]`` into per-motor commands ``u_i`` (PX4's
    pseudo-inverse allocation, clipped to 0-1), and the motor speeds into thrust and
    torques."""

    def _init_motors(self, v, u4_hover: float, seed: int) -> None:
        r: Realism = v.realism
        A = motor_layout(r.motors, r.arm_m, r.yaw_moment_m)
        n = A.shape[1]
        self.n = n
        self.t_max = v.thrust_scale_n / n                     # N per motor at u = 1
        self.omega_max = 1000.0                               # rad/s at u = 1
        rng = np.random.default_rng(60_000 + seed)
        spread = np.clip(rng.normal(0.0, r.motor_spread, (2, n)), -0.2, 0.2)
        k_nom = self.t_max / self.omega_max ** 2
        self.k = (k_nom * (1.0 + spread[0])).tolist()
        self.inv_T = (1.0 / (r.motor_T_s * (1.0 + spread[1]))).tolist()
        mix = np.linalg.pinv(A) / self.t_max                   # demands -> u
        self._mix_rows = [tuple(float(c) for c in mix[i]) for i in range(n)]
        self._A_rows = A.tolist()
        self._i0 = len(self.x)
        # trim: each motor at the speed that gives its share of the hover thrust with its
        # own thrust constant; the demands that command those speeds (torques that offset
        # the motors' spread) are what the controllers' integrators hold in trimmed hover
        share = np.linalg.pinv(A) @ np.array([u4_hover, 0.0, 0.0, 0.0])
        omega = np.sqrt(share / np.asarray(self.k))
        u0 = np.clip((omega / self.omega_max) ** 2, 0.0, 1.0)
        self.trim_demands = tuple(float(d) for d in self.t_max * (A @ u0))
        self.x = self.x + omega.tolist()

    def _motors(self, x, thrust_n: float, tr: float, tp: float, ty: float):
        """Motor speed derivatives and the total thrust [N] and torques [N m] they give."""
        wmax, f, i0 = self.omega_max, self.thrust_factor, self._i0
        dmot = []
        T = []
        for i, (a, b, c, d) in enumerate(self._mix_rows):
            u = a * thrust_n + b * tr + c * tp + d * ty
            u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
            w = x[i0 + i]
            dmot.append((wmax * math.sqrt(u) - w) * self.inv_T[i])
            T.append(f * self.k[i] * w * w)
        A = self._A_rows
        return (dmot, sum(T), sum(a * t for a, t in zip(A[1], T)),
                sum(a * t for a, t in zip(A[2], T)), sum(a * t for a, t in zip(A[3], T)))

    def _kick(self, areas) -> None:
        """Pass an impulse of the demands through the motors: ``areas`` are the impulse
        areas of ``[thrust (N s), roll, pitch, yaw torque (N m s)]`` (a derivative-on-error
        term's kick when the held setpoint steps).  Each motor's command gets the impulse
        of area ``a_i`` (the allocation of ``areas``); linearised about the motor's speed
        ``ω_i``, its speed jumps by ``ω_max² a_i / (2 ω_i T_m,i)``, so its thrust decays
        as ``t_max a_i / T_m,i e^{-t/T_m,i}``: the kick's force and torque arrive through
        the rotor lag, with the kick's area, as the rest of the demands do."""
        i0, w2 = self._i0, self.omega_max ** 2
        x = list(self.x)
        for i, (a, b, c, d) in enumerate(self._mix_rows):
            area = a * areas[0] + b * areas[1] + c * areas[2] + d * areas[3]
            w = x[i0 + i]
            if w > 1e-6:
                x[i0 + i] = max(w + w2 * area * self.inv_T[i] / (2.0 * w), 0.0)
        self.x = x

    def thrust(self) -> float:
        f, i0 = self.thrust_factor, self._i0
        return sum(f * k * w * w for k, w in zip(self.k, self.x[i0:i0 + self.n]))


class MotorPx4Plant(_Motors, Px4Plant):
    """:class:`Px4Plant` with per-motor dynamics through a mixer instead of the lumped
    rotor lag (state: the PX4 plant's, then the motor speeds [rad/s])."""

    def __init__(self, v, p0, u4_hover: float, seed: int = 0):
        Px4Plant.__init__(self, v, p0, u4_hover)
        self._init_motors(v, u4_hover, seed)
        J = v.inertia_kg_m2
        B = self.c.effectiveness_radps2
        self._torque_scale = (J[0] * B[0], J[1] * B[1], J[2] * B[2])
        for i in range(3):          # the rate integrators hold the trim torques
            self.x[27 + i] = self.trim_demands[1 + i] / self._torque_scale[i]

    def deriv(self, x, sp):
        t0, t1, t2, ctrl = self._control(x, sp)
        s0, s1, s2 = self._torque_scale
        dmot, total, tr, tp, ty = self._motors(x, sp[3], s0 * t0, s1 * t1, s2 * t2)
        Jx, Jy, Jz = self.J
        return self._body(x, total, (tr / Jx, tp / Jy, ty / Jz)) + [0.0, 0.0] + ctrl + dmot


class MotorPlant(_Motors):
    """The paper's loops (eq. 14 torques, eq. 15 thrust PID on the rotors' thrust) through
    a mixer and per-motor dynamics instead of the lumped rotor lag."""

    def __init__(self, base, v, u4_hover: float, seed: int = 0):
        self._base = base
        self.thrust_factor = 1.0
        self.x = base.x
        self._init_motors(v, u4_hover, seed)
        # the PID integrators hold the trim demands (thrust and the spread's torques)
        for i, pid in enumerate((v.roll, v.pitch, v.yaw)):
            if pid.I:
                self.x[16 + i] = self.trim_demands[1 + i] / pid.I
        if v.thrust_pid.I:
            self.x[15] = self.trim_demands[0] / v.thrust_pid.I
        base.x = self.x

    @property
    def F(self):
        return self._base.F

    @F.setter
    def F(self, value):
        self._base.F = value

    def deriv(self, x, sp):
        b = self._base
        # the thrust PID regulates the rotors' thrust: feed it in place of the lumped lag
        i0 = self._i0
        thrust = sum(self.thrust_factor * k * w * w for k, w in zip(self.k, x[i0:i0 + self.n]))
        xs = list(x[:i0])
        xs[13], xs[14] = thrust, 0.0
        d = b.deriv(xs, sp)
        tr, tp, ty, cmd = b.last_demands
        dmot, total, mr, mp, my = self._motors(x, cmd, tr, tp, ty)
        qw, qx, qy, qz = x[6:10]
        wx, wy, wz = x[10:13]
        m = b.m
        Fx, Fy, Fz = b.F
        Jx, Jy, Jz = b.J
        r02, r12, r22 = body_z_of_quat(qw, qx, qy, qz)
        d[3] = (-r02 * total + Fx) / m
        d[4] = (-r12 * total + Fy) / m
        d[5] = (-r22 * total + Fz) / m + G_MPS2
        d[10] = (mr - (wy * Jz * wz - wz * Jy * wy)) / Jx
        d[11] = (mp - (wz * Jx * wx - wx * Jz * wz)) / Jy
        d[12] = (my - (wx * Jy * wy - wy * Jx * wx)) / Jz
        d[13] = d[14] = 0.0
        return d + dmot

    def step(self, dt: float, sp) -> None:
        type(self._base).step(self, dt, sp)
        self._base.x = self.x

    def setpoint_jump(self, d_phi, d_theta, d_psi, d_u4) -> None:
        """The derivative-on-error kicks of a setpoint step go through the motors (they are
        torque and thrust demands like the rest), not straight into the body rates as in
        the lumped plant, whose torques have no rotor lag."""
        v = self._base.v
        self._kick((v.thrust_pid.D * d_u4, v.roll.D * d_phi, v.pitch.D * d_theta,
                    v.yaw.D * d_psi))
        self._base.x = self.x

    def accel(self):
        d = self.deriv(self.x, (0.0, 0.0, 0.0, 0.0))
        return d[3], d[4], d[5]


class Wind:
    """Mean wind plus first-order filtered gusts, and the quadratic drag it causes.

    The gust of each axis is an Ornstein-Uhlenbeck process (rms ``gust_mps``, correlation
    time ``gust_time_s``) advanced at the control rate.
    """

    def __init__(self, r: Realism, fs_hz: float, n: int, seed: int):
        rng = np.random.default_rng(70_000 + seed)
        a = math.exp(-1.0 / (fs_hz * r.gust_time_s))
        w = np.zeros((n, 3))
        e = rng.normal(0.0, r.gust_mps * math.sqrt(1 - a * a), (n, 3))
        g = rng.normal(0.0, r.gust_mps, 3)
        for k in range(n):
            g = a * g + e[k]
            w[k] = g
        w[:, 2] *= 0.3                                          # vertical gusts are weaker
        self.w = w + np.asarray(r.wind_mps, dtype=float)
        self.c = r.drag_n_per_mps2

    def force(self, k: int, v) -> tuple[float, float, float]:
        """Drag force [N, NED] at control step ``k`` for the vehicle velocity ``v``."""
        rx, ry, rz = v[0] - self.w[k, 0], v[1] - self.w[k, 1], v[2] - self.w[k, 2]
        s = -self.c * math.sqrt(rx * rx + ry * ry + rz * rz)
        return s * rx, s * ry, s * rz


def vibration(t_s: np.ndarray, amp: float, f_hz: float, phases: np.ndarray, period_s: float
              ) -> np.ndarray:
    """Mean over each logging interval ``[t - period, t]`` of ``amp sin(2π f t + φ_axis)``
    (what an IMU integrator logs of a vibration), shape (N, 3)."""
    w = 2 * np.pi * f_hz
    t = np.asarray(t_s)[:, None]
    return amp * (np.cos(w * (t - period_s) + phases) - np.cos(w * t + phases)) / (w * period_s)


def ekf_error(t_s: np.ndarray, r: Realism, seed: int) -> np.ndarray:
    """The attitude estimate's slowly varying error [rad, body rotation vector]: two
    sinusoids per roll/pitch axis (periods 11-37 s), total amplitude ``ekf_error_rad``;
    shape (N, 3)."""
    rng = np.random.default_rng(80_000 + seed)
    periods = rng.uniform(11.0, 37.0, (2, 2))
    phases = rng.uniform(0, 2 * np.pi, (2, 2))
    err = np.zeros((np.size(t_s), 3))
    for ax in range(2):
        err[:, ax] = 0.5 * r.ekf_error_rad * sum(
            np.sin(2 * np.pi * np.asarray(t_s) / periods[ax, j] + phases[ax, j]) for j in range(2))
    return err


def ground_effect(height_m: float, rotor_radius_m: float) -> float:
    """Thrust ratio in ground effect, ``1 / (1 - (R / 4h)²)`` (Cheeseman-Bennett), with
    the height clipped at R."""
    h = max(height_m, rotor_radius_m)
    return 1.0 / (1.0 - (rotor_radius_m / (4.0 * h)) ** 2)
