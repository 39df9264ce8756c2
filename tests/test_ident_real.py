"""Identification on the real public logs (../shared/data/real): what each can support.

None of these logs comes with a vehicle file, so a generic one (mass only, no gains) is
used: the thrust gain K then scales with the assumed mass, but its ratio to the log's own
``m g / hover_thrust`` does not.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import real_file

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
    assert res.attitude_model.fitted == {"roll": True, "pitch": True}
    assert any("logged below 100 Hz" in w for w in res.warnings)
    for ch in ("roll", "pitch", "thrust"):
        c = res.channels[ch]
        assert c.rate_hz < 25
        assert c.timing_s > 0.02                     # ±h/2 of a 48 ms period is in the interval
        lo, hi = c.ci95["T_d_direct"]
        assert hi - lo > 0.04


def test_px4_events_cli(generic_vehicle, tmp_path, capsys):
    path = real_file("pyulog/sample_px4_events.ulg")
    rc = main(["ident", str(path), "--vehicle", str(generic_vehicle), "--json", "-",
               "--save-vehicle", str(tmp_path / "out.toml")])
    assert rc == 0
    j = json.loads(capsys.readouterr().out)
    assert j["thrust"]["K_hover"] == pytest.approx(1.5 * 9.80665 / j["thrust"]["hover_thrust"])
    v = Vehicle.load(tmp_path / "out.toml")
    assert set(v.delays_s) == {"roll", "pitch", "thrust"} and v.thrust_scale_n == j["thrust"]["K"]


def test_thrust_only_log_reports_what_it_can(generic_vehicle):
    """impulse-response/log1.ulg has setpoints and a 1 kHz IMU but no attitude estimate:
    the thrust channel is identified, roll and pitch are NaN with a warning."""
    path = real_file("impulse-response/log1.ulg")
    res = identify(read_flight(path), Vehicle.load(generic_vehicle))
    assert np.isnan(res.channels["roll"].T_d) and np.isnan(res.channels["pitch"].T_d_direct)
    assert np.isfinite(res.thrust.K) and np.isfinite(res.channels["thrust"].T_d)
    assert any("no attitude" in w for w in res.warnings)


@pytest.mark.parametrize("rel, why", [
    ("pyulog/sample.ulg", "no in-air interval"),                 # disarmed on the ground
    ("robologs-px4-actions/test.ulg", "no in-air interval"),     # armed, not airborne
    ("mavlink-logs/2021-12-08-14-59-44.tlog", "no 'thrust_sp'"),  # telemetry: no setpoints
    ("dronekit-python/flight.tlog", "no 'thrust_sp'"),
    ("methodic-configurator/backend_log_80k.bin", "only 5 samples"),
    ("rosbag2/talker.mcap", "no 'thrust_sp'"),
])
def test_logs_that_cannot_support_identification_are_refused(rel, why, generic_vehicle, capsys):
    path = real_file(rel)
    assert main(["ident", str(path), "--vehicle", str(generic_vehicle)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert why in err[0] and path.name in err[0]


def test_missing_vehicle_is_refused(capsys):
    path = real_file("pyulog/sample_px4_events.ulg")
    assert main(["ident", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "mass" in err[0]
