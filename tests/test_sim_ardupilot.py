"""The simulator's ``ardupilot`` profile and the DataFlash writer: ArduCopter's cascade
against an independent closed loop (python-control), the input shaping against its own
equations, exact transport delays off the physics grid, and the ``.bin`` read back value
for value by pymavlink's DFReader."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from oracle import QUIET, step_excitation

from hexaid.sim.ardu_loop import ArduParams, ArduPlant, InputShaper, sqrt_controller
from hexaid.sim.core import SensorNoise, SimConfig, simulate
from hexaid.sim.profiles import ardupilot

RATES = {"control_rate_hz": 400.0, "physics_rate_hz": 1200.0}


def _forward(c: ArduParams, axis: int):
    """ArduCopter's roll/pitch loop written out by hand from AC_PID's structure (not
    hexaid.sim.linear): ω = B/s τ, τ = F_E (P + I/s + D s F_D) (F_T ω_t - F_g ω) + FF F_T ω_t,
    ω_t = u - P_a φ with u = P_a φ_t + φ̇_t (the angle P on the target and the rate
    feed-forward); returns φ / u, closed with python-control's own algebra."""
    import control

    s = control.tf("s")
    pid = (c.roll_rate, c.pitch_rate)[axis]
    p_a = c.ang_p[axis]
    B = c.effectiveness_radps2[axis]

    def lp1(f):
        return 1 if f <= 0 else (2 * np.pi * f) / (s + 2 * np.pi * f)

    wg = 2 * np.pi * c.gyro_filter_hz
    Fg = wg ** 2 / (s ** 2 + np.sqrt(2) * wg * s + wg ** 2)
    C = lp1(pid.FLTE) * (pid.P + pid.I / s + pid.D * s * lp1(pid.FLTD))
    A = (C + pid.FF) * lp1(pid.FLTT)
    rate = control.feedback(B / s * A, Fg * C / A)          # ω / ω_t
    return control.feedback(rate / s, p_a), rate


@pytest.mark.parametrize("axis", [0, 1])
def test_ardupilot_attitude_follows_the_closed_loop(axis):
    """No delay, a small demand step: the shaped target (what ATT.DesRoll logs) and its rate
    drive the simulated vehicle as the hand-written linear cascade predicts, to 1 % of the
    step; the logged rate target is the angle P on the error plus the feed-forward."""
    import control

    veh = dataclasses.replace(ardupilot(), T_d_attitude_s=0.0, T_d_thrust_s=0.0)
    c = veh.ardupilot
    amp, t_step = 0.03, 0.3
    res = simulate(SimConfig(duration_s=1.5, vehicle=veh, excitation=step_excitation(axis, amp, t_step),
                             noise=SensorNoise.none(), position_gains=QUIET, dob_enabled=False,
                             **RATES))
    # the shaper's output, reproduced from its equations: φ_t(k+1) = φ_t(k) + φ̇_t(k) dt
    target = res.r_d[:, axis]
    dt = 1.0 / 400.0
    rate_t = np.append(np.diff(target) / dt, 0.0)
    u = c.ang_p[axis] * target + rate_t
    closed, _ = _forward(c, axis)
    up = 30                                     # the held input on a 12 kHz grid
    tf = np.arange(u.size * up) * dt / up
    y = control.forced_response(closed, tf, np.repeat(u, up)).outputs[::up]
    err = np.abs(res.euler_rad[:, axis] - y).max()
    assert err <= 0.01 * amp, f"max error {err / amp:.3%} of the step"
    assert abs(target[-1] - amp) < 0.01 * amp and np.abs(target).max() < 1.01 * amp
    # the logged rate target: P_a (φ_t - φ) + φ̇_t at the logging instant (linear here)
    e = target - res.euler_rad[:, axis]
    np.testing.assert_allclose(res.rate_sp[:, axis], c.ang_p[axis] * e + rate_t, atol=0.02 * amp * 4.5)


def test_truth_model_is_the_closed_loop():
    """truth.json's T_n comes from hexaid.sim.linear's ArduCopter model: it equals the
    hand-written python-control loop (``φ/φ_t = closed · (P_a + s)``) at every frequency."""
    import control

    from hexaid.sim.linear import channel_models

    v = ardupilot()
    c = v.ardupilot
    models = channel_models(v)
    w = np.geomspace(0.3, 300.0, 25)
    for axis, name in enumerate(("roll", "pitch")):
        closed, _ = _forward(c, axis)
        ref = control.frequency_response(closed, w).complex.ravel() * (c.ang_p[axis] + 1j * w)
        num, den = models[name]
        ours = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
        np.testing.assert_allclose(ours, ref, rtol=1e-6)


def test_input_shaping_is_first_order_with_the_acceleration_limit():
    """ATC_INPUT_TC shaping: a small demand step is approached at the acceleration limit
    ATC_ACCEL_R_MAX, then as ``φ̇_t = (φ_des - φ_t) / TC``; ArduPilot's sqrt_controller is
    linear within ``lim / p²`` of zero and has deceleration ``lim`` beyond."""
    c = ArduParams()
    dt = 1 / 400
    sh = InputShaper(c, dt)
    acc = c.accel_max_radss[0]
    out = [sh.step((0.05, 0.0)) for _ in range(400)]
    ang = np.array([o[0][0] for o in out])
    rate = np.array([o[1][0] for o in out])
    assert np.max(np.abs(np.diff(rate))) <= acc * dt * (1 + 1e-9)     # acceleration limit
    late = slice(200, 399)                                            # past the limited start
    np.testing.assert_allclose(rate[late], (0.05 - ang[late]) / c.input_tc_s, rtol=1e-9)
    np.testing.assert_allclose(ang[1:], ang[:-1] + rate[:-1] * dt, rtol=1e-12)
    assert sqrt_controller(0.01, 4.5, 9.6) == pytest.approx(0.045)
    lin = 9.6 / 4.5 ** 2
    assert sqrt_controller(2 * lin, 4.5, 9.6) == pytest.approx(math.sqrt(2 * 9.6 * 1.5 * lin))


def test_rate_feed_forward_is_the_target_angular_velocity_in_the_body_frame():
    """ArduCopter's rate feed-forward (AC_AttitudeControl): the target's Euler rates
    converted to its angular velocity (``euler_rate_to_ang_vel`` at the target's angles,
    ``ψ̇_t = 0``), then rotated from the target frame into the body frame
    (``attitude_body⁻¹ attitude_target``).  Closed form: the explicit ZYX Euler-rate matrix
    and scipy's Rotation, the body attitude given to the plant as scipy's quaternion.  With
    the body off the target by 0.1-0.15 rad the rotation moves the feed-forward by > 0.05
    rad/s (the unrotated one fails this test); on the target it is the conversion alone."""
    from scipy.spatial.transform import Rotation

    plant = ArduPlant(ardupilot(), (0.0, 0.0, -10.0), 15.0)
    target = (0.25, 0.35, 0.15)                       # φ_t, θ_t, ψ_t [rad]
    rates = (0.8, -1.1)                               # φ̇_t, θ̇_t [rad/s]
    phi_t, the_t = target[0], target[1]
    to_ang_vel = np.array([[1.0, 0.0, -math.sin(the_t)],
                           [0.0, math.cos(phi_t), math.sin(phi_t) * math.cos(the_t)],
                           [0.0, -math.sin(phi_t), math.cos(phi_t) * math.cos(the_t)]])
    v_target = to_ang_vel @ np.array([rates[0], rates[1], 0.0])
    r_target = Rotation.from_euler("ZYX", target[::-1])
    for body in ((0.1, 0.45, 0.3), target):
        r_body = Rotation.from_euler("ZYX", body[::-1])
        qx, qy, qz, qw = r_body.as_quat()
        plant.x[6:10] = [qw, qx, qy, qz]
        with_ff = np.array(plant.rate_setpoint(plant.x, (*target, 15.0, *rates)))
        without = np.array(plant.rate_setpoint(plant.x, (*target, 15.0, 0.0, 0.0)))
        want = (r_body.inv() * r_target).apply(v_target)
        np.testing.assert_allclose(with_ff - without, want, atol=1e-12)
        if body != target:
            assert np.abs(want - v_target).max() > 0.05


def test_ardupilot_delay_is_exact_off_the_physics_grid():
    """Delays of 21.7 ms and 27.3 ms (not multiples of the 1/1200 s physics step) shift the
    responses by exactly that: the delayed flight equals the undelayed one interpolated."""
    base = dict(duration_s=1.0, noise=SensorNoise.none(), position_gains=QUIET, dob_enabled=False,
                excitation=lambda t: (0.03 if t >= 0.2 else 0.0, 0.0, 2.0 if t >= 0.3 else 0.0))
    v0 = dataclasses.replace(ardupilot(), T_d_attitude_s=0.0, T_d_thrust_s=0.0)
    v1 = ardupilot()
    assert (v1.T_d_attitude_s * 1200) % 1 > 0.01 and (v1.T_d_thrust_s * 1200) % 1 > 0.01
    a = simulate(SimConfig(vehicle=v0, control_rate_hz=400.0, physics_rate_hz=4800.0, **base))
    b = simulate(SimConfig(vehicle=v1, **RATES, **base))
    for true_out, ref_out, T_d in ((b.euler_rad[:, 0], a.euler_rad[:, 0], v1.T_d_attitude_s),
                                   (b.thrust_n, a.thrust_n, v1.T_d_thrust_s)):
        shifts = np.arange(T_d - 0.002, T_d + 0.002, 1e-5)
        err = [np.abs(true_out - np.interp(b.t_s - d, a.t_s, ref_out)).max() for d in shifts]
        assert shifts[int(np.argmin(err))] == pytest.approx(T_d, abs=5e-5)


def test_throttle_out_is_the_filtered_boosted_throttle():
    """The thrust path: throttle out = the motors' first-order 2 Hz filter of the boosted
    demand (ThI / cos tilt), then the rotor lag; ThI is the demand before both."""
    from scipy import signal

    veh = dataclasses.replace(ardupilot(), T_d_attitude_s=0.0, T_d_thrust_s=0.0)
    amp, t_step = 2.0, 0.25
    res = simulate(SimConfig(duration_s=1.0, vehicle=veh, noise=SensorNoise.none(),
                             position_gains=QUIET, dob_enabled=False,
                             excitation=lambda t: (0.0, 0.0, amp if t >= t_step else 0.0), **RATES))
    K, hover = veh.thrust_scale_n, veh.mass_kg * 9.80665
    alpha = (1 / 400) / (1 / 400 + 1 / (2 * np.pi * 2.0))
    k = np.arange(res.t_s.size)
    n_on = np.where(res.t_s >= t_step, k - int(round(t_step * 400)) + 1, 0)
    np.testing.assert_allclose(res.r_d[:, 2] - hover, amp * (1 - (1 - alpha) ** n_on), atol=1e-9)
    np.testing.assert_allclose(res.throttle_in * K, hover + amp * (res.t_s >= t_step), atol=1e-9)
    lag = signal.lti([1.0], [veh.T_th_s ** 2, 2 * veh.zeta * veh.T_th_s, 1.0])
    up = 30
    tf = np.arange(res.t_s.size * up) / (400 * up)
    _, y, _ = signal.lsim(lag, np.repeat(res.r_d[:, 2] - hover, up), tf)
    np.testing.assert_allclose(res.thrust_n - hover, y[::up], atol=2e-3 * amp)


# --------------------------------------------------------------------------- the writer
def _df_rows(path, types):
    from pymavlink import DFReader

    r = DFReader.DFReader_binary(str(path))
    out: dict[str, list] = {t: [] for t in types}
    while (m := r.recv_match(type=list(types))) is not None:
        out[m.get_type()].append(m.to_dict())
    return out


def test_dataflash_writer_round_trip(tmp_path):
    """Every format character the writer knows, read back value for value by DFReader
    (scaled types ×100 / ×1e7 and rounded, as AP_Logger stores them)."""
    from hexaid.sim.write_dataflash import DataFlashLog, write_dataflash

    n = 7
    t = 1_000_000 + 2500 * np.arange(n, dtype=np.uint64)
    rng = np.random.default_rng(1)
    vals = {"TimeUS": t, "a": rng.integers(-100, 100, n), "b": rng.integers(0, 200, n),
            "h": rng.integers(-30000, 30000, n), "H": rng.integers(0, 60000, n),
            "i": rng.integers(-2 ** 30, 2 ** 30, n), "I": rng.integers(0, 2 ** 31, n),
            "f": rng.normal(size=n), "d": rng.normal(size=n), "c": np.round(rng.normal(size=n) * 50, 2),
            "C": np.round(rng.uniform(0, 300, n), 2), "e": np.round(rng.normal(size=n) * 1e4, 2),
            "L": np.round(rng.uniform(-90, 90, n), 7), "q": rng.integers(-2 ** 40, 2 ** 40, n)}
    fmt, cols = "QbBhHiIfdcCeLq", ["TimeUS", "a", "b", "h", "H", "i", "I", "f", "d", "c", "C",
                                   "e", "L", "q"]
    log = DataFlashLog({"TST": (fmt, cols), "MSG": ("QZ", ["TimeUS", "Message"])},
                       {"TST": vals, "MSG": {"TimeUS": t[:1], "Message": np.array(["ArduCopter V4.4.4"])}},
                       params={"ATC_ANG_RLL_P": 4.5, "INS_GYRO_FILTER": 20.0})
    p = write_dataflash(log, tmp_path / "t.bin")
    rows = _df_rows(p, ["TST", "PARM", "MSG"])
    assert len(rows["TST"]) == n
    for k, r in enumerate(rows["TST"]):
        assert r["TimeUS"] == int(t[k])
        for col in ("a", "b", "h", "H", "i", "I", "q"):
            assert r[col] == int(vals[col][k]), col
        assert r["f"] == pytest.approx(vals["f"][k], rel=1e-7)
        assert r["d"] == vals["d"][k]
        for col, tol in (("c", 1e-9), ("C", 1e-9), ("e", 1e-9), ("L", 1e-7)):
            assert r[col] == pytest.approx(vals[col][k], abs=tol), col
    assert {r["Name"]: r["Value"] for r in rows["PARM"]} == {"ATC_ANG_RLL_P": 4.5,
                                                             "INS_GYRO_FILTER": 20.0}
    assert rows["MSG"][0]["Message"] == "ArduCopter V4.4.4"


@pytest.fixture(scope="module")
def ardu_flight(tmp_path_factory):
    """One short ``ident`` flight of the ardupilot profile written twice: fast logging
    (ATTITUDE_FAST, IMU_FAST) and ArduCopter's default rates."""
    from hexaid.sim.folder import write_flight_folder
    from hexaid.sim.scenarios import ident

    root = tmp_path_factory.mktemp("ardu")
    scen = ident(seed=2, duration_s=12.0, vehicle=ardupilot(), **RATES)
    res = simulate(scen.config)
    for lr in ("fast", "attitude", "default"):
        write_flight_folder(scen, res, "bin", root / lr, 2, log_rates=lr)
    return root, res


@pytest.mark.parametrize("rates", ["fast", "attitude", "default"])
def test_simulated_bin_read_by_dfreader_and_hexaid(ardu_flight, rates):
    """The simulated .bin at ArduCopter's rates: DFReader reads ATT/RATE at 400 Hz (fast) or
    10 Hz (default), IMU at 400/25 Hz, CTUN at 10 Hz, the PARM parameters; hexaid's reader
    gives the same values, with the throttle out as the thrust command."""
    from hexaid.core.rotations import quat_to_euler
    from hexaid.io import read_flight

    root, res = ardu_flight
    p = root / rates / "flight.bin"
    rows = _df_rows(p, ["ATT", "RATE", "CTUN", "IMU", "PARM", "XKF1"])
    fast = rates != "default"             # ATT and RATE at the loop rate
    imu_fast = rates == "fast"
    dur = res.t_s[-1] - res.t_s[0]
    for name, hz in (("ATT", 400 if fast else 10), ("RATE", 400 if fast else 10),
                     ("IMU", 400 if imu_fast else 25), ("CTUN", 10)):
        ts = np.array([r["TimeUS"] for r in rows[name]]) * 1e-6
        assert np.median(np.diff(ts)) == pytest.approx(1 / hz, rel=1e-3), name
        assert len(ts) == pytest.approx(dur * hz, abs=1.5), name
    par = {r["Name"]: r["Value"] for r in rows["PARM"]}
    c = res.config.vehicle.ardupilot
    assert par["ATC_ANG_RLL_P"] == pytest.approx(c.ang_p[0]) and par["ATC_RATE_FF_ENAB"] == 1
    assert par["ATC_RAT_PIT_D"] == pytest.approx(c.pitch_rate.D, rel=1e-6)
    assert par["INS_GYRO_FILTER"] == c.gyro_filter_hz and par["SCHED_LOOP_RATE"] == 400
    assert par["LOG_BITMASK"] == {"fast": 438271, "attitude": 176127, "default": 176126}[rates]
    # the values: ATT.DesRoll is the shaped target, RATE.AOut the throttle out
    k = 1 if fast else 40
    att = rows["ATT"]
    np.testing.assert_allclose([r["DesRoll"] for r in att], np.degrees(res.r_d[::k, 0]),
                               rtol=1e-6, atol=1e-5)
    K = res.config.vehicle.thrust_scale_n
    np.testing.assert_allclose([r["AOut"] for r in rows["RATE"]], res.r_d[::k, 2] / K, rtol=1e-6)
    np.testing.assert_allclose([r["ThO"] for r in rows["CTUN"]], res.r_d[::40, 2] / K, rtol=1e-6)
    np.testing.assert_allclose([r["ThI"] for r in rows["CTUN"]], res.throttle_in[::40], rtol=1e-6)
    f = read_flight(p)
    assert f.format == "bin" and f.params == par
    e_sp = np.degrees(quat_to_euler(f.channel("attitude_sp").values))
    np.testing.assert_allclose(e_sp[:, 0], [r["DesRoll"] for r in att], atol=1e-9)
    thr = f.channel("thrust_sp")
    want = rows["RATE"] if fast else rows["CTUN"]
    np.testing.assert_array_equal(thr.values, [r["AOut" if fast else "ThO"] for r in want])
    assert thr.source.startswith("RATE.AOut" if fast else "CTUN.ThO")
    gyro = f.channel("gyro")
    if rates == "attitude":      # RATE logs the same filtered gyro 16 times as often as IMU
        np.testing.assert_allclose(np.degrees(gyro.values[:, 0]), [r["R"] for r in rows["RATE"]],
                                   rtol=1e-12)
        assert gyro.source.startswith("RATE.R,P,Y")
    else:
        np.testing.assert_array_equal(gyro.values[:, 0], [r["GyrX"] for r in rows["IMU"]])
    # the accelerometer is logged after INS_ACCEL_FILTER (20 Hz Butterworth, from steady state)
    from scipy import signal

    b, a = signal.butter(2, par["INS_ACCEL_FILTER"], fs=400.0)
    fz = res.specific_force_meas[:, 2]
    want_z = signal.lfilter(b, a, fz, zi=signal.lfilter_zi(b, a) * fz[0])[0][::1 if imu_fast else 16]
    np.testing.assert_allclose([r["AccZ"] for r in rows["IMU"]], want_z, rtol=1e-6)
    assert {k: v.count for k, v in f.topics.items()}["ATT"] == len(att)


def test_bin_format_goes_with_the_ardupilot_profile(tmp_path, capsys):
    from hexaid.cli import main

    assert main(["simulate", "ident", "--profile", "px4", "--format", "bin", "--out",
                 str(tmp_path / "x")]) == 2
    assert "goes with --profile ardupilot" in capsys.readouterr().err


def test_ang_message_of_arducopter_46_is_read(tmp_path):
    """ArduCopter 4.6+ logs the attitude target in ANG (ATT then lacks DesRoll): hexaid reads
    ANG.DesRoll/DesPitch/DesYaw as the attitude setpoint; the throttle out is CTUN.ThO
    (RATE logged no faster than CTUN), not ThI."""
    from hexaid.core.rotations import quat_to_euler
    from hexaid.io import read_flight
    from hexaid.sim.write_dataflash import DataFlashLog, write_dataflash

    n = 50
    t = 1_000_000 + 100_000 * np.arange(n, dtype=np.uint64)
    ramp = np.linspace(-5.0, 5.0, n)
    z = np.zeros(n)
    log = DataFlashLog(
        {"ATT": ("QffffB", ["TimeUS", "Roll", "Pitch", "Yaw", "ErrRP", "AEKF"]),
         "ANG": ("Qfffffff", ["TimeUS", "DesRoll", "Roll", "DesPitch", "Pitch", "DesYaw", "Yaw", "Dt"]),
         "CTUN": ("Qffff", ["TimeUS", "ThI", "ABst", "ThO", "ThH"])},
        {"ATT": {"TimeUS": t, "Roll": ramp, "Pitch": z, "Yaw": z + 10, "ErrRP": z, "AEKF": z + 3},
         "ANG": {"TimeUS": t, "DesRoll": ramp + 1, "Roll": ramp, "DesPitch": -ramp, "Pitch": z,
                 "DesYaw": z + 10, "Yaw": z + 10, "Dt": z + 0.0025},
         "CTUN": {"TimeUS": t, "ThI": z + 0.40, "ABst": z + 0.02, "ThO": z + 0.42, "ThH": z + 0.41}})
    f = read_flight(write_dataflash(log, tmp_path / "ang.bin"))
    e = np.degrees(quat_to_euler(f.channel("attitude_sp").values))
    np.testing.assert_allclose(e[:, 0], ramp + 1, atol=1e-4)
    np.testing.assert_allclose(e[:, 1], -ramp, atol=1e-4)
    assert f.channel("attitude_sp").source.startswith("ANG.DesRoll")
    assert f.channel("attitude").source.startswith("ATT.Roll")
    np.testing.assert_allclose(f.channel("thrust_sp").values, 0.42, rtol=1e-6)
    assert f.channel("thrust_sp").source.startswith("CTUN.ThO")


def test_simulate_cli_writes_the_bin(tmp_path):
    """``hexaid simulate ident --profile ardupilot`` writes a .bin by default (the profile's
    format) with the chosen log rates, and truth.json says which."""
    import json

    from hexaid.cli import main
    from hexaid.io import read_flight

    out = tmp_path / "f"
    assert main(["simulate", "ident", "--profile", "ardupilot", "--duration", "2", "--log-rates",
                 "default", "--out", str(out), "--json", str(tmp_path / "s.json")]) == 0
    js = json.loads((tmp_path / "s.json").read_text())
    assert js["format"] == "bin" and "flight.bin" in js["files"]
    truth = json.loads((out / "truth.json").read_text())
    assert truth["log_rates_hz"]["ATT"] == 10.0 and truth["log_rates_hz"]["IMU"] == 25.0
    assert truth["log_bitmask"] == 176126 and truth["vehicle"]["profile"] == "ardupilot"
    assert "roll" not in truth["vehicle"] and "thrust_pid" not in truth["vehicle"]   # unused
    assert truth["vehicle"]["ardupilot"]["ang_p"] == [4.5, 4.5, 4.5]
    f = read_flight(out / "flight.bin")
    assert f.channel("attitude_sp").rate_hz == pytest.approx(10.0, rel=1e-3)
