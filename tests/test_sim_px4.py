"""The simulator's ``px4`` profile: PX4's cascade against an independent closed form, its
parameters read back by the reference libraries (pyulog, pymavlink), exact transport
delays that are not multiples of the physics step."""

from __future__ import annotations

import dataclasses
import json
import struct

import numpy as np
import pytest
from oracle import QUIET, step_excitation
from scipy import signal

from hexaid.cli import main
from hexaid.sim.core import SensorNoise, SimConfig, simulate
from hexaid.sim.profiles import px4
from hexaid.sim.scenarios import ident


def _cascade_tf(c, axis: int):
    """PX4's roll/pitch loop written out by hand from its structure (not hexaid.sim.linear):
    ω̇ = B τ, τ = K P (ω_sp - L_g ω) + K I/s (ω_sp - L_g ω) - K D s L_d ω + FF ω_sp,
    ω_sp = P_att (φ_d - φ), closed with python-control's own algebra."""
    import control

    s = control.tf("s")
    rate = (c.roll_rate, c.pitch_rate)[axis]
    p_att = (c.roll_p, c.pitch_p)[axis]
    B = c.effectiveness_radps2[axis]
    wg, wd = 2 * np.pi * c.gyro_cutoff_hz, 2 * np.pi * c.dgyro_cutoff_hz
    Lg = wg ** 2 / (s ** 2 + np.sqrt(2) * wg * s + wg ** 2)
    Ld = wd ** 2 / (s ** 2 + np.sqrt(2) * wd * s + wd ** 2)
    C = rate.K * (rate.P + rate.I / s)
    # ω = B/s [ (C + FF) ω_sp - (C L_g + K D s L_d) ω ]
    plant = B / s
    inner = (C + rate.FF) * plant / (1 + plant * (C * Lg + rate.K * rate.D * s * Ld))
    return control.minreal(control.feedback(p_att * inner / s, 1), verbose=False)


@pytest.mark.parametrize("axis", [0, 1])
def test_px4_attitude_step_matches_cascade(axis):
    """With no delay, a small attitude step follows the linear cascade to 1 % of the step."""
    import control

    veh = dataclasses.replace(px4(), T_d_attitude_s=0.0, T_d_thrust_s=0.0)
    amp, t_step = 0.03, 0.5
    cfg = SimConfig(duration_s=2.5, vehicle=veh, excitation=step_excitation(axis, amp, t_step),
                    noise=SensorNoise.none(), position_gains=QUIET, dob_enabled=False)
    res = simulate(cfg)
    sel = res.t_s >= t_step
    expected = amp * control.step_response(_cascade_tf(veh.px4, axis), res.t_s[sel] - t_step).y[0, 0]
    err = np.abs(res.euler_rad[sel, axis] - expected).max()
    assert err <= 0.01 * amp, f"max error {err / amp:.3%} of the step"
    # the logged rate setpoint is the attitude P on the angle error, at the instant it is
    # logged (the loop still holds the previous setpoint sample then)
    p_att = (veh.px4.roll_p, veh.px4.pitch_p)[axis]
    e = res.r_d[:-1, axis] - res.euler_rad[1:, axis]
    np.testing.assert_allclose(res.rate_sp[1:, axis], p_att * e, atol=0.002 * p_att * amp)


def test_px4_delay_is_exact_off_the_physics_grid():
    """A delay of 43.7 ms (not a multiple of the 1 ms physics step) shifts the response by
    exactly 43.7 ms: the delayed flight equals the undelayed one interpolated."""
    base = dict(duration_s=1.5, noise=SensorNoise.none(), position_gains=QUIET, dob_enabled=False,
                excitation=lambda t: (0.03 if t >= 0.3 else 0.0, 0.0, 2.0 if t >= 0.5 else 0.0))
    v0 = dataclasses.replace(px4(), T_d_attitude_s=0.0, T_d_thrust_s=0.0)
    v1 = px4()
    assert (v1.T_d_attitude_s * 1000) % 1 > 0.1 and (v1.T_d_thrust_s * 1000) % 1 > 0.05
    a = simulate(SimConfig(vehicle=v0, physics_rate_hz=4000.0, **base))  # fine reference
    b = simulate(SimConfig(vehicle=v1, **base))
    t = b.t_s
    for true_out, ref_out, T_d in ((b.euler_rad[:, 0], a.euler_rad[:, 0], v1.T_d_attitude_s),
                                   (b.thrust_n, a.thrust_n, v1.T_d_thrust_s)):
        shifts = np.arange(T_d - 0.002, T_d + 0.002, 1e-5)
        err = [np.abs(true_out - np.interp(t - d, a.t_s, ref_out)).max() for d in shifts]
        best = shifts[int(np.argmin(err))]
        assert best == pytest.approx(T_d, abs=5e-5)

def test_px4_thrust_is_open_loop_rotor_lag():
    veh = dataclasses.replace(px4(), T_d_attitude_s=0.0, T_d_thrust_s=0.0)
    amp, t_step = 2.0, 0.3

    def exc(t):
        return (0.0, 0.0, amp if t >= t_step else 0.0)

    res = simulate(SimConfig(duration_s=1.0, vehicle=veh, excitation=exc, noise=SensorNoise.none(),
                             position_gains=QUIET, dob_enabled=False))
    sel = res.t_s >= t_step
    lag = signal.lti([1.0], [veh.T_th_s ** 2, 2 * veh.zeta * veh.T_th_s, 1.0])
    _, y = signal.step(lag, T=res.t_s[sel] - t_step)
    hover = veh.mass_kg * 9.80665
    np.testing.assert_allclose(res.thrust_n[sel] - hover, amp * y, atol=1e-4 * amp)


@pytest.fixture(scope="module")
def px4_folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("px4")
    for fmt in ("ulog", "tlog"):
        assert main(["simulate", "ident", "--profile", "px4", "--format", fmt, "--duration", "5",
                     "--seed", "4", "--out", str(root / fmt)]) == 0
    return root


def test_px4_parameters_in_the_ulog(px4_folders):
    """pyulog reads PX4's parameters from the ULog's parameter section, and the topics."""
    from pyulog import ULog

    c = px4().px4
    ulog = ULog(str(px4_folders / "ulog" / "flight.ulg"))
    p = ulog.initial_parameters
    truth = json.loads((px4_folders / "ulog" / "truth.json").read_text())
    assert p["MC_ROLL_P"] == pytest.approx(c.roll_p, rel=1e-6)
    assert p["MC_PITCHRATE_D"] == pytest.approx(c.pitch_rate.D, rel=1e-6)
    assert p["MC_ROLLRATE_K"] == pytest.approx(1.0) and p["MC_ROLLRATE_FF"] == 0.0
    assert p["IMU_GYRO_CUTOFF"] == pytest.approx(c.gyro_cutoff_hz)
    assert p["IMU_DGYRO_CUTOFF"] == pytest.approx(c.dgyro_cutoff_hz)
    assert p["IMU_GYRO_RATEMAX"] == 1000 and isinstance(p["IMU_GYRO_RATEMAX"], int)
    assert p["MPC_THR_HOVER"] == pytest.approx(truth["vehicle"]["hover_thrust"], rel=1e-6)
    names = {d.name for d in ulog.data_list}
    assert {"vehicle_rates_setpoint", "vehicle_angular_velocity", "hover_thrust_estimate"} <= names
    rs = ulog.get_dataset("vehicle_rates_setpoint").data
    assert np.abs(rs["roll"]).max() > 0.05
    np.testing.assert_array_equal(rs["thrust_body[2]"],
                                  ulog.get_dataset("vehicle_attitude_setpoint").data["thrust_body[2]"])
    # truth: injected delays (not multiples of the 1 ms step) and the control effectiveness
    assert truth["delays_s"] == {"roll": 0.0437, "pitch": 0.0437, "thrust": 0.0281}
    assert truth["vehicle"]["control_effectiveness_radps2"] == list(c.effectiveness_radps2)
    assert truth["vehicle"]["profile"] == "px4"


def test_px4_parameters_in_the_tlog(px4_folders):
    """pymavlink reads the PARAM_VALUE messages a ground station records, and the rate
    setpoints in ATTITUDE_TARGET."""
    from pymavlink import mavutil

    c = px4().px4
    mlog = mavutil.mavlink_connection(str(px4_folders / "tlog" / "flight.tlog"))
    params, rates = {}, []
    while (m := mlog.recv_match(type=["PARAM_VALUE", "ATTITUDE_TARGET"])) is not None:
        if m.get_type() == "PARAM_VALUE":
            v = m.param_value
            if m.param_type == 6:      # MAV_PARAM_TYPE_INT32, PX4 sends it byte-wise
                v = struct.unpack("<i", struct.pack("<f", v))[0]
            params[m.param_id] = v
        else:
            rates.append(m.body_roll_rate)
    assert params["MC_ROLLRATE_P"] == pytest.approx(c.roll_rate.P, rel=1e-6)
    assert params["MC_PITCH_P"] == pytest.approx(c.pitch_p, rel=1e-6)
    assert params["IMU_GYRO_RATEMAX"] == 1000
    assert np.abs(rates).max() > 0.05


def test_truth_lag_definition_against_closed_form():
    """The simulator's own lag (hexaid.sim.linear.lag_s) of a held 1 ms pulse through the
    rotor lag is the time of the impulse response's peak,
    ``atan(√(1-ζ²)/ζ) / (ω_n √(1-ζ²))``, plus the hold's half sample (0.5 ms); a shift of
    the response adds to it exactly."""
    from hexaid.sim.linear import channel_models, lag_s, response_zoh

    v = px4()
    u = np.zeros(2000)
    u[500] = 1.0
    y = response_zoh(channel_models(v)["thrust"], u, 1000.0)
    z, wn = v.zeta, 1.0 / v.T_th_s
    wd = wn * np.sqrt(1 - z * z)
    t_peak = np.arctan(np.sqrt(1 - z * z) / z) / wd + 0.0005
    assert lag_s(u, y) == pytest.approx(t_peak, abs=5e-5)
    assert lag_s(u, np.concatenate([np.zeros(37), y[:-37]])) == pytest.approx(t_peak + 0.037,
                                                                                abs=5e-5)


def test_px4_truth_from_the_simulators_own_model():
    from hexaid.sim.folder import truth_dict

    scen = ident(seed=3, duration_s=6.0, vehicle=px4())
    res = simulate(scen.config)
    tr = truth_dict(scen, res, "ulog", 3)
    for ch in ("roll", "pitch", "thrust"):
        c = tr["channels"][ch]
        assert c["T_d"] == tr["delays_s"][ch]
        assert c["T_p"] - c["T_n"] == pytest.approx(c["T_d"], abs=1e-12), ch
        assert 0.02 < c["T_n"] < 0.3
