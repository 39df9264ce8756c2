"""Fast CSV text of numeric tables, byte-identical to pandas' ``to_csv``.

``DataFrame.to_csv(float_format="%.6g")`` calls a Python formatter per value (about 5 µs
each: 60 s for a 60-minute d̂ table of 900 000 rows × 13 columns).  :func:`frame_to_csv`
formats a block of rows per ``%`` operation instead (about 6× faster) and gives the same text; any
frame it cannot reproduce exactly (non-float columns, NaN, names that need quoting, a
non-default index) goes to pandas itself.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["frame_to_csv"]

_SPECIAL = set(',"\n\r')
_BLOCK_ROWS = 20_000        # rows per % operation (bounds the temporary tuple)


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
            and not any(_SPECIAL & set(n) for n in names)
            and df.columns.is_unique)
    if fast:
        arr = df.to_numpy(dtype=np.float64)
        fast = not np.isnan(arr).any()   # pandas writes NaN as an empty field
    if not fast:
        return df.to_csv(index=False, float_format=float_format)
    # one % operation per block of rows (the format string repeated row by row)
    row = ",".join([float_format] * arr.shape[1]) + "\n"
    out = [",".join(names) + "\n"]
    for s in range(0, arr.shape[0], _BLOCK_ROWS):
        block = arr[s:s + _BLOCK_ROWS]
        out.append((row * block.shape[0]) % tuple(block.ravel().tolist()))
    return "".join(out)
