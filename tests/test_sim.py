"""The simulator against closed forms, the paper's qualitative result, and its own logs."""

from __future__ import annotations

import dataclasses
import hashlib
import json

import control
import numpy as np
import oracle
import pytest

from hexaid.core.frames import G_MPS2
from hexaid.sim.core import SensorNoise, SimConfig, SimVehicle, simulate
from hexaid.sim.folder import simulate_folder
from hexaid.sim.scenarios import circle


def _qfiltered(x: np.ndarray, t: np.ndarray, tau: float) -> np.ndarray:
    Q = control.tf(*oracle.q_filter(tau))
    return np.stack([control.forced_response(Q, t, x[:, i]).y[0] for i in range(x.shape[1])], 1)


def test_hover_thrust_equals_weight():
    res = simulate(SimConfig(duration_s=5.0, noise=SensorNoise.none()))
    v = res.config.vehicle
    assert res.thrust_n[-1] == pytest.approx(v.mass_kg * G_MPS2, rel=1e-9)
    assert res.r_d[-1, 2] == pytest.approx(v.mass_kg * G_MPS2, rel=1e-9)
    assert np.abs(res.position_ned_m - res.position_sp).max() < 1e-9
    # the IMU reads -g along body z in hover (no bias, no noise)
    assert res.specific_force_meas[-1] == pytest.approx([0.0, 0.0, -G_MPS2], abs=1e-9)


@pytest.mark.parametrize("axis", [0, 1])
def test_attitude_step_matches_eq14(axis):
    """With no delay, a setpoint step through the attitude loop follows eq. 14 to 1 %."""
    veh = SimVehicle(T_d_attitude_s=0.0, T_d_thrust_s=0.0)
    amp, t_step = 0.05, 0.5

    def step(t):
        e = [0.0, 0.0, 0.0]
        if t >= t_step:
            e[axis] = amp
        return tuple(e)

    cfg = SimConfig(duration_s=4.0, vehicle=veh, excitation=step, noise=SensorNoise.none(),
                    position_gains={"xy": (0.0, 0.0, 0.0), "z": (0.0, 0.0, 0.0)}, dob_enabled=False)
    res = simulate(cfg)
    pid = veh.roll if axis == 0 else veh.pitch
    lam = control.tf(*oracle.lambda_attitude(pid.P, pid.I, pid.D, veh.inertia_kg_m2[axis]))
    t_rel = res.t_s - t_step
    sel = t_rel >= 0
    expected = amp * control.step_response(lam, t_rel[sel]).y[0, 0]
    err = np.abs(res.euler_rad[sel, axis] - expected).max()
    assert err <= 0.01 * amp, f"max error {err / amp:.4%} of the step"


def test_thrust_step_matches_eq15():
    veh = SimVehicle(T_d_attitude_s=0.0, T_d_thrust_s=0.0)
    amp, t_step = 2.0, 0.5
    cfg = SimConfig(duration_s=2.0, vehicle=veh, noise=SensorNoise.none(),
                    excitation=lambda t: (0.0, 0.0, amp if t >= t_step else 0.0),
                    position_gains={"xy": (0.0, 0.0, 0.0), "z": (0.0, 0.0, 0.0)}, dob_enabled=False)
    res = simulate(cfg)
    tp = veh.thrust_pid
    lam = control.tf(*oracle.lambda_thrust(tp.P, tp.I, tp.D, veh.T_th_s, veh.zeta))
    sel = res.t_s >= t_step
    expected = res.thrust_n[0] + amp * control.step_response(lam, res.t_s[sel] - t_step).y[0, 0]
    assert np.abs(res.thrust_n[sel] - expected).max() <= 0.01 * amp


def test_delay_is_a_pure_shift():
    """The true gray box is exp(-s T_d) times the no-delay loop (eq. 17)."""
    exc = lambda t: (0.05 * np.sin(2.0 * t), 0.03 * np.sin(3.1 * t), 1.0 * np.sin(1.7 * t))  # noqa: E731
    base = dict(duration_s=3.0, excitation=exc, noise=SensorNoise.none(),
                position_gains={"xy": (0.0, 0.0, 0.0), "z": (0.0, 0.0, 0.0)}, dob_enabled=False)
    a = simulate(SimConfig(vehicle=SimVehicle(T_d_attitude_s=0.0, T_d_thrust_s=0.0), **base))
    b = simulate(SimConfig(vehicle=SimVehicle(T_d_attitude_s=0.1, T_d_thrust_s=0.06), **base))
    k_att, k_thr = 25, 15      # samples at 250 Hz
    np.testing.assert_allclose(b.euler_rad[k_att:, 0], a.euler_rad[:-k_att, 0], atol=2e-4)
    np.testing.assert_allclose(b.thrust_n[k_thr:], a.thrust_n[:-k_thr], atol=2e-3)


@pytest.fixture(scope="module")
def circle_pair():
    on = circle(seed=3, duration_s=30.0, dob_enabled=True)
    off = circle(seed=3, duration_s=30.0, dob_enabled=False)
    return simulate(on.config), simulate(off.config)


def test_circle_dob_beats_pid(circle_pair):
    on, off = circle_pair
    sel = on.t_s > 5.0

    def rms(r):
        e = r.position_ned_m[sel, :2] - r.position_sp[sel, :2]
        return float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))

    ratio = rms(off) / rms(on)
    assert ratio >= 2.5, f"PID-only / DOB tracking RMS ratio {ratio:.2f}"
    assert rms(on) < 1.0


def test_circle_online_dhat_tracks_qd(circle_pair):
    on, _ = circle_pair
    qd = _qfiltered(on.disturbance_ned_mps2, on.t_s, on.config.tau_s)
    sel = on.t_s > 2.0
    peak = np.abs(qd[:, :2]).max()
    err = np.abs(on.d_hat[sel, :2] - qd[sel, :2]).max()
    assert err <= 0.10 * peak, f"online d_hat error {err / peak:.1%} of the peak of Q d"


def test_stable_with_sample_vehicle_under_tether_pull(tmp_path):
    out = simulate_folder("tether", "ulog", tmp_path / "f", seed=2, duration_s=30.0)
    truth = json.loads((out / "truth.json").read_text())
    assert truth["tracking_rms_m"] < 0.5
    assert truth["loadcell"]["clock_offset_s"] == pytest.approx(12.345)


@pytest.mark.parametrize("fmt", ["ulog", "tlog", "mcap"])
def test_logs_read_back_with_reference_libraries(tmp_path, fmt):
    from hexaid.sim.core import simulate as run
    from hexaid.sim.folder import to_topic_log, write_flight_folder
    from hexaid.sim.scenarios import tether

    scen = tether(seed=5, duration_s=6.0)
    res = run(scen.config)
    folder = write_flight_folder(scen, res, fmt, tmp_path / fmt, seed=5)
    f32 = res.specific_force_meas.astype(np.float32)
    if fmt == "ulog":
        from pyulog import ULog

        ul = ULog(str(folder / "flight.ulg"))
        d = ul.get_dataset("sensor_combined").data
        got = np.stack([d[f"accelerometer_m_s2[{i}]"] for i in range(3)], 1)
        np.testing.assert_array_equal(got, f32)
        dob = ul.get_dataset("dob_status").data
        np.testing.assert_array_equal(dob["d_hat[0]"], res.d_hat[:, 0].astype(np.float32))
    elif fmt == "tlog":
        from pymavlink import mavutil

        conn = mavutil.mavlink_connection(str(folder / "flight.tlog"))
        rows = []
        try:
            while (m := conn.recv_match(type="HIGHRES_IMU")) is not None:
                rows.append((m.xacc, m.yacc, m.zacc))
        finally:
            conn.close()
        np.testing.assert_array_equal(np.array(rows, dtype=np.float32), f32)
    else:
        from mcap_ros2.reader import read_ros2_messages

        rows = [tuple(m.ros_msg.accelerometer_m_s2) for m in
                read_ros2_messages(str(folder / "flight.mcap"), topics=["/fmu/out/sensor_combined"])]
        np.testing.assert_array_equal(np.array(rows, dtype=np.float32), f32)
    # the topic log is what was written
    assert to_topic_log(res, 5).topics["sensor_combined"]["timestamp"][1] == 4000


def test_simulation_is_deterministic(tmp_path):
    a = simulate_folder("ident", "ulog", tmp_path / "a", seed=7, duration_s=4.0)
    b = simulate_folder("ident", "ulog", tmp_path / "b", seed=7, duration_s=4.0)
    c = simulate_folder("ident", "ulog", tmp_path / "c", seed=8, duration_s=4.0)

    def digest(p):
        return hashlib.sha256((p / "flight.ulg").read_bytes()).hexdigest()

    assert digest(a) == digest(b)
    assert digest(a) != digest(c)


def test_cli_simulate_rejects_bad_options(tmp_path, capsys):
    from hexaid.cli import main

    assert main(["simulate", "ident", "--out", str(tmp_path / "x"), "--dob", "on"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--dob" in err[0]
    assert not (tmp_path / "x").exists()


def test_sim_vehicle_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        SimVehicle().mass_kg = 3.0  # type: ignore[misc]
