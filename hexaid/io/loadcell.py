"""Load-cell CSV importer: :func:`read_loadcell` -> :class:`LoadCell` (newtons, seconds).

A load-cell file (DESIGN.md) is a CSV with a time column and either one force column
(tether tension) or three (``Fx, Fy, Fz`` in NED).  Columns and units are found from the
header names:

* time: ``time``, ``timestamp``, ``t``, ``stamp``, ``elapsed`` ... with the unit as a
  suffix (``time_ms``, ``time_us``), in brackets or parentheses (``time [ms]``,
  ``t (s)``); units ``s``, ``ms``, ``us``/``µs``, ``ns``;
* force: ``force``, ``tension``, ``load``, ``thrust``, ``weight``, ``reading`` (one
  column), or ``fx, fy, fz`` / ``force_x ...`` / ``fn, fe, fd`` (three), with units
  ``N``, ``kN``, ``mN``, ``kgf`` (``kg``: a scale's reading in kilograms is kilogram-force),
  ``gf``/``g``, ``lbf``/``lb``.

A named column without a unit is taken as SI (seconds, newtons) with a warning.  A file
without a header row needs explicit units (``time_unit`` and ``force_unit``): it is refused
rather than guessed.  Non-numeric rows are dropped with a warning (an error when most rows
are bad), repeated timestamps are dropped, a few backward time steps are sorted out with a
warning and many are an error.
"""

from __future__ import annotations

import io
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from hexaid.errors import InputError, LogFormatError, notice
from hexaid.io.flight import find_gaps
from hexaid.io.timecheck import breaks, longest_run

__all__ = ["LoadCell", "read_loadcell", "TIME_UNITS_S", "FORCE_UNITS_N"]

#: time unit -> seconds per unit
TIME_UNITS_S: dict[str, float] = {
    "s": 1.0, "sec": 1.0, "secs": 1.0, "second": 1.0, "seconds": 1.0,
    "ms": 1e-3, "msec": 1e-3, "millis": 1e-3,
    "us": 1e-6, "µs": 1e-6, "μs": 1e-6, "usec": 1e-6, "micros": 1e-6,
    "ns": 1e-9, "nsec": 1e-9,
}
#: force unit -> newtons per unit (kg and g read as kilogram-/gram-force)
FORCE_UNITS_N: dict[str, float] = {
    "n": 1.0, "newton": 1.0, "newtons": 1.0, "kn": 1e3, "mn": 1e-3,
    "kgf": 9.80665, "kg": 9.80665, "kp": 9.80665,
    "gf": 9.80665e-3, "g": 9.80665e-3, "grams": 9.80665e-3,
    "lbf": 4.4482216152605, "lb": 4.4482216152605, "lbs": 4.4482216152605,
}
_TIME_NAMES = ("time", "timestamp", "t", "stamp", "elapsed", "timestamps")
_TENSION_NAMES = ("tension", "force", "load", "thrust", "weight", "reading", "mass", "f")
# ("force_n", "f_n" would read as newtons: NED axes are spelt fn, fe, fd)
_AXES = (("fx", "fy", "fz"), ("force_x", "force_y", "force_z"), ("f_x", "f_y", "f_z"),
         ("fn", "fe", "fd"))
_MAX_BAD_FRACTION = 0.5
_MAX_BACKWARD_FRACTION = 0.01


@dataclass(frozen=True)
class LoadCell:
    """A load-cell record in SI units.

    Attributes
    ----------
    t_s : ndarray (N,) [s, on the load cell's own clock]
        Strictly increasing sample times.
    tension_n : ndarray (N,) [N] or None
        Tether tension (a one-axis cell).
    force_ned_n : ndarray (N, 3) [N, NED] or None
        Force vector (a three-axis cell).
    source : Path
        The CSV file.
    columns : dict[str, str]
        Role (``time``, ``tension`` or ``fx``, ``fy``, ``fz``) -> column it was read from.
    units : dict[str, str]
        ``{"time": unit, "force": unit}`` as detected or given.
    warnings : list[str]
        What the import dropped or assumed.
    """

    t_s: np.ndarray
    tension_n: np.ndarray | None
    force_ned_n: np.ndarray | None
    source: Path
    columns: dict[str, str] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def rate_hz(self) -> float:
        """Median sample rate [Hz]."""
        dt = np.diff(self.t_s)
        return float(1.0 / np.median(dt)) if dt.size else 0.0

    @property
    def is_3axis(self) -> bool:
        """True for a three-axis cell (``force_ned_n`` set)."""
        return self.force_ned_n is not None

    def summary(self) -> dict:
        """Plain-data description (``hexaid info`` on a CSV): counts, rate, columns, ranges."""
        out = {
            "format": "loadcell",
            "path": str(self.source),
            "duration_s": float(self.t_s[-1] - self.t_s[0]) if len(self) else 0.0,
            "count": len(self),
            "rate_hz": self.rate_hz,
            "columns": dict(self.columns),
            "units": dict(self.units),
        }
        for key, v in (("tension_n", self.tension_n), ("force_ned_n", self.force_ned_n)):
            if v is not None:
                out[key] = {"min": np.min(v, axis=0).tolist(), "max": np.max(v, axis=0).tolist(),
                            "mean": np.mean(v, axis=0).tolist()}
        out["warnings"] = list(self.warnings)
        return out

    def to_pandas(self):
        """The record as a DataFrame indexed by ``t_s`` [s]: ``tension_n`` or ``f_n, f_e, f_d``."""
        import pandas as pd

        if self.force_ned_n is not None:
            cols = {f"f{a}_n": self.force_ned_n[:, i] for i, a in enumerate("ned")}
        else:
            cols = {"tension_n": self.tension_n}
        return pd.DataFrame(cols, index=pd.Index(self.t_s, name="t_s"))


# --------------------------------------------------------------------------- header names

_UNIT_RE = re.compile(r"^(?P<base>.*?)\s*[\[(](?P<unit>[^\])]*)[\])]\s*$")


def _norm_unit(u: str) -> str:
    return u.strip().replace("μ", "µ").lower()


def _split_header(name: str) -> tuple[str, str | None]:
    """``"time [ms]"`` -> ``("time", "ms")``; ``"force_N"`` -> ``("force", "n")``."""
    raw = name.strip()
    m = _UNIT_RE.match(raw)
    if m:
        return m.group("base").strip().lower().replace(" ", "_"), _norm_unit(m.group("unit"))
    low = raw.lower().replace(" ", "_")
    for sep in ("_", "-", " "):
        if sep in low:
            base, unit = low.rsplit(sep, 1)
            unit = _norm_unit(unit)
            if base and (unit in TIME_UNITS_S or unit in FORCE_UNITS_N):
                return base, unit
    return low, None


def _scale(unit: str, table: dict[str, float], what: str, path: Path) -> float:
    u = _norm_unit(unit)
    if u not in table:
        raise InputError(f"unknown {what} unit '{unit}' (known: "
                         f"{', '.join(sorted(set(table)))})", path=path)
    return table[u]


def _seen(columns: Sequence[str]) -> str:
    names = [str(c)[:30] for c in columns[:12]]
    more = f", ... ({len(columns)} columns)" if len(columns) > 12 else ""
    return ", ".join(repr(" ".join(n.split())) for n in names) + more


# --------------------------------------------------------------------------- reading


def _read_text(path: Path) -> str:
    from hexaid.io.paths import check_input_file, check_not_mostly_zeros

    check_input_file(path, "load-cell file")
    check_not_mostly_zeros(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputError("load-cell file not found", path=path) from None
    except IsADirectoryError:
        raise InputError("is a folder, not a load-cell CSV", path=path) from None
    if b"\x00" in raw[:4096]:
        raise LogFormatError("not a text CSV (binary data)", path=path)
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _lines(text: str):
    """The lines of ``text``, lazily (a large file is not split at once)."""
    start = 0
    while start < len(text):
        end = text.find("\n", start)
        if end < 0:
            end = len(text)
        yield text[start:end].rstrip("\r")
        start = end + 1


def _float_columns(text: str, read_kw: dict, positions: list[int], names: list[str]
                   ) -> dict[str, np.ndarray] | None:
    """The columns at ``positions`` parsed as float64 by pandas' C reader, or None when
    any cell is not a plain number or a row is ragged."""
    import pandas as pd

    if read_kw.get("engine") != "c":
        return None
    try:
        df = pd.read_csv(io.StringIO(text), usecols=positions, dtype=np.float64, **read_kw)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, ValueError, TypeError):
        return None
    out = {}
    cols = list(df.columns)
    for pos, name in zip(positions, names):
        out[name] = df[cols[sorted(positions).index(pos)]].to_numpy(np.float64)
    return out


#: the longest field the plain reader (:func:`_plain_table`) takes [characters]: at most 15
#: digits, an integer below 2**53 that pandas' converter holds exactly before it divides by
#: the exact power of ten, so its double is the correctly rounded one, as numpy's
_PLAIN_MAX_FIELD = 15


def _plain_table(text: str, sep: str | None, headerless: bool
                 ) -> tuple[list[str], np.ndarray] | None:
    """The column names and values of a plain CSV, read by numpy's C reader without pandas
    (whose import alone is about 0.35 CPU-s, issue 18), or None when it is not plain.

    Plain: the first line is the header (names without quotes, ``#``, surrounding spaces or
    repeats) or, ``headerless``, the first data row; then rows of exactly as many fields,
    each of 1 to :data:`_PLAIN_MAX_FIELD` digits, ``.`` and ``-``, separated by ``sep``
    (``,``, ``;`` or a tab) and ended by newlines (``\\r\\n`` too), at least one row, every
    field a number to numpy's ``loadtxt`` (``1-2``, ``1.2.3``, ``-`` are not, to pandas
    either; ``.5``, ``5.`` are, to both).  pandas reads such a file (:func:`_text_frame`,
    :func:`_float_columns`) without an error, a comment, a blank row or a missing cell,
    under the same names, and each of its fields to the double ``loadtxt`` reads, the
    correctly rounded one, bit for bit (tests/test_loadcell_plain.py, against pandas);
    columns of fixed decimals by :func:`_fixed_point_table` instead (the same doubles: 0.06
    against loadtxt's 0.17-0.19 CPU-s for the benchmark's 361 000 rows).  Anything else is
    pandas' to read.

    Returns
    -------
    columns : list of str
        The names as :func:`read_loadcell` takes them from pandas (``"0"``, ``"1"`` ... when
        ``headerless``).
    table : ndarray (rows, columns) float64
        The values in file order.
    """
    if sep is None:
        return None
    nl = text.find("\n")
    line0 = (text if nl < 0 else text[:nl]).removesuffix("\r")
    names = line0.split(sep)
    if headerless:
        names, data = [str(i) for i in range(len(names))], text
    elif (any(c in line0 for c in '"#\r') or len(set(names)) < len(names)
          or any(not n or n != n.strip() for n in names)):
        return None
    else:
        data = "" if nl < 0 else text[nl + 1:]
    if "\r" in data:
        if data.count("\r") != data.count("\r\n"):
            return None
        data = data.replace("\r\n", "\n")
    if not data:
        return None
    if not data.endswith("\n"):
        data += "\n"
    try:
        raw = data.encode("ascii")
    except UnicodeEncodeError:
        return None
    if raw.translate(None, b"0123456789.-\n" + sep.encode()):    # another character
        return None
    b = np.frombuffer(raw, np.uint8)
    ends = np.flatnonzero((b == ord(sep)) | (b == 10))
    width = np.diff(ends, prepend=-1) - 1
    if ends.size % len(names) or width.min() < 1 or width.max() > _PLAIN_MAX_FIELD:
        return None
    ender = b[ends].reshape(-1, len(names))
    if not ((ender[:, :-1] == ord(sep)).all() and (ender[:, -1] == 10).all()):
        return None
    table = _fixed_point_table(b, ends, width, len(names))
    if table is not None:
        return names, table
    try:
        table = np.loadtxt(io.StringIO(data), dtype=np.float64, delimiter=sep, comments=None,
                           ndmin=2)
    except ValueError:
        return None
    return (names, table) if table.shape == ender.shape else None


#: ``_ZEROS``: eight ASCII '0'; ``_KEEP[k, z]``: the bits of word ``k`` of a 16-byte window
#: (two little-endian words, ``0`` its first 8 bytes) past the window's first ``z`` bytes,
#: ``_FILL[k, z]`` ASCII '0' in the others
_ZEROS = np.uint64(0x3030303030303030)
_KEEP = np.array([[((1 << 64) - 1) ^ ((1 << 8 * min(max(z - 8 * k, 0), 8)) - 1) for z in range(17)]
                  for k in range(2)], dtype=np.uint64)
_FILL = _ZEROS & ~_KEEP
_POW10 = np.array([10.0 ** k for k in range(_PLAIN_MAX_FIELD + 1)])     # exact doubles
_POW10_INT = np.array([10 ** k for k in range(_PLAIN_MAX_FIELD + 1)], dtype=np.uint64)


def _digits8(x: np.ndarray) -> np.ndarray:
    """The integers that words of eight ASCII digits (the first digit in the low byte) spell
    (SWAR: pairs, then fours, then eights)."""
    x = x - _ZEROS
    x = (x * np.uint64(10) + (x >> np.uint64(8))) & np.uint64(0x00FF00FF00FF00FF)
    x = (x * np.uint64(100) + (x >> np.uint64(16))) & np.uint64(0x0000FFFF0000FFFF)
    return (x * np.uint64(10000) + (x >> np.uint64(32))) & np.uint64(0xFFFFFFFF)


def _fixed_point_table(b: np.ndarray, ends: np.ndarray, width: np.ndarray, ncols: int
                       ) -> np.ndarray | None:
    """The values of :func:`_plain_table`'s fields (bytes ``b``, terminators at ``ends``,
    ``width`` characters each, ``ncols`` to a row) when each column has the same number of
    decimals throughout (the first row's: ``%.4f`` and the like), or None.

    Each field is read as pandas' converter reads it: its digits as one integer ``M``
    (exact: at most 15 digits), divided by ``10**decimals`` (exact), the correctly rounded
    quotient, negated after a leading ``-``; the integers by eight digits at a time from the
    16 bytes before the field's end.  A dot anywhere else, a minus not first in its field or
    a field without a digit (``-``) leaves the file to ``np.loadtxt``, as does a big-endian
    machine."""
    if sys.byteorder != "little":
        return None
    dec = np.zeros(ncols, np.int64)              # the first row's decimals, column by column
    for c in range(ncols):
        field = b[ends[c] - width[c]:ends[c]].tobytes()
        dec[c] = width[c] - 1 - field.index(b".") if b"." in field else 0
    by_col = ends.reshape(-1, ncols)
    wid = width.reshape(-1, ncols)
    n_dots = 0
    for c in np.flatnonzero(dec):               # each field's dot where the first row's is
        if wid[:, c].min() <= dec[c] or not (b[by_col[:, c] - dec[c] - 1] == ord(".")).all():
            return None
        n_dots += by_col.shape[0]
    neg = b[ends - width] == ord("-")
    d = np.tile(dec, by_col.shape[0])
    if (int(np.count_nonzero(b == ord("."))) != n_dots
            or int(np.count_nonzero(b == ord("-"))) != int(np.count_nonzero(neg))
            or (width - neg - (d > 0) < 1).any()):
        return None
    # the 16 bytes before each field's end, the ones before its first digit and its dot '0'
    win = np.lib.stride_tricks.sliding_window_view(np.concatenate([np.full(16, 48, np.uint8), b]),
                                                   16)[ends]
    for c in np.flatnonzero(dec):
        win.reshape(-1, ncols, 16)[:, c, 15 - dec[c]] = ord("0")
    words = win.view(np.uint64)
    lead = 16 - width
    lead += neg                                 # the bytes before the first digit
    for k in range(2):
        words[:, k] &= _KEEP[k][lead]
        words[:, k] |= _FILL[k][lead]
    v = _digits8(words[:, 0]) * np.uint64(10 ** 8) + _digits8(words[:, 1])
    r = v % _POW10_INT[d]                       # the dot's '0' sits above the decimals
    m = np.where(d > 0, (v - r) // np.uint64(10) + r, v)
    out = m.astype(np.float64) / _POW10[d]
    np.negative(out, out=out, where=neg)
    return out.reshape(-1, ncols)


def _delimiter(line: str) -> str | None:
    for sep in (",", ";", "\t"):
        if sep in line:
            return sep
    return None  # whitespace


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _header(text: str, path: Path) -> tuple[list[str], bool, dict]:
    """The first line's fields, whether it is data (no header), and the pandas read options.

    Parameters
    ----------
    text : str
        The whole CSV text.
    path : Path
        The file, for error messages.

    Returns
    -------
    first : list of str
        The first non-comment line split into fields.
    headerless : bool
        True when every field of that line is a number.
    read_kw : dict
        Keyword arguments for ``pandas.read_csv`` (separator, header row, engine).
    """
    line0 = next((ln for ln in _lines(text) if ln.strip() and not ln.lstrip().startswith("#")),
                 None)
    if line0 is None:
        raise LogFormatError("empty load-cell file", path=path)
    sep = _delimiter(line0)
    first = [f.strip().strip('"') for f in (line0.split(sep) if sep else line0.split())]
    headerless = all(_is_number(f) for f in first if f != "")
    read_kw = dict(sep=sep if sep else r"\s+", header=None if headerless else 0, comment="#",
                   skipinitialspace=True, engine="python" if not sep else "c",
                   skip_blank_lines=True, keep_default_na=False)
    return first, headerless, read_kw


def _text_frame(text: str, read_kw: dict, first: list[str], path: Path, nrows: int | None = None):
    """The CSV as a DataFrame of strings (``nrows`` rows, or all); an unreadable file is a
    :class:`LogFormatError` naming the first line."""
    import pandas as pd

    try:
        return pd.read_csv(io.StringIO(text), dtype=str, nrows=nrows, **read_kw)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, ValueError) as exc:
        msg = " ".join(str(exc).split())
        raise LogFormatError(f"not a readable CSV ({msg}; first line: {_seen(first)})",
                             path=path) from None


def _resolve(col: str | int, role: str, columns: list[str], path: Path) -> str:
    """The column named (exactly, then case-insensitively) or indexed by ``col``."""
    if isinstance(col, (int, np.integer)) and not isinstance(col, bool):
        if not 0 <= int(col) < len(columns):
            raise InputError(f"{role} column index {col} out of range; columns: "
                             f"{_seen(columns)}", path=path)
        return columns[int(col)]
    if col in columns:
        return str(col)
    low = {c.lower(): c for c in columns}
    if str(col).lower() in low:
        return low[str(col).lower()]
    raise InputError(f"no {role} column '{col}'; columns: {_seen(columns)}", path=path)


def _time_column(columns: list[str], parsed: dict, time_col, headerless: bool, path: Path) -> str:
    """The time column: given, the first of a headerless file, or the first time-like name."""
    if time_col is not None:
        return _resolve(time_col, "time", columns, path)
    if headerless:
        return columns[0]
    cands = [c for c in columns if parsed[c][0] in _TIME_NAMES
             or parsed[c][0].startswith("time")]
    if not cands:
        raise LogFormatError(f"cannot find a time column (columns: {_seen(columns)}); "
                             "pass time_col / --time-col", path=path)
    return cands[0]


def _named_force_columns(columns: list[str], rest: list[str], parsed: dict, path: Path) -> list[str]:
    """The force columns found by header name: three NED axes, else one tension column."""
    bases = {parsed[c][0]: c for c in rest}
    for axes in _AXES:
        if all(a in bases for a in axes):
            return [bases[a] for a in axes]
    one = [c for c in rest if parsed[c][0] in _TENSION_NAMES
           or parsed[c][0].startswith(("force", "tension"))]
    if len(one) > 1:
        raise LogFormatError(f"several force columns ({_seen(one)}); pass force_cols "
                             f"(columns: {_seen(columns)})", path=path)
    if not one:
        raise LogFormatError(f"cannot find a force column: expected tension/force or "
                             f"Fx, Fy, Fz (columns: {_seen(columns)}); pass force_cols / "
                             "--force-col", path=path)
    return one


def _force_columns(columns: list[str], parsed: dict, tcol: str, force_cols, headerless: bool,
                   path: Path) -> list[str]:
    """The tension column or the ``Fx, Fy, Fz`` columns: given, the rest of a headerless
    file, or found by name."""
    rest = [c for c in columns if c != tcol]
    if force_cols is not None:
        fl = [force_cols] if isinstance(force_cols, (str, int, np.integer)) else list(force_cols)
        if len(fl) not in (1, 3):
            raise InputError(f"force_cols needs 1 (tension) or 3 (Fx, Fy, Fz) columns, got "
                             f"{len(fl)}", path=path)
        return [_resolve(c, "force", columns, path) for c in fl]
    if headerless:
        if len(rest) in (1, 3):
            return rest
        raise LogFormatError(f"headerless CSV with {len(columns)} columns: pass time_col and "
                             "force_cols", path=path)
    return _named_force_columns(columns, rest, parsed, path)


def _units(columns: list[str], parsed: dict, tcol: str, fcols: list[str], time_unit, force_unit,
           headerless: bool, path: Path, warnings: list[str]) -> tuple[str, bool, str]:
    """The time and force units (given, else from the header, else SI with a warning).

    Returns
    -------
    t_unit : str
        Time unit name.
    t_assumed : bool
        True when seconds were assumed for want of a unit.
    f_unit : str
        Force unit name.
    """
    if headerless and (time_unit is None or force_unit is None):
        missing = " and ".join(n for n, v in (("time_unit", time_unit),
                                              ("force_unit", force_unit)) if v is None)
        raise InputError(f"CSV has no header row ({len(columns)} unnamed columns), so its units "
                         f"are unknown: pass {missing} (e.g. time_unit='s', force_unit='kgf')",
                         path=path)
    t_unit = time_unit or parsed[tcol][1]
    t_assumed = t_unit is None
    if t_assumed:
        t_unit = "s"
        warnings.append(notice("unit-assumed", f"time column '{tcol}' has no unit: assumed "
                               "seconds", channel="load cell"))
    f_units = {parsed[c][1] for c in fcols}
    if force_unit is not None:
        f_unit = force_unit
    elif len(f_units - {None}) > 1:
        raise LogFormatError(f"force columns have different units ({_seen(fcols)})", path=path)
    elif f_units == {None}:
        f_unit = "N"
        warnings.append(notice("unit-assumed", f"force column(s) {_seen(fcols)} have no unit: "
                               "assumed newtons", channel="load cell"))
    else:
        f_unit = next(u for u in f_units if u is not None)
    return t_unit, t_assumed, f_unit


def _numbers(text: str, read_kw: dict, first: list[str], columns: list[str], used: list[str],
             headerless: bool, path: Path) -> dict[str, np.ndarray]:
    """The ``used`` columns as float64 (NaN where a cell is not a number).

    One typed read of the used columns; any odd cell or row (text, empty, ragged) falls back
    to the text read, which names the problem or lets the caller drop the rows it cannot use.
    """
    import pandas as pd

    num = _float_columns(text, read_kw, [columns.index(c) for c in used], used)
    if num is None:
        df = _text_frame(text, read_kw, first, path)
        df.columns = [str(i) for i in range(df.shape[1])] if headerless else \
            [str(c).strip() for c in df.columns]
        num = {c: pd.to_numeric(df[c].str.strip(), errors="coerce").to_numpy(np.float64)
               for c in used}
    return num


def _numeric_rows(num: dict[str, np.ndarray], tcol: str, fcols: list[str], path: Path,
                  warnings: list[str]) -> np.ndarray:
    """Mask of the rows whose time and force cells are all finite; too many bad rows is an error."""
    ok = np.isfinite(num[tcol])
    for c in fcols:
        ok &= np.isfinite(num[c])
    n_bad = int((~ok).sum())
    if n_bad:
        if n_bad > _MAX_BAD_FRACTION * ok.size or ok.sum() < 2:
            raise LogFormatError(f"{n_bad} of {ok.size} rows are not numeric in columns "
                                 f"{_seen([tcol] + fcols)}", path=path)
        first_bad = int(np.flatnonzero(~ok)[0])
        warnings.append(notice("samples-dropped", f"dropped {n_bad} rows with non-numeric or "
                               f"missing values (first at data row {first_bad + 1})",
                               channel="load cell"))
    return ok


def _clean_time(t: np.ndarray, f: np.ndarray, tcol: str, t_assumed: bool, path: Path,
                warnings: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Samples sorted, repeated times dropped and cut to the longest stretch without a jump.

    Parameters
    ----------
    t : ndarray (N,) [s]
        Sample times as read.
    f : ndarray (N, 1 or 3) [N]
        Forces as read.
    tcol : str
        Time column name, for messages.
    t_assumed : bool
        True when the time unit was assumed (steps over 1 s are then refused).
    path : Path
        The file, for error messages.
    warnings : list of str
        Appended to: what was sorted, dropped or cut, and the gaps left.

    Returns
    -------
    t, f : ndarray
        Strictly increasing times [s] and their forces [N].
    """
    if t.size < 2:
        raise LogFormatError("fewer than two numeric rows", path=path)
    dt = np.diff(t)
    if t_assumed and np.median(np.abs(dt)) > 1.0:
        raise InputError(f"time column '{tcol}' has no unit and its steps (median "
                         f"{np.median(np.abs(dt)):.4g}) do not look like seconds: pass time_unit "
                         "(s, ms, us, ns)", path=path)
    back = int((dt < 0).sum())
    if back:
        if back > max(_MAX_BACKWARD_FRACTION * t.size, 1):
            raise LogFormatError(f"time column '{tcol}' runs backwards {back} times (a clock "
                                 "reset or concatenated records?)", path=path)
        order = np.argsort(t, kind="stable")
        t, f = t[order], f[order]
        warnings.append(notice("time-backwards", f"time column '{tcol}' ran backwards {back} "
                               "times: samples sorted", channel="load cell"))
    keep = np.concatenate([[True], np.diff(t) > 0])
    if not keep.all():
        warnings.append(notice("samples-dropped", f"dropped {int((~keep).sum())} rows with "
                               "repeated timestamps", channel="load cell"))
        t, f = t[keep], f[keep]
    jumps = breaks(t)
    if jumps.size:   # never grid the load cell across a jump of its clock
        a, z = longest_run(t)
        gap = float(np.max(np.diff(t)[jumps]))
        warnings.append(notice("time-jump", f"time column '{tcol}' jumps {jumps.size} time(s) "
                               f"(largest {gap:.6g} s): kept the longest stretch without a "
                               f"jump, {t[a]:.3f}-{t[z - 1]:.3f} s ({z - a} of {t.size} samples)",
                               channel="load cell", seconds=float(t[a])))
        t, f = t[a:z], f[a:z]
        if t.size < 2:
            raise LogFormatError(f"time column '{tcol}' has no two samples without a jump",
                                 path=path)
    find_gaps("load cell", t, warnings)
    return t, f


def read_loadcell(
    path: str | Path,
    time_col: str | int | None = None,
    force_cols: str | int | Sequence[str | int] | None = None,
    time_unit: str | None = None,
    force_unit: str | None = None,
) -> LoadCell:
    """Read a load-cell CSV into newtons and seconds.

    Parameters
    ----------
    path : str or Path
        The CSV file (header row recommended; ``#`` starts a comment).
    time_col : str or int, optional
        Time column name (or 0-based index); default detected from the header.
    force_cols : str, int or sequence of 1 or 3 of them, optional
        The tension column, or the ``Fx, Fy, Fz`` (NED) columns; default detected.
    time_unit : str, optional
        ``s``, ``ms``, ``us``/``µs``, ``ns``; overrides the header's unit.
    force_unit : str, optional
        ``N``, ``kN``, ``mN``, ``kgf``/``kg``, ``gf``/``g``, ``lbf``/``lb``; overrides the header.

    Returns
    -------
    LoadCell
        ``t_s`` [s, load-cell clock], ``tension_n`` [N] or ``force_ned_n`` [N, NED].

    Raises
    ------
    LogFormatError
        The file cannot be interpreted (no time/force column found, too few numeric rows,
        time running backwards); the message lists the columns seen.
    InputError
        A given column or unit does not exist, or a headerless file lacks explicit units.

    Examples
    --------
    >>> lc = read_loadcell("tether.csv")            # "time [ms]", "tension [kgf]"   doctest: +SKIP
    >>> lc.tension_n[:2]                                                         # doctest: +SKIP
    array([9.80665, 19.6133])
    """
    path = Path(path)
    text = _read_text(path)
    first, headerless, read_kw = _header(text, path)
    warnings: list[str] = []
    plain = _plain_table(text, read_kw["sep"] if read_kw["engine"] == "c" else None, headerless)
    if plain is not None:
        columns = plain[0]
    else:   # the header and a few rows first (columns and units); the numbers below
        df = _text_frame(text, read_kw, first, path, nrows=64)
        if headerless:
            df.columns = [str(i) for i in range(df.shape[1])]
        columns = [str(c).strip() for c in df.columns]
        if df.shape[0] == 0:
            raise LogFormatError(f"no data rows (columns: {_seen(columns)})", path=path)
    parsed = {c: _split_header(c) for c in columns}
    tcol = _time_column(columns, parsed, time_col, headerless, path)
    fcols = _force_columns(columns, parsed, tcol, force_cols, headerless, path)
    t_unit, t_assumed, f_unit = _units(columns, parsed, tcol, fcols, time_unit, force_unit,
                                       headerless, path, warnings)
    t_scale = _scale(t_unit, TIME_UNITS_S, "time", path)
    f_scale = _scale(f_unit, FORCE_UNITS_N, "force", path)

    if plain is not None:
        num = {c: plain[1][:, columns.index(c)] for c in [tcol] + fcols}
    else:
        num = _numbers(text, read_kw, first, columns, [tcol] + fcols, headerless, path)
    ok = _numeric_rows(num, tcol, fcols, path, warnings)
    t = num[tcol][ok] * t_scale
    f = np.stack([num[c][ok] for c in fcols], axis=1) * f_scale
    t, f = _clean_time(t, f, tcol, t_assumed, path, warnings)

    roles = {"time": tcol}
    if len(fcols) == 3:
        roles.update(fx=fcols[0], fy=fcols[1], fz=fcols[2])
    else:
        roles["tension"] = fcols[0]
    return LoadCell(
        t_s=t,
        tension_n=f[:, 0].copy() if len(fcols) == 1 else None,
        force_ned_n=f if len(fcols) == 3 else None,
        source=path,
        columns=roles,
        units={"time": t_unit, "force": f_unit},
        warnings=warnings,
    )
