"""Column-wise rows of one MAVLink message type from one source: what both tlog paths give.

The vectorised scan (:mod:`hexaid.io.tlog_scan`) and pymavlink's loop
(:mod:`hexaid.io.tlog`) both deliver each wanted message type as :class:`Rows`, so the
channel mapping reads one form.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

__all__ = ["Rows"]


class Rows:
    """Column-wise rows of one message type from one source.

    Attributes
    ----------
    rx : ndarray (n,) [s since the Unix epoch]
        Receive time of each message (the tlog record stamp).
    cols : list
        One column per requested field: ndarray (n,) of numbers, (n, k) for array fields,
        or an ndarray of str for char fields.
    """

    __slots__ = ("rx", "cols")

    def __init__(self, rx: np.ndarray, cols: Sequence[Any]) -> None:
        self.rx = np.asarray(rx, dtype=np.float64)
        self.cols = list(cols)

    @classmethod
    def from_tuples(cls, rows: list, n_fields: int) -> Rows:
        """From pymavlink's rows.

        Parameters
        ----------
        rows : list of (float, tuple)
            ``(receive time [s], (field0, field1, ...))`` per message.
        n_fields : int
            Fields per message.

        Returns
        -------
        Rows
            Numbers as int64/float64 columns, lists as (n, k) float64, str as str arrays.
        """
        rx = np.array([r for r, _ in rows], dtype=np.float64)
        cols = []
        for i in range(n_fields):
            vals = [f[i] for _, f in rows]
            if vals and isinstance(vals[0], str):
                cols.append(np.array(vals, dtype=str))
            elif vals and isinstance(vals[0], (list, tuple)):
                cols.append(np.array([list(v) for v in vals], dtype=np.float64))
            else:
                cols.append(np.array(vals))
        return cls(rx, cols)

    @classmethod
    def empty(cls, n_fields: int = 0) -> Rows:
        """No rows, ``n_fields`` empty columns.

        Parameters
        ----------
        n_fields : int
            Number of columns.

        Returns
        -------
        Rows
        """
        return cls(np.zeros(0), [np.zeros(0)] * n_fields)

    def __len__(self) -> int:
        return int(self.rx.size)

    def col(self, i: int, dtype=None) -> np.ndarray:
        """Column ``i``.

        Parameters
        ----------
        i : int
            Column index (the field's position in the requested field tuple).
        dtype : numpy dtype, optional
            Convert to this type (values are exact: float32 -> float64, ints -> int64).

        Returns
        -------
        ndarray
        """
        c = self.cols[i] if self.cols else np.zeros(len(self))
        return c if dtype is None else np.asarray(c).astype(dtype)

    def block(self, a: int, b: int) -> np.ndarray:
        """Columns ``a .. b-1`` side by side.

        Parameters
        ----------
        a, b : int
            First and one-past-last column.

        Returns
        -------
        ndarray (n, b - a) of float64
        """
        if len(self) == 0:
            return np.zeros((0, b - a))
        return np.stack([np.asarray(self.cols[i], dtype=np.float64) for i in range(a, b)],
                        axis=1)

    def take(self, mask: np.ndarray) -> Rows:
        """The rows where ``mask`` is true.

        Parameters
        ----------
        mask : ndarray (n,) of bool

        Returns
        -------
        Rows
        """
        return Rows(self.rx[mask], [np.asarray(c)[mask] for c in self.cols])
