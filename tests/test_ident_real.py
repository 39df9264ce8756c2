"""Identification on the real public logs (../shared/data/real): what each can support.

None of these logs comes with a vehicle file.  With a generic one (mass only, no gains)
the thrust gain K scales with the assumed mass, but its ratio to the log's own
``m g / hover_thrust`` does not; with none, the thrust model is per unit mass.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import real_file
from json_keys import undocumented

from hexaid.cli import main
from hexaid.ident import identify
from hexaid.io import Vehicle, read_flight

GENERIC = 'name = "generic"\nmass_kg = 1.5\ninertia_kg_m2 = [0.03, 0.03, 0.05]\n'


@pytest.fixture
def generic_vehicle(tmp_path):
    p = tmp_path / "vehicle.toml"
    p.write_text(GENERIC)
    return p


def test_px4_events_thrust_gain_against_hover_estimate(generic_vehicle):
    """SITL take-off to 2 m and landing: about 5 s in the air at 21 Hz setpoints.  K agrees
    with m g / hover_thrust_estimate, the hover estimate is the log's (≈ 0.475-0.49), and
    the slow setpoints are flagged with honest (wide) delay intervals."""
    path = real_file("pyulog/sample_px4_events.ulg")
    res = identify(read_flight(path), Vehicle.load(generic_vehicle))
    th = res.thrust
    assert 0.47 < th.hover_thrust < 0.50 and th.hover_source == "hover_thrust_estimate"
    assert th.K == pytest.approx(th.K_hover_n, rel=0.05)
    assert th.structure == "p2du" and th.fit_percent > 50
    (t0, t1), = res.segments
    assert 19.0 < t0 and t1 < 26.0                   # only the in-air part, above 0.3 m
    # the log holds PX4's gains: the attitude model is the cascade, not fitted eq. 14 gains
    assert res.attitude_model.fitted == {"roll": False, "pitch": False}
    assert all(s.startswith("log parameters (PX4") for s in res.attitude_model.sources.values())
    assert any(getattr(w, "code", None) == "rate-too-low" and w.channel is None for w in res.warnings)
    # 21 Hz setpoints cannot resolve the 11 ms rotor lag: said, not trusted
    assert not th.reliable and "21 Hz" in th.why
    for ch in ("roll", "pitch", "thrust"):
        c = res.channels[ch]
        assert c.timing_s > 0.009                    # ±h/2 of a 20-48 ms period is in it
        lo, hi = c.ci95["T_d_direct"]
        assert hi - lo > 0.018
        assert not c.reliable and c.why              # every delay here is marked unreliable


def test_px4_events_cli(generic_vehicle, tmp_path, capsys):
    path = real_file("pyulog/sample_px4_events.ulg")
    rc = main(["ident", str(path), "--vehicle", str(generic_vehicle), "--json", "-",
               "--save-vehicle", str(tmp_path / "out.toml")])
    assert rc == 0
    j = json.loads(capsys.readouterr().out)
    assert undocumented(j) == []         # docs/json.md lists every key (PX4's cascade here)
    assert j["thrust"]["K_hover"] == pytest.approx(1.5 * 9.80665 / j["thrust"]["hover_thrust"])
    v = Vehicle.load(tmp_path / "out.toml")
    assert set(v.delays_s) == {"roll", "pitch", "thrust"}
    assert v.thrust_scale_n == pytest.approx(j["thrust"]["K"], rel=1e-12)  # JSON: 15 digits


def test_rate_commanded_log_without_attitude_uses_the_rate_loop():
    """impulse-response/log1.ulg has rate setpoints at 208 Hz and a 1 kHz IMU but no
    attitude estimate: roll and pitch come from the rate loop; its old PX4 logs no gyro
    or D-term filter, and the effectiveness runs to its bound, which is said."""
    path = real_file("impulse-response/log1.ulg")
    res = identify(read_flight(path), None)
    for ax in ("roll", "pitch"):
        c = res.channels[ax]
        assert c.loop == "rate" and 0.0 < c.T_d_s < 0.02
        assert not c.reliable and "bound of its search" in c.why
    assert res.thrust.K_n is None and np.isfinite(res.thrust.K_mps2)
    assert not res.thrust.reliable and "fits the measured thrust poorly" in res.thrust.why
    assert any(getattr(w, "code", None) == "no-attitude" for w in res.warnings)


@pytest.mark.parametrize("rel, why", [
    ("pyulog/sample.ulg", "no in-air interval"),                 # disarmed on the ground
    ("robologs-px4-actions/test.ulg", "no in-air interval"),     # armed, not airborne
    ("mavlink-logs/2021-12-08-14-59-44.tlog", "no 'thrust_sp'"),  # telemetry: no setpoints
    # a tlog's error says where its thrust setpoint would have come from
    ("dronekit-python/flight.tlog", "only in ATTITUDE_TARGET messages that use their thrust"),
    ("methodic-configurator/backend_log_80k.bin", "only 5 samples"),
    ("rosbag2/talker.mcap", "no 'thrust_sp'"),
])
def test_logs_that_cannot_support_identification_are_refused(rel, why, capsys):
    path = real_file(rel)
    assert main(["ident", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert why in err[0] and path.name in err[0]


def test_no_vehicle_gives_the_same_model_per_unit_mass(generic_vehicle):
    """No vehicle file, no mass: K_mps2 is the generic vehicle's K over its 1.5 kg, and
    the delays and the rotor lag are the same (to the optimiser's tolerance on this
    weakly determined 21 Hz fit)."""
    path = real_file("pyulog/sample_px4_events.ulg")
    fl = read_flight(path)
    a, b = identify(fl, None), identify(fl, Vehicle.load(generic_vehicle))
    assert a.thrust.K_n is None and a.mass_kg is None
    assert a.thrust.K_mps2 == pytest.approx(b.thrust.K / 1.5, rel=0.01)
    assert a.thrust.K_hover_mps2 == pytest.approx(b.thrust.K_hover_n / 1.5, rel=1e-9)
    # T_th is not determined by this 21 Hz thrust setpoint (both fits land at 4-11 ms, under
    # one sample period, in a flat cost): both must say so rather than agree by luck
    for x in (a, b):
        assert x.thrust.reliable is False and "logged at 21 Hz" in x.thrust.why
    # the attitude channels do not involve the mass; they use the thrust model's rotor lag
    # only when the log resolves it, which this 21 Hz setpoint does not
    for ch in ("roll", "pitch"):
        assert "rotor lag" not in a.attitude_model.sources.get(ch, "")
        assert a.channels[ch].T_d_s == b.channels[ch].T_d_s
    # the thrust delay rests on that undetermined rotor lag and a 21 Hz setpoint: never
    # reliable; its interval holds the setpoint's timing (±h/2) and the rotor lag's
    # uncertainty carried onto T_n, so it is wider than the timing alone (it was negative
    # while the 21 Hz samples were held: tests/test_ident_sampled.py)
    for x in (a, b):
        c = x.channels["thrust"]
        lo, hi = c.ci95["T_d"]
        assert c.reliable is False and "T_d is poorly determined" in c.why
        assert lo < c.T_d_s < hi and hi - lo > 2 * c.timing_s + 0.01
