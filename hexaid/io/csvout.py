"""Numeric tables out: fast CSV text (byte-identical to pandas' ``to_csv``) and Parquet.

``DataFrame.to_csv(float_format="%.6g")`` calls a Python formatter per value (about 5 µs
each: 60 s for a 60-minute d̂ table of 900 000 rows × 13 columns).  :func:`columns_to_csv`
gives the same text faster: ``%.Pg`` columns (the replay's) are formatted by whole-array
operations (:func:`hexaid.io.gformat.g_chars`, Python's characters; about 4× less CPU than
``%``) on two threads, other formats a block of rows per ``%`` operation (about 6× faster
than pandas) on two processes; :func:`frame_to_csv` sends any frame it cannot reproduce
exactly (non-float columns, names that need quoting) to pandas itself.

:func:`write_table` writes named columns as CSV (with the units in a JSON sidecar, so the
CSV itself stays a plain table that every reader parses) or as Parquet (the units in the
schema's field metadata), chosen by the file name.
"""

from __future__ import annotations

import functools
import json
import re
from pathlib import Path
from typing import Any, Mapping

import numpy as np

__all__ = ["frame_to_csv", "columns_to_csv", "write_table", "units_sidecar"]

_SPECIAL = set(',"\n\r')
_BLOCK_ROWS = 20_000        # rows per % operation (bounds the temporary tuple)
_PARALLEL_ROWS = 200_000    # from this many rows, two processes format half each
_VECTOR_ROWS = 16_384       # rows per whole-array block (its temporaries stay in the cache)
_G_FORMAT = re.compile(r"%\.([0-9]+)g\Z")


def frame_to_csv(df: Any, float_format: str = "%.6g") -> str:
    """``df.to_csv(index=False, float_format=float_format)``, fast for float tables.

    Parameters
    ----------
    df : pandas.DataFrame
        The table.
    float_format : str
        printf-style format of each float (pandas' ``float_format``).

    Returns
    -------
    str
        The CSV text: a header row of the column names, one line per row, ``\\n`` line
        ends (as pandas writes on this platform when it returns a string).
    """
    import os

    names = [str(c) for c in df.columns]
    fast = (os.linesep == "\n" and len(names) > 0
            and all(np.dtype(t).kind == "f" for t in df.dtypes)
            and df.columns.is_unique)
    text = None
    if fast:
        text = columns_to_csv(names, df.to_numpy(dtype=np.float64).T, float_format)
    return df.to_csv(index=False, float_format=float_format) if text is None else text


def columns_to_csv(names: list[str], columns: Any, formats: str | list[str] = "%.6g",
                   jobs: int | None = None) -> str | None:
    """CSV text of float columns, or None when it would differ from pandas' ``to_csv``.

    Parameters
    ----------
    names : list of str
        Column names (the header row).
    columns : sequence of (N,) float arrays
        The columns, in ``names``' order.
    formats : str or list of str
        printf-style format of each float, one for all columns or one per column.
    jobs : int, optional
        Threads (``%.Pg`` formats: :func:`hexaid.parallel.in_thread`) or processes (other
        formats: :func:`hexaid.parallel.run_tasks`) for long tables; the same text.

    Returns
    -------
    str or None
        ``pd.DataFrame(dict(zip(names, columns))).to_csv(index=False, float_format=...)``
        for a single format (one line per row, ``\\n`` line ends; NaN as an empty field);
        None when a name needs quoting or there are no columns.
    """
    data = _csv_bytes(names, columns, formats, jobs)
    return None if data is None else data.decode("utf-8")


def _csv_bytes(names: list[str], columns: Any, formats: str | list[str] = "%.6g",
               jobs: int | None = None) -> bytes | None:
    """:func:`columns_to_csv` as UTF-8 bytes (what :func:`write_table` writes)."""
    if not names or any(_SPECIAL & set(n) for n in names):
        return None
    fmts = [formats] * len(names) if isinstance(formats, str) else list(formats)
    from hexaid.io.gformat import MAX_PRECISION

    precs = [int(m.group(1)) if (m := _G_FORMAT.match(f)) else 0 for f in fmts]
    if all(1 <= p <= MAX_PRECISION for p in precs):
        return _g_csv(names, columns, fmts, precs, jobs)
    return _percent_csv(names, columns, fmts, jobs).encode("utf-8")


def _g_csv(names: list[str], columns: Any, fmts: list[str], precs: list[int],
           jobs: int | None) -> bytes:
    """The CSV of ``%.Pg`` columns by whole-array blocks, the second half of a long table
    in a thread (numpy's loops release the GIL)."""
    from hexaid.io.gformat import g_chars, g_width
    from hexaid.parallel import in_two_halves

    cols = [np.ascontiguousarray(c, dtype=np.float64) for c in columns]
    n = cols[0].shape[0] if cols else 0
    widths = [g_width(p) for p in precs]
    starts = np.cumsum([0] + [w + 1 for w in widths])       # each column, then , or \n
    total = int(starts[-1])

    def rows(s: int) -> bytes:          # the CSV text of rows [s, s + _VECTOR_ROWS)
        e = min(s + _VECTOR_ROWS, n)
        text = np.empty((e - s, total), dtype=np.uint8)
        keep = np.empty((e - s, total), dtype=bool)
        for k, (c, p, w) in enumerate(zip(cols, precs, widths)):
            o = int(starts[k])
            block = text[:, o:o + w]
            _, lo, hi, fb = g_chars(c[s:e], p, out=block)
            for i in np.flatnonzero(fb):        # exponent notation, inf: Python's %
                b_ = (fmts[k] % float(c[s + i])).encode("ascii")
                block[i, :len(b_)] = np.frombuffer(b_, dtype=np.uint8)
                lo[i], hi[i] = 0, len(b_)
            keep[:, o:o + w] = _spans(w)[lo * (w + 1) + hi]
            text[:, o + w] = ord(",") if k < len(cols) - 1 else ord("\n")
            keep[:, o + w] = True
        return np.compress(keep.ravel(), text.ravel()).tobytes()

    head = [(",".join(names) + "\n").encode("utf-8")]
    blocks = range(0, n, _VECTOR_ROWS)
    if n >= _PARALLEL_ROWS:
        return b"".join(head + in_two_halves(blocks, rows, jobs))
    return b"".join(head + [rows(s) for s in blocks])


@functools.lru_cache(maxsize=None)
def _spans(w: int) -> np.ndarray:
    """``[lo * (w + 1) + hi, c]``: whether column ``c`` lies in ``[lo, hi)``, for
    ``0 <= lo, hi <= w`` (the characters a field keeps of its block)."""
    lo, hi = np.divmod(np.arange((w + 1) ** 2), w + 1)
    c = np.arange(w)
    return (c >= lo[:, None]) & (c < hi[:, None])


def _percent_csv(names: list[str], columns: Any, fmts: list[str], jobs: int | None) -> str:
    """The CSV of any printf formats, a block of rows per ``%`` operation."""
    arr = np.column_stack([np.asarray(c, dtype=np.float64) for c in columns])
    has_nan = bool(np.isnan(arr).any())
    # one % operation per block of rows (the format string repeated row by row)
    row = ",".join(fmts) + "\n"

    def rows(a: int, b: int):
        def text() -> str:
            out = []
            for s in range(a, b, _BLOCK_ROWS):
                block = arr[s:min(s + _BLOCK_ROWS, b)]
                t = (row * block.shape[0]) % tuple(block.ravel().tolist())
                # pandas writes NaN as an empty field; a formatted number holds "nan" only
                # as NaN
                out.append(t.replace("nan", "") if has_nan else t)
            return "".join(out)
        return text

    n = arr.shape[0]
    if n >= _PARALLEL_ROWS:     # halves on two processes (the same text)
        from hexaid.parallel import run_tasks

        parts = run_tasks([rows(0, n // 2), rows(n // 2, n)], jobs)
    else:
        parts = [rows(0, n)()]
    return "".join([",".join(names) + "\n"] + parts)


def units_sidecar(path: str | Path) -> Path:
    """The units file written beside a CSV table: ``d.csv`` -> ``d.units.json``."""
    path = Path(path)
    return path.with_name(path.stem + ".units.json") if path.suffix else \
        path.with_name(path.name + ".units.json")


def write_table(path: str | Path, columns: Mapping[str, np.ndarray],
                units: Mapping[str, tuple[str, str]], meta: Mapping[str, Any] | None = None,
                formats: Mapping[str, str] | None = None) -> list[Path]:
    """Write named float columns as CSV or Parquet (by ``path``'s suffix), atomically.

    Parameters
    ----------
    path : str or Path
        ``*.parquet`` (or ``*.pq``): Parquet, one float64 column per entry, each field's
        metadata ``unit`` and ``description``, the schema's metadata ``hexaid`` = JSON of
        ``meta``.  Anything else: CSV (header row of the names; ``formats`` per column,
        default ``%.6g``) and the sidecar :func:`units_sidecar` (JSON: ``columns`` ->
        ``{"unit", "description"}`` in column order, plus ``meta``).
    columns : mapping of str -> (N,) array
        The table, in column order.
    units : mapping of str -> (unit, description)
        Unit and meaning of every column.
    meta : mapping, optional
        What the table was computed from (JSON-serialisable).
    formats : mapping of str -> str, optional
        CSV number format of some columns (printf style).

    Returns
    -------
    list of Path
        The files written (the table first).
    """
    from hexaid.io.atomic import atomic_write_bytes, atomic_write_text

    path = Path(path)
    names = list(columns)
    meta = dict(meta or {})
    if path.suffix.lower() in (".parquet", ".pq"):
        import pyarrow as pa
        import pyarrow.parquet as pq

        fields = [pa.field(n, pa.float64(), metadata={"unit": units[n][0],
                                                      "description": units[n][1]})
                  for n in names]
        schema = pa.schema(fields, metadata={"hexaid": json.dumps(meta)})
        arrays = [np.ascontiguousarray(columns[n], dtype=np.float64) for n in names]
        # from the buffers: pa.array() would import pandas to check for a pandas object
        table = pa.Table.from_arrays([pa.Array.from_buffers(pa.float64(), a.size,
                                                            [None, pa.py_buffer(a)])
                                      for a in arrays], schema=schema)
        buf = pa.BufferOutputStream()
        pq.write_table(table, buf)
        atomic_write_bytes(path, buf.getvalue().to_pybytes())
        return [path]
    fmts = [(formats or {}).get(n, "%.6g") for n in names]
    data = _csv_bytes(names, [columns[n] for n in names], fmts)
    if data is None:
        raise ValueError(f"column names that need quoting in a CSV: {names}")
    atomic_write_bytes(path, data)
    side = units_sidecar(path)
    doc = {"table": path.name, "columns": {n: {"unit": units[n][0], "description": units[n][1]}
                                           for n in names}, **meta}
    atomic_write_text(side, json.dumps(doc, indent=2, ensure_ascii=False) + "\n")
    return [path, side]
