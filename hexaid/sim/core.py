"""The paper's closed loop (Fig. 4) with known truth.

Structure, per control period (``control_rate_hz``, default 250 Hz, also the log rate of
the fast topics):

1. sensors: IMU specific force (body FRD, with bias and noise), gyro, attitude estimate
   (true attitude rotated by a small noise), position and velocity (NED, noisy);
2. outer position PID -> earth-frame acceleration command ``ẍ_d``;
3. online DOB (eq. 10-11, DESIGN.md's ``dob`` form):
   ``r̂ = G⁻¹(q̂, Q u4_d)(â - g Z_e)``, ``d̂ = G (Q Λ_n⁻¹ r̂ - Q r_d)``, discretised with
   :mod:`hexaid.dob.discrete` (``Q Λ_n⁻¹`` by Tustin, ``Q r_d`` by ZOH so that the loop
   has no algebraic loop); when enabled the command becomes ``ẍ_d - d̂``;
4. exact nonlinear inversion of eq. 2 (:func:`hexaid.core.frames.attitude_thrust_from_accel`)
   -> ``r_d = [φ_d, θ_d, u4_d]`` (+ optional excitation for identification);
5. a transport delay ``T_d`` (own value for attitude and for thrust) between ``r_d`` and the
   inner loops, which see ``r_d`` as a zero-order hold of the logged samples.

Inner loops and physics run at ``physics_rate_hz`` (default 1 kHz, RK4): angle PID ->
torque with inertia J (eq. 14 structure, derivative on the error), thrust PID through the
second-order rotor lag ``T_th``, ``ζ`` (eq. 15 structure), the nonlinear rigid body of
eq. 2 (full rotation, NED/FRD) with an external force on the translational dynamics
(:mod:`hexaid.sim.paper_loop`; PX4's and ArduCopter's cascades instead:
:mod:`hexaid.sim.px4_loop`, :mod:`hexaid.sim.ardu_loop`).
So the true gray box is exactly ``exp(-s T_d) Λ_n`` (eq. 17) for a ZOH input.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

from hexaid.core.frames import G_MPS2, attitude_thrust_of_accel
from hexaid.core.pid import PID
from hexaid.core.rotations import (
    euler_of_quat,
    quat_mul,
    quat_of_euler,
    quat_of_rotvec,
    rotmat_of_quat,
    wrap_angle,
)
from hexaid.sim.paper_loop import PaperPlant
from hexaid.sim.px4_loop import Px4Params, Px4Plant

if TYPE_CHECKING:
    from hexaid.sim.ardu_loop import ArduParams
    from hexaid.sim.realism import Realism

__all__ = ["SimVehicle", "SensorNoise", "SimConfig", "SimResult", "simulate", "Reference", "hover_reference"]


@dataclass(frozen=True)
class SimVehicle:
    """True parameters of the simulated vehicle (the sample hexarotor by default).

    Attributes
    ----------
    mass_kg : float [kg]
    inertia_kg_m2 : tuple [kg m²]  (Jxx, Jyy, Jzz)
    roll, pitch, yaw : PID
        Angle PID -> torque gains [N m / rad, N m / (rad s), N m s / rad].
    thrust_pid : PID
        Thrust PID of eq. 15 (dimensionless: newtons of rotor command per newton of error).
    T_th_s : float [s]
        Rotor lag time constant of eq. 15.
    zeta : float
        Rotor lag damping of eq. 15.
    thrust_scale_n : float [N]
        Newtons per unit of normalised thrust setpoint (the gain K).
    T_d_attitude_s, T_d_thrust_s : float [s]
        Transport delays between the setpoint and the inner loops (any value: a setpoint
        sample reaches the inner loops exactly ``T_d`` after it was logged, between
        physics steps if need be).
    px4 : Px4Params or None
        None: the paper's inner loops (eq. 14 angle PID -> torque, eq. 15 thrust PID).
        Given: PX4's cascade (:mod:`hexaid.sim.px4_loop`: attitude P -> rate PID ->
        normalised torque -> control effectiveness) and an open-loop thrust path
        (normalised thrust -> rotor lag ``T_th``, ``ζ``); ``roll``, ``pitch``, ``yaw`` and
        ``thrust_pid`` are then unused.
    realism : Realism or None
        Realism factors (:mod:`hexaid.sim.realism`).
    ardupilot : ArduParams or None
        Given: ArduCopter's cascade (:mod:`hexaid.sim.ardu_loop`: input shaping -> angle P
        + rate feed-forward -> rate PID -> normalised torque -> control effectiveness), the
        motors' throttle filter and an open-loop thrust path; ``r_d`` is then the shaped
        target and the throttle out.
    """

    name: str = "sim-hexa"
    mass_kg: float = 2.1
    inertia_kg_m2: tuple[float, float, float] = (0.03, 0.03, 0.05)
    roll: PID = PID(0.6, 0.2, 0.15)
    pitch: PID = PID(0.6, 0.2, 0.15)
    yaw: PID = PID(0.4, 0.05, 0.12)
    thrust_pid: PID = PID(1.0, 20.0, 0.0)
    T_th_s: float = 0.05
    zeta: float = 0.7
    thrust_scale_n: float = 45.0
    T_d_attitude_s: float = 0.100
    T_d_thrust_s: float = 0.060
    px4: Px4Params | None = None
    realism: "Realism | None" = None
    ardupilot: "ArduParams | None" = None


@dataclass(frozen=True)
class SensorNoise:
    """Sensor noise (1-sigma, white, per sample) and biases.

    Attributes
    ----------
    accel_mps2, gyro_radps, attitude_rad, position_m, velocity_mps : float
    accel_bias_mps2 : tuple [m/s², body FRD]
    gyro_bias_radps : tuple [rad/s]
    """

    accel_mps2: float = 0.05
    gyro_radps: float = 0.003
    attitude_rad: float = 0.001
    position_m: float = 0.01
    velocity_mps: float = 0.01
    accel_bias_mps2: tuple[float, float, float] = (0.03, -0.02, 0.05)
    gyro_bias_radps: tuple[float, float, float] = (0.001, -0.001, 0.0005)

    @staticmethod
    def none() -> "SensorNoise":
        return SensorNoise(0.0, 0.0, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


#: reference: t_s -> (position NED [m], velocity [m/s], acceleration feed-forward [m/s²], yaw [rad])
Reference = Callable[[float], tuple[tuple[float, float, float], tuple[float, float, float],
                                     tuple[float, float, float], float]]


def hover_reference(position_ned_m=(0.0, 0.0, -2.0), yaw_rad: float = 0.0) -> Reference:
    """A fixed hover point."""
    p = tuple(float(x) for x in position_ned_m)

    def ref(t_s: float):
        return p, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), yaw_rad

    return ref


@dataclass(frozen=True)
class SimConfig:
    """One simulated flight.

    Attributes
    ----------
    duration_s : float [s]
    vehicle : SimVehicle
    reference : callable
        ``t_s -> (p, v, a_ff, yaw)`` (NED).
    disturbance : callable or None
        ``(t_s, p, v) -> force [N, NED]`` on the translational dynamics.
    excitation : callable or None
        ``t_s -> (dphi [rad], dtheta [rad], du4 [N])`` added to ``r_d`` after the inversion.
    dob_enabled : bool
        Feed the online d̂ back (DOB on) or only log it (PID only).
    tau_s : float [s]
        Q-filter τ of the online DOB.
    q_a : tuple
        Q-filter denominator coefficients (eq. 11).
    position_gains : dict
        ``kp``, ``kd``, ``ki`` per axis group ``xy`` / ``z``.
    noise : SensorNoise
    physics_rate_hz, control_rate_hz : float [Hz]
        Physics / inner loops, and controller + DOB + fast logging.
    start_position_ned_m : tuple [m]
        Initial position (the vehicle starts in trimmed hover there).
    seed : int
    max_tilt_rad : float [rad]
        Tilt limit of the inversion.
    """

    duration_s: float = 30.0
    vehicle: SimVehicle = SimVehicle()
    reference: Reference = field(default_factory=hover_reference)
    disturbance: Callable | None = None
    excitation: Callable | None = None
    dob_enabled: bool = True
    tau_s: float = 0.25
    q_a: tuple[float, ...] = (1.0, 2.0)
    position_gains: dict = field(default_factory=lambda: {
        "xy": (1.2, 1.8, 0.15), "z": (3.0, 3.0, 0.5)})
    noise: SensorNoise = SensorNoise()
    physics_rate_hz: float = 1000.0
    control_rate_hz: float = 250.0
    start_position_ned_m: tuple[float, float, float] = (0.0, 0.0, -2.0)
    seed: int = 0
    max_tilt_rad: float = 0.7


@dataclass(frozen=True)
class SimResult:
    """Everything a simulated flight produced, at the control rate (time first).

    Attributes
    ----------
    t_s : (N,) [s]  control instants since the start
    position_ned_m, velocity_ned_mps, accel_ned_mps2 : (N, 3) true states [NED]
    quat : (N, 4) true attitude [w, x, y, z]
    euler_rad : (N, 3) true ZYX Euler angles
    thrust_n : (N,) true rotor thrust u4 [N]
    disturbance_ned_mps2 : (N, 3) true external acceleration d = F_ext / m [m/s², NED]
    specific_force_meas : (N, 3) IMU reading [m/s², FRD] (bias and noise included)
    gyro_meas : (N, 3) [rad/s]
    quat_meas : (N, 4) attitude estimate
    position_meas, velocity_meas : (N, 3)
    position_sp, velocity_sp : (N, 3) reference
    accel_cmd : (N, 3) position controller output ẍ_d [m/s², NED]
    accel_cmd_dob : (N, 3) compensated command ẍ_d - d̂ (= accel_cmd when the DOB is off)
    d_hat : (N, 3) online DOB estimate [m/s², NED]
    r_d : (N, 3) setpoint [φ_d, θ_d, u4_d] [rad, rad, N] (excitation included)
    yaw_sp : (N,) [rad]
    quat_sp : (N, 4) attitude setpoint quaternion
    config : SimConfig
    rate_sp : (N, 3) or None
        ``px4`` profile: the attitude controller's body rate setpoint [rad/s, FRD].
    gyro_filtered : (N, 3) or None
        ``px4`` profile: the gyro after the ``IMU_GYRO_CUTOFF`` low-pass [rad/s, FRD].
    thrust_scale_true_n : float or None [N]
        Static thrust per unit normalised command at the start (with the motors' spread).
    throttle_in : (N,) or None
        ``ardupilot`` profile: the throttle before the angle boost and the throttle filter
        (``CTUN.ThI``, normalised); ``r_d[:, 2]`` is then the throttle out in newtons.
    """

    t_s: np.ndarray
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    accel_ned_mps2: np.ndarray
    quat: np.ndarray
    euler_rad: np.ndarray
    thrust_n: np.ndarray
    disturbance_ned_mps2: np.ndarray
    specific_force_meas: np.ndarray
    gyro_meas: np.ndarray
    quat_meas: np.ndarray
    position_meas: np.ndarray
    velocity_meas: np.ndarray
    position_sp: np.ndarray
    velocity_sp: np.ndarray
    accel_cmd: np.ndarray
    accel_cmd_dob: np.ndarray
    d_hat: np.ndarray
    r_d: np.ndarray
    yaw_sp: np.ndarray
    quat_sp: np.ndarray
    config: SimConfig
    rate_sp: np.ndarray | None = None
    gyro_filtered: np.ndarray | None = None
    thrust_scale_true_n: float | None = None
    throttle_in: np.ndarray | None = None


def simulate(cfg: SimConfig) -> SimResult:
    """Run one closed-loop flight; deterministic for a given ``cfg.seed``.

    Returns
    -------
    SimResult
        Truth, measurements and controller signals at the control rate.
    """
    from hexaid.dob.discrete import OnlineDob

    v = cfg.vehicle
    rng = np.random.default_rng(cfg.seed)
    fs_p, fs_c = float(cfg.physics_rate_hz), float(cfg.control_rate_hz)
    sub = int(round(fs_p / fs_c))
    if abs(sub * fs_c - fs_p) > 1e-9 or sub < 1:
        raise ValueError(f"physics_rate_hz={fs_p} must be a multiple of control_rate_hz={fs_c}")
    dt = 1.0 / fs_p
    n = int(round(cfg.duration_s * fs_c))
    m = v.mass_kg
    u4_hover = m * G_MPS2
    real = v.realism
    ardu = v.ardupilot is not None
    if ardu:
        from hexaid.sim.ardu_loop import ArduPlant, InputShaper, ThrottleFilter

        if real is not None and real.motors:
            raise ValueError("the ardupilot profile does not simulate per-motor dynamics")
        plant = ArduPlant(v, cfg.start_position_ned_m, u4_hover)
        shaper = InputShaper(v.ardupilot, 1.0 / fs_c)
        thr_filter = ThrottleFilter(v.ardupilot.throttle_filter_hz, 1.0 / fs_c, u4_hover)
        thr_in = np.zeros(n)
    elif real is not None and real.motors:
        from hexaid.sim.realism import MotorPlant, MotorPx4Plant

        if v.px4 is not None:
            plant = MotorPx4Plant(v, cfg.start_position_ned_m, u4_hover, seed=cfg.seed)
        else:
            plant = MotorPlant(PaperPlant(v, cfg.start_position_ned_m, u4_hover), v, u4_hover,
                               seed=cfg.seed)
    else:
        plant = (Px4Plant if v.px4 is not None else PaperPlant)(v, cfg.start_position_ned_m, u4_hover)
    if v.T_d_attitude_s < 0 or v.T_d_thrust_s < 0:
        raise ValueError("T_d values must not be negative")
    dob = OnlineDob.create(v, cfg.tau_s, cfg.q_a, fs_c, u4_hover)

    noise = cfg.noise
    acc_noise = rng.normal(0.0, noise.accel_mps2, (n, 3)) if noise.accel_mps2 else np.zeros((n, 3))
    gyr_noise = rng.normal(0.0, noise.gyro_radps, (n, 3)) if noise.gyro_radps else np.zeros((n, 3))
    att_noise = rng.normal(0.0, noise.attitude_rad, (n, 3)) if noise.attitude_rad else np.zeros((n, 3))
    pos_noise = rng.normal(0.0, noise.position_m, (n, 3)) if noise.position_m else np.zeros((n, 3))
    vel_noise = rng.normal(0.0, noise.velocity_mps, (n, 3)) if noise.velocity_mps else np.zeros((n, 3))
    ab, gb = noise.accel_bias_mps2, noise.gyro_bias_radps
    # realism factors on the sensors and the environment (hexaid.sim.realism)
    vib_acc = vib_gyr = None
    wind = None
    ekf_err = None
    if real is not None:
        from hexaid.sim import realism as rl

        t_log = np.arange(n) / fs_c
        ph = np.random.default_rng(90_000 + cfg.seed).uniform(0, 2 * np.pi, (2, 3))
        if real.vibration_accel_mps2:
            vib_acc = rl.vibration(t_log, real.vibration_accel_mps2, real.vibration_hz, ph[0],
                                   1.0 / fs_c)
        if real.vibration_gyro_radps:
            vib_gyr = rl.vibration(t_log, real.vibration_gyro_radps, real.vibration_hz, ph[1],
                                   1.0 / fs_c)
        if real.wind_mps is not None:
            wind = rl.Wind(real, fs_c, n, cfg.seed)
        if real.ekf_lag_s or real.ekf_error_rad:
            ekf_err = rl.ekf_error(t_log, real, cfg.seed)
        w_vib = 2 * math.pi * real.vibration_hz
    q_est = None
    prev_f = prev_w = None

    out = {k: np.zeros((n, 3)) for k in (
        "pos", "vel", "acc", "eul", "dist", "f_meas", "g_meas", "p_meas", "v_meas", "p_sp",
        "v_sp", "a_cmd", "a_dob", "d_hat", "r_d")}
    rate_sp = np.zeros((n, 3))
    gyro_filt = np.zeros((n, 3))
    quat = np.zeros((n, 4))
    quat_meas = np.zeros((n, 4))
    quat_sp = np.zeros((n, 4))
    thrust = np.zeros(n)
    yaw_sp = np.zeros(n)

    kp_xy, kd_xy, ki_xy = cfg.position_gains["xy"]
    kp_z, kd_z, ki_z = cfg.position_gains["z"]
    integ = [0.0, 0.0, 0.0]
    # the inner loops see a zero-order hold of the logged setpoints, each sample arriving
    # exactly T_d after it was logged (between physics steps when T_d is not a multiple)
    pending_att: deque[tuple[float, tuple[float, ...]]] = deque()
    pending_thr: deque[tuple[float, float]] = deque()
    # (φ_d, θ_d, ψ_d, u4_d) and, for the ardupilot profile, the target's rates (φ̇_t, θ̇_t)
    held = [0.0, 0.0, float(cfg.reference(0.0)[3]), u4_hover] + ([0.0, 0.0] if ardu else [])
    eps = 1e-9 / fs_p
    px4 = v.px4 is not None or ardu      # a cascade: rate setpoint, filtered gyro, fast noise
    if px4:
        rng_g = np.random.default_rng(50_000 + cfg.seed)
        gyr_fast = (rng_g.normal(0.0, noise.gyro_radps * math.sqrt(sub), (n * sub, 3))
                    if noise.gyro_radps else np.zeros((n * sub, 3)))

    def switch(kind: str, value) -> None:
        nonlocal held
        new = list(held)
        if kind == "att":
            new[0], new[1], new[2] = value[:3]
            if ardu:
                new[4], new[5] = value[3:]
        else:
            new[3] = value
        plant.setpoint_jump(new[0] - held[0], new[1] - held[1], wrap_angle(new[2] - held[2]),
                            new[3] - held[3])
        held = new

    for k in range(n):
        t = k / fs_c
        x = plant.x
        px, py, pz, vx, vy, vz = x[0], x[1], x[2], x[3], x[4], x[5]
        qt = (x[6], x[7], x[8], x[9])
        F = cfg.disturbance(t, (px, py, pz), (vx, vy, vz)) if cfg.disturbance else (0.0, 0.0, 0.0)
        if wind is not None:
            Fw = wind.force(k, (vx, vy, vz))
            F = (F[0] + Fw[0], F[1] + Fw[1], F[2] + Fw[2])
        plant.F = (float(F[0]), float(F[1]), float(F[2]))
        a_true = plant.accel()
        # --- sensors ------------------------------------------------------------------
        R = rotmat_of_quat(qt)
        sf = [a_true[0], a_true[1], a_true[2] - G_MPS2]                 # R f = a - g Z
        f_body = [R[0][i] * sf[0] + R[1][i] * sf[1] + R[2][i] * sf[2] for i in range(3)]
        w_true = [x[10], x[11], x[12]]
        if real is not None:           # the IMU integrator logs the mean over the interval
            f_log = f_body if prev_f is None else [0.5 * (a + b) for a, b in zip(f_body, prev_f)]
            w_log = w_true if prev_w is None else [0.5 * (a + b) for a, b in zip(w_true, prev_w)]
            prev_f, prev_w = f_body, w_true
            if vib_acc is not None:
                f_log = [f_log[i] + vib_acc[k, i] for i in range(3)]
            if vib_gyr is not None:
                w_log = [w_log[i] + vib_gyr[k, i] for i in range(3)]
        else:
            f_log, w_log = f_body, w_true
        f_meas = [f_log[i] + ab[i] + acc_noise[k, i] for i in range(3)]
        g_meas = [w_log[i] + gb[i] + gyr_noise[k, i] for i in range(3)]
        dq = quat_of_rotvec(att_noise[k])
        if ekf_err is not None:
            q_est = qt if q_est is None else _lag_rotation(q_est, qt, 1.0 / fs_c, real.ekf_lag_s)
            q_meas = quat_mul(quat_mul(q_est, quat_of_rotvec(ekf_err[k])), dq)
        else:
            q_meas = quat_mul(qt, dq)
        p_meas = [x[i] + pos_noise[k, i] for i in range(3)]
        v_meas = [x[3 + i] + vel_noise[k, i] for i in range(3)]
        # --- position controller -------------------------------------------------------
        p_ref, v_ref, a_ff, psi_ref = cfg.reference(t)
        a_cmd = [0.0, 0.0, 0.0]
        for i in range(3):
            kp, kd, ki = (kp_z, kd_z, ki_z) if i == 2 else (kp_xy, kd_xy, ki_xy)
            e = p_ref[i] - p_meas[i]
            integ[i] += e / fs_c
            a_cmd[i] = a_ff[i] + kp * e + kd * (v_ref[i] - v_meas[i]) + ki * integ[i]
        # --- online DOB ----------------------------------------------------------------
        d_hat = dob.estimate(q_meas, f_meas)
        if cfg.dob_enabled:
            a_c = [a_cmd[i] - d_hat[i] for i in range(3)]
        else:
            a_c = list(a_cmd)
        # --- inversion of eq. 2 -> r_d -----------------------------------------------------
        phi_d, theta_d, u4_d = attitude_thrust_of_accel(a_c, psi_ref, m, cfg.max_tilt_rad)
        if cfg.excitation is not None:
            e_phi, e_theta, e_u4 = cfg.excitation(t)
            phi_d += e_phi
            theta_d += e_theta
            u4_d += e_u4
        u4_d = min(max(u4_d, 0.1 * v.thrust_scale_n), 0.95 * v.thrust_scale_n)
        if ardu:
            # ATC_INPUT_TC shaping -> the logged target; angle boost and throttle filter
            # -> the throttle out (u4_d is the boosted demand)
            (phi_d, theta_d), rate_t = shaper.step((phi_d, theta_d))
            thr_in[k] = u4_d * math.cos(phi_d) * math.cos(theta_d) / v.thrust_scale_n
            u4_d = thr_filter.step(u4_d)
        dob.update_command(phi_d, theta_d, u4_d)
        # --- record --------------------------------------------------------------------
        eul = euler_of_quat(*qt)
        out["pos"][k] = (px, py, pz)
        out["vel"][k] = (vx, vy, vz)
        out["acc"][k] = a_true
        out["eul"][k] = eul
        out["dist"][k] = (plant.F[0] / m, plant.F[1] / m, plant.F[2] / m)
        out["f_meas"][k] = f_meas
        out["g_meas"][k] = g_meas
        out["p_meas"][k] = p_meas
        out["v_meas"][k] = v_meas
        out["p_sp"][k] = p_ref
        out["v_sp"][k] = v_ref
        out["a_cmd"][k] = a_cmd
        out["a_dob"][k] = a_c
        out["d_hat"][k] = d_hat
        out["r_d"][k] = (phi_d, theta_d, u4_d)
        quat[k] = qt
        quat_meas[k] = q_meas
        quat_sp[k] = quat_of_euler(phi_d, theta_d, psi_ref)
        thrust[k] = plant.thrust()
        yaw_sp[k] = psi_ref
        pending_att.append((t + v.T_d_attitude_s, (phi_d, theta_d, psi_ref) + (rate_t if ardu else ())))
        pending_thr.append((t + v.T_d_thrust_s, u4_d))
        if px4:
            sp_now = list(held)
            if ardu:    # ArduCopter's RATE logs the rate target of this loop: the target due now
                for ta, val in pending_att:
                    if ta > t + eps:
                        break
                    sp_now[0:3], sp_now[4:6] = val[:3], val[3:]
            rate_sp[k] = plant.rate_setpoint(plant.x, tuple(sp_now))
            gyro_filt[k] = plant.filtered_gyro()
        # --- physics until the next control instant ---------------------------------------
        for j in range(sub):
            if px4:
                w = gyr_fast[k * sub + j]
                if vib_gyr is not None:
                    tv = t + j * dt
                    a_g = real.vibration_gyro_radps
                    w = [w[i] + a_g * math.sin(w_vib * tv + ph[1, i]) for i in range(3)]
                plant.gyro_offset = (gb[0] + w[0], gb[1] + w[1], gb[2] + w[2])
            if real is not None:
                factor = 1.0 - real.battery_sag * (t + j * dt) / cfg.duration_s
                if real.ground_effect:
                    factor *= rl.ground_effect(-plant.x[2], real.rotor_radius_m)
                plant.thrust_factor = factor
            t0 = t + j * dt
            t1 = t0 + dt
            now = t0
            while True:
                ta = pending_att[0][0] if pending_att else math.inf
                tt = pending_thr[0][0] if pending_thr else math.inf
                te = min(ta, tt)
                if te >= t1 - eps:
                    break
                if te > now + eps:
                    plant.step(te - now, tuple(held))
                    now = te
                if ta <= tt:
                    switch("att", pending_att.popleft()[1])
                else:
                    switch("thr", pending_thr.popleft()[1])
            plant.step(dt if now == t0 else t1 - now, tuple(held))

    return SimResult(
        t_s=np.arange(n) / fs_c,
        position_ned_m=out["pos"], velocity_ned_mps=out["vel"], accel_ned_mps2=out["acc"],
        quat=quat, euler_rad=out["eul"], thrust_n=thrust,
        disturbance_ned_mps2=out["dist"], specific_force_meas=out["f_meas"],
        gyro_meas=out["g_meas"], quat_meas=quat_meas, position_meas=out["p_meas"],
        velocity_meas=out["v_meas"], position_sp=out["p_sp"], velocity_sp=out["v_sp"],
        accel_cmd=out["a_cmd"], accel_cmd_dob=out["a_dob"], d_hat=out["d_hat"],
        r_d=out["r_d"], yaw_sp=yaw_sp, quat_sp=quat_sp, config=cfg,
        rate_sp=rate_sp if px4 else None, gyro_filtered=gyro_filt if px4 else None,
        thrust_scale_true_n=_true_thrust_scale(plant, v),
        throttle_in=thr_in if ardu else None,
    )


def _true_thrust_scale(plant, v) -> float:
    """Static thrust per unit of normalised thrust command [N] of the simulated rotors at
    the start of the flight (the motors' spread included)."""
    k = getattr(plant, "k", None)
    if k is None:
        return float(v.thrust_scale_n)
    return float(sum(k) * plant.omega_max ** 2)


def _lag_rotation(q_est, q_true, dt: float, lag_s: float):
    """One first-order step of an estimate towards the truth: rotate ``q_est`` by the
    fraction ``dt / (lag + dt)`` of the rotation from it to ``q_true``."""
    if lag_s <= 0:
        return q_true
    w, x, y, z = quat_mul((q_est[0], -q_est[1], -q_est[2], -q_est[3]), q_true)
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s == 0:
        return q_est
    angle = 2 * math.atan2(s, w) * dt / (lag_s + dt)
    return quat_mul(q_est, quat_of_rotvec((x / s * angle, y / s * angle, z / s * angle)))
