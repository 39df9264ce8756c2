"""The attitude estimate's lag measured from the gyro (hexaid.ident.estimator_lag): the
simulator's injected EKF lag on a short flight, about 0 on a real PX4 log (EKF2's output
predictor), and its subtraction from the attitude loop's delays."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import real_file

from hexaid.ident.delays import ChannelDelays
from hexaid.ident.estimator_lag import EstimatorLag, body_rate_of_quat, estimator_lag, less_estimator_lag
from hexaid.ident.segments import select_segments
from hexaid.ident.signals import prepare_signals
from hexaid.io import read_flight
from hexaid.sim.core import simulate
from hexaid.sim.folder import write_flight_folder
from hexaid.sim.profiles import px4, with_factors
from hexaid.sim.scenarios import ident


def _lag_of(log) -> EstimatorLag:
    fl = read_flight(log)
    sig = prepare_signals(fl, None)
    return estimator_lag(fl, sig, select_segments(sig, None, None, None, None))


def test_the_simulated_ekf_lag_is_measured_against_the_gyro(tmp_path):
    """An 8 s flight whose logged attitude lags the truth by 6 ms (first order, with the
    EKF's slowly varying error; the gyro is the IMU integrator's mean): the lag found from
    the gyro is within 0.6 ms of 6 ms and its interval holds it."""
    v = with_factors("ekf", base=px4())
    v = dataclasses.replace(v, realism=dataclasses.replace(v.realism, ekf_lag_s=0.006))
    scen = ident(seed=5, duration_s=8.0, vehicle=v)
    folder = write_flight_folder(scen, simulate(scen.config), "ulog", tmp_path / "f", 5)
    el = _lag_of(folder / "flight.ulg")
    assert el.measured, el.why
    assert el.gyro_lag_s == pytest.approx(0.002)
    assert el.lag_s == pytest.approx(0.006, abs=0.0006)
    assert el.ci95[0] <= 0.006 <= el.ci95[1]


def test_a_real_px4_estimate_has_almost_no_lag():
    """log_84 (a real hexacopter, EKF2 at 31 Hz in the log, gyro at 250 Hz): the attitude
    estimate's lag behind the gyro is under 1 ms; the esc_status log's 10 Hz gyro cannot
    measure one."""
    el = _lag_of(real_file("toopazo/log_84_2019-5-30-14-41-30.ulg"))
    assert el.measured, el.why
    assert abs(el.lag_s) < 0.001
    slow = _lag_of(real_file("px4-ulog-rs/esc_status_log.ulg"))
    assert not slow.measured and "gyro is logged at" in slow.why


def test_the_gyro_integral_interval_in_both_units():
    """``sensor_combined.gyro_integral_dt``: µs (uint32) on log_84, float seconds on the old PX4
    of pyulog's sample.ulg; both integrate the 250 Hz gyro over 4 ms."""
    for rel in ("toopazo/log_84_2019-5-30-14-41-30.ulg", "pyulog/sample.ulg"):
        fl = read_flight(real_file(rel))
        assert fl.info["gyro_integral_dt_s"] == pytest.approx(0.004, rel=1e-3), rel
        assert fl.channel("gyro").rate_hz == pytest.approx(250.0, rel=0.01), rel


def test_body_rate_of_quat_is_the_constant_rate():
    """A constant body rate (0.3, -0.2, 0.5) rad/s from a tilted start: recovered exactly."""
    from scipy.spatial.transform import Rotation

    w = np.array([0.3, -0.2, 0.5])
    t = np.arange(0.0, 2.0, 0.004)
    r = Rotation.from_euler("ZYX", [0.4, 0.2, -0.3]) * Rotation.from_rotvec(t[:, None] * w)
    xyzw = r.as_quat()
    q = np.column_stack([xyzw[:, 3], xyzw[:, :3]])
    tm, wq = body_rate_of_quat(t, q)
    np.testing.assert_allclose(wq, np.broadcast_to(w, wq.shape), atol=1e-9)
    np.testing.assert_allclose(tm, t[:-1] + 0.002)


def test_the_lag_is_subtracted_from_the_attitude_loop_only():
    """T_p, T_d and T_d_direct less the lag, each interval's distances widened in quadrature
    by the lag's opposite ones; T_n and the rate loop as they were."""
    ci = {"T_d": (0.040, 0.052), "T_d_direct": (0.042, 0.050), "T_n": (0.1, 0.11), "T_p": (0.14, 0.16)}
    cd = ChannelDelays("roll", 0.105, 0.151, 0.046, 0.046, ci, 90.0, 0.0, 250.0, 0.002, 0.1, 8)
    el = EstimatorLag(0.004, (0.0037, 0.0044), 0.002, 0.002, 1.0, 0.99, 8, True, "")
    out = less_estimator_lag(cd, el)
    assert out.T_d_s == pytest.approx(0.042) and out.T_p_s == pytest.approx(0.147)
    assert out.T_d_direct_s == pytest.approx(0.042) and out.T_n_s == cd.T_n_s
    assert out.ci95["T_d"][0] == pytest.approx(0.042 - np.hypot(0.006, 0.0004))
    assert out.ci95["T_d"][1] == pytest.approx(0.042 + np.hypot(0.006, 0.0003))
    assert out.components["estimator_lag"]["T_d_logged"] == 0.046
    rate = dataclasses.replace(cd, loop="rate")
    assert less_estimator_lag(rate, el) is rate
    unmeasured = less_estimator_lag(cd, dataclasses.replace(el, measured=False))
    assert unmeasured.T_d_s == cd.T_d_s and not unmeasured.components["estimator_lag"]["subtracted"]


def test_a_long_record_is_worked_on_windows_around_its_blocks():
    """The whole record unless the padded blocks cover under half of it; then the merged
    padded blocks (clipped to the record), each lengthened to a 5-smooth number of samples
    into the record beside it (its end first, then its start; a window without room
    stays), never overlapping another."""
    from scipy.fft import next_fast_len

    from hexaid.ident.estimator_lag import _windows

    assert _windows([(100, 600), (600, 1100)], 1200, 50) == [(0, 1200)]
    blocks = [(100, 200), (230, 330), (5000, 5100), (9950, 10000)]
    # 330 -> 360 samples, 200 stays (5-smooth), the last one's 100 too (at the record's end)
    assert _windows(blocks, 10_000, 50) == [(50, 410), (4950, 5150), (9900, 10000)]
    # 8042 samples (2 x 4021) -> 8100: the end has room
    assert _windows([(2000, 8042)], 100_000, 1000) == [(1000, 9100)]
    # at the record's end the start moves back
    assert _windows([(92_958, 99_000)], 100_000, 1000) == [(91_900, 100_000)]
    # 8 samples to the next window: the first stays, the second grows (2950 -> 3000), the
    # third too (2101 -> 2160)
    w = _windows([(1000, 7042), (9050, 10_000), (30_000, 30_101)], 100_000, 1000)
    assert w == [(0, 8042), (8050, 11_050), (29_000, 31_160)]
    assert [b - a for a, b in w][1:] == [next_fast_len(2950, True), next_fast_len(2101, True)]


def test_an_implausible_integration_interval_is_not_used():
    """A stated integration interval the 250 Hz record cannot have (negative, or 1000 s from a
    damaged field) is not taken as the gyro's lag: no lag is measured, and log_84's own
    4 ms gives its lag of under 1 ms (the test above)."""
    fl = read_flight(real_file("toopazo/log_84_2019-5-30-14-41-30.ulg"))
    sig = prepare_signals(fl, None)
    segs = select_segments(sig, None, None, None, None)
    for bad in (-0.004, 1000.0, 0.02):
        damaged = dataclasses.replace(fl, info={**fl.info, "gyro_integral_dt_s": bad})
        el = estimator_lag(damaged, sig, segs)
        assert not el.measured and "integration interval" in el.why, bad
    assert estimator_lag(fl, sig, segs).measured
