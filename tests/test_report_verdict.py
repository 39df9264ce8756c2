"""The report's verdict (issue 17): pass, fail or inconclusive, and a clock alignment that does
not depend on the identified models.

End to end on simulated tether flights with known truth: with the folder's own vehicle file
(no thrust model, no delays: identified from a hover with pulls, which does not support
them) the report is inconclusive, says why first, and still finds the clock offset within
5 ms of the truth; calibrated by an identification flight of the same vehicle
(``hexaid ident --save-vehicle``) the same flight passes.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hexaid.cli import main
from hexaid.io import Vehicle, read_flight
from hexaid.io.loadcell import read_loadcell
from hexaid.report import build_report
from hexaid.report.criteria import Criterion, CriterionResult
from hexaid.report.verdict import decide, model_doubts
from hexaid.sim.folder import simulate_folder

SEEDS = (3, 4)


def _truth_offset_s(folder: Path, rep) -> float:
    lc = json.loads((folder / "truth.json").read_text())
    cell, dur = lc["loadcell"], lc["duration_s"]
    if rep.alignment.drift_method == "fitted":
        return cell["clock_offset_s"]
    return cell["clock_offset_s"] + cell["drift_ppm"] * 1e-6 * 0.5 * dur


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    """Per seed: a tether flight folder and a vehicle file calibrated by an ident flight."""
    root = tmp_path_factory.mktemp("verdict")
    out = {}
    for seed in SEEDS:
        t = simulate_folder("tether", "ulog", root / f"tether{seed}", seed=seed, duration_s=30.0)
        i = simulate_folder("ident", "ulog", root / f"ident{seed}", seed=seed, duration_s=30.0)
        cal = root / f"cal{seed}.toml"
        assert main(["ident", str(i), "--vehicle", str(t / "vehicle.toml"),
                     "--save-vehicle", str(cal), "--json", str(root / f"i{seed}.json")]) == 0
        out[seed] = (t, cal)
    return out


def _report(folder: Path, vehicle_path: Path):
    return build_report(read_flight(folder / "flight.ulg"), Vehicle.load(vehicle_path),
                        read_loadcell(folder / "loadcell.csv"))


@pytest.mark.parametrize("seed", SEEDS)
def test_uncalibrated_is_inconclusive_and_offset_within_5ms(flights, seed):
    folder, _ = flights[seed]
    rep = _report(folder, folder / "vehicle.toml")
    assert rep.verdict == "inconclusive" and rep.passed is False
    assert any("thrust model" in r and "not reliable" in r for r in rep.reasons)
    # the alignment does not lean on the unreliable models: within 5 ms of the truth
    assert abs(rep.alignment.clock_offset_s - _truth_offset_s(folder, rep)) < 0.005
    assert "implies" in rep.alignment.signal
    d = rep.to_dict()
    assert d["verdict"] == "inconclusive" and d["pass"] is False
    assert d["verdict_reasons"] == rep.reasons
    # no silent substitution: each identified value is named with how reliable it is, and
    # the scale's source does not contradict the identification
    subs = [w for w in rep.warnings if w.startswith("the vehicle file lacks ")]
    assert any(w.startswith("the vehicle file lacks thrust.T_th, thrust.zeta: identified from "
                            "this log") and "NOT reliable" in w for w in subs), subs
    assert any(w.startswith("the vehicle file lacks delays.thrust: identified") for w in subs)
    assert any(w.startswith("the vehicle file lacks thrust.scale_N") for w in subs)
    src = d["vehicle_used"]["thrust_scale_source"]
    assert src.startswith("identified from this log") and "vehicle file" not in src
    assert not any("from vehicle file thrust.scale_N" in n for n in rep.notes)


@pytest.mark.parametrize("seed", SEEDS)
def test_calibrated_by_an_ident_flight_passes(flights, seed):
    folder, cal = flights[seed]
    rep = _report(folder, cal)
    assert rep.verdict == "pass", (rep.reasons, [r.message for r in rep.failures])
    assert rep.reasons == [] and rep.passed
    truth = _truth_offset_s(folder, rep)
    assert abs(rep.alignment.clock_offset_s - truth) < 0.005
    lo, hi = rep.alignment.offset_ci95_s
    assert hi - lo < 0.02
    tau = {r.name: r for r in rep.results}["tau.tau_margin"]
    assert tau.passed and tau.value > 1.0


def test_cli_inconclusive_exit_1_reasons_first(flights, tmp_path, capsys):
    folder, cal = flights[SEEDS[0]]
    out = tmp_path / "rep"
    assert main(["report", str(folder), "--out", str(out)]) == 1
    text = capsys.readouterr().out
    lines = text.splitlines()
    assert lines[0] == "verdict: INCONCLUSIVE"
    i_reason = next(i for i, s in enumerate(lines) if "not reliable" in s)
    i_table = next(i for i, s in enumerate(lines) if s.startswith("criterion"))
    assert i_reason < i_table
    rj = json.loads((out / "report.json").read_text())
    assert rj["verdict"] == "inconclusive" and rj["pass"] is False and rj["verdict_reasons"]
    page = (out / "report.html").read_text()
    assert page.index('id="reasons"') < page.index("<h2>Criteria</h2>")
    assert "INCONCLUSIVE" in page[:page.index("<h2>")]
    junit = (out / "junit.xml").read_text()
    assert 'type="InconclusiveVerdict"' in junit and 'name="verdict"' in junit
    assert main(["report", str(folder), "--vehicle", str(cal), "--out", str(out)]) == 0
    assert json.loads((out / "report.json").read_text())["verdict"] == "pass"


# --------------------------------------------------------------------------- rules
def _result(section: str, passed: bool, skipped: bool = False) -> CriterionResult:
    c = Criterion(section, "x", "min", 1.0)
    return CriterionResult(c, 1.0 if passed else 0.0, passed, skipped, f"{section}.x")


def test_decide_rules():
    assert decide([_result("dob", True)], []) == ("pass", [])
    assert decide([_result("dob", False)], []) == ("fail", [])
    assert decide([_result("dob", False, skipped=True)], []) == ("pass", [])
    # a failed alignment criterion: inconclusive, whatever else holds
    v, why = decide([_result("alignment", False), _result("dob", True)], [])
    assert v == "inconclusive" and why == ["alignment.x"]
    # a doubt outranks a failure (the failure may be the model's)
    v, why = decide([_result("dob", False)], ["model"])
    assert v == "inconclusive" and why == ["model"]


def test_model_doubts_use_the_identifications_reliable_flags_and_fall_back():
    good = {"thrust": {"fit_percent": 95.0, "K": 45.0, "K_hover": 45.1},
            "channels": {"thrust": {"T_d": 0.06}, "roll": {"T_d": 0.1}}, "warnings": []}
    assert model_doubts(good, ["thrust.T_th", "thrust.zeta", "delays.thrust"]) == []
    assert model_doubts(None, ["thrust.T_th"]) == []
    bad_fit = {**good, "thrust": {"fit_percent": 14.0, "K": 6.1, "K_hover": 45.0}}
    why = model_doubts(bad_fit, ["thrust.T_th"])
    assert len(why) == 1 and "14 %" in why[0] and "-86 %" in why[0]
    warned = {**good, "warnings": ["roll: T_d is poorly determined (95 % -7..160 ms)"]}
    assert model_doubts(warned, ["delays.thrust"]) == []
    assert "poorly determined" in model_doubts(warned, [], used_delays=["roll"])[0]
    # the identification's own flags win over the fallback
    flagged = {**bad_fit, "thrust": {**bad_fit["thrust"], "reliable": True, "why": "ok"}}
    assert model_doubts(flagged, ["thrust.T_th"]) == []
    flagged = {**good, "channels": {"thrust": {"T_d": 0.06, "reliable": False,
                                               "why": "low excitation"}}}
    assert "low excitation" in model_doubts(flagged, ["delays.thrust"])[0]
    # a scale from the hover estimate alone is not a doubt; without one it is the fit's
    assert model_doubts(bad_fit, ["thrust.scale_N"]) == []
    no_hover = {**bad_fit, "thrust": {"fit_percent": 14.0, "K": 6.1, "K_hover": None}}
    assert model_doubts(no_hover, ["thrust.scale_N"])


def test_tau_margin_uses_the_upper_95_bound_of_an_identified_T_d():
    """The report's τ check takes its T_d by ``delay_for_tau`` (the vehicle file's
    [delays] first, else the reliable identified channels); the margin is at the upper
    95 % bound of an identified T_d, at T_d itself for the vehicle file's."""
    from types import SimpleNamespace

    from hexaid.analysis import tau_range
    from hexaid.io import Vehicle
    from hexaid.report.tau_check import _tau

    def chan(td, lo, hi, reliable=True):
        return SimpleNamespace(T_d_s=td, T_d_direct_s=td, ci95={"T_d": (lo, hi)}, reliable=reliable)

    # roll 0.10 [0.09, 0.12] is the largest reliable one; pitch 0.15 is unreliable
    ident = SimpleNamespace(channels={"roll": chan(0.10, 0.09, 0.12),
                                      "pitch": chan(0.15, -0.2, 0.5, reliable=False),
                                      "thrust": chan(0.06, 0.05, 0.07)})
    blank = Vehicle(mass_kg=2.0, tau_s=0.05)
    d, why, chosen = _tau(blank, ident, blank, 1.0, 0.5)
    hi = tau_range(0.12).tau_min_small_gain_s
    assert why == "" and d["T_d"] == 0.10
    assert d["T_d_channel"] == "roll" and d["T_d_identified"] is True and d["T_d_reliable"]
    assert d["ci95"]["T_d"] == [0.09, 0.12]          # (max lo, max hi) over roll and thrust
    assert "left out the unreliable delay pitch" in chosen.notes[0]
    assert d["tau_min_small_gain_upper95"] == pytest.approx(hi, rel=1e-6)
    assert d["tau_margin"] == pytest.approx(0.05 / hi, rel=1e-6)
    assert d["tau_margin"] < 1.0 < 0.05 / tau_range(0.10).tau_min_small_gain_s
    # the vehicle file's [delays] win: their largest (0.11 pitch), no interval
    v = Vehicle(mass_kg=2.0, delays_s={"roll": 0.08, "pitch": 0.11}, tau_s=0.05)
    d, _, _ = _tau(v, ident, v, 1.0, 0.5)
    assert d["T_d"] == 0.11 and d["T_d_channel"] == "pitch" and d["T_d_identified"] is False
    assert d["tau_margin"] == pytest.approx(0.05 / tau_range(0.11).tau_min_small_gain_s,
                                            rel=1e-6)
    # nothing known: no range, and why
    d, why, _ = _tau(blank, None, blank, 1.0, 0.5)
    assert d is None and "no [delays]" in why
