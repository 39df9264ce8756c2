"""Load-cell CSVs: header/unit variants give the same newtons and seconds; odd files refused."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest
from conftest import real_file

from hexaid.cli import main
from hexaid.errors import InputError, LogFormatError
from hexaid.io.loadcell import read_loadcell

G = 9.80665
LBF_N = 0.45359237 * G  # the pound-force, by definition

# truth: 50 samples at 100 Hz starting at t = 12.5 s, tension 0 .. 20 N
T_S = 12.5 + np.arange(50) * 0.01
F_N = np.linspace(0.0, 20.0, 50)
F3_N = np.stack([F_N, -0.5 * F_N, np.full(50, 3.0)], axis=1)


def _write(path, header, rows, sep=",", encoding="utf-8"):
    lines = ([sep.join(header)] if header else []) + [sep.join(r) for r in rows]
    path.write_text("\n".join(lines) + "\n", encoding=encoding)
    return path


def _fmt(x):
    return repr(float(x))


VARIANTS = {
    # name: (header, time scale per s, force scale per N, separator, extra kwargs)
    "seconds_newtons": (["time_s", "force_N"], 1.0, 1.0, ",", {}),
    "ms_kgf": (["time [ms]", "tension [kgf]"], 1e3, 1 / G, ",", {}),
    "us_lbf_semicolon": (["timestamp_us", "Force (lbf)"], 1e6, 1 / LBF_N, ";", {}),
    "micro_sign_tab": (["time [µs]", "tension_kgf"], 1e6, 1 / G, "\t", {}),
    "kg_reading_space": (["t(s)", "mass[kg]"], 1.0, 1 / G, " ", {}),
    "grams_ms": (["Time (ms)", "Load (g)"], 1e3, 1000 / G, ",", {}),
}


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_header_and_unit_variants_give_same_si_values(tmp_path, name):
    header, ts, fs, sep, kw = VARIANTS[name]
    rows = [[_fmt(t * ts), _fmt(f * fs)] for t, f in zip(T_S, F_N)]
    lc = read_loadcell(_write(tmp_path / f"{name}.csv", header, rows, sep), **kw)
    np.testing.assert_allclose(lc.t_s, T_S, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lc.tension_n, F_N, rtol=1e-12, atol=1e-12)
    assert lc.force_ned_n is None and not lc.is_3axis
    assert lc.columns == {"time": header[0], "tension": header[1]}
    assert lc.rate_hz == pytest.approx(100.0)
    assert lc.warnings == []


def test_three_axis_ned(tmp_path):
    rows = [[_fmt(t * 1e3)] + [_fmt(v / G) for v in f] for t, f in zip(T_S, F3_N)]
    p = _write(tmp_path / "f3.csv", ["time_ms", "Fx [kgf]", "Fy [kgf]", "Fz [kgf]"], rows)
    lc = read_loadcell(p)
    assert lc.is_3axis and lc.tension_n is None
    np.testing.assert_allclose(lc.force_ned_n, F3_N, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lc.t_s, T_S, rtol=1e-12)
    assert lc.columns == {"time": "time_ms", "fx": "Fx [kgf]", "fy": "Fy [kgf]",
                          "fz": "Fz [kgf]"}
    df = lc.to_pandas()
    assert list(df.columns) == ["fn_n", "fe_n", "fd_n"]
    assert df.index.name == "t_s" and df["fe_n"].iloc[-1] == pytest.approx(-10.0)


def test_explicit_columns_and_units_override(tmp_path):
    rows = [[_fmt(f * 1000 / G), "x", _fmt(t * 1e3)] for t, f in zip(T_S, F_N)]
    p = _write(tmp_path / "odd_names.csv", ["a", "b", "c"], rows)
    with pytest.raises(LogFormatError) as exc:
        read_loadcell(p)
    assert "'a', 'b', 'c'" in str(exc.value) and "odd_names.csv" in str(exc.value)
    lc = read_loadcell(p, time_col="c", force_cols="a", time_unit="ms", force_unit="gf")
    np.testing.assert_allclose(lc.t_s, T_S, rtol=1e-12)
    np.testing.assert_allclose(lc.tension_n, F_N, rtol=1e-12, atol=1e-12)
    lc2 = read_loadcell(p, time_col=2, force_cols=[0], time_unit="ms", force_unit="g")
    np.testing.assert_array_equal(lc2.tension_n, lc.tension_n)
    with pytest.raises(InputError, match="no force column 'zz'.*'a', 'b', 'c'"):
        read_loadcell(p, time_col="c", force_cols="zz", time_unit="ms", force_unit="N")
    with pytest.raises(InputError, match="unknown force unit 'stone'"):
        read_loadcell(p, time_col="c", force_cols="a", time_unit="ms", force_unit="stone")


def test_no_unit_assumes_si_with_warning_and_refuses_implausible_seconds(tmp_path):
    rows = [[_fmt(t), _fmt(f)] for t, f in zip(T_S, F_N)]
    lc = read_loadcell(_write(tmp_path / "plain.csv", ["time", "tension"], rows))
    np.testing.assert_allclose(lc.tension_n, F_N)
    assert [(w.code, w.channel) for w in lc.warnings] == [("unit-assumed", "load cell")] * 2
    assert lc.units == {"time": "s", "force": "N"}
    rows_us = [[str(int(t * 1e6)), _fmt(f)] for t, f in zip(T_S, F_N)]
    with pytest.raises(InputError, match="do not look like seconds"):
        read_loadcell(_write(tmp_path / "us.csv", ["timestamp", "tension"], rows_us))
    lc_us = read_loadcell(tmp_path / "us.csv", time_unit="us")
    np.testing.assert_allclose(lc_us.t_s, T_S, rtol=1e-12)


def test_bad_rows_and_time_order(tmp_path):
    rows = [[_fmt(t), _fmt(f)] for t, f in zip(T_S, F_N)]
    rows[5] = [_fmt(T_S[5]), "overload"]
    rows[9] = [_fmt(T_S[9]), "nan"]
    rows[20] = [_fmt(T_S[19]), _fmt(F_N[20])]          # a repeated stamp
    rows[30], rows[31] = rows[31], rows[30]            # one step backwards
    lc = read_loadcell(_write(tmp_path / "dirty.csv", ["time_s", "tension_N"], rows))
    assert len(lc) == 50 - 3
    assert np.all(np.diff(lc.t_s) > 0)
    text = " ".join(lc.warnings)
    assert "dropped 2 rows with non-numeric" in text and "backwards 1 times" in text
    assert "repeated timestamps" in text
    np.testing.assert_allclose(lc.tension_n[lc.t_s == T_S[31]], F_N[31])
    # mostly garbage / clock resets -> refused
    bad = [[_fmt(t), "err"] for t in T_S]
    with pytest.raises(LogFormatError, match="not numeric"):
        read_loadcell(_write(tmp_path / "garbage.csv", ["time_s", "tension_N"], bad))
    saw = [[_fmt(t % 0.1), _fmt(f)] for t, f in zip(T_S, F_N)]
    with pytest.raises(LogFormatError, match="runs backwards"):
        read_loadcell(_write(tmp_path / "saw.csv", ["time_s", "tension_N"], saw))


def test_headerless_real_thrust_stand_needs_units():
    p = real_file("peterkrull-quad/0500_thrust_response.csv")
    with pytest.raises(InputError, match="no header row.*time_unit and force_unit"):
        read_loadcell(p)
    lc = read_loadcell(p, time_unit="s", force_unit="kgf")
    raw = np.loadtxt(p, delimiter=",")
    assert len(lc) == raw.shape[0] == 384
    np.testing.assert_allclose(lc.t_s, raw[:, 0], rtol=0, atol=0)
    np.testing.assert_allclose(lc.tension_n, raw[:, 1] * G, rtol=1e-15)
    assert lc.rate_hz == pytest.approx(50.0, rel=1e-6)          # SOURCES.md: 50 Hz
    assert lc.tension_n[0] == pytest.approx(0.793 * G)          # baseline ~0.79 kg


def _cli(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("content, expect", [
    ("a,b,c\n1,2,3\n4,5,6\n", "'a', 'b', 'c'"),                       # no time column
    ("time_s,voltage\n0,1\n1,2\n", "'time_s', 'voltage'"),             # no force column
    ("time_s,tension_N\n", "'time_s', 'tension_N'"),                  # header only
    ("time_s,tension_N,force_N\n0,1,2\n1,2,3\n", "several force columns"),
    ("time_s,tension_N\n0,1\n1,2,3,4\n", "time_s"),                    # ragged row
    ("", "empty"),
])
def test_odd_csvs_exit_2_with_one_line_naming_columns(tmp_path, content, expect):
    p = tmp_path / "loadcell.csv"
    p.write_text(content)
    rc, out, err = _cli(["info", str(p)])
    assert rc == 2, out
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hexaid: error:")
    assert str(p) in lines[0] and expect in lines[0] and "unexpected" not in lines[0]


def test_info_on_a_loadcell_csv(tmp_path):
    rows = [[_fmt(t * 1e3), _fmt(f / G)] for t, f in zip(T_S, F_N)]
    p = _write(tmp_path / "lc.csv", ["time [ms]", "tension [kgf]"], rows)
    rc, out, err = _cli(["info", str(p), "--json", "-"])
    assert rc == 0 and err == ""
    doc = json.loads(out)
    assert doc["format"] == "loadcell" and doc["count"] == 50
    assert doc["rate_hz"] == pytest.approx(100.0)
    assert doc["duration_s"] == pytest.approx(0.49)
    assert doc["columns"] == {"time": "time [ms]", "tension": "tension [kgf]"}
    assert doc["units"] == {"time": "ms", "force": "kgf"}
    assert doc["tension_n"]["max"] == pytest.approx(20.0)
    rc, out, _ = _cli(["info", str(p)])
    assert rc == 0 and "tension [kgf]" in out and "100.0 Hz" in out


def _text_path_only(monkeypatch):
    """Make read_loadcell take its text (str + to_numeric) path for every file."""
    import hexaid.io.loadcell as lcmod

    monkeypatch.setattr(lcmod, "_plain_table", lambda *a, **k: None)
    monkeypatch.setattr(lcmod, "_float_columns", lambda *a, **k: None)


@pytest.mark.parametrize("case", ["plain", "three_axis", "extra_columns", "dirty", "blank_cell"])
def test_typed_read_equals_text_read(tmp_path, monkeypatch, case):
    """The typed float read of the used columns gives the same LoadCell as the text read
    (values bit for bit, warnings); a file it cannot take falls back to the text read."""
    rng = np.random.default_rng(3)
    t = 0.5 + np.cumsum(rng.uniform(0.004, 0.006, 3000))
    f = rng.normal(5.0, 2.0, (3000, 3)) * 10.0 ** rng.integers(-3, 3, (3000, 1))
    if case == "plain":
        header, rows = ["time [ms]", "tension [kgf]"], [[_fmt(a * 1e3), _fmt(b)] for a, b in zip(t, f[:, 0])]
    elif case == "three_axis":
        header = ["t_s", "Fx [N]", "Fy [N]", "Fz [N]"]
        rows = [[_fmt(a)] + [f"{v:.9g}" for v in b] for a, b in zip(t, f)]
    elif case == "extra_columns":
        header = ["status", "time_s", "temp_C", "tension_N"]
        rows = [["ok", _fmt(a), "21.5", _fmt(b)] for a, b in zip(t, f[:, 0])]
    elif case == "dirty":
        header, rows = ["time_s", "tension_N"], [[_fmt(a), _fmt(b)] for a, b in zip(t, f[:, 0])]
        rows[7][1] = "overload"
    else:
        header, rows = ["time_s", "tension_N"], [[_fmt(a), _fmt(b)] for a, b in zip(t, f[:, 0])]
        rows[11][1] = ""
    path = _write(tmp_path / f"{case}.csv", header, rows)
    typed = read_loadcell(path)
    with monkeypatch.context() as m:
        _text_path_only(m)
        text = read_loadcell(path)
    assert np.array_equal(typed.t_s, text.t_s)
    for name in ("tension_n", "force_ned_n"):
        a, b = getattr(typed, name), getattr(text, name)
        assert (a is None and b is None) or np.array_equal(a, b)
    assert typed.warnings == text.warnings and typed.columns == text.columns
    assert len(typed) == 3000 - (case in ("dirty", "blank_cell"))
