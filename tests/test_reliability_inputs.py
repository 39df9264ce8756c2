"""Validation at the edges (issue 14): vehicle files key by key, numeric options, and
negative numbers in exponent form as option values."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from hexaid.cli import main
from hexaid.errors import InputError
from hexaid.io.vehicle import Vehicle
from hexaid.io.vehicle_check import stable_q_denominator

SAMPLES = Path(__file__).resolve().parents[1] / "data" / "samples"
GOOD = (SAMPLES / "tether" / "vehicle.toml").read_text()


def _edit(text: str, section: str | None, key: str, value: str) -> str:
    """``text`` with ``key = value`` set in ``[section]`` (or at the top)."""
    lines = text.splitlines()
    start = 0
    if section is not None:
        start = lines.index(f"[{section}]") + 1
    end = next((i for i in range(start, len(lines)) if lines[i].startswith("[")), len(lines))
    for i in range(start, end):
        if lines[i].split("=")[0].strip() == key:
            lines[i] = f"{key} = {value}"
            return "\n".join(lines) + "\n"
    lines.insert(start, f"{key} = {value}")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("section,key,value,needle", [
    (None, "mass_kg", "true", "mass_kg = True is not a number"),
    (None, "mass_kg", '"2.1"', "mass_kg = '2.1' is not a number"),
    (None, "mass_kg", "-2.1", "mass_kg = -2.1 is out of range (allowed (0, 1000] kg)"),
    (None, "mass_kg", "nan", "mass_kg = nan is not finite"),
    (None, "inertia_kg_m2", "[0.03, nan, 0.05]", "inertia_kg_m2 = nan is not finite"),
    (None, "inertia_kg_m2", "[0.03, 0.0, 0.05]", "inertia_kg_m2 = 0.0 is out of range"),
    (None, "inertia_kg_m2", "[0.03, 0.05]", "must be a list of 3"),
    ("attitude.roll", "P", "nan", "attitude.roll.P = nan is not finite"),
    ("attitude.pitch", "D", "-1.0", "attitude.pitch.D = -1.0 is out of range (allowed >= 0)"),
    ("thrust", "T_th", "1e9", "thrust.T_th = 1000000000.0 is out of range (allowed [0.001, 1] s)"),
    ("thrust", "T_th", "0.0001", "(allowed [0.001, 1] s)"),
    ("thrust", "zeta", "7.0", "thrust.zeta = 7.0 is out of range (allowed [0.05, 5])"),
    ("thrust", "scale_N", "-45.0", "thrust.scale_N = -45.0 is out of range (allowed (0, 100000] N)"),
    ("thrust", "I", "inf", "thrust.I = inf is not finite"),
    ("delays", "roll", "-0.02", "delays.roll = -0.02 is out of range (allowed [0, 1] s)"),
    ("dob", "tau", "0.0", "dob.tau = 0.0 is out of range"),
    ("dob", "a", "[0.0, 0.0]", "dob.a = [0.0, 0.0] is not a stable Q-filter denominator"),
    ("dob", "a", "[1.0, -2.0]", "is not a stable Q-filter denominator"),
    ("dob", "a", "[true, 2.0]", "dob.a = True is not a number"),
])
def test_vehicle_file_refused_key_by_key(tmp_path, section, key, value, needle):
    p = tmp_path / "vehicle.toml"
    p.write_text(_edit(GOOD, section, key, value))
    with pytest.raises(InputError) as info:
        Vehicle.load(p)
    msg = info.value.one_line()
    assert msg.startswith(str(p) + ": ") and needle in msg, msg


def test_the_sample_vehicle_files_pass_and_edge_values_are_accepted(tmp_path):
    for f in sorted(SAMPLES.glob("*/vehicle.toml")):
        Vehicle.load(f)
    p = tmp_path / "vehicle.toml"
    text = _edit(_edit(_edit(GOOD, "thrust", "T_th", "0.001"), "thrust", "zeta", "5.0"),
                 "dob", "a", "[1.0, 3.0, 3.0]")
    p.write_text(text)
    v = Vehicle.load(p)
    assert (v.T_th_s, v.zeta, v.q_a) == (0.001, 5.0, (1.0, 3.0, 3.0))


def test_stable_q_denominator_against_closed_forms():
    assert stable_q_denominator([1.0, 2.0])             # (x + 1)^2
    assert stable_q_denominator([1.0, 3.0, 3.0])        # (x + 1)^3
    assert not stable_q_denominator([1.0, 0.0])         # x^2 + 1: on the axis
    assert not stable_q_denominator([6.0, 1.0, 1.0])    # x^3 + x^2 + x + 6: Routh fails
    assert stable_q_denominator([0.5, 1.0, 2.0])        # a2 a1 > a0: Routh holds
    assert not stable_q_denominator([0.0, 2.0])


def test_a_bad_vehicle_file_through_the_cli_names_file_and_key(tmp_path, capfd):
    f = tmp_path / "F"
    shutil.copytree(SAMPLES / "tether", f)
    (f / "vehicle.toml").write_text(_edit(GOOD, "delays", "roll", "-0.05"))
    rc = main(["report", str(f), "--out", str(tmp_path / "r")])
    _, err = capfd.readouterr()
    assert rc == 2
    assert err.count("\n") == 1 and "vehicle.toml: delays.roll = -0.05 is out of range" in err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("argv,needle", [
    (["tau", "--td", "0.05", "--tau", "-1e-3"], "--tau -0.001: must be finite, > 0"),
    (["tau", "--td", "0.05", "--tau", "-.5E+1"], "--tau -5: must be finite, > 0"),
    (["tau", "--td", "0.05", "--tau", "nan"], "--tau nan: must be finite"),
    (["tau", "--td", "0.05", "--tau", "inf"], "--tau inf: must be finite"),
    (["tau", "--td", "-1e-3"], "--td -0.001: must be finite, > 0"),
    (["tau", "--td", "0"], "--td 0: must be finite, > 0"),
    (["tau", "--td", "0.05", "--a", "0", "0"], "--a 0 0: not stable as a Q-filter"),
    (["tau", "--td", "0.05", "--td-ci95", "0.06", "0.04"], "--td-ci95 0.06 0.04: LO must not"),
    (["tau", "--td", "0.05", "--epsilon", "-1"], "--epsilon -1: must be finite, > 0"),
    (["replay", "{F}", "--tau", "-1e-3"], "--tau -0.001: must be finite, > 0"),
    (["replay", "{F}", "--tau", "0.25", "-1e-3"], "--tau -0.001"),
    (["report", "{F}", "--clock-offset", "nan"], "--clock-offset nan: must be finite"),
    (["info", "{F}", "--instance", "99"], "instance 99 does not exist in this log"),
    (["info", "{F}", "--instance", "-1"], "--instance -1: must be finite, >= 0"),
    (["ident", "{F}", "--interval", "0", "inf"], "--interval inf: must be finite"),
    (["tau", "--td", "0.05", "--tau", "abc"], "argument --tau: invalid float value: 'abc'"),
])
def test_bad_options_exit_2_with_one_line_naming_the_option(argv, needle, capfd):
    argv = [a.format(F=SAMPLES / "ident") for a in argv]
    rc = main(argv)
    out, err = capfd.readouterr()
    assert rc == 2
    assert err.count("\n") == 1 and needle in err, err
    assert "Traceback" not in err + out


def test_negative_numbers_in_exponent_form_are_values(capfd):
    """``--td-ci95 -1e-3 0.06`` is read as two numbers (then judged), not as an unknown
    option ``-1e-3``; a valid negative value in exponent form runs."""
    rc = main(["tau", "--td", "0.05", "--td-ci95", "-1e-3", "0.06"])
    _, err = capfd.readouterr()
    assert rc == 2 and "T_d_ci95=(-0.001, 0.06)" in err and "expected" not in err
    rc = main(["tau", "--td", "0.05", "--b", "1e0", "-2.5e-2", "--a", "1", "2", "1",
               "--json", "-"])
    out, err = capfd.readouterr()
    assert rc == 0, err
    assert '"T_d": 0.05' in out
