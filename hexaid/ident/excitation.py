"""What a flight lacks when a fit is degenerate: named data-quality reasons, not linear algebra.

:func:`excitation_problems` measures how much the commands and the response vary over the
flight; :func:`degenerate_fit_message` turns a fit's numerical failure (a singular matrix,
a non-finite value) into one line that says what is missing, e.g. "the thrust command
varies by 0.3 % over the flight: no excitation".
"""

from __future__ import annotations

import numpy as np

__all__ = ["excitation_problems", "degenerate_fit_message", "MIN_THRUST_VARIATION",
           "MIN_ANGLE_VARIATION_DEG", "MIN_ACCEL_VARIATION_MPS2"]

#: thrust command spread (1st-99th percentile) over its median below which nothing is excited
MIN_THRUST_VARIATION = 0.02
#: roll/pitch setpoint spread [deg] below which the attitude loops are not excited
MIN_ANGLE_VARIATION_DEG = 0.5
#: spread of the measured vertical specific force [m/s²] below which there is no response
MIN_ACCEL_VARIATION_MPS2 = 0.05


def _spread(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    if x.size < 2:
        return 0.0
    lo, hi = np.percentile(x, [1.0, 99.0])
    return float(hi - lo)


def excitation_problems(flight) -> list[str]:
    """Each missing excitation of ``flight`` as a sentence (empty when none is found).

    Parameters
    ----------
    flight : Flight
        Uses ``thrust_sp``, ``attitude_sp`` and ``accel`` when present.
    """
    out = []
    if flight.has("thrust_sp"):
        v = np.asarray(flight.channel("thrust_sp").values, dtype=np.float64)
        med = float(np.nanmedian(np.abs(v))) if v.size else 0.0
        rel = _spread(v) / med if med > 0 else 0.0
        if rel < MIN_THRUST_VARIATION:
            out.append(f"the thrust command varies by {100 * rel:.1f} % over the flight: no "
                       "excitation")
    else:
        out.append("the log has no thrust command (thrust_sp)")
    if flight.has("attitude_sp"):
        from hexaid.core.rotations import quat_to_euler

        e = np.degrees(quat_to_euler(flight.channel("attitude_sp").values))
        for k, axis in enumerate(("roll", "pitch")):
            s = _spread(e[:, k])
            if s < MIN_ANGLE_VARIATION_DEG:
                out.append(f"the {axis} setpoint varies by {s:.2f} deg over the flight: no "
                           f"excitation of {axis}")
    if flight.has("accel"):
        s = _spread(np.asarray(flight.channel("accel").values, dtype=np.float64)[:, 2])
        if s < MIN_ACCEL_VARIATION_MPS2:
            out.append(f"the measured vertical specific force varies by {s:.3f} m/s²: the "
                       "vehicle shows no thrust response")
    else:
        out.append("the log has no IMU specific force (accel)")
    return out


def degenerate_fit_message(flight) -> str:
    """One line for a fit that failed numerically on ``flight``: what the data lack."""
    reasons = excitation_problems(flight)
    if not reasons:
        reasons = ["the in-air data do not determine the model (too little excitation or too "
                   "few independent samples in the selected segments)"]
    return "cannot identify this flight: " + "; ".join(reasons)
