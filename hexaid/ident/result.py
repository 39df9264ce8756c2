"""The result of an identification: :class:`Identification` (DESIGN.md "ident" JSON)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hexaid.ident.attitude import AttitudeModel
from hexaid.ident.delays import ChannelDelays
from hexaid.ident.segments import Segments
from hexaid.ident.thrust import ThrustModel
from hexaid.io.vehicle import Vehicle

__all__ = ["Identification", "Trace", "vehicle_thrust_scale_n"]


@dataclass(frozen=True)
class Trace:
    """One channel's signals for fit overlays (time first; NaN where not simulated).

    Attributes
    ----------
    channel : str
    t_s : ndarray (N,) [s]
    command : ndarray (N,) [rad, or N]
    nominal : ndarray (N,)
        Λ_n's response to the command (no delay).
    predicted : ndarray (N,)
        ``e^{-s T_d_direct} Λ_n`` response plus the fitted offset.
    measured : ndarray (N,)
    ranges : list of (int, int)
        The chosen segments (index ranges).
    units : str
    """

    channel: str
    t_s: np.ndarray
    command: np.ndarray
    nominal: np.ndarray
    predicted: np.ndarray
    measured: np.ndarray
    ranges: list[tuple[int, int]]
    units: str

    @property
    def residual(self) -> np.ndarray:
        """``measured - predicted``."""
        return self.measured - self.predicted

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame({"command": self.command, "nominal": self.nominal,
                             "predicted": self.predicted, "measured": self.measured},
                            index=pd.Index(self.t_s, name="t_s"))


@dataclass(frozen=True)
class Identification:
    """Thrust model and delays of one flight.

    Attributes
    ----------
    thrust : ThrustModel
        ``K`` [N per unit setpoint], ``T_th_s`` [s], ``zeta``, ``offset_n`` [N], fit %,
        ``ci95``.
    channels : dict[str, ChannelDelays]
        ``roll``, ``pitch``, ``thrust``: ``T_n``, ``T_p``, ``T_d``, ``T_d_direct`` [s] and
        ``ci95``.
    segments : list of (float, float) [s]
        The chosen in-air intervals.
    selection : Segments
        How they were chosen (in-air intervals, excitation, hover level).
    attitude_model : AttitudeModel
        The attitude gains used and whether they were fitted.
    warnings : list of str
    grid_rate_hz : float [Hz]
    mass_kg : float [kg]
    log : Path or None
    traces : dict[str, Trace]
        Signals for :mod:`hexaid.ident.plots`.
    """

    thrust: ThrustModel
    channels: dict[str, ChannelDelays]
    segments: list[tuple[float, float]]
    selection: Segments
    attitude_model: AttitudeModel
    warnings: list[str]
    grid_rate_hz: float
    mass_kg: float
    log: Path | None = None
    traces: dict[str, Trace] = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict:
        """DESIGN.md's ident JSON (``thrust`` and ``channels``) plus context keys."""
        return {
            "thrust": self.thrust.to_dict(),
            "channels": {k: v.to_dict() for k, v in self.channels.items()},
            "segments": [list(s) for s in self.segments],
            "selection": self.selection.to_dict(),
            "attitude_model": self.attitude_model.to_dict(),
            "warnings": list(self.warnings),
            "grid_rate_hz": self.grid_rate_hz,
            "mass_kg": self.mass_kg,
            "log": None if self.log is None else str(self.log),
        }

    def to_pandas(self):
        """One row per channel: delays [s] and their 95 % intervals."""
        import pandas as pd

        rows = []
        for name, c in self.channels.items():
            row = {"channel": name, "T_n": c.T_n, "T_p": c.T_p, "T_d": c.T_d,
                   "T_d_direct": c.T_d_direct, "fit_percent": c.fit_percent}
            for k, (lo, hi) in c.ci95.items():
                row[f"{k}_lo"], row[f"{k}_hi"] = lo, hi
            rows.append(row)
        return pd.DataFrame(rows).set_index("channel")

    def to_vehicle(self, vehicle: Vehicle) -> Vehicle:
        """``vehicle`` with the identified ``thrust.T_th``, ``thrust.zeta``,
        ``thrust.scale_N`` (= K) and ``[delays]`` (T_d of eq. 25 per channel) filled in.

        Channels the log could not identify keep the vehicle's value.
        """
        delays = dict(vehicle.delays_s)
        for name, c in self.channels.items():
            if np.isfinite(c.T_d):
                delays[name] = float(c.T_d)
            elif np.isfinite(c.T_d_direct):
                delays[name] = float(c.T_d_direct)
        return vehicle.replace(T_th_s=float(self.thrust.T_th_s), zeta=float(self.thrust.zeta),
                               thrust_scale_n=float(vehicle_thrust_scale_n(self.thrust)),
                               delays_s=delays)


def vehicle_thrust_scale_n(thrust) -> float:
    """The ``scale_N`` a vehicle file should get from a thrust fit [N per unit].

    The fitted K, unless the fit is poorly supported (fit below 50 %, or K more than 20 %
    from ``m g / hover thrust``) and the log has a hover-thrust estimate: then the hover
    estimate's ``m g / hover_thrust``, which a flight without thrust excitation still gives.
    """
    K, K_hover = float(thrust.K), thrust.K_hover_n
    if K_hover is None or not np.isfinite(K_hover):
        return K
    poor_fit = not np.isfinite(thrust.fit_percent) or thrust.fit_percent < 50.0
    if poor_fit or abs(K / K_hover - 1.0) > 0.2:
        return float(K_hover)
    return K
