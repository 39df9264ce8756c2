"""The rotor lag located by the attitude data when the thrust fit does not determine it
(hexaid.ident.rotor_joint): recovered on a flight whose torques come through first-order
motors, rejected on the simulator's lumped plant (no lag in its torque path)."""

from __future__ import annotations

import dataclasses
import json

import pytest

import hexaid.ident.identification as identification
from hexaid.ident import identify
from hexaid.io import Vehicle, read_flight
from hexaid.sim.core import simulate
from hexaid.sim.folder import write_flight_folder
from hexaid.sim.profiles import paper, px4, with_factors
from hexaid.sim.scenarios import ident


def _identified_without_thrust_lag(vehicle, tmp_path, seed, monkeypatch):
    """A 12 s ``ident`` flight identified as if its thrust fit did not determine the rotor
    lag (as on the realism table's "all" flight, whose thrust fit explains 44 %)."""
    scen = ident(seed=seed, duration_s=12.0, vehicle=vehicle)
    folder = write_flight_folder(scen, simulate(scen.config), "ulog", tmp_path / "f", seed)
    truth = json.loads((folder / "truth.json").read_text())
    monkeypatch.setattr(identification, "_attitude_rotor_lag", lambda thrust, rate: None)
    idn = identify(read_flight(folder / "flight.ulg"), Vehicle.load(folder / "vehicle.toml"))
    return idn, truth


@pytest.mark.parametrize("profile", ["paper", "px4"])
def test_joint_fit_recovers_the_motors_lag_and_the_delay(tmp_path, monkeypatch, profile):
    """First-order motors of T_m = 40 ms (no motor-to-motor spread, so that the torque per
    unit demand is the vehicle file's): the lag from the attitude response is within its
    interval of 40 ms and within 3 ms of it, and T_d within 3 ms of the injected delay
    (without the lag 10-20 ms off).  ``paper``: eq. 14 with the vehicle file's gains;
    ``px4``: the cascade read from the log, its effectiveness fitted with the lag."""
    base = (dataclasses.replace(paper(), T_d_attitude_s=0.0937) if profile == "paper"
            else px4())
    v = with_factors("motors", base=base)
    v = dataclasses.replace(v, realism=dataclasses.replace(v.realism, motor_spread=0.0))
    idn, truth = _identified_without_thrust_lag(v, tmp_path, 3, monkeypatch)
    T_m = v.realism.motor_T_s
    for ax in ("roll", "pitch"):
        choice = idn.attitude_model.details[ax]["rotor_lag_choice"]
        joint = choice["joint"]
        assert choice["used"] and choice["source"] == "attitude response", joint["why"]
        assert "rotor lag" in idn.attitude_model.sources[ax]
        lo, hi = joint["T_m_ci95"]
        assert lo <= T_m <= hi and joint["T_m"] == pytest.approx(T_m, abs=0.003), ax
        c = idn.channels[ax]
        true = truth["delays_s"][ax]
        assert c.T_d_s == pytest.approx(true, abs=0.003), ax
        assert c.T_d_direct_s == pytest.approx(true, abs=0.003), ax
        assert c.ci95["T_d"][0] <= true <= c.ci95["T_d"][1], ax
        # the lag's uncertainty is on T_n, so in the interval of T_d
        assert c.T_n_sigma_s > 0
        assert abs(choice["T_d"]["without"] - true) > 0.01


def test_joint_fit_is_rejected_on_the_lumped_plant(tmp_path, monkeypatch):
    """In class (the paper profile: no lag in the torque path) the profile's best lag is 0:
    rejected, and the delays are those of eq. 14 as filed (within 2 ms of the truth)."""
    idn, truth = _identified_without_thrust_lag(paper(), tmp_path, 21, monkeypatch)
    for ax in ("roll", "pitch"):
        choice = idn.attitude_model.details[ax]["rotor_lag_choice"]
        assert choice["source"] == "attitude response"
        assert not choice["used"] and not choice["joint"]["accepted"], choice["joint"]["why"]
        assert choice["joint"]["grid_fit_percent"][0] == max(choice["joint"]["grid_fit_percent"])
        assert "rotor lag" not in idn.attitude_model.sources[ax]
        c = idn.channels[ax]
        assert c.T_d_s == choice["T_d"]["without"]
        assert c.T_d_s == pytest.approx(truth["delays_s"][ax], abs=0.002), ax
        # the rejected lag's model error (hexaid.ident.model_error.rotor_lag_term): the joint
        # fit's delay is the filed model's here, so the intervals grow by under 2 ms
        term = c.components["rotor_lag"]
        assert term["shift_s"] == pytest.approx(choice["joint"]["T_d_direct"] - c.T_d_direct_s)
        assert abs(term["shift_s"]) < 0.002
        assert c.ci95["T_d"][0] <= truth["delays_s"][ax] <= c.ci95["T_d"][1]


def test_a_rejected_lag_widens_the_delays_intervals_to_the_truth(tmp_path, monkeypatch):
    """The motors' 40 ms lag in the torque path, but the joint fit's lag not kept (its rule
    made unreachable here; on the per-motor tether flights of benchmarks/no_vehicle.py it
    gained 1.4 points, under 2): the delays of the model without a lag are 10-20 ms off, and
    their intervals, extended by the joint fit's shift on its side, hold the injected delay."""
    import hexaid.ident.rotor_joint as rotor_joint

    monkeypatch.setattr(rotor_joint, "MIN_GAIN_PERCENT", 1e3)
    v = with_factors("motors", base=dataclasses.replace(paper(), T_d_attitude_s=0.0937))
    v = dataclasses.replace(v, realism=dataclasses.replace(v.realism, motor_spread=0.0))
    idn, truth = _identified_without_thrust_lag(v, tmp_path, 3, monkeypatch)
    for ax in ("roll", "pitch"):
        choice = idn.attitude_model.details[ax]["rotor_lag_choice"]
        assert not choice["used"] and choice["source"] == "attitude response"
        c, true = idn.channels[ax], truth["delays_s"][ax]
        assert abs(c.T_d_direct_s - true) > 0.008, ax           # the model without the lag
        shift = c.components["rotor_lag"]["shift_s"]
        assert shift == pytest.approx(true - c.T_d_direct_s, abs=0.003), ax
        for k in ("T_d", "T_d_direct"):
            lo, hi = c.ci95[k]
            assert lo <= true <= hi, (ax, k, lo, hi)
            assert c.components[k]["rotor_lag_s"] == ([0.0, shift] if shift > 0 else [-shift, 0.0])


def test_the_attitude_responses_own_lag_is_weighed_against_the_thrust_models(tmp_path):
    """First-order motors (no spread, so that the torque per unit demand is the file's),
    eq. 14 with the file's gains, the thrust fit good enough to give its rotor lag (a
    second-order model of first-order motors): the response holds a lag, so the joint fit
    is tried beside it, and the lag that fits the response better is the torque path's.
    The choice records both fits, and T_d is within 3 ms of the injected delay."""
    v = with_factors("motors", base=dataclasses.replace(paper(), T_d_attitude_s=0.0937))
    v = dataclasses.replace(v, realism=dataclasses.replace(v.realism, motor_spread=0.0))
    scen = ident(seed=3, duration_s=8.0, vehicle=v)
    folder = write_flight_folder(scen, simulate(scen.config), "ulog", tmp_path / "f", 3)
    truth = json.loads((folder / "truth.json").read_text())
    idn = identify(read_flight(folder / "flight.ulg"), Vehicle.load(folder / "vehicle.toml"))
    for ax in ("roll", "pitch"):
        choice = idn.attitude_model.details[ax]["rotor_lag_choice"]
        assert choice["used"], choice
        if choice["source"] == "attitude response":      # it beat the thrust model's lag
            assert choice["joint"]["accepted"]
            assert choice["joint"]["fit_percent"] > choice["thrust_model"]["fit_percent"]
            assert "fits the response better" in idn.attitude_model.sources[ax]
        else:                                           # the thrust model's lag fits better
            assert choice["source"] == "thrust model"
            tried = choice["attitude_response"]
            assert not tried["accepted"] or tried["fit_percent"] <= choice["fit_percent"]["with"]
        c = idn.channels[ax]
        assert c.T_d_s == pytest.approx(truth["delays_s"][ax], abs=0.003), ax
        assert c.ci95["T_d"][0] <= truth["delays_s"][ax] <= c.ci95["T_d"][1], ax
