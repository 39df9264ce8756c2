"""A battery-sag flight is flagged non-stationary with its K(t) trend, never averaged
silently (hexaid.ident.drift); a steady flight is not."""

from __future__ import annotations

import json
import math

import pytest

from hexaid.ident import identify
from hexaid.io import Vehicle, read_flight
from hexaid.sim.core import SimConfig, simulate
from hexaid.sim.folder import write_flight_folder
from hexaid.sim.profiles import paper, with_factors
from hexaid.sim.scenarios import Scenario, hover_reference


def _thrust_multisine(t: float):
    """Thrust excitation throughout (2 N, 0.3-3 Hz), gentle roll/pitch ones for the
    attitude channels."""
    f = (0.3, 0.7, 1.3, 2.1, 3.0)
    u = sum(math.sin(2 * math.pi * fk * t + k) for k, fk in enumerate(f)) / math.sqrt(len(f))
    a = 0.03 * math.sin(2 * math.pi * 0.9 * t)
    return (a, -a, 2.0 * u)


@pytest.fixture(scope="module")
def sag_flight(tmp_path_factory):
    v = with_factors("battery_sag")
    cfg = SimConfig(duration_s=24.0, vehicle=v, reference=hover_reference(), seed=11,
                    excitation=_thrust_multisine, dob_enabled=False)
    scen = Scenario("sag", cfg, description="px4 hover, thrust multisine, 10 % battery sag")
    res = simulate(cfg)
    folder = write_flight_folder(scen, res, "ulog", tmp_path_factory.mktemp("sag") / "f", 11)
    # the PX4 attitude model is not part of this test: give the identification eq. 14
    # gains so that it runs; only the thrust model is checked
    veh = Vehicle.load(folder / "vehicle.toml").replace(roll=paper().roll, pitch=paper().pitch)
    return identify(read_flight(folder / "flight.ulg"), veh), json.loads(
        (folder / "truth.json").read_text())


def test_battery_sag_is_flagged_with_its_trend(sag_flight):
    idn, truth = sag_flight
    tr = idn.thrust.K_trend
    assert tr is not None and not tr["stationary"]
    tv = truth["vehicle"]
    true_change = 100 * (tv["K_end"] / tv["K"] - 1)            # -10 % over the flight
    assert true_change == pytest.approx(-10.0, abs=0.01)
    # the trend over the chosen data (a little shorter than the flight)
    assert tr["change_percent"] == pytest.approx(true_change * 0.9, abs=2.5)
    # the relative slope's interval holds the truth (the level of K is biased: the single
    # fit's offset absorbs part of the drift, which this trend reveals but cannot undo)
    lo, hi = (x / tr["K_start"] for x in tr["slope_ci95"])
    true_slope = (tv["K_end"] / tv["K"] - 1) / truth["duration_s"]
    assert lo < true_slope < hi < 0
    warn = [w for w in idn.warnings if getattr(w, "code", None) == "thrust-gain-drift"]
    assert len(warn) == 1 and warn[0].channel == "thrust"
    assert "K_trend" in idn.to_dict()["thrust"]
