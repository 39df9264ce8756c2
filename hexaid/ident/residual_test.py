"""Does a fitted model leave a response to its input in the residual?  (a model-structure test)

An output-error fit of the right structure leaves a residual that no causal linear filter
of the input explains: at the optimum the residual is orthogonal to the model's own
directions, and what remains is noise and effects the input does not drive.  A structure
that misses part of the path (the paper's eq. 15 thrust loop fitted as an open-loop rotor
lag: the PI controller's slow pole-zero pair) leaves a residual that is largely a linear
response to the input, whatever the fitted parameters.

:func:`setpoint_explained` measures that: the share of the residual's variance explained
by least squares on the input lagged 0 - :data:`MAX_LAG_S` (a finite impulse response of
taps :data:`STEP_S` apart).  On the simulator's flights identified without the vehicle file
(benchmarks/no_vehicle.py) it is 0.01-0.15 where the model's class holds the thrust path
(open loop, first-order motors, vibration, wind, slow logs) and about 0.5 on the paper
profile's PI loop.
"""

from __future__ import annotations

import numpy as np

__all__ = ["setpoint_explained", "MAX_LAG_S", "STEP_S", "MAX_ROWS", "MAX_RESIDUAL_SETPOINT_R2"]

#: largest share of the thrust residual a causal filter of the setpoint may explain for the
#: structure to hold the thrust path (benchmarks/no_vehicle.py: 0.01-0.16 where it holds the
#: simulated path, 0.52 on the paper's PI loop fitted open loop)
MAX_RESIDUAL_SETPOINT_R2 = 0.3
#: [s] the longest lag of the input the test regresses on (the thrust path's delay and
#: lag are under 0.3 s on any vehicle the fit accepts as plausible)
MAX_LAG_S = 0.4
#: [s] spacing of the lags (taps)
STEP_S = 0.01
#: rows of the least-squares problem at most (evenly spread; an hour's log has 900 000)
MAX_ROWS = 20_000


def setpoint_explained(residual: np.ndarray, u: np.ndarray, lengths, fs_hz: float) -> float:
    """Share of ``residual``'s variance explained by a causal FIR of ``u`` (module docstring).

    Parameters
    ----------
    residual, u : ndarray
        The residual and the input on the same samples, packed range after range (filtered
        alike: the fit's band).
    lengths : sequence of int
        Samples per range; a range's first :data:`MAX_LAG_S` are used only as lagged input.
    fs_hz : float [Hz]
        The grid rate.

    Returns
    -------
    float
        R² in [0, 1]; NaN when the ranges hold too few rows for the taps.
    """
    r = np.asarray(residual, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    step = max(1, int(round(STEP_S * fs_hz)))
    lags = np.arange(0, max(int(round(MAX_LAG_S * fs_hz)), step) + 1, step)
    rows = []
    start = 0
    for n in lengths:
        n = int(n)
        if n > lags[-1]:
            rows.append(np.arange(start + lags[-1], start + n))
        start += n
    idx = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
    if idx.size < 5 * lags.size:
        return float("nan")
    if idx.size > MAX_ROWS:
        idx = idx[np.linspace(0, idx.size - 1, MAX_ROWS).astype(np.int64)]
    A = u[idx[:, None] - lags[None, :]]
    A = np.column_stack([A, np.ones(idx.size)])
    y = r[idx]
    var = float(np.var(y))
    if not var > 0:
        return float("nan")
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    return float(np.clip(1.0 - np.var(y - A @ coef) / var, 0.0, 1.0))
