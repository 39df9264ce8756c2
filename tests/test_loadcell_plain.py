"""The plain-CSV reader of the load cell (numpy's loadtxt, no pandas) against pandas' read.

``read_loadcell`` takes a plain file (a header or a headerless first row, then only short
decimal numbers in regular rows) through ``_plain_table``; anything else through pandas.
Every file here is read both ways: the same LoadCell (arrays bit for bit, columns, units,
warnings) or the same error, and the plain reader is taken exactly where it should be.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import real_params

import hexaid.io.loadcell as lcmod
from hexaid.errors import HexaidError
from hexaid.io.loadcell import read_loadcell

SAMPLES = Path(__file__).resolve().parents[1] / "data" / "samples"
RNG = np.random.default_rng(18)
T = 12.5 + np.cumsum(RNG.uniform(0.009, 0.011, 400))
F = RNG.normal(0.0, 30.0, (400, 3))


def _rows(fmt_t="{:.4f}", fmt_f="{:.4f}", n_f=1, t=T):
    return [[fmt_t.format(a)] + [fmt_f.format(v) for v in b[:n_f]] for a, b in zip(t, F)]


def _text(header, rows, sep=",", nl="\n", last_nl=True):
    lines = ([sep.join(header)] if header else []) + [sep.join(r) for r in rows]
    return nl.join(lines) + (nl if last_nl else "")


def _pandas_read(monkeypatch, path, **kw):
    with monkeypatch.context() as m:
        m.setattr(lcmod, "_plain_table", lambda *a, **k: None)
        return _outcome(path, **kw)


def _outcome(path, **kw):
    try:
        return read_loadcell(path, **kw)
    except HexaidError as exc:
        return type(exc), str(exc)


def _same(a, b):
    if isinstance(a, tuple) or isinstance(b, tuple):
        assert a == b
        return
    for name in ("t_s", "tension_n", "force_ned_n"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None and y is None) or (x.dtype == y.dtype and x.shape == y.shape
                                             and x.tobytes() == y.tobytes()), name
    assert (a.columns, a.units, a.warnings) == (b.columns, b.units, b.warnings)


def _check(tmp_path, monkeypatch, name, text, plain, encoding="utf-8", **kw):
    """``text`` written as a file reads the same through both paths; ``plain`` says
    whether the plain reader takes it."""
    path = tmp_path / f"{name}.csv"
    path.write_bytes(text.encode(encoding))
    taken = []
    real = lcmod._plain_table
    monkeypatch.setattr(lcmod, "_plain_table", lambda *a: taken.append(real(*a)) or taken[-1])
    fast = _outcome(path, **kw)
    monkeypatch.undo()
    assert (taken[0] is not None) == plain, name
    _same(fast, _pandas_read(monkeypatch, path, **kw))
    return fast


PLAIN = {
    # name: (text, read_loadcell keywords)
    "benchmark_form": (_text(["time_s", "tension_N"], _rows()), {}),
    "ms_kgf_brackets": (_text(["time [ms]", "tension [kgf]"], _rows("{:.1f}", "{:.6f}",
                                                                    t=T * 1e3)), {}),
    "integer_us": (_text(["timestamp_us", "force_N"], _rows("{:.0f}", "{:.3f}", t=T * 1e6)), {}),
    "three_axis_semicolon": (_text(["time_ms", "Fx [kgf]", "Fy [kgf]", "Fz [kgf]"],
                                   _rows("{:.2f}", "{:.5f}", 3, t=T * 1e3), sep=";"), {}),
    "tab": (_text(["time [µs]", "tension_kgf"], _rows("{:.0f}", "{:.4f}", t=T * 1e6),
                  sep="\t"), {}),
    "crlf_no_last_newline": (_text(["time_s", "tension_N"], _rows(), nl="\r\n",
                                   last_nl=False), {}),
    "no_unit_warnings": (_text(["time", "tension"], _rows()), {}),
    "extra_numeric_columns": (_text(["time_s", "temp_C", "tension_N", "status"],
                                    [[a, "21.5", b, "0"] for a, b in _rows()]), {}),
    "fifteen_characters": (_text(["time_s", "tension_N", "count"],
                                 [[f"{a * 1e2:.10f}", f"{b / 100:.12f}", f"{123456789012345 - i}"]
                                  for i, (a, b) in enumerate(zip(T, F[:, 0]))]), {}),
    "negative_zero_and_steps": (_text(["time_s", "tension_N"],
                                      [["0.00", "-0.0"], ["0.01", "0"], ["0.01", "5"],
                                       ["0.005", "-12.5"], ["0.02", "-0.000"],
                                       ["0.03", "7"]]), {}),
    "headerless": (_text(None, _rows("{:.3f}", "{:.3f}")),
                   {"time_unit": "s", "force_unit": "kgf"}),
    "headerless_needs_units": (_text(None, _rows("{:.3f}", "{:.3f}")), {}),
    "explicit_columns": (_text(["a", "b", "c"], [[b, "1", a] for a, b in _rows("{:.2f}")]),
                         {"time_col": "c", "force_cols": [0], "time_unit": "ms",
                          "force_unit": "g"}),
    "no_time_column": (_text(["a", "b"], _rows()), {}),
    "utf8_bom": ("\ufefftime [µs],tension_N\n" + _text(None, _rows("{:.0f}", t=T * 1e6)), {}),
    "latin1_header": ("time [µs],tension_N\n" + _text(None, _rows("{:.0f}", t=T * 1e6)), {}),
    "one_row": ("time_s,tension_N\n0.5,1.25\n", {}),
    "leading_dot": (_text(["time_s", "tension_N"],
                          [[a, b.replace("0.", ".")] for a, b in _rows()]), {}),
    "trailing_dot": (_text(["time_ms", "tension_N"],
                           [[a + ".", b] for a, b in _rows("{:.0f}", t=T * 1e3)]), {}),
    "clock_resets": (_text(["time_s", "tension_N"], _rows(t=T % 1.0)), {}),
    "clock_wraps_once": (_text(["time_s", "tension_N"], _rows(t=T % 4.0)), {}),
}

NOT_PLAIN = {
    "repr_floats": _text(["time_s", "tension_N"], _rows("{!r}", "{!r}")),
    "sixteen_chars": _text(["time_s", "tension_N"], _rows("{:.11f}", t=T * 1e3)),
    "exponent": _text(["time_s", "tension_N"], _rows("{:.4e}")),
    "nan_cell": _text(["time_s", "tension_N"], _rows()[:5] + [["0.5", "nan"]]),
    "empty_cell": _text(["time_s", "tension_N"], _rows()[:5] + [["0.5", ""]] + _rows()[6:]),
    "text_cell": _text(["time_s", "tension_N"], _rows()[:5] + [["0.5", "overload"]]
                       + _rows()[6:]),
    "quoted": _text(['"time_s"', '"tension_N"'], _rows()),
    "comment_first": "# cell 42\n" + _text(["time_s", "tension_N"], _rows()),
    "comment_in_data": _text(["time_s", "tension_N"], _rows()) + "# end\n",
    "blank_line": _text(["time_s", "tension_N"], _rows()[:9] + [[""]] + _rows()[9:]),
    "space_after_comma": _text(["time_s", "tension_N"], _rows(), sep=", "),
    "plus_sign": _text(["time_s", "tension_N"], [[a, "+" + b] for a, b in _rows()]),
    "minus_inside": _text(["time_s", "tension_N"], _rows()[:3] + [["0.5", "1-2"]] + _rows()[3:]),
    "two_dots": _text(["time_s", "tension_N"], _rows()[:3] + [["0.5", "1.2.3"]] + _rows()[3:]),
    "ragged_short": _text(["time_s", "tension_N"], _rows()[:3] + [["0.5"]] + _rows()[3:]),
    "ragged_long": _text(["time_s", "tension_N"], _rows()[:3] + [["0.5", "1", "2"]]
                         + _rows()[3:]),
    "truncated_last_line": _text(["time_s", "tension_N"], _rows()) + "13.3",
    "header_only": "time_s,tension_N\n",
    "duplicate_names": _text(["time_s", "tension_N", "tension_N"],
                             [r + [r[1]] for r in _rows()]),
    "name_with_trailing_space": _text(["time_s ", "tension_N"], _rows()),
    "empty_name": _text(["time_s", "", "tension_N"], [[a, "1", b] for a, b in _rows()]),
    "index_column": _text(["time_s", "tension_N"], [["1"] + r for r in _rows()]),
    "lone_cr": _text(["time_s", "tension_N"], _rows(), nl="\r"),
    "decimal_comma": _text(["time_s", "tension_N"],
                           [[a.replace(".", ","), b.replace(".", ",")] for a, b in _rows()],
                           sep=";"),
    "whitespace": _text(["time_s", "tension_N"], _rows(), sep=" "),
}


@pytest.mark.parametrize("name", sorted(PLAIN))
def test_plain_csv_reads_as_pandas_reads_it(tmp_path, monkeypatch, name):
    text, kw = PLAIN[name]
    enc = "latin-1" if name.startswith("latin1") else "utf-8"
    _check(tmp_path, monkeypatch, name, text, True, encoding=enc, **kw)


def test_plain_csv_values_and_outcomes(tmp_path, monkeypatch):
    """Not only equal to pandas: the values the text says (a few by hand)."""
    lc = _check(tmp_path, monkeypatch, "by_hand", PLAIN["negative_zero_and_steps"][0], True)
    assert lc.t_s.tolist() == [0.0, 0.005, 0.01, 0.02, 0.03]      # sorted, repeat dropped
    assert lc.tension_n.tolist() == [0.0, -12.5, 0.0, -0.0, 7.0]
    assert np.signbit(lc.tension_n).tolist() == [True, True, False, True, False]
    assert any("backwards 1 times" in w for w in lc.warnings)
    err = _check(tmp_path, monkeypatch, "units", *PLAIN["headerless_needs_units"][:1], True)
    assert err[0].__name__ == "InputError" and "no header row" in err[1]


@pytest.mark.parametrize("name", sorted(NOT_PLAIN))
def test_other_csv_forms_go_to_pandas(tmp_path, monkeypatch, name):
    _check(tmp_path, monkeypatch, name, NOT_PLAIN[name], False)


def test_plain_table_equals_pandas_read_csv_on_random_numbers(monkeypatch):
    """``_plain_table`` against ``pandas.read_csv(dtype=float64)`` on 200 000 random
    fields of every length up to 15 characters, their decimals changing from row to row
    (``np.loadtxt`` reads them): the same doubles, bit for bit."""
    import io

    import pandas as pd

    rng = np.random.default_rng(7)
    n = 100_000
    mag = 10.0 ** rng.integers(-6, 12, (n, 2))
    x = rng.uniform(-1.0, 1.0, (n, 2)) * mag
    dec = rng.integers(0, 12, (n, 2))
    cells = [[f"{v:.{d}f}" for v, d in zip(r, e)] for r, e in zip(x, dec)]
    cells = [[c if len(c) <= 15 else c[:15].rstrip(".") for c in r] for r in cells]
    text = "a,b\n" + "\n".join(",".join(r) for r in cells) + "\n"
    (names, table), loadtxt = _by_loadtxt(monkeypatch, text)
    ref = pd.read_csv(io.StringIO(text), dtype=np.float64).to_numpy()
    assert loadtxt and names == ["a", "b"] and table.shape == (n, 2)
    assert table.tobytes() == ref.tobytes()
    assert max(len(c) for r in cells for c in r) == 15


def _by_loadtxt(monkeypatch, text, sep=",", headerless=False):
    """``_plain_table`` of ``text`` and whether it called ``np.loadtxt`` (else its fixed-point
    reader read the numbers)."""
    calls = []
    real = np.loadtxt
    monkeypatch.setattr(lcmod.np, "loadtxt", lambda *a, **k: calls.append(1) or real(*a, **k))
    out = lcmod._plain_table(text, sep, headerless)
    monkeypatch.undo()
    return out, bool(calls)


def test_fixed_point_fields_equal_pandas_read_csv(monkeypatch):
    """Columns of fixed decimals (``%.{d}f``, d = 0 .. 12 a column, 1 to 15 characters, signs,
    leading zeros, ``.5``, ``-.5``, ``-0``) by the fixed-point reader: pandas' doubles bit
    for bit."""
    import io

    import pandas as pd

    rng = np.random.default_rng(11)
    n, decs = 60_000, [0, 1, 3, 4, 6, 9, 12, 2]
    cols = []
    for d in decs:
        x = rng.uniform(-1.0, 1.0, n) * 10.0 ** rng.integers(-3, 15 - d - 2, n)
        c = [f"{v:.{d}f}" for v in x]
        cols.append([v if len(v) <= 15 else f"{v[:1]}{v[-14:]}".replace("-", "") for v in c])
    cols[2][:4] = ["0.500", "-0.000", "007.250", "-12.000"]
    cols[1][:3] = [".5", "-.5", "-0.0"]
    cols[0][:2] = ["-0", "000000000000001"]
    text = "a,b,c,d,e,f,g,h\n" + "\n".join(",".join(r) for r in zip(*cols))
    (names, table), loadtxt = _by_loadtxt(monkeypatch, text)
    assert not loadtxt and table.shape == (n, len(decs))
    ref = pd.read_csv(io.StringIO(text), dtype=np.float64).to_numpy()
    assert table.tobytes() == ref.tobytes()
    assert table[0, 2] == 0.5 and np.signbit(table[1, 2]) and table[1, 1] == -0.5
    assert np.signbit(table[0, 0]) and table[1, 0] == 1.0


@pytest.mark.parametrize("rows, loadtxt", [
    ([["1.5", "2"], ["1.25", "3"]], True),         # decimals change down a column
    ([["1.5", "2"], ["1.5", "3."]], True),          # a dot in a column of integers
    ([["1.5", "2"], ["15", "3"]], True),            # a field without its dot
    ([["1.25", "2"], [".5", "3"]], True),           # a field shorter than its decimals
    ([["1.5", "-2"], ["1.5", "3"]], False),
    ([["1.5", "2"], ["1.5", "--3"]], None),         # no number: pandas' to read
    ([["1.5", "2"], ["1.5", "3-"]], None),
    ([["1.5", "2"], ["1.5", "-"]], None),
    ([["-1.5", "2"], ["1.5", "3"]], False),
])
def test_fixed_point_reader_leaves_the_others_to_loadtxt(monkeypatch, rows, loadtxt):
    text = _text(["a", "b"], rows)
    out, called = _by_loadtxt(monkeypatch, text)
    if loadtxt is None:
        assert out is None
        return
    import io

    import pandas as pd

    assert called == loadtxt
    assert out[1].tobytes() == pd.read_csv(io.StringIO(text), dtype=np.float64).to_numpy().tobytes()


def test_sample_load_cell_reads_as_pandas_reads_it(monkeypatch):
    """The tether sample (the benchmark flights' form: ``%.4f`` in two columns)."""
    p = SAMPLES / "tether" / "loadcell.csv"
    assert lcmod._plain_table(lcmod._read_text(p), ",", False) is not None
    _same(read_loadcell(p), _pandas_read(monkeypatch, p))


@pytest.mark.parametrize("path", real_params("peterkrull-quad/*.csv"))
def test_real_thrust_stand_csvs_read_as_pandas_reads_them(monkeypatch, path):
    """The real headerless thrust-stand files (17-digit times with exponents) go to pandas."""
    kw = {"time_unit": "s", "force_unit": "kgf"}
    text = lcmod._read_text(path)
    assert lcmod._plain_table(text, ",", True) is None
    _same(read_loadcell(path, **kw), _pandas_read(monkeypatch, path, **kw))
