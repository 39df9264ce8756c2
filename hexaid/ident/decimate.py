"""A coarser grid for the searches of a fit whose band ends well below the grid's Nyquist
frequency (the thrust fit compares in 1-20 Hz on a 250 Hz grid).

Every ``q``-th sample of the grid is a sample of the coarse grid: coarse sample ``m`` is
grid sample ``m q``, at the same time.  Both the command and the response first go
through the same zero-phase low-pass at 0.8 times the coarse Nyquist frequency (Butterworth
of order :data:`ANTIALIAS_ORDER`, forward and backward over the whole record): what a
vehicle's vibration puts into the response above it would otherwise fold into the band
(on the simulator's "all" flight the coarse residual was 50 times the grid's), and the
same filter on both sides keeps a model's gain and delay.  On the coarse grid:

- the **command** is held over each coarse period at the mean of the ``q`` grid samples it
  covers (``u[m q] .. u[m q + q - 1]``).  The zero-order hold of those means carries the
  same input over each period as the grid's hold (the same integral, so the same centre in
  time): a model simulated on it (:mod:`hexaid.ident.lti`) differs from the grid's
  simulation only by the part of the command near the coarse Nyquist frequency, and a
  fitted delay has no bias of a sample period (a coarse point sample would put it at up
  to ``(q - 1) h / 2``);
- the **response** is the grid's sample at ``m q`` (the model's coarse output is the
  response at that instant);
- grid index ranges ``[a, b)`` hold the coarse samples ``m`` with ``a <= m q < b``.

A fit on the coarse grid is therefore close to the grid's (not equal): it is used for
starting points, and the reported fit runs on the grid from its optimum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CoarseGrid", "coarse_grid", "ANTIALIAS_ORDER"]

#: order of the anti-alias Butterworth low-pass (run forward and backward: twice this)
ANTIALIAS_ORDER = 8


@dataclass(frozen=True)
class CoarseGrid:
    """The command and response on every ``q``-th grid sample (module docstring).

    Attributes
    ----------
    q : int
        Grid samples per coarse sample.
    fs_hz : float [Hz]
        The coarse grid's rate (the grid's over ``q``).
    u : ndarray (ceil(N / q),)
        Command held per coarse period: the mean of its ``q`` grid samples.
    y : ndarray (ceil(N / q),)
        Response at the coarse instants.
    """

    q: int
    fs_hz: float
    u: np.ndarray
    y: np.ndarray

    def index(self, i: int) -> int:
        """The first coarse sample at or after grid index ``i``."""
        return -(-int(i) // self.q)

    def ranges(self, ranges) -> list[tuple[int, int]]:
        """Grid ranges ``[a, b)`` as the coarse ranges of their samples (empty ones left
        out)."""
        out = [(self.index(a), self.index(b)) for a, b in ranges]
        return [(a, b) for a, b in out if b > a]

    def runs(self, runs) -> list[tuple[int, int, list]]:
        """:attr:`hexaid.ident.segments.Segments.runs` on the coarse grid."""
        out = []
        for i0, i1, rr in runs:
            c0, c1 = self.index(i0), self.index(i1)
            if c1 > c0:
                out.append((c0, c1, self.ranges(rr)))
        return out


def coarse_grid(u: np.ndarray, y: np.ndarray, fs_hz: float, q: int) -> CoarseGrid:
    """:class:`CoarseGrid` of the command ``u`` and response ``y`` (finite, the whole
    record) on a grid at ``fs_hz`` [Hz], ``q`` grid samples per coarse sample."""
    from scipy.signal import butter, sosfiltfilt

    q = int(q)
    sos = butter(ANTIALIAS_ORDER, 0.8 * 0.5 * fs_hz / q, fs=fs_hz, output="sos")
    u = sosfiltfilt(sos, np.asarray(u, dtype=np.float64))
    y = sosfiltfilt(sos, np.asarray(y, dtype=np.float64))
    n_full = u.size // q
    held = u[:n_full * q].reshape(n_full, q).mean(axis=1)
    if u.size > n_full * q:
        held = np.append(held, u[n_full * q:].mean())
    return CoarseGrid(q=q, fs_hz=float(fs_hz) / q, u=held,
                      y=np.ascontiguousarray(y[::q]))
