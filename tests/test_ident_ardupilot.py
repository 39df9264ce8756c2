"""hexaid on simulated ArduCopter flights (the simulator's ``ardupilot`` profile, a
DataFlash ``.bin`` alone: no vehicle file, no mass): the cascade read from the PARM
parameters, T_d against the injected delays and K_mps2 against the truth and g / ThH on
a fast-logged flight; honest (unreliable, with the reason) estimates at ArduCopter's
default 10 Hz logging; and the cause of the negative delays real ArduCopter logs gave:
holding setpoints that are 10 Hz samples of a 400 Hz loop."""

from __future__ import annotations

import json
import shutil
import warnings

import numpy as np
import pytest

from hexaid.cli import main


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    """One 20 s ``ident`` flight of the ardupilot profile, logged fast (ATTITUDE_FAST,
    IMU_FAST: ATT/RATE/IMU at 400 Hz) and at ArduCopter's default rates (10/25 Hz); each
    .bin copied alone into its own folder (no vehicle.toml: no mass, no gains)."""
    from hexaid.sim.core import simulate
    from hexaid.sim.folder import write_flight_folder
    from hexaid.sim.profiles import PROFILE_RATES_HZ, ardupilot
    from hexaid.sim.scenarios import ident

    root = tmp_path_factory.mktemp("ardu_ident")
    fs_c, fs_p = PROFILE_RATES_HZ["ardupilot"]
    scen = ident(seed=7, duration_s=20.0, vehicle=ardupilot(), control_rate_hz=fs_c,
                 physics_rate_hz=fs_p)
    res = simulate(scen.config)
    out = {}
    for lr in ("fast", "default"):
        d = write_flight_folder(scen, res, "bin", root / f"sim_{lr}", 7, log_rates=lr)
        bare = root / lr
        bare.mkdir()
        shutil.copy(d / "flight.bin", bare / "flight.bin")
        out[lr] = (bare / "flight.bin", json.loads((d / "truth.json").read_text()))
    return out


def _identify(path):
    from hexaid.ident import identify
    from hexaid.io import read_flight

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return identify(read_flight(path), None)


@pytest.fixture(scope="module")
def fast_ident(flights):
    return _identify(flights["fast"][0])


@pytest.fixture(scope="module")
def default_ident(flights):
    return _identify(flights["default"][0])


def test_fast_logged_flight_delays_and_gain(flights, fast_ident):
    """ATTITUDE_FAST: T_d within 2 ms of the injected delays on roll, pitch and thrust
    (attitude loop, inside their 95 % intervals), K_mps2 within 1 % of the truth and of
    g / ThH, every estimate reliable; the model is ArduCopter's cascade from PARM with the
    effectiveness within 3 %."""
    _, truth = flights["fast"]
    res = fast_ident
    tv = truth["vehicle"]
    assert res.mass_kg is None and res.thrust.K_n is None
    K_true = tv["K"] / tv["mass_kg"]
    assert res.thrust.K_mps2 == pytest.approx(K_true, rel=0.01)
    assert res.thrust.K_hover_mps2 == pytest.approx(K_true, rel=0.01)
    assert res.thrust.reliable, res.thrust.why
    assert res.thrust.T_th_s == pytest.approx(tv["T_th_s"], rel=0.1)
    # the logged accelerometer is after INS_ACCEL_FILTER: in the model of the measured thrust
    assert res.thrust.accel_filter_hz == tv["ardupilot"]["INS_ACCEL_FILTER"] == 20.0
    for k, ax in enumerate(("roll", "pitch")):
        assert res.attitude_model.sources[ax].startswith("log parameters (ArduCopter")
        b = res.attitude_model.details[ax]["effectiveness_radps2"]
        assert b == pytest.approx(tv["control_effectiveness_radps2"][k], rel=0.03)
    for ch in ("roll", "pitch", "thrust"):
        c = res.channels[ch]
        T_d = truth["delays_s"][ch]
        assert c.loop == "attitude" and c.reliable, (ch, c.why)
        assert abs(c.T_d_s - T_d) < 0.002, (ch, c.T_d_s)
        lo, hi = c.ci95["T_d"]
        assert lo <= T_d <= hi, ch
    # the rate loop (RATE.RDes -> IMU gyro, after INS_GYRO_FILTER): its setpoint is computed
    # after the injected delay, so its delay is 0
    for ax in ("roll", "pitch"):
        other = res.other_loops[ax]
        assert other.loop == "rate"
        assert abs(other.T_d_s - truth["rate_loop_delays_s"][ax]) < 0.002, (ax, other.T_d_s)


def test_default_rate_flight_is_honest(flights, default_ident):
    """ArduCopter's default logging (ATT, RATE, CTUN 10 Hz, IMU 25 Hz): the delays and the
    rotor lag cannot be resolved and say so (unreliable, naming the 10 Hz rate); the
    intervals hold the truth; K_mps2 still within 3 %."""
    truth = flights["default"][1]
    res = default_ident
    assert not res.thrust.reliable and "10 Hz" in res.thrust.why
    K_true = truth["vehicle"]["K"] / truth["vehicle"]["mass_kg"]
    assert res.thrust.K_mps2 == pytest.approx(K_true, rel=0.03)
    for ch in ("roll", "pitch", "thrust"):
        c = res.channels[ch]
        assert not c.reliable and "10 Hz" in c.why, (ch, c.why)
        lo, hi = c.ci95["T_d"]
        assert lo <= truth["delays_s"][ch] <= hi, ch


def test_holding_10hz_samples_gives_the_negative_delays(flights, default_ident, monkeypatch):
    """The cause of the negative roll/pitch delays on real ArduCopter logs: ATT.DesRoll at
    10 Hz is a sample of the 400 Hz loop's target, and holding it lags the target the loop
    saw by half a log period (and the model driven by it leads the vehicle by that much).
    Held, roll and pitch T_d come out at least 20 ms below the injected delay (below 0
    here); interpolated at mid-interval (what hexaid does), within 15 ms of it."""
    import hexaid.ident.signals as signals

    path, truth = flights["default"]
    interp = default_ident
    monkeypatch.setattr(signals, "sampled_setpoint", lambda flight, channel: False)
    held = _identify(path)
    for ax in ("roll", "pitch"):
        T_d = truth["delays_s"][ax]
        assert held.channels[ax].T_d_s < T_d - 0.02, (ax, held.channels[ax].T_d_s)
        assert abs(interp.channels[ax].T_d_s - T_d) < 0.015, (ax, interp.channels[ax].T_d_s)


@pytest.mark.parametrize("rates, tau", [("fast", False), ("default", True)])
def test_chain_exits_0_on_the_bin(flights, rates, tau, tmp_path):
    """``hexaid replay`` (the DOB over the in-air time) and ``hexaid tau`` on the bare .bin
    (tau on one of the two only: it identifies the log again, as replay does)."""
    path, truth = flights[rates]
    out = tmp_path / "d.csv"
    assert main(["replay", str(path), "--out", str(out)]) == 0
    d = np.genfromtxt(out, delimiter=",", names=True)
    assert d["t"][0] < 0.1 and d["t"][-1] > truth["duration_s"] - 0.2
    assert np.all(np.isfinite(d["d_n"])) and np.abs(d["d_n"]).max() < 1.0   # no disturbance
    if not tau:
        return
    js = tmp_path / "tau.json"
    assert main(["tau", str(path), "--json", str(js)]) == 0
    tau = json.loads(js.read_text())
    assert tau["tau_min_small_gain"] > 0 and tau["tau_max"] > 0


def test_without_rate_feedforward(tmp_path):
    """ATC_RATE_FF_ENAB = 0: ArduCopter neither shapes the target nor feeds its rate forward
    (ATT.DesRoll is the demand itself); the model read from PARM has no feed-forward and
    roll/pitch T_d still come out within 2 ms of the injected delay (a short flight)."""
    import dataclasses

    from hexaid.sim.core import simulate
    from hexaid.sim.folder import write_flight_folder
    from hexaid.sim.profiles import PROFILE_RATES_HZ, ardupilot
    from hexaid.sim.scenarios import ident

    v = ardupilot()
    v = dataclasses.replace(v, ardupilot=dataclasses.replace(v.ardupilot, rate_ff=False))
    fs_c, fs_p = PROFILE_RATES_HZ["ardupilot"]
    scen = ident(seed=4, duration_s=12.0, vehicle=v, control_rate_hz=fs_c, physics_rate_hz=fs_p)
    d = write_flight_folder(scen, simulate(scen.config), "bin", tmp_path / "f", 4)
    truth = json.loads((d / "truth.json").read_text())
    assert truth["vehicle"]["ardupilot"]["ATC_RATE_FF_ENAB"] == 0
    bare = tmp_path / "bare.bin"
    shutil.copy(d / "flight.bin", bare)
    res = _identify(bare)
    for ax in ("roll", "pitch"):
        assert "(rate FF 0)" in res.attitude_model.details[ax]["structure"]
        c = res.channels[ax]
        assert abs(c.T_d_s - truth["delays_s"][ax]) < 0.002, (ax, c.T_d_s)


@pytest.mark.slow
def test_roll_delay_under_a_pitch_swing_with_the_body_frame_terms_out(tmp_path):
    """ArduCopter's angle P acts on the body-frame rotation error, its feed-forward is the
    target's angular velocity rotated into the body frame; the identification compares Euler
    angles.  Under a pilot's pitch swing (0.25 rad at 0.8 Hz on the excitation of a 30 s
    ``ident`` flight, seed 0: θ 0.22 rad rms) the yaw tracking error times the pitch
    (``δ - e ≈ sin θ δψ``) and the feed-forward's rotation (``≈ -θ̇ cos θ δψ``) are in the
    measured roll, not in the Euler model: roll's T_d came out 2.6 ms early with a fit of
    94.2 % (the flight without the swing: -0.6 ms, 96.8 %).  With both taken out
    (hexaid.ident.coupling.body_frame_response; docs/method.md, "Session 13") roll's T_d is
    within 2 ms of the injected delay and its fit above 96 %, as without the swing; its
    interval, widened by the shift the terms made, holds the delay."""
    from hexaid.ident import identify
    from hexaid.io import Vehicle, read_flight
    from hexaid.sim.core import simulate
    from hexaid.sim.folder import write_flight_folder
    from hexaid.sim.profiles import PROFILE_RATES_HZ, ardupilot
    from hexaid.sim.scenarios import ident, with_pitch_swing

    fs_c, fs_p = PROFILE_RATES_HZ["ardupilot"]
    scen = with_pitch_swing(ident(seed=0, duration_s=30.0, vehicle=ardupilot(), control_rate_hz=fs_c,
                                  physics_rate_hz=fs_p), 0.25, 0.8)
    d = write_flight_folder(scen, simulate(scen.config), "bin", tmp_path / "f", 0)
    truth = json.loads((d / "truth.json").read_text())
    res = identify(read_flight(d / "flight.bin"), Vehicle.load(d / "vehicle.toml"))
    roll = res.channels["roll"]
    assert roll.loop == "attitude"
    det = res.attitude_model.details["roll"]["body_frame"]
    assert det["fraction_of_response"] > 0.02          # the swing's terms are there
    want = truth["delays_s"]["roll"]
    assert abs(roll.T_d_s - want) < 0.002 and abs(roll.T_d_direct_s - want) < 0.002
    assert roll.fit_percent > 96.0
    # what is not modelled (the gyroscopic acceleration, second order) is as large as the shift
    # the terms made, on its side: the intervals' upper ends moved by it (model_error.body_frame_term)
    shift = det["T_d_shift_s"]
    assert 0.0005 < shift < 0.002
    assert roll.components["other_axes"]["shift_s"] == shift
    assert roll.components["T_d"]["other_axes_s"] == [0.0, shift]
    lo, hi = roll.ci95["T_d"]
    assert lo <= want <= hi
