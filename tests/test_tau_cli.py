"""``hexaid tau``: JSON contract, T_d from a vehicle file or identification, exit codes."""

from __future__ import annotations

import json
import math
import sys
import types

import pytest

from hexaid.cli import main

VEHICLE = """\
name = "t"
mass_kg = 2.0
[delays]
roll = 0.08
pitch = 0.12
thrust = 0.05
[dob]
tau = 0.25
a = [1.0, 3.0, 3.0]
"""


def exact_closed_form(T: float) -> float:
    x = math.sqrt(-2.0 + math.sqrt(5.0))
    return T * x / (math.pi / 2 - math.atan(x / 2))


def run_json(argv, capsys):
    rc = main(argv + ["--json", "-"])
    out = capsys.readouterr()
    return rc, json.loads(out.out) if rc == 0 else None, out.err


def test_td_json_contract(capsys, tmp_path):
    png = tmp_path / "fig7.png"
    rc, d, _ = run_json(["tau", "--td", "0.1", "--plot", str(png)], capsys)
    assert rc == 0
    assert d["T_d"] == 0.1 and d["T_d_source"] == "--td"
    assert d["tau_min_exact"] == pytest.approx(exact_closed_form(0.1), rel=1e-9)
    assert d["tau_min_small_gain"] > d["tau_min_exact"]
    assert d["tau_max"] == pytest.approx(0.042219, abs=1e-6)
    assert "check" not in d
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_options_change_the_answer(capsys):
    rc, d, _ = run_json(["tau", "--td", "0.2", "--td-ci95", "0.15", "0.3", "--epsilon", "0.3",
                         "--band-hz", "0.5", "--tau", "0.25"], capsys)
    assert rc == 0
    assert d["ci95"]["tau_min_exact"] == pytest.approx(
        [exact_closed_form(0.15), exact_closed_form(0.3)], rel=1e-9)
    # (1-ε²) y² + (4-2ε²) y - ε² = 0 with y = (ωτ)², ω = 2π·0.5
    e = 0.3
    A, B, C = 1 - e * e, 4 - 2 * e * e, -e * e
    y = (-B + math.sqrt(B * B - 4 * A * C)) / (2 * A)
    assert d["tau_max"] == pytest.approx(math.sqrt(y) / math.pi, rel=1e-9)
    assert d["check"]["tau_s"] == 0.25 and d["check"]["stable_exact"] is True
    rc3, d3, _ = run_json(["tau", "--td", "0.1", "--a", "1", "3", "3"], capsys)
    assert d3["a"] == [1.0, 3.0, 3.0]
    assert d3["tau_min_exact"] != pytest.approx(exact_closed_form(0.1), rel=1e-3)


def test_log_folder_uses_vehicle_delays(tmp_path, capsys):
    (tmp_path / "flight.ulg").write_bytes(b"not read: [delays] are in the vehicle file")
    (tmp_path / "vehicle.toml").write_text(VEHICLE)
    rc, d, _ = run_json(["tau", str(tmp_path)], capsys)
    assert rc == 0
    assert d["T_d"] == 0.12 and "pitch" in d["T_d_source"]
    assert d["a"] == [1.0, 3.0, 3.0]                  # from [dob] a
    assert d["check"]["tau_s"] == 0.25                 # from [dob] tau
    rc, _, _ = run_json(["tau", str(tmp_path), "--a", "1", "2"], capsys)
    assert rc == 0
    # terminal output names the bounds
    assert main(["tau", str(tmp_path), "--a", "1", "2"]) == 0
    text = capsys.readouterr().out
    assert "pitch" in text and f"{exact_closed_form(0.12):.4g} s" in text


def test_log_identified(tmp_path, capsys, monkeypatch):
    """Without [delays] the log is identified; the largest T_d and its interval are used."""
    (tmp_path / "flight.ulg").write_bytes(b"x")
    (tmp_path / "vehicle.toml").write_text('name = "t"\nmass_kg = 2.0\n')

    def chan(td, lo, hi):
        return types.SimpleNamespace(T_d_s=td, ci95={"T_d": (lo, hi)})

    flight_read = types.SimpleNamespace(warnings=["file is truncated: the log's own warning"],
                                        info={}, params={}, channels={})

    def identify(flight, vehicle, traces=True):
        assert flight is flight_read and vehicle.mass_kg == 2.0
        assert traces is False                  # tau reads values only: no fit traces
        return types.SimpleNamespace(channels={"roll": chan(0.09, 0.07, 0.11),
                                               "pitch": chan(0.1, 0.08, 0.13),
                                               "thrust": chan(0.04, 0.03, 0.05)})

    fake = types.ModuleType("hexaid.ident")
    fake.identify = identify
    monkeypatch.setitem(sys.modules, "hexaid.ident", fake)
    monkeypatch.setattr("hexaid.io.read.read_flight", lambda path: flight_read)
    rc, d, err = run_json(["tau", str(tmp_path)], capsys)
    assert rc == 0, err
    assert d["T_d"] == 0.1 and "pitch" in d["T_d_source"]
    assert d["warnings"][0] == "file is truncated: the log's own warning"
    assert d["ci95"]["T_d"] == [0.08, 0.13]
    assert d["ci95"]["tau_min_exact"] == pytest.approx(
        [exact_closed_form(0.08), exact_closed_form(0.13)], rel=1e-9)


def test_log_without_delays_is_identified_first(capsys):
    """A flight folder whose vehicle file has no [delays]: T_d is identified from the log."""
    import json
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "data" / "samples" / "ident"
    truth = json.loads((folder / "truth.json").read_text())
    assert main(["tau", str(folder), "--json", "-"]) == 0
    out = json.loads(capsys.readouterr().out)
    worst = max(truth["delays_s"].values())
    assert abs(out["T_d"] - worst) < 0.002
    # the bounds scale with the identified T_d (closed-form ratio of the exact boundary)
    assert out["tau_min_exact"] / out["T_d"] == pytest.approx(0.364635, rel=1e-4)
    assert "identified" in out["T_d_source"]


@pytest.mark.parametrize("argv,match", [
    (["tau"], "exactly one"),
    (["tau", "--td", "0.1", "somewhere"], "exactly one"),
    (["tau", "--td", "-0.1"], "--td -0.1: must be finite, > 0"),
    (["tau", "--td", "0.1", "--a", "1", "-2"], "not stable"),
    (["tau", "--td", "0.1", "--epsilon", "0"], "epsilon"),
    (["tau", "/no/such/log.ulg"], "no such file"),
    (["tau", "--td", "0.1", "--vehicle", "/no/vehicle.toml"], "vehicle file not found"),
    (["tau", "--td", "0.1", "--plot", "/no/dir/f.png"], "cannot write the plot"),
])
def test_bad_input_exit_2(argv, match, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1 and "Traceback" not in err


def test_non_number_is_usage_error(capsys):
    assert main(["tau", "--td", "abc"]) == 2
    assert "invalid float" in capsys.readouterr().err
