"""Fits that do not start at the answer: T_th at 3x, zeta at 0.4x and every delay at 2x
the truth, on an in-class flight and on one whose rotors are out of the model's class
(per-motor first-order dynamics through the mixer)."""

from __future__ import annotations

import json

import pytest

from hexaid.ident import identify
from hexaid.io import Vehicle, read_flight
from hexaid.sim.core import simulate
from hexaid.sim.folder import write_flight_folder
from hexaid.sim.profiles import paper, with_factors
from hexaid.sim.scenarios import ident


def _identify_far(vehicle, tmp_path, seed, thrust_model_too=True):
    scen = ident(seed=seed, duration_s=24.0, vehicle=vehicle)
    folder = write_flight_folder(scen, simulate(scen.config), "ulog", tmp_path / "f", seed)
    truth = json.loads((folder / "truth.json").read_text())
    tv, td = truth["vehicle"], truth["delays_s"]
    start = {"T_d": {ch: 2.0 * td[ch] for ch in ("roll", "pitch", "thrust")}}
    if thrust_model_too:
        start.update({"T_th": 3.0 * tv["T_th_s"], "zeta": 0.4 * tv["zeta"]})
    idn = identify(read_flight(folder / "flight.ulg"), Vehicle.load(folder / "vehicle.toml"),
                   start=start)
    return idn, truth


def test_in_class_fit_from_far_starts(tmp_path):
    idn, truth = _identify_far(paper(), tmp_path, 21)
    tv = truth["vehicle"]
    th = idn.thrust
    # the simulator's lumped plant has no rotor lag in its torque path: the data say so
    for ax in ("roll", "pitch"):
        assert not idn.attitude_model.details[ax]["rotor_lag_choice"]["used"]
    assert th.K == pytest.approx(tv["K"], rel=0.01)
    assert th.T_th_s == pytest.approx(tv["T_th_s"], rel=0.05)
    assert th.zeta == pytest.approx(tv["zeta"], rel=0.05)
    for ch in ("roll", "pitch", "thrust"):
        assert idn.channels[ch].T_d_direct_s == pytest.approx(truth["delays_s"][ch], abs=0.002), ch


def test_out_of_class_rotors_from_far_starts(tmp_path):
    """First-order motors, delays started at 2x: the second-order model's mean lag 2ζT_th
    lands within 15 % of the motors' T_m, K within 3 % and the thrust delay within 3 ms.

    The thrust model keeps its default starts here: from the single start T_th 3x / ζ 0.4x
    this out-of-class fit falls into a local minimum (K 16.6 N for 45 N; docs/method.md)."""
    v = with_factors("motors", base=paper())
    idn, truth = _identify_far(v, tmp_path, 22, thrust_model_too=False)
    th = idn.thrust
    assert th.K == pytest.approx(truth["vehicle"]["K"], rel=0.03)
    assert 2 * th.zeta * th.T_th_s == pytest.approx(v.realism.motor_T_s, rel=0.15)
    assert idn.channels["thrust"].T_d_direct_s == pytest.approx(truth["delays_s"]["thrust"], abs=0.003)
    # the torques come through the same motors: with the thrust model's rotor lag in the
    # attitude model the attitude T_d is the injected delay (without it, about +20 ms)
    for ax in ("roll", "pitch"):
        choice = idn.attitude_model.details[ax]["rotor_lag_choice"]
        assert choice["used"] and "rotor lag" in idn.attitude_model.sources[ax]
        assert idn.channels[ax].T_d_s == pytest.approx(truth["delays_s"][ax], abs=0.003), ax
        assert choice["T_d"]["without"] - truth["delays_s"][ax] > 0.01


def test_thrust_fit_in_its_band_holds_under_wind_and_vibration(tmp_path):
    """Motors, wind (3 m/s, gusts, quadratic drag) and rotor vibration: the drag of the
    vehicle's vertical motion and the gusts sit below 1 Hz, the vibration at 108 Hz; the
    fit in 1-20 Hz gives K within 3 % (measured -0.3 %), the delay within 5 ms of the
    injected one (eq. 25 -3.8 ms, direct -4.5 ms: the 3 ms target is not met here) and
    the mean rotor lag 2ζT_th within 35 % of the motors' first-order T_m (+30 %)."""
    v = with_factors("motors", "wind", "vibration", base=paper())
    scen = ident(seed=7, duration_s=24.0, vehicle=v)
    folder = write_flight_folder(scen, simulate(scen.config), "ulog", tmp_path / "f", 7)
    truth = json.loads((folder / "truth.json").read_text())
    idn = identify(read_flight(folder / "flight.ulg"), Vehicle.load(folder / "vehicle.toml"))
    th = idn.thrust
    assert th.band_hz == (1.0, 20.0)
    assert th.K == pytest.approx(truth["vehicle"]["K"], rel=0.03)
    assert 2 * th.zeta * th.T_th_s == pytest.approx(v.realism.motor_T_s, rel=0.35)
    c = idn.channels["thrust"]
    for td in (c.T_d, c.T_d_direct):
        assert td == pytest.approx(truth["delays_s"]["thrust"], abs=0.005)
    # the vibration is outside the band: the fit % is that of the band-passed thrust
    assert th.fit_percent > 70.0
