"""The simulator's realism factors (hexaid.sim.realism), each against its own physics."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexaid.sim.core import SensorNoise, SimConfig, simulate
from hexaid.sim.profiles import REALISTIC, paper, px4, realistic, with_factors
from hexaid.sim.realism import Realism, ground_effect, motor_layout
from hexaid.sim.scenarios import ident

QUIET = {"xy": (0.0, 0.0, 0.0), "z": (0.0, 0.0, 0.0)}


def _no_delay(v):
    return dataclasses.replace(v, T_d_attitude_s=0.0, T_d_thrust_s=0.0)


@pytest.mark.parametrize("kind", ["hexa", "quad"])
def test_mixer_layout_allocates_thrust_and_torques(kind):
    A = motor_layout(kind, 0.275, 0.016)
    n = A.shape[1]
    assert n == (6 if kind == "hexa" else 4)
    mix = np.linalg.pinv(A)
    # pure thrust: every motor the same share; pure roll: opposite sides, no net thrust
    np.testing.assert_allclose(mix @ [12.0, 0, 0, 0], np.full(n, 12.0 / n), atol=1e-12)
    d = mix @ [0.0, 0.5, 0, 0]
    assert abs(d.sum()) < 1e-12 and np.allclose(A @ d, [0, 0.5, 0, 0])


def test_motor_thrust_step_is_first_order_with_the_motor_time_constant():
    """With per-motor dynamics the small-signal thrust lag is first order T_m (thrust k ω²
    linearised), not the lumped second-order lag."""
    v = _no_delay(with_factors("motors"))
    amp, t_step = 1.0, 0.3
    res = simulate(SimConfig(duration_s=0.8, vehicle=v, noise=SensorNoise.none(),
                             excitation=lambda t: (0.0, 0.0, amp if t >= t_step else 0.0),
                             position_gains=QUIET, dob_enabled=False))
    sel = res.t_s >= t_step
    t = res.t_s[sel] - t_step
    y = res.thrust_n[sel] - res.thrust_n[sel][0]
    gain = y[-1]
    first = gain * (1 - np.exp(-t / v.realism.motor_T_s))
    assert np.abs(y - first).max() < 0.05 * gain
    # the true static gain is the simulator's K (motor spread included), not the nominal 45 N
    K_true = res.thrust_scale_true_n
    assert K_true != pytest.approx(v.thrust_scale_n, rel=1e-4)
    assert gain == pytest.approx(amp * K_true / v.thrust_scale_n, rel=0.03)


def test_motors_saturate_between_zero_and_full():
    v = _no_delay(with_factors("motors"))
    res = simulate(SimConfig(duration_s=0.6, vehicle=v, noise=SensorNoise.none(),
                             excitation=lambda t: (0.0, 0.0, 60.0 if t >= 0.1 else 0.0),
                             position_gains=QUIET, dob_enabled=False))
    # the command asks for far more than 45 N: the rotors give at most their full thrust
    assert res.thrust_n.max() <= res.thrust_scale_true_n * 1.0001
    assert res.thrust_n.max() > 0.9 * res.thrust_scale_true_n


def test_paper_loops_fly_through_motors_too():
    v = _no_delay(with_factors("motors", base=paper()))
    res = simulate(SimConfig(duration_s=2.0, vehicle=v, noise=SensorNoise.none(),
                             excitation=lambda t: (0.03 if t >= 0.5 else 0.0, 0.0, 0.0),
                             position_gains=QUIET, dob_enabled=False))
    assert res.euler_rad[-1, 0] == pytest.approx(0.03, abs=3e-3)


def test_paper_attitude_step_through_motors_is_eq14_with_the_motor_lag_in_the_loop():
    """Every torque demand, the D term's kick at a setpoint step too, reaches the body
    through the motors: the roll step response is that of the closed loop
    ``(D s² + P s + I) / (J s³ (T_m s + 1) + D s² + P s + I)``, simulated by scipy, not
    eq. 14's (the kick used to bypass the motors and make the response faster than
    either)."""
    from scipy import signal

    v = _no_delay(dataclasses.replace(with_factors("motors", base=paper()),
                                      realism=Realism(motors="hexa", motor_T_s=0.04,
                                                      motor_spread=0.0)))
    amp, t0 = 0.03, 0.2
    res = simulate(SimConfig(duration_s=1.7, vehicle=v, noise=SensorNoise.none(),
                             excitation=lambda t: (amp if t >= t0 else 0.0, 0.0, 0.0),
                             position_gains=QUIET, dob_enabled=False))
    sel = res.t_s >= t0
    t = res.t_s[sel] - t0
    y = res.euler_rad[sel, 0] - res.euler_rad[sel, 0][0]
    pid, J, Tm = v.roll, v.inertia_kg_m2[0], 0.04
    num = [pid.D, pid.P, pid.I]
    with_lag = signal.step((num, np.polyadd(np.polymul([J, 0, 0, 0], [Tm, 1.0]), num)), T=t)[1]
    eq14 = signal.step((num, np.polyadd([J, 0, 0, 0], num)), T=t)[1]
    err = np.abs(y - amp * with_lag).max()
    assert err < 0.005 * amp
    assert np.abs(y - amp * eq14).max() > 4 * err
    # truth.json's T_n comes from the simulator's linear model: the same closed loop
    from hexaid.sim.linear import channel_models

    np.testing.assert_allclose(signal.step(channel_models(v)["roll"], T=t)[1], with_lag, atol=1e-9)


def test_vibration_reaches_the_log_through_the_imu_integrator():
    """The logged accelerometer holds the rotor-frequency vibration as the mean over each
    4 ms interval: amplitude A |sinc(f T)| at 108 Hz (aliased nowhere: below 125 Hz)."""
    real = Realism(vibration_accel_mps2=2.0, vibration_gyro_radps=0.05, vibration_hz=108.0)
    v = dataclasses.replace(px4(), realism=real)
    res = simulate(SimConfig(duration_s=2.0, vehicle=v, noise=SensorNoise.none(),
                             position_gains=QUIET, dob_enabled=False))
    fs = res.config.control_rate_hz
    f = res.specific_force_meas[:, 0]
    spec = np.abs(np.fft.rfft(f - f.mean())) * 2 / f.size
    freqs = np.fft.rfftfreq(f.size, 1 / fs)
    k = int(np.argmax(spec))
    assert freqs[k] == pytest.approx(108.0, abs=1.0)
    want = 2.0 * abs(np.sinc(108.0 / fs))
    assert spec[k - 2:k + 3].max() == pytest.approx(want, rel=0.15)
    # the rate loop sees the gyro vibration through IMU_GYRO_CUTOFF (40 Hz): the vehicle
    # still holds its attitude to well under a degree
    assert np.abs(res.euler_rad[:, :2]).max() < 0.01


def test_attitude_estimate_lags_and_drifts():
    real = Realism(ekf_lag_s=0.004, ekf_error_rad=0.005)
    v = dataclasses.replace(paper(), realism=real)
    res = simulate(ident(seed=2, duration_s=8.0, vehicle=v, noise=SensorNoise.none()).config)
    from oracle import euler_zyx

    est = euler_zyx(res.quat_meas)[:, 0]
    true = res.euler_rad[:, 0]
    err = est - true
    assert 0.001 < np.abs(err).max() < 0.02
    # the estimate's fast part is the truth 4 ms (one sample) later: lag of best fit
    fs = 250.0
    d_true, d_est = np.diff(true), np.diff(est)
    lags = [np.sum((d_est[k:] - d_true[:d_true.size - k]) ** 2) for k in range(4)]
    assert int(np.argmin(lags)) == 1
    del fs


def test_wind_drag_is_the_applied_disturbance():
    """The disturbance truth is the force the plant applied: the quadratic drag of a 3 m/s
    wind on a hovering vehicle, ½ρC_dA |w|² along the wind, on average."""
    real = Realism(wind_mps=(3.0, 0.0, 0.0), gust_mps=0.0)
    v = dataclasses.replace(paper(), realism=real)
    res = simulate(SimConfig(duration_s=4.0, vehicle=v, noise=SensorNoise.none(), dob_enabled=False))
    F = res.disturbance_ned_mps2 * v.mass_kg
    rel = res.velocity_ned_mps - np.array([3.0, 0.0, 0.0])
    want = -real.drag_n_per_mps2 * np.linalg.norm(rel, axis=1)[:, None] * rel
    np.testing.assert_allclose(F, want, atol=1e-9)
    assert F[:, 0].mean() == pytest.approx(real.drag_n_per_mps2 * 9.0, rel=0.1)


def test_battery_sag_lowers_thrust_per_command_by_ten_percent():
    """PX4's thrust path is open loop: to hover with 10 % less thrust per unit command at the
    end, the position loop raises the command by 1/0.9."""
    v = with_factors("battery_sag")
    res = simulate(SimConfig(duration_s=6.0, vehicle=v, noise=SensorNoise.none()))
    u = res.r_d[:, 2]
    assert u[-1] / u[0] == pytest.approx(1.0 / (1.0 - 0.1 * (1 - 1 / 250.0 / 6)), rel=0.01)
    assert res.thrust_n[-1] == pytest.approx(v.mass_kg * 9.80665, rel=2e-3)


def test_ground_effect_at_take_off():
    """Taking off from 0.2 m, the rotors give 1/(1 - (R/4h)²) more thrust for the same
    command than out of ground effect; at the 2 m hover height the ratio is ~1."""
    real = Realism(ground_effect=True)
    v = dataclasses.replace(px4(), realism=real)
    scen = ident(seed=0, duration_s=3.0, vehicle=v, noise=SensorNoise.none())
    res = simulate(scen.config)
    no_ge = simulate(dataclasses.replace(scen.config, vehicle=dataclasses.replace(
        v, realism=Realism(ground_effect=False))))
    assert res.position_ned_m[0, 2] == pytest.approx(-0.2)
    ratio = ground_effect(0.2, real.rotor_radius_m)
    assert ratio == pytest.approx(1 / (1 - (0.12 / 0.8) ** 2))
    assert res.thrust_n[1] / no_ge.thrust_n[1] == pytest.approx(ratio, rel=2e-3)
    assert res.position_ned_m[-1, 2] == pytest.approx(-2.0, abs=0.1)
    assert ground_effect(2.0, real.rotor_radius_m) < 1.001


def test_realistic_profile_has_every_factor():
    v = realistic()
    assert v.realism == REALISTIC and v.px4 is not None
    assert len(REALISTIC.factors()) == 6
    assert (v.T_d_attitude_s * 1000) % 1 and (v.T_d_thrust_s * 1000) % 1


def test_the_hover_estimate_sags_only_where_the_plant_does(tmp_path):
    """The log's hover thrust estimate and truth.json's K_end follow the sag the plant
    applies: through the motors (1 / 0.9 by the end) but not on the paper loops' lumped
    plant, whose eq. 15 demand becomes thrust through the lumped lag alone (its hover
    thrust at the end equals its start)."""
    import json

    from hexaid.io import read_flight
    from hexaid.sim.folder import write_flight_folder

    for names, end in ((("battery_sag",), 1.0), (("motors", "battery_sag"), 0.9)):
        scen = ident(seed=0, duration_s=3.0, vehicle=with_factors(*names, base=paper()),
                     noise=SensorNoise.none())
        res = simulate(scen.config)
        folder = write_flight_folder(scen, res, "ulog", tmp_path / "_".join(names), 0)
        truth = json.loads((folder / "truth.json").read_text())
        h = read_flight(folder / "flight.ulg").channel("hover_thrust")
        t_end = float(h.t_s[-1])
        assert h.values[0] / h.values[-1] == pytest.approx(1 - (1 - end) * t_end / 3.0, abs=0.005), names
        assert truth["vehicle"]["K_end"] / truth["vehicle"]["K"] == pytest.approx(end, abs=1e-9), names
    # the lumped plant itself flies the same with and without the sag switch
    cfg = ident(seed=0, duration_s=3.0, vehicle=paper(), noise=SensorNoise.none()).config
    plain = simulate(cfg)
    sagged = simulate(dataclasses.replace(cfg, vehicle=with_factors("battery_sag", base=paper())))
    np.testing.assert_allclose(sagged.thrust_n, plain.thrust_n, rtol=1e-12)
    np.testing.assert_allclose(sagged.r_d, plain.r_d, rtol=1e-12, atol=1e-12)
