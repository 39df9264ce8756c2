"""One TopicLog written as ULog, tlog and MCAP imports to the same channels."""

from __future__ import annotations

import numpy as np
import pytest

from hexaid.core.rotations import euler_to_quat
from hexaid.io.read import read_flight
from hexaid.sim.px4_topics import TopicLog, empty_topic
from hexaid.sim.writers import write_log

#: channels the tlog mapping carries (write_tlog.TLOG_MAP); ULog and MCAP carry them all
COMMON = ("accel", "gyro", "attitude", "attitude_sp", "thrust_sp", "position", "velocity",
          "position_sp", "velocity_sp", "accel_sp", "dob_d_hat", "accel_sp_dob")
PX4_ONLY = ("thrust_cmd", "hover_thrust")


def _topic_log() -> TopicLog:
    rng = np.random.default_rng(21)
    start = 3_000_000  # µs since boot

    def stamps(rate_hz: int, n: int, jitter_us: int = 0) -> np.ndarray:
        t = start + np.arange(n, dtype=np.int64) * (1_000_000 // rate_hz)
        return t + rng.integers(0, jitter_us + 1, n) if jitter_us else t

    topics = {}
    sc = empty_topic("sensor_combined", 500)
    sc["timestamp"][:] = stamps(250, 500, 37)
    sc["gyro_rad"][:] = rng.normal(scale=0.2, size=(500, 3))
    sc["accelerometer_m_s2"][:] = rng.normal(size=(500, 3)) + [0.0, 0.0, -9.80665]
    sc["accelerometer_timestamp_relative"][:] = 300
    topics["sensor_combined"] = sc
    n = 200
    va = empty_topic("vehicle_attitude", n)
    va["timestamp"][:] = stamps(100, n, 20)
    va["timestamp_sample"][:] = va["timestamp"] - 400
    e = np.stack([0.2 * np.sin(np.arange(n) / 30), 0.1 * np.cos(np.arange(n) / 17),
                  np.linspace(-3.0, 3.0, n)], 1)
    va["q"][:] = euler_to_quat(e)
    topics["vehicle_attitude"] = va
    sp = empty_topic("vehicle_attitude_setpoint", n)
    sp["timestamp"][:] = stamps(100, n, 15)
    sp["q_d"][:] = euler_to_quat(e[::-1])
    sp["thrust_body"][:, 2] = -0.3 - 0.2 * rng.random(n)
    topics["vehicle_attitude_setpoint"] = sp
    ts = empty_topic("vehicle_thrust_setpoint", n)
    ts["timestamp"][:] = stamps(100, n)
    ts["timestamp_sample"][:] = ts["timestamp"]
    ts["xyz"][:, 2] = sp["thrust_body"][:, 2]
    topics["vehicle_thrust_setpoint"] = ts
    m = 100
    lp = empty_topic("vehicle_local_position", m)
    lp["timestamp"][:] = stamps(50, m, 11)
    lp["timestamp_sample"][:] = lp["timestamp"] - 250
    for k, f in enumerate(("x", "y", "z", "vx", "vy", "vz")):
        lp[f][:] = rng.normal(size=m) * (k + 1)
    topics["vehicle_local_position"] = lp
    lps = empty_topic("vehicle_local_position_setpoint", m)
    lps["timestamp"][:] = stamps(50, m, 9)
    for f in ("x", "y", "z", "vx", "vy", "vz"):
        lps[f][:] = rng.normal(size=m)
    lps["acceleration"][:] = rng.normal(size=(m, 3))
    lps["yaw"][:] = 0.5
    topics["vehicle_local_position_setpoint"] = lps
    ht = empty_topic("hover_thrust_estimate", 20)
    ht["timestamp"][:] = stamps(5, 20)
    ht["timestamp_sample"][:] = ht["timestamp"]
    ht["hover_thrust"][:] = 0.42 + 0.001 * np.arange(20)
    ht["valid"][:] = True
    topics["hover_thrust_estimate"] = ht
    dob = empty_topic("dob_status", m)
    dob["timestamp"][:] = stamps(50, m, 5)
    dob["d_hat"][:] = rng.normal(size=(m, 3))
    dob["accel_sp"][:] = lps["acceleration"]
    dob["accel_sp_dob"][:] = lps["acceleration"] - dob["d_hat"]
    dob["tau"][:] = 0.25
    dob["enabled"][:] = True
    topics["dob_status"] = dob
    return TopicLog(topics=topics, params={"MPC_XY_P": 0.95, "MAV_SYS_ID": 1},
                    info={"sys_name": "hexaid-sim"})


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    d = tmp_path_factory.mktemp("xfmt")
    tl = _topic_log()
    return {fmt: read_flight(write_log(tl, d / f"log{ext}", fmt))
            for fmt, ext in (("ulog", ".ulg"), ("tlog", ".tlog"), ("mcap", ".mcap"))}


def _boot_times(f) -> float:
    """Boot-clock time [s] of t_s = 0 in each format."""
    if f.format == "ulog":
        return f.info["start_timestamp_us"] * 1e-6
    return f.info["boot_time_origin_s"]


@pytest.mark.parametrize("other", ["tlog", "mcap"])
def test_same_channels_values_and_times(flights, other):
    ref, f = flights["ulog"], flights[other]
    names = COMMON + (PX4_ONLY if other == "mcap" else ())
    assert set(names) <= set(ref.channels) and set(names) <= set(f.channels)
    for name in names:
        a, b = ref.channel(name), f.channel(name)
        assert len(a) == len(b), name
        # both on the boot clock: the tlog's milliseconds and HIGHRES_IMU's single stamp
        # (the accelerometer's) keep them within 1 ms
        ta, tb = a.t_s + _boot_times(ref), b.t_s + _boot_times(f)
        tol = 0.0 if other == "mcap" else 1e-3
        assert np.max(np.abs(ta - tb)) <= tol + 1e-9, name
        va, vb = a.values, b.values
        if va.ndim == 2 and va.shape[1] == 4:
            va = va * np.sign(np.sum(va * vb, axis=1))[:, None]
        np.testing.assert_allclose(vb, va, rtol=0, atol=1e-6 * max(1.0, np.abs(va).max()),
                                   err_msg=name)
    assert abs(_boot_times(ref) - _boot_times(f)) <= 1e-3


def test_time_origins_agree(flights):
    u, t, m = flights["ulog"], flights["tlog"], flights["mcap"]
    assert _boot_times(m) == pytest.approx(_boot_times(u), abs=1e-9)
    assert _boot_times(t) == pytest.approx(_boot_times(u), abs=1e-3)
    assert m.start_time_utc == u.start_time_utc or u.start_time_utc is None
    assert t.start_time_utc is not None and m.start_time_utc is not None
    assert abs((t.start_time_utc - m.start_time_utc).total_seconds()) < 0.05


def test_params_survive_every_format(flights):
    for fmt in ("ulog", "mcap"):
        assert flights[fmt].params["MPC_XY_P"] == pytest.approx(0.95, rel=1e-7)
        assert flights[fmt].params["MAV_SYS_ID"] == 1
    assert flights["tlog"].params["MPC_XY_P"] == pytest.approx(0.95, rel=1e-7)
    assert flights["tlog"].params["MAV_SYS_ID"] == 1    # PX4's bytewise int32
