"""The chain on every real log in ../shared/data/real, as a new user runs it: no vehicle
file, no mass.  An airborne multirotor flight gets ``ident``, ``replay`` and ``tau`` with
exit 0 and a d̂ series over its in-air time; a log is refused (exit 2, one line naming the
problem) only when it cannot be analysed.  What each gives is in docs/real-logs.md."""

from __future__ import annotations

import csv
import json

import pytest
from conftest import real_file

from hexaid.cli import main

PLAUSIBLE = {"T_th": (0.005, 0.300), "zeta": (0.2, 2.0), "T_d": (0.0, 0.300)}


def _run(capsys, *argv) -> tuple[int, str]:
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err.strip()
    return rc, err


def _never(*args, **kwargs):
    raise AssertionError("identified, although the replay cannot run on this log")


def _check_plausible(ident: dict) -> None:
    """Every estimate marked reliable is physically plausible (issue 15)."""
    th = ident["thrust"]
    assert isinstance(th["reliable"], bool) and th["why"]
    if th["reliable"]:
        assert PLAUSIBLE["T_th"][0] <= th["T_th"] <= PLAUSIBLE["T_th"][1]
        assert PLAUSIBLE["zeta"][0] <= th["zeta"] <= PLAUSIBLE["zeta"][1]
        if th["K_hover_mps2"] is not None:
            assert abs(th["K_mps2"] / th["K_hover_mps2"] - 1) <= 0.25
    for c in ident["channels"].values():
        assert isinstance(c["reliable"], bool) and c["why"] and c["loop"] in ("attitude", "rate")
        if c["reliable"]:
            assert PLAUSIBLE["T_d"][0] <= c["T_d"] <= PLAUSIBLE["T_d"][1]


#: airborne multirotor flights: (log, airborne span it must cover [s], replay possible)
AIRBORNE = [
    ("toopazo/log_84_2019-5-30-14-41-30.ulg", (7.5, 71.0), True),     # 0.1 m up 7.2-71.7 s
    ("px4-ulog-rs/esc_status_log.ulg", (5.0, 41.0), True),             # 10 Hz logging
    ("pyulog/sample_px4_events.ulg", (19.5, 25.3), True),              # SITL take-off, land
    # rate setpoints and a 1 kHz IMU but no attitude estimate: no replay (needs attitude)
    ("impulse-response/log1.ulg", None, False),
]


@pytest.mark.parametrize("rel, span, replayable", AIRBORNE, ids=[a[0] for a in AIRBORNE])
def test_airborne_flight_chain_without_a_vehicle_file(rel, span, replayable, tmp_path, capsys,
                                                     monkeypatch):
    log = real_file(rel)
    rc, err = _run(capsys, "ident", log, "--json", tmp_path / "i.json",
                   "--save-vehicle", tmp_path / "v.toml")
    assert rc == 0, err
    ident = json.loads((tmp_path / "i.json").read_text())
    assert ident["thrust"]["K"] is None and ident["thrust"]["K_mps2"] > 0
    _check_plausible(ident)
    saved = (tmp_path / "v.toml").read_text()
    assert saved.startswith("# written by hexaid ident from") and "95 %" in saved
    assert "[delays]" in saved and "scale_mps2" in saved
    if not replayable:      # refused before anything is identified (nothing it could use)
        import hexaid.ident

        monkeypatch.setattr(hexaid.ident, "identify", _never)
    rc, err = _run(capsys, "replay", log, "--out", tmp_path / "d.csv")
    if not replayable:
        monkeypatch.undo()
    if replayable:
        assert rc == 0, err
        rows = list(csv.reader(open(tmp_path / "d.csv")))
        assert rows[0][:4] == ["t", "d_n", "d_e", "d_d"]
        t0, t1 = float(rows[1][0]), float(rows[-1][0])
        assert t0 <= span[0] and t1 >= span[1]          # the in-air time is covered
        if "px4_events" in rel:      # the saved vehicle file replays without re-identifying
            rc, err = _run(capsys, "replay", log, "--vehicle", tmp_path / "v.toml",
                           "--out", tmp_path / "d2.csv")
            assert rc == 0, err
            again = list(csv.reader(open(tmp_path / "d2.csv")))
            assert len(again) == len(rows) and again[1][0] == rows[1][0]
    else:
        assert rc == 2 and len(err.splitlines()) == 1 and "attitude" in err
    rc, err = _run(capsys, "tau", log, "--json", tmp_path / "t.json")
    assert rc == 0, err
    tau = json.loads((tmp_path / "t.json").read_text())
    assert tau["T_d"] > 0 and tau["tau_min_small_gain"] > 0
    if tau["ci95"].get("T_d"):
        assert tau["ci95"]["T_d"][0] >= 0.0           # a lower bound below 0 is clamped
    if not tau["T_d_reliable"]:
        assert tau["warnings"]


#: logs that cannot be analysed, and what the one-line refusal names
REFUSED = [
    ("toopazo/log_75_2019-5-30-13-18-50.ulg", "no in-air interval"),   # landed, thrust 0
    ("toopazo/log_76_2019-5-30-13-36-20.ulg", "no in-air interval"),
    ("toopazo/log_77_2019-5-30-13-52-00.ulg", "no in-air interval"),
    ("pyulog/sample.ulg", "no in-air interval"),                       # disarmed
    ("robologs-px4-actions/test.ulg", "no in-air interval"),           # armed, on the ground
    ("pyulog/sample_log_small.ulg", "no in-air interval"),             # VTOL hop under 3 s
    ("mavlink-logs/2021-12-08-14-59-44.tlog", "no 'thrust_sp'"),       # telemetry, no setpoints
    ("dronekit-python/flight.tlog", "no 'thrust_sp'"),
    ("methodic-configurator/backend_log_80k.bin", "only 5 samples"),   # 0.4 s cut-off log
]


@pytest.mark.parametrize("rel, why", REFUSED, ids=[r[0] for r in REFUSED])
def test_unanalysable_logs_are_refused_in_one_line(rel, why, capsys):
    log = real_file(rel)
    for cmd in ("ident", "replay", "tau"):
        rc, err = _run(capsys, cmd, log)
        assert rc == 2 and len(err.splitlines()) == 1, (cmd, err)
        assert log.name in err and (why in err or cmd == "replay"), (cmd, err)
