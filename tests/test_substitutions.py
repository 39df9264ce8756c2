"""No silent substitutions (issue 17): what ``hexaid replay`` (and the report, through the
same :func:`hexaid.dob.complete_vehicle`) identifies from the log because the vehicle file
lacks it is named in a warning with the value used and how reliable it is; what the
vehicle file gives is kept.  On the bundled identification flight (truth: T_th 0.05 s,
ζ 0.7, scale 45 N, roll/pitch PID 0.6/0.2/0.15)."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import pytest

from hexaid.cli import main
from hexaid.dob import complete_vehicle
from hexaid.ident import identify
from hexaid.io import Vehicle, read_flight

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "samples" / "ident"
TRUTH = json.loads((SAMPLE / "truth.json").read_text())["vehicle"]


def _without_roll(tmp_path: Path) -> Path:
    """The sample's vehicle file (no T_th, zeta, scale_N, [delays]) without [attitude.roll]."""
    text = (SAMPLE / "vehicle.toml").read_text()
    text = re.sub(r"\[attitude\.roll\]\n(?:[^\[\n][^\n]*\n)*\n?", "", text)
    assert "[attitude.roll]" not in text and "[attitude.pitch]" in text
    out = tmp_path / "no-roll.toml"
    out.write_text(text)
    return out


@pytest.fixture(scope="module")
def flight():
    return read_flight(SAMPLE / "flight.ulg")


def test_replay_names_every_identified_value(tmp_path, flight, capsys):
    vpath = _without_roll(tmp_path)
    js = tmp_path / "r.json"
    assert main(["replay", str(SAMPLE), "--vehicle", str(vpath), "--json", str(js)]) == 0
    printed = capsys.readouterr().out
    d = json.loads(js.read_text())
    ident = identify(flight, Vehicle.load(vpath))          # what the replay identified
    th, roll = ident.thrust, ident.channels["roll"]
    subs = [w for w in d["warnings"] if w.startswith("the vehicle file lacks ")]
    assert len(subs) == 3, subs
    t_w, s_w, a_w = subs
    # thrust model: the values used (near the truth) and the identification's own verdict
    assert t_w.startswith(f"the vehicle file lacks thrust.T_th, thrust.zeta: identified from "
                          f"this log (T_th = {th.T_th_s:.3g} s, ζ = {th.zeta:.3g}); ")
    assert th.T_th_s == pytest.approx(TRUTH["T_th_s"], rel=0.1)
    assert th.zeta == pytest.approx(TRUTH["zeta"], rel=0.1)
    assert th.reliable and t_w.endswith(f"reliable: {th.why}")
    # the scale: its value, where it came from; the notes do not say "vehicle file"
    used = float(re.search(r"thrust.scale_N: ([0-9.]+) N/unit", s_w).group(1))
    assert used == pytest.approx(TRUTH["thrust_scale_n"], rel=0.01)
    assert "identified from this log: fitted K" in s_w
    scale_note = [n for n in d["notes"] if n.startswith("thrust scale ")]
    assert len(scale_note) == 1 and "identified from this log" in scale_note[0]
    assert not any("vehicle file thrust.scale" in n for n in d["notes"])
    # the roll model: where it came from and the roll channel's fit
    assert a_w.startswith("the vehicle file lacks attitude.roll: nominal model fitted")
    assert f"its roll fit {roll.fit_percent:.0f} %, " in a_w and roll.fit_percent > 90
    assert a_w.endswith(("reliable: " if roll.reliable else "NOT reliable: ") + roll.why)
    # the console shows the same lines as warnings
    for w in subs:
        assert f"warning: {w}" in printed


def test_vehicle_file_values_are_kept_and_unreliable_ones_flagged(flight):
    """A file with a (deliberately wrong) thrust model and delays but no scale_N: only the
    scale is identified and warned about; T_th, ζ and the delays stay the file's."""
    base = Vehicle.load(SAMPLE / "vehicle.toml")
    given = base.replace(T_th_s=0.08, zeta=0.9, delays_s={"roll": 0.2, "pitch": 0.2,
                                                          "thrust": 0.1})
    ident = identify(flight, given)
    full, notes, got, warns = complete_vehicle(flight, given, "force", identification=ident)
    assert got is ident
    assert (full.T_th_s, full.zeta) == (0.08, 0.9)
    assert full.delays_s == {"roll": 0.2, "pitch": 0.2, "thrust": 0.1}
    assert full.thrust_scale_n == pytest.approx(TRUTH["thrust_scale_n"], rel=0.01)
    assert notes == ["identified from this log (not in the vehicle file): thrust.scale_N"]
    assert len(warns) == 1 and warns[0].startswith("the vehicle file lacks thrust.scale_N: ")
    # an unreliable identification says so: the same values marked unreliable
    bad = dataclasses.replace(ident, thrust=dataclasses.replace(ident.thrust, reliable=False,
                                                                why="fit 14 %"))
    _, _, _, warns = complete_vehicle(flight, base, "dob", identification=bad)
    thrust_w = [w for w in warns if w.startswith("the vehicle file lacks thrust.T_th")]
    assert thrust_w and thrust_w[0].endswith("; NOT reliable: fit 14 %")


def test_nothing_missing_nothing_identified(flight):
    full = Vehicle.load(SAMPLE.parent / "circle" / "vehicle.toml")
    assert complete_vehicle(flight, full, "force") == (full, [], None, [])
