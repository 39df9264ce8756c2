"""Turn a simulated flight into a flight folder: log, ``loadcell.csv``, ``vehicle.toml``,
``truth.json`` (DESIGN.md "Flight folder")."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hexaid.core.frames import G_MPS2
from hexaid.io.atomic import atomic_dir
from hexaid.io.vehicle import Vehicle
from hexaid.sim.core import SimResult, simulate
from hexaid.sim.px4_topics import TopicLog, empty_topic
from hexaid.sim.scenarios import SCENARIOS, Scenario

__all__ = ["to_topic_log", "loadcell_samples", "truth_dict", "sample_vehicle",
           "write_flight_folder", "simulate_folder"]

SLOW_DIVIDER = 5          # local position, its setpoint, trajectory_setpoint at 50 Hz
HOVER_DIVIDER = 25        # hover_thrust_estimate at 10 Hz


def to_topic_log(res: SimResult, seed: int = 0) -> TopicLog:
    """PX4 topics of a simulated flight (µs timestamps since boot = since the start).

    Parameters
    ----------
    res : SimResult
        The simulated flight.
    seed : int
        Seed of the hover thrust estimate's noise.

    Returns
    -------
    TopicLog
        The topics in the order the writers lay them out, the parameters and the info.
    """
    ts = np.round(res.t_s * 1e6).astype(np.uint64)
    topics = {**_attitude_topics(res, ts), **_rate_loop_topics(res, ts), **_dob_topic(res, ts),
              **_position_topics(res, ts), **_hover_thrust_topic(res, ts, seed)}
    info = {"sys_name": "hexaid-sim", "ver_sw": "hexaid-sim-0.1", "ver_hw": "SITL",
            "sys_mav_type": "13"}
    return TopicLog(topics=topics, params=_log_params(res), info=info)


def _attitude_topics(res: SimResult, ts: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    """The IMU, the attitude estimate and the attitude setpoint at the control rate.

    Parameters
    ----------
    res : SimResult
        The simulated flight.
    ts : (N,) uint64 [µs]
        The control instants since the start.

    Returns
    -------
    dict
        ``sensor_combined`` (specific force [m/s², FRD], gyro [rad/s]), ``vehicle_attitude``
        (the estimate) and ``vehicle_attitude_setpoint`` (``q_d``, normalised thrust [-, FRD]).
    """
    cfg = res.config
    n = ts.size
    sc = empty_topic("sensor_combined", n)
    sc["timestamp"][:] = ts
    sc["gyro_rad"][:] = res.gyro_meas
    sc["accelerometer_m_s2"][:] = res.specific_force_meas
    # the IMU integrator's interval where the simulator logs the mean over it (any realism
    # factor on: hexaid.sim.core); 0 where it logs point samples
    dt_us = int(round(1e6 / cfg.control_rate_hz)) if cfg.vehicle.realism is not None else 0
    sc["gyro_integral_dt"][:] = dt_us
    sc["accelerometer_integral_dt"][:] = dt_us

    va = empty_topic("vehicle_attitude", n)
    va["timestamp"][:] = ts
    va["timestamp_sample"][:] = ts
    va["q"][:] = res.quat_meas

    sp = empty_topic("vehicle_attitude_setpoint", n)
    sp["timestamp"][:] = ts
    sp["q_d"][:] = res.quat_sp
    sp["thrust_body"][:, 2] = -res.r_d[:, 2] / cfg.vehicle.thrust_scale_n
    return {"sensor_combined": sc, "vehicle_attitude": va, "vehicle_attitude_setpoint": sp}


def _rate_loop_topics(res: SimResult, ts: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    """The rate loop's input and feedback, for a cascade profile (none for the paper's loops).

    Parameters
    ----------
    res : SimResult
        The simulated flight.
    ts : (N,) uint64 [µs]
        The control instants since the start.

    Returns
    -------
    dict
        ``vehicle_rates_setpoint`` (body rates [rad/s, FRD], normalised thrust) and
        ``vehicle_angular_velocity`` (the filtered gyro [rad/s] and its derivative
        [rad/s²]); empty when the flight has no rate setpoint.
    """
    if res.rate_sp is None:
        return {}
    cfg = res.config
    n = ts.size
    rs = empty_topic("vehicle_rates_setpoint", n)
    rs["timestamp"][:] = ts
    rs["roll"][:], rs["pitch"][:], rs["yaw"][:] = res.rate_sp.T
    rs["thrust_body"][:, 2] = -res.r_d[:, 2] / cfg.vehicle.thrust_scale_n
    av = empty_topic("vehicle_angular_velocity", n)
    av["timestamp"][:] = ts
    av["timestamp_sample"][:] = ts
    av["xyz"][:] = res.gyro_filtered
    av["xyz_derivative"][1:] = np.diff(res.gyro_filtered, axis=0) * cfg.control_rate_hz
    return {"vehicle_rates_setpoint": rs, "vehicle_angular_velocity": av}


def _dob_topic(res: SimResult, ts: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    """The online DOB's status at the control rate.

    Parameters
    ----------
    res : SimResult
        The simulated flight.
    ts : (N,) uint64 [µs]
        The control instants since the start.

    Returns
    -------
    dict
        ``dob_status``: d̂, the acceleration command before and after the compensation
        [m/s², NED], the Q-filter τ [s] and whether d̂ was fed back.
    """
    cfg = res.config
    dob = empty_topic("dob_status", ts.size)
    dob["timestamp"][:] = ts
    dob["d_hat"][:] = res.d_hat
    dob["accel_sp"][:] = res.accel_cmd
    dob["accel_sp_dob"][:] = res.accel_cmd_dob
    dob["tau"][:] = cfg.tau_s
    dob["enabled"][:] = cfg.dob_enabled
    return {"dob_status": dob}


def _position_topics(res: SimResult, ts: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    """The position estimate, its setpoint and the trajectory setpoint, every
    :data:`SLOW_DIVIDER`-th control instant.

    Parameters
    ----------
    res : SimResult
        The simulated flight.
    ts : (N,) uint64 [µs]
        The control instants since the start.

    Returns
    -------
    dict
        ``vehicle_local_position`` (measured position [m] and velocity [m/s], true
        acceleration [m/s²], NED; heading [rad]), ``vehicle_local_position_setpoint``
        (reference, acceleration command, normalised thrust, yaw) and
        ``trajectory_setpoint`` (the reference, no feed-forward).
    """
    sl = slice(None, None, SLOW_DIVIDER)
    m = ts[sl].size
    lp = empty_topic("vehicle_local_position", m)
    lp["timestamp"][:] = ts[sl]
    lp["timestamp_sample"][:] = ts[sl]
    lp["x"][:], lp["y"][:], lp["z"][:] = res.position_meas[sl].T
    lp["vx"][:], lp["vy"][:], lp["vz"][:] = res.velocity_meas[sl].T
    lp["ax"][:], lp["ay"][:], lp["az"][:] = res.accel_ned_mps2[sl].T
    lp["heading"][:] = res.euler_rad[sl, 2]
    for f in ("xy_valid", "z_valid", "v_xy_valid", "v_z_valid"):
        lp[f][:] = True

    lsp = empty_topic("vehicle_local_position_setpoint", m)
    lsp["timestamp"][:] = ts[sl]
    lsp["x"][:], lsp["y"][:], lsp["z"][:] = res.position_sp[sl].T
    lsp["vx"][:], lsp["vy"][:], lsp["vz"][:] = res.velocity_sp[sl].T
    lsp["acceleration"][:] = res.accel_cmd[sl]
    lsp["thrust"][:, 2] = -res.r_d[sl, 2] / res.config.vehicle.thrust_scale_n
    lsp["yaw"][:] = res.yaw_sp[sl]

    tr = empty_topic("trajectory_setpoint", m)
    tr["timestamp"][:] = ts[sl]
    tr["position"][:] = res.position_sp[sl]
    tr["velocity"][:] = res.velocity_sp[sl]
    tr["acceleration"][:] = np.nan     # PX4: NaN = no feed-forward given
    tr["jerk"][:] = np.nan
    tr["yaw"][:] = res.yaw_sp[sl]
    tr["yawspeed"][:] = np.nan
    return {"vehicle_local_position": lp, "vehicle_local_position_setpoint": lsp,
            "trajectory_setpoint": tr}


def _hover_thrust_topic(res: SimResult, ts: np.ndarray, seed: int
                        ) -> dict[str, dict[str, np.ndarray]]:
    """PX4's hover thrust estimate every :data:`HOVER_DIVIDER`-th control instant.

    Parameters
    ----------
    res : SimResult
        The simulated flight.
    ts : (N,) uint64 [µs]
        The control instants since the start.
    seed : int
        Seed of the estimate's noise (1-sigma 0.001).

    Returns
    -------
    dict
        ``hover_thrust_estimate``: the true hover thrust (normalised, battery sag
        included) plus noise.
    """
    v = res.config.vehicle
    hs = slice(None, None, HOVER_DIVIDER)
    h = ts[hs].size
    rng = np.random.default_rng(30_000 + seed)
    ht = empty_topic("hover_thrust_estimate", h)
    ht["timestamp"][:] = ts[hs]
    ht["timestamp_sample"][:] = ts[hs]
    ht["hover_thrust"][:] = (v.mass_kg * G_MPS2 / (_true_scale(res) * _sag(res, res.t_s[hs]))
                             + rng.normal(0, 0.001, h))
    ht["hover_thrust_var"][:] = 1e-6
    ht["valid"][:] = True
    return {"hover_thrust_estimate": ht}


def _log_params(res: SimResult) -> dict[str, float | int]:
    """The parameters written into the log.

    Parameters
    ----------
    res : SimResult
        The simulated flight.

    Returns
    -------
    dict
        ``px4`` profile: PX4's own (:meth:`hexaid.sim.px4_loop.Px4Params.log_params`); otherwise the hover
        thrust (normalised), the logger profile, the gyro rate [Hz] and the angle P gains.
    """
    cfg, v = res.config, res.config.vehicle
    hover = float(v.mass_kg * G_MPS2 / _true_scale(res))
    if v.px4 is not None:
        return {**v.px4.log_params(hover, int(round(cfg.physics_rate_hz))),
                "SDLOG_PROFILE": 1 + 8 + 16}
    return {
        "MPC_THR_HOVER": hover,
        "SDLOG_PROFILE": 1 + 8 + 16,     # default + system identification + high rate
        "IMU_GYRO_RATEMAX": 1000,
        "MC_ROLL_P": float(v.roll.P),
        "MC_PITCH_P": float(v.pitch.P),
    }


def _true_scale(res: SimResult) -> float:
    """Static thrust per unit normalised command at the start [N] (the motors' spread in)."""
    return float(res.thrust_scale_true_n or res.config.vehicle.thrust_scale_n)


def _sag(res: SimResult, t_s: np.ndarray) -> np.ndarray:
    """Thrust per unit command relative to the start at ``t_s`` (battery sag), as the
    plant applies it: through the per-motor dynamics or PX4's thrust path; the paper
    loops' lumped plant has no thrust per unit command to sag (its eq. 15 demand becomes
    thrust through the lumped lag alone), so there it stays 1 and the log's hover
    estimate stays flat."""
    v = res.config.vehicle
    r = v.realism
    applied = r is not None and (bool(r.motors) or v.px4 is not None)
    sag = r.battery_sag if applied else 0.0
    return 1.0 - sag * np.asarray(t_s) / res.config.duration_s


def loadcell_samples(scenario: Scenario, res: SimResult, seed: int = 0
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Tension samples on the load cell's own clock: ``(t_cell_s, tension_n)``.

    The cell samples uniformly on its clock from its time 0 to 2 s after the flight; its
    time relates to log time by ``t_cell = offset + (1 + drift) t_log``; outside the
    flight the tether is slack (0 N).
    """
    lc = scenario.loadcell
    assert lc is not None and scenario.tension_n is not None
    true_t = np.array([scenario.tension_n(t, p, v) for t, p, v in
                       zip(res.t_s, res.position_ned_m, res.velocity_ned_mps)])
    scale = 1.0 + lc.drift_ppm * 1e-6
    t_end_cell = lc.offset_s + scale * (res.t_s[-1] + 2.0)
    t_cell = np.arange(0.0, t_end_cell, 1.0 / lc.rate_hz)
    t_log = (t_cell - lc.offset_s) / scale
    tension = np.interp(t_log, res.t_s, true_t, left=0.0, right=0.0)
    rng = np.random.default_rng(40_000 + seed)
    tension = tension + rng.normal(0.0, lc.noise_n, tension.size)
    return t_cell, tension


def sample_vehicle(res: SimResult, scenario: Scenario) -> Vehicle:
    """The vehicle file a user would have before identification: mass, inertia, gains."""
    v, cfg = res.config.vehicle, res.config
    if v.px4 is not None or v.ardupilot is not None:
        # PX4 / ArduCopter: the gains are in the log; the thrust path is open loop
        return Vehicle(name=v.name, mass_kg=v.mass_kg, inertia_kg_m2=v.inertia_kg_m2,
                       tau_s=cfg.tau_s, q_a=tuple(cfg.q_a),
                       tether_anchor_ned_m=scenario.anchor_ned_m)
    return Vehicle(
        name=v.name, mass_kg=v.mass_kg, inertia_kg_m2=v.inertia_kg_m2, roll=v.roll,
        pitch=v.pitch, thrust_pid=v.thrust_pid, tau_s=cfg.tau_s, q_a=tuple(cfg.q_a),
        tether_anchor_ned_m=scenario.anchor_ned_m,
    )


def truth_dict(scenario: Scenario, res: SimResult, fmt: str, seed: int) -> dict:
    """Every true parameter of the flight (``truth.json``).

    T_d is the transport delay the simulator injected; T_n and T_p come from the
    simulator's own linear models and lag definition (:mod:`hexaid.sim.linear`), never
    from an estimator.
    """
    from hexaid.sim.linear import LAG_RATE_HZ, channel_models, lag_s, response_zoh

    cfg, v = res.config, res.config.vehicle
    fs = cfg.control_rate_hz
    models = channel_models(v)
    channels = {}
    T_d = {"roll": v.T_d_attitude_s, "pitch": v.T_d_attitude_s, "thrust": v.T_d_thrust_s}
    up = int(round(LAG_RATE_HZ / fs))
    for i, name in enumerate(("roll", "pitch", "thrust")):
        cmd = np.repeat(res.r_d[:, i], up)
        T_n = lag_s(cmd, response_zoh(models[name], res.r_d[:, i], fs))
        channels[name] = {"T_d": T_d[name], "T_n": T_n, "T_p": T_n + T_d[name]}
    out = {
        "scenario": scenario.name,
        "description": scenario.description,
        "format": fmt,
        "seed": seed,
        "duration_s": float(cfg.duration_s),
        "vehicle": _vehicle_truth(res),
        "delays_s": T_d,
        **({"rate_loop_delays_s": {"roll": 0.0, "pitch": 0.0},
            "rate_loop_note": "the rate setpoint (RATE.RDes) is computed after the injected "
                              "delay: the rate loop RDes -> gyro has no transport delay"}
           if v.ardupilot is not None or v.px4 is not None else {}),
        "realism": _realism_dict(v),
        "channels": channels,
        "lag_definition": "T_d: the transport delay the simulator injected between the logged "
                          "setpoint and the inner loops. T_n: lag of the simulator's own "
                          "delay-free linear model of the inner loop (hexaid.sim.linear) "
                          "behind the command; T_p = T_n + T_d (the plant is that model "
                          "delayed by T_d by construction); lag = "
                          "maximum over 0-0.5 s of the cross-correlation of the mean-removed "
                          "zero-order-held command and the response on a 1 kHz grid, refined "
                          "on a cubic spline (hexaid.sim.linear.lag_s)",
        "dob": {"enabled": cfg.dob_enabled, "tau_s": cfg.tau_s, "a": list(cfg.q_a),
                "discretisation": "Q Lambda_n^-1 Tustin, Q on r_d zero-order hold, at the "
                                  "control rate"},
        "rates_hz": {"control": cfg.control_rate_hz, "physics": cfg.physics_rate_hz,
                     "local_position": cfg.control_rate_hz / SLOW_DIVIDER},
        "noise": {"accel_mps2": cfg.noise.accel_mps2, "gyro_radps": cfg.noise.gyro_radps,
                  "attitude_rad": cfg.noise.attitude_rad,
                  "accel_bias_mps2": list(cfg.noise.accel_bias_mps2)},
        "disturbance": {
            "rms_mps2": np.sqrt(np.mean(res.disturbance_ned_mps2 ** 2, axis=0)).tolist(),
            "peak_mps2": np.abs(res.disturbance_ned_mps2).max(axis=0).tolist(),
        },
        "tracking_rms_m": float(np.sqrt(np.mean(np.sum(
            (res.position_ned_m[:, :2] - res.position_sp[:, :2]) ** 2, axis=1)))),
    }
    if scenario.loadcell is not None:
        lc = scenario.loadcell
        out["loadcell"] = {"clock_offset_s": lc.offset_s, "drift_ppm": lc.drift_ppm,
                           "rate_hz": lc.rate_hz, "noise_n": lc.noise_n,
                           "definition": "t_cell = clock_offset_s + (1 + drift) * t_log"}
        out["tether"] = {"anchor_ned_m": list(scenario.anchor_ned_m), **scenario.extra}
    return out


def _vehicle_truth(res: SimResult) -> dict:
    """The true vehicle of ``truth.json``.

    Parameters
    ----------
    res : SimResult
        The simulated flight.

    Returns
    -------
    dict
        Mass [kg], inertia [kg m²], the paper profile's PIDs, the rotor lag ``T_th_s`` [s]
        and ``zeta``, the thrust per unit command ``K`` [N] at the start, at the end and on
        average (battery sag), the hover thrust (normalised), the profile and, for a
        cascade, its parameters and what its thrust path and setpoints are.
    """
    cfg, v = res.config, res.config.vehicle
    return {
        "mass_kg": v.mass_kg, "inertia_kg_m2": list(v.inertia_kg_m2),
        **({"roll": vars(v.roll), "pitch": vars(v.pitch), "yaw": vars(v.yaw),
            "thrust_pid": vars(v.thrust_pid)} if v.px4 is None and v.ardupilot is None else {}),
        "T_th_s": v.T_th_s, "zeta": v.zeta,
        "thrust_scale_n": v.thrust_scale_n, "K": _true_scale(res),
        "K_end": _true_scale(res) * float(_sag(res, cfg.duration_s)),
        "K_mean": _true_scale(res) * float(np.mean(_sag(res, res.t_s))),
        "hover_thrust": v.mass_kg * G_MPS2 / _true_scale(res),
        "profile": _profile_name(v),
        **({"px4": v.px4.as_dict(),
            "control_effectiveness_radps2": list(v.px4.effectiveness_radps2),
            "thrust_path": "open loop: normalised thrust -> rotor lag (T_th_s, zeta) -> "
                           "thrust_scale_n"} if v.px4 is not None else {}),
        **({"ardupilot": v.ardupilot.as_dict(),
            "control_effectiveness_radps2": list(v.ardupilot.effectiveness_radps2),
            "thrust_path": "open loop: throttle out (CTUN.ThO, after the angle boost and "
                           "the motors' throttle filter) -> rotor lag (T_th_s, zeta) -> "
                           "thrust_scale_n; CTUN.ThI is the throttle before both",
            "attitude_setpoint": "ATT.DesRoll/DesPitch: the target after ATC_INPUT_TC "
                                 "shaping (the input of the delay and the cascade)"}
           if v.ardupilot is not None else {}),
    }


def _profile_name(v) -> str:
    if v.ardupilot is not None:
        return "ardupilot"
    return "px4" if v.px4 is not None else "paper"


def _realism_dict(v) -> dict | None:
    r = v.realism
    if r is None:
        return None
    d = {k: (list(val) if isinstance(val, tuple) else val) for k, val in vars(r).items()}
    d["factors"] = r.factors()
    d["K_definition"] = ("vehicle.K: static thrust per unit normalised command at the start "
                         "(motor spread included); battery sag lowers it linearly to K_end")
    if r.motors:
        d["thrust_path"] = ("per-motor first order in speed (motor_T_s), thrust k w^2, through "
                            "PX4's mixer; small-signal thrust lag first order, T_m = motor_T_s")
    return d


def write_flight_folder(scenario: Scenario, res: SimResult, fmt: str, out_dir: str | Path,
                        seed: int = 0, vehicle: Vehicle | None = None,
                        log_rates: str = "fast") -> Path:
    """Write the flight folder atomically: ``flight<ext>``, ``loadcell.csv`` (when the
    scenario has a load cell), ``vehicle.toml``, ``truth.json``.  ``log_rates`` (DataFlash
    only): ``"fast"`` logs ATT/RATE/IMU at the loop rate (LOG_BITMASK ATTITUDE_FAST and
    IMU_FAST), ``"attitude"`` ATT/RATE only (ATTITUDE_FAST; IMU 25 Hz), ``"default"`` at
    ArduCopter's default rates (ATT/RATE/CTUN 10 Hz, IMU 25 Hz)
    (:data:`hexaid.sim.ardu_log.LOG_RATES`)."""
    from hexaid.sim.writers import LOG_EXTENSIONS, write_log

    out_dir = Path(out_dir)
    truth = truth_dict(scenario, res, fmt, seed)
    veh = vehicle or sample_vehicle(res, scenario)
    if fmt == "bin":
        from hexaid.sim.ardu_log import dataflash_log

        log = dataflash_log(res, seed, rates=log_rates)
        truth["log_rates_hz"] = log.rates_hz
        truth["log_bitmask"] = log.params.get("LOG_BITMASK")
    else:
        log = to_topic_log(res, seed)
    with atomic_dir(out_dir) as tmp:
        write_log(log, tmp / f"flight{LOG_EXTENSIONS[fmt]}", fmt)
        if scenario.loadcell is not None:
            t_cell, tension = loadcell_samples(scenario, res, seed)
            lines = ["time_s,tension_N"] + [f"{a:.4f},{b:.4f}" for a, b in zip(t_cell, tension)]
            (tmp / "loadcell.csv").write_text("\n".join(lines) + "\n")
        (tmp / "vehicle.toml").write_text(veh.to_toml())
        (tmp / "truth.json").write_text(json.dumps(truth, indent=2) + "\n")
    return out_dir


def simulate_folder(name: str, fmt: str, out_dir: str | Path, seed: int = 0,
                    duration_s: float | None = None, profile: str = "paper",
                    log_rates: str = "fast", **kwargs) -> Path:
    """Run scenario ``name`` with the vehicle of ``profile``
    (:data:`hexaid.sim.profiles.PROFILES`) and write its flight folder; returns the folder.
    ``log_rates``: see :func:`write_flight_folder`."""
    from hexaid.sim.profiles import PROFILE_RATES_HZ, profile_vehicle

    if (fmt == "bin") != (profile == "ardupilot"):
        from hexaid.errors import InputError

        raise InputError(f"--format bin (ArduPilot DataFlash) goes with --profile ardupilot "
                         f"and only with it (got --format {fmt}, --profile {profile})")
    if profile in PROFILE_RATES_HZ:
        kwargs.setdefault("control_rate_hz", PROFILE_RATES_HZ[profile][0])
        kwargs.setdefault("physics_rate_hz", PROFILE_RATES_HZ[profile][1])

    if name not in SCENARIOS:
        from hexaid.errors import InputError

        raise InputError(f"unknown scenario '{name}' (choose from {', '.join(SCENARIOS)})")
    if duration_s is not None:
        kwargs["duration_s"] = duration_s
    kwargs["vehicle"] = profile_vehicle(profile)
    scen = SCENARIOS[name](seed=seed, **kwargs)
    res = simulate(scen.config)
    return write_flight_folder(scen, res, fmt, out_dir, seed, log_rates=log_rates)
