"""A battery-sag flight is flagged non-stationary with its K(t) trend, never averaged
silently (hexaid.ident.drift); a steady flight is not."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from hexaid.ident import identify
from hexaid.io import Vehicle, read_flight
from hexaid.sim.core import SimConfig, simulate
from hexaid.sim.folder import write_flight_folder
from hexaid.sim.profiles import paper, with_factors
from hexaid.sim.scenarios import Scenario, hover_reference, ident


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


def test_torque_scale_weighs_the_hover_estimate_by_the_axis_excitation():
    """Closed form: a hover estimate rising as 1 / (1 - 0.1 t / T) (10 % sag) and an axis
    excited only in the second half: the scale is the mean of 1 - 0.1 t / T over that half
    (0.925), relative to the start; a steady estimate gives none."""
    import numpy as np

    from hexaid.ident.drift import torque_scale

    n, T = 10_000, 100.0
    t = np.linspace(0.0, T, n, endpoint=False)
    sag = 1.0 - 0.1 * t / T
    y = np.where(t >= 50.0, 0.05 * np.sin(2 * np.pi * 1.3 * t), 0.0)
    ts = torque_scale(0.45 / sag, [(0, n)], y, ref_fraction=0.001)
    assert ts["scale"] == pytest.approx(float(np.mean(sag[t >= 50.0])), abs=5e-4)
    assert ts["min"] == pytest.approx(sag[-1], rel=1e-3)
    assert torque_scale(np.full(n, 0.45), [(0, n)], y) is None


def test_torque_scale_is_relative_to_the_start_of_the_flight_not_of_the_first_segment():
    """Closed form: the same sag, but the chosen samples start at 40 s (as when the first
    segments after take-off are left out): relative to the in-air start the scale is the mean
    of 1 - 0.1 t / T over the chosen samples (0.93), whatever the selection keeps; taken
    from the first chosen samples it would be 0.96 / 0.93 of that, 3 % high."""
    import numpy as np

    from hexaid.ident.drift import torque_scale

    n, T = 10_000, 100.0
    t = np.linspace(0.0, T, n, endpoint=False)
    sag = 1.0 - 0.1 * t / T
    y = 0.05 * np.sin(2 * np.pi * 1.3 * t)
    late = [(4000, n)]
    true = float(np.average(sag[4000:], weights=np.diff(y[4000:], prepend=y[4000]) ** 2))
    ts = torque_scale(0.45 / sag, late, y, ref_fraction=0.001, reference_ranges=[(0, n)])
    assert ts["scale"] == pytest.approx(true, abs=5e-4)
    first = torque_scale(0.45 / sag, late, y, ref_fraction=0.001)
    assert first["scale"] == pytest.approx(true / 0.96, abs=5e-4)


def test_battery_sag_scales_the_eq14_torque_for_the_attitude_delays(tmp_path):
    """Per-motor dynamics and a 10 % battery sag, paper loops (eq. 14 torques through the
    mixer, eq. 15's thrust PID hiding the sag from the thrust): the hover estimate's rise
    scales eq. 14's torque, and roll/pitch T_d come within 3 / 6 ms of the injected delay
    (measured -0.1 / +5.4 ms; with eq. 14's torque as in the file, +6.1 / +14.9 ms), their
    intervals holding it.  Pitch's torque per unit demand is 0.989 of the file's on this seed
    (the motors' 3 % spread, which the response cannot settle: about +3 ms of the +5.4; the
    interval holds it, and the channel's why says so)."""
    seed = 3
    base = dataclasses.replace(paper(), T_d_attitude_s=0.0937, T_d_thrust_s=0.0581)
    scen = ident(seed=seed, duration_s=30.0, vehicle=with_factors("motors", "battery_sag", base=base))
    folder = write_flight_folder(scen, simulate(scen.config), "ulog", tmp_path / "f", seed)
    truth = json.loads((folder / "truth.json").read_text())
    idn = identify(read_flight(folder / "flight.ulg"), Vehicle.load(folder / "vehicle.toml"))
    for ax, tol in (("roll", 0.003), ("pitch", 0.006)):
        ts = idn.attitude_model.details[ax]["torque_scale"]
        # the true thrust per unit command relative to the start falls from 1 to 0.9
        assert 0.9 < ts["scale"] < 0.98 and ts["min"] == pytest.approx(0.9, abs=0.01)
        assert "torque scaled" in idn.attitude_model.sources[ax]
        c = idn.channels[ax]
        assert c.T_d_s == pytest.approx(truth["delays_s"][ax], abs=tol), ax
        assert c.ci95["T_d"][0] <= truth["delays_s"][ax] <= c.ci95["T_d"][1], ax
    assert "torque per unit demand" in idn.channels["pitch"].why
    assert sum(getattr(w, "code", "") == "torque-scaled" for w in idn.warnings) == 2
