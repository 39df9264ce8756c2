"""The autopilot's cascade read from log parameters, its closed forms, the reliability
rules and the one rule for the delay that feeds the tau bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexaid.analysis.delay import delay_for_tau
from hexaid.core.cascade import cascade_coeffs, rate_loop_coeffs
from hexaid.ident.autopilot import RateLoop, read_autopilot
from hexaid.ident.delays import ChannelDelays
from hexaid.ident.reliability import judge_channel
from hexaid.io.vehicle import Vehicle

PX4 = {"MC_ROLL_P": 6.5, "MC_PITCH_P": 6.0, "MC_ROLLRATE_P": 0.15, "MC_ROLLRATE_I": 0.2,
       "MC_ROLLRATE_D": 0.003, "MC_ROLLRATE_K": 1.05, "MC_ROLLRATE_FF": 0.0,
       "MC_PITCHRATE_P": 0.15, "MC_PITCHRATE_I": 0.2, "MC_PITCHRATE_D": 0.003,
       "IMU_GYRO_CUTOFF": 40.0, "IMU_DGYRO_CUTOFF": 30.0, "MPC_THR_HOVER": 0.5}
ARDU = {"ATC_ANG_RLL_P": 4.5, "ATC_ANG_PIT_P": 4.5, "ATC_RAT_RLL_P": 0.121,
        "ATC_RAT_RLL_I": 0.121, "ATC_RAT_RLL_D": 0.0036, "ATC_RAT_RLL_FF": 0.0,
        "ATC_RAT_RLL_FLTD": 21.0, "ATC_RAT_RLL_FLTE": 0.0, "ATC_RAT_RLL_FLTT": 21.0,
        "ATC_RAT_PIT_P": 0.121, "ATC_RAT_PIT_I": 0.121, "ATC_RAT_PIT_D": 0.0036,
        "INS_GYRO_FILTER": 42.0, "ATC_INPUT_TC": 0.15}


def _freq(num, den, w):
    s = 1j * np.asarray(w)
    return np.polyval(num, s) / np.polyval(den, s)


def test_px4_parameters_are_read_with_their_defaults():
    loops = read_autopilot(PX4)
    r, p = loops["roll"], loops["pitch"]
    assert (r.autopilot, r.angle_p, r.P, r.I, r.D, r.K) == ("px4", 6.5, 0.15, 0.2, 0.003, 1.05)
    assert r.gyro_cutoff_hz == 40.0 and r.d_cutoff_hz == 30.0 and r.d_cutoff_on_gyro
    assert p.angle_p == 6.0 and p.K == 1.0 and any("MC_PITCHRATE_K" in n for n in p.notes)
    old = read_autopilot({**{k: v for k, v in PX4.items() if k != "IMU_DGYRO_CUTOFF"},
                          "MC_DTERM_CUTOFF": 20.0})["roll"]
    assert old.d_cutoff_hz == 20.0 and not old.d_cutoff_on_gyro
    assert read_autopilot({"MC_ROLL_P": 0.6, "MC_PITCH_P": 0.6}) == {}   # no rate gains


def test_ardupilot_parameters_are_read():
    r = read_autopilot(ARDU)["roll"]
    assert (r.autopilot, r.angle_p, r.P, r.D, r.d_cutoff_hz, r.target_cutoff_hz) == \
        ("ardupilot", 4.5, 0.121, 0.0036, 21.0, 21.0)
    assert r.gyro_cutoff_hz == 42.0 and r.rate_ff == 1.0 and r.d_order == 1
    assert "ATC_INPUT_TC" in r.params


def test_cascade_closed_form_of_a_p_only_loop():
    # no filters, P only: T_r = bKP/(s + bKP), phi/phi_d = Pa bKP / (s^2 + bKP s + Pa bKP)
    loop = RateLoop("px4", "roll", angle_p=5.0, P=0.2, I=0.0, D=0.0, K=1.5)
    b = 80.0
    g = b * 1.5 * 0.2
    w = np.array([0.3, 3.0, 30.0, 300.0])
    num, den = rate_loop_coeffs(loop, b)
    assert np.allclose(_freq(num, den, w), g / (1j * w + g), rtol=1e-12)
    num, den = cascade_coeffs(loop, b)
    want = 5.0 * g / ((1j * w) ** 2 + g * 1j * w + 5.0 * g)
    assert np.allclose(_freq(num, den, w), want, rtol=1e-12)


@pytest.mark.parametrize("params", [PX4, ARDU])
def test_cascade_has_unit_dc_gain_and_no_pole_at_zero(params):
    loop = read_autopilot(params)["roll"]
    for f in (rate_loop_coeffs, cascade_coeffs):
        num, den = f(loop, 120.0)
        assert abs(den[-1]) > 0                            # the integrator's s cancelled
        assert num[-1] / den[-1] == pytest.approx(1.0, rel=1e-9)
        assert np.all(np.roots(den).real < 0)              # stable for this effectiveness


def test_px4_cascade_against_its_loop_equations():
    """The closed loop from the block equations evaluated at single frequencies."""
    loop = read_autopilot(PX4)["roll"]
    b, w = 110.0, np.array([1.0, 10.0, 60.0])
    s = 1j * w
    lp = lambda fc: (2 * math.pi * fc) ** 2 / (s ** 2 + math.sqrt(2) * 2 * math.pi * fc * s  # noqa: E731
                                              + (2 * math.pi * fc) ** 2)
    K, P, I, D = loop.K, loop.P, loop.I, loop.D
    A = K * (P + I / s)
    B = K * (P + I / s) * lp(40.0) + K * D * s * lp(30.0)
    Tr = b * A / (s + b * B)
    want = Tr * 6.5 / (s + 6.5 * Tr)
    num, den = cascade_coeffs(loop, b)
    assert np.allclose(_freq(num, den, w), want, rtol=1e-9)


def test_cascade_and_eq14_through_a_rotor_lag_against_their_loop_equations():
    """With a rotor lag L the torque reaches the body as ``ω = b L τ / s`` (cascade) or
    ``J s² φ = L τ`` (eq. 14): the closed loops from the block equations at single
    frequencies, and the loops without L are unchanged."""
    from hexaid.core.models import nominal_attitude_coeffs, rotor_lag_coeffs
    from hexaid.core.pid import PID

    loop = read_autopilot(PX4)["roll"]
    b, w = 110.0, np.array([1.0, 10.0, 60.0])
    s = 1j * w
    T, z = 0.03, 0.8
    L = 1.0 / (T * T * s ** 2 + 2 * z * T * s + 1)
    lp = lambda fc: (2 * math.pi * fc) ** 2 / (s ** 2 + math.sqrt(2) * 2 * math.pi * fc * s  # noqa: E731
                                              + (2 * math.pi * fc) ** 2)
    K, P, I, D = loop.K, loop.P, loop.I, loop.D
    A = K * (P + I / s)
    B = K * (P + I / s) * lp(40.0) + K * D * s * lp(30.0)
    Tr = b * L * A / (s + b * L * B)
    rotor = rotor_lag_coeffs(T, z)
    assert np.allclose(_freq(*rate_loop_coeffs(loop, b, rotor), w), Tr, rtol=1e-9)
    assert np.allclose(_freq(*cascade_coeffs(loop, b, rotor), w), Tr * 6.5 / (s + 6.5 * Tr),
                       rtol=1e-9)
    pid, J = PID(0.6, 0.2, 0.15), 0.03
    C = (pid.D * s ** 2 + pid.P * s + pid.I) / s
    got = _freq(*nominal_attitude_coeffs(pid, J, rotor), w)
    assert np.allclose(got, C * L / (J * s ** 2 + C * L), rtol=1e-9)
    assert np.allclose(_freq(*nominal_attitude_coeffs(pid, J), w), C / (J * s ** 2 + C), rtol=1e-9)


def _cd(ch, td, lo, hi, tdd=None, fit=90.0, rate=250.0, exc=0.05):
    tdd = td if tdd is None else tdd
    return ChannelDelays(ch, 0.05, 0.05 + td, td, tdd,
                         {"T_d": (lo, hi), "T_d_direct": (tdd - 0.003, tdd + 0.003),
                          "T_n": (0.0, 0.1), "T_p": (0.0, 0.2)}, fit, 0.0, rate,
                         0.95 * 0.5 / rate, exc, 10)


def test_reliability_rules():
    ok, why = judge_channel(_cd("roll", 0.030, 0.027, 0.033), 0.005)
    assert ok and "30.0 ms" in why
    ok, why = judge_channel(_cd("roll", -0.030, -0.040, -0.020, tdd=0.0), 0.005)
    assert not ok and "negative T_d" in why
    ok, why = judge_channel(_cd("roll", 0.4, 0.39, 0.41, tdd=0.4), 0.005)
    assert not ok and "plausible" in why
    ok, why = judge_channel(_cd("roll", 0.05, -0.02, 0.12, rate=10.0), 0.005)
    assert not ok and "poorly determined" in why and "10 Hz" in why
    ok, why = judge_channel(_cd("roll", 0.05, 0.045, 0.055, exc=0.001), 0.005)
    assert not ok and "excitation" in why


class _Ident:
    def __init__(self, channels):
        self.channels = channels


def _rel(c, ok):
    import dataclasses

    return dataclasses.replace(c, reliable=ok, why="x")


def test_delay_for_tau_rule():
    chans = {"roll": _rel(_cd("roll", 0.030, 0.025, 0.035), True),
             "pitch": _rel(_cd("pitch", 0.050, -0.010, 0.110), False),
             "thrust": _rel(_cd("thrust", 0.020, -0.004, 0.041), True)}
    d = delay_for_tau(None, _Ident(chans))
    # reliable ones only: roll is the largest; the interval (max lo, max hi) over them
    assert d.T_d_s == 0.030 and d.channel == "roll" and d.reliable
    assert d.ci95 == (0.025, 0.041)
    assert any("pitch" in n for n in d.notes)
    # none reliable: all of them, with a warning, never a refusal; lower bound clamped at 0
    chans = {k: _rel(v, False) for k, v in chans.items()}
    d = delay_for_tau(None, _Ident(chans))
    assert d.T_d_s == 0.050 and not d.reliable and d.warnings
    assert d.ci95 == (0.025, 0.110)
    neg = {"roll": _rel(_cd("roll", -0.030, -0.050, -0.010), False)}
    d = delay_for_tau(None, _Ident(neg))
    assert d.T_d_s == pytest.approx(1e-3) and d.ci95 == (0.0, 1e-3) and d.warnings
    assert any("clamped at 0" in n for n in d.notes)
    v = Vehicle(delays_s={"roll": 0.08, "thrust": 0.05})
    d = delay_for_tau(v, _Ident(chans))
    assert d.T_d_s == 0.08 and d.ci95 is None and "vehicle file" in d.source
    # the largest reliable delay is a rate loop's (the attitude loop unreliable): the delay
    # after the rate setpoint only, a lower bound; the bounds from it are not reliable
    import dataclasses

    rate = {"roll": dataclasses.replace(_rel(_cd("roll", 0.090, 0.080, 0.100), True), loop="rate"),
            "thrust": _rel(_cd("thrust", 0.020, 0.015, 0.025), True)}
    d = delay_for_tau(None, _Ident(rate))
    assert d.T_d_s == 0.090 and d.channel == "roll" and not d.reliable
    assert [w.code for w in d.warnings] == ["tau-delay-lower-bound"]
    rate["roll"] = dataclasses.replace(rate["roll"], loop="attitude")
    d = delay_for_tau(None, _Ident(rate))
    assert d.T_d_s == 0.090 and d.reliable and not d.warnings


@pytest.mark.parametrize("fmt", ["ulog", "tlog"])
def test_px4_profile_read_from_the_log(fmt, tmp_path):
    """The simulator's PX4 profile (PX4's cascade, parameters in the ULog parameter section
    or the tlog's PARAM_VALUE): with no vehicle file the controller is read from the log,
    the effectiveness fitted, T_d within 2 ms of the injected delays and K_mps2 within 1 %."""
    import json

    from hexaid.ident import identify
    from hexaid.io import read_flight
    from hexaid.sim.folder import simulate_folder

    d = simulate_folder("ident", fmt, tmp_path / "f", seed=5, duration_s=20.0, profile="px4")
    truth = json.loads((d / "truth.json").read_text())
    res = identify(read_flight(next(d.glob("flight.*"))), None)
    tv = truth["vehicle"]
    assert res.thrust.K_n is None
    assert res.thrust.K_mps2 == pytest.approx(tv["K"] / tv["mass_kg"], rel=0.01)
    assert res.thrust.T_th_s == pytest.approx(tv["T_th_s"], rel=0.05) and res.thrust.reliable
    # the open-loop path is in the model's class: the residual test does not fire (no PID fit)
    assert res.thrust.residual_setpoint_r2 < 0.1 and not res.thrust.pid_fitted
    assert res.thrust.structure == "p2du"
    for k, ax in enumerate(("roll", "pitch")):
        assert res.attitude_model.sources[ax].startswith("log parameters (PX4")
        b = res.attitude_model.details[ax]["effectiveness_radps2"]
        assert b == pytest.approx(tv["control_effectiveness_radps2"][k], rel=0.02)
    for ch in ("roll", "pitch", "thrust"):
        c = res.channels[ch]
        assert c.loop == "attitude" and c.reliable, c.why
        assert abs(c.T_d_s - truth["channels"][ch]["T_d"]) < 0.002
        lo, hi = c.ci95["T_d"]
        assert lo <= truth["channels"][ch]["T_d"] <= hi
    if fmt == "ulog":           # the rate loop too: its setpoint is after the injected delay
        for ax in ("roll", "pitch"):
            assert res.other_loops[ax].loop == "rate" and abs(res.other_loops[ax].T_d_s) < 0.002


def test_px4_cascade_through_the_motors_rotor_lag(tmp_path):
    """PX4's cascade flying through per-motor dynamics (first order, 40 ms): the cascade
    through the thrust model's rotor lag gives the control effectiveness within 3 % of
    the simulator's (without the lag the fit doubles it to absorb the lag) and the
    attitude loop's T_d within 2 ms of the injected delay (the rate loop's, whose setpoint
    comes after the delay, within 2 ms of 0)."""
    import json

    from hexaid.ident import identify
    from hexaid.io import read_flight
    from hexaid.sim.core import simulate
    from hexaid.sim.folder import write_flight_folder
    from hexaid.sim.profiles import with_factors
    from hexaid.sim.scenarios import ident

    scen = ident(seed=5, duration_s=20.0, vehicle=with_factors("motors"))
    d = write_flight_folder(scen, simulate(scen.config), "ulog", tmp_path / "f", 5)
    truth = json.loads((d / "truth.json").read_text())
    res = identify(read_flight(d / "flight.ulg"), None)
    # first-order motors fitted by the second-order rotor lag: out of its class, but the
    # residual is no response to the setpoint (no PID fit, the structure test does not fire)
    assert res.thrust.residual_setpoint_r2 < 0.1 and res.thrust.structure == "p2du"
    for k, ax in enumerate(("roll", "pitch")):
        det = res.attitude_model.details[ax]
        assert det["rotor_lag"] and "rotor lag" in res.attitude_model.sources[ax]
        assert det["effectiveness_radps2"] == pytest.approx(
            truth["vehicle"]["control_effectiveness_radps2"][k], rel=0.03)
        loops = {c.loop: c for c in (res.channels[ax], res.other_loops[ax])}
        assert abs(loops["attitude"].T_d_s - truth["delays_s"][ax]) < 0.002, ax
        assert abs(loops["rate"].T_d_s) < 0.002, ax
        # the channel is the attitude loop (its delay is the channel's), the rate loop is
        # consistent with it, and their difference is the delay before the rate setpoint
        choice = det["loop_choice"]
        assert res.channels[ax].loop == "attitude" and choice["chosen"] == "attitude"
        assert choice["consistent"] is True
        lo, hi = choice["upstream_delay_ci95"]
        assert lo <= truth["delays_s"][ax] - truth["rate_loop_delays_s"][ax] <= hi
        assert abs(choice["upstream_delay"] - truth["delays_s"][ax]) < 0.003


def test_report_needs_the_mass_and_takes_it_from_the_option(tmp_path, capsys):
    """The acceptance report compares newtons of the load cell with d̂ in m/s²: without a
    mass it is refused in one line (exit 2), --mass-kg supplies it."""
    import shutil
    from pathlib import Path

    from hexaid.cli import main

    src = Path(__file__).resolve().parents[1] / "data" / "samples" / "tether"
    d = tmp_path / "f"
    d.mkdir()
    for f in ("flight.ulg", "loadcell.csv"):
        shutil.copy(src / f, d / f)
    text = (src / "vehicle.toml").read_text()
    (d / "vehicle.toml").write_text("\n".join(x for x in text.splitlines()
                                              if not x.startswith("mass_kg")))
    assert main(["report", str(d), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "mass" in err[0] and "vehicle.toml" in err[0]
    assert main(["report", str(d), "--mass-kg", "2.1", "--out", str(tmp_path / "o")]) in (0, 1)
    assert (tmp_path / "o" / "report.json").exists()


def test_report_without_vehicle_models_runs_on_the_mass_option(tmp_path, capsys):
    """No PIDs, no thrust model, no mass in the vehicle file (only the tether's anchor, which
    a tension-only cell needs): ``--mass-kg`` is enough, the models come from the log, and the
    load cell's clock is found as with the full vehicle file (truth: 12.345 s); with no vehicle
    file at all the tension cell is refused in one line naming what it lacks."""
    import json
    import shutil
    from pathlib import Path

    from hexaid.cli import main

    src = Path(__file__).resolve().parents[1] / "data" / "samples" / "tether"
    truth = json.loads((src / "truth.json").read_text())
    d = tmp_path / "f"
    d.mkdir()
    for f in ("flight.ulg", "loadcell.csv"):
        shutil.copy(src / f, d / f)
    assert main(["report", str(d), "--mass-kg", "2.1", "--out", str(tmp_path / "o0")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "tether" in err[0]
    (d / "vehicle.toml").write_text("[tether]\nanchor_ned_m = [6.0, 0.0, 0.0]\n")
    code = main(["report", str(d), "--mass-kg", "2.1", "--out", str(tmp_path / "o")])
    rep = json.loads((tmp_path / "o" / "report.json").read_text())
    assert code == {"pass": 0}.get(rep["verdict"], 1)
    assert rep["clock_offset_s"] == pytest.approx(truth["loadcell"]["clock_offset_s"], abs=0.005)
