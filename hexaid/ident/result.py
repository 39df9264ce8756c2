"""The result of an identification: :class:`Identification` (DESIGN.md "ident" JSON)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hexaid.errors import notice_records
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
        Λ_n's response to the command (no delay) plus the fitted offset (so that it sits
        on the measured response as ``predicted`` does).
    predicted : ndarray (N,)
        ``e^{-s T_d_direct} Λ_n`` response plus the fitted offset.
    measured : ndarray (N,)
    ranges : list of (int, int)
        The segments the fit used (index ranges ``[a, b)``).
    units : str
        ``rad``, ``rad/s``, ``N`` or ``m/s^2`` (thrust per unit mass).
    offset : float
        The fitted offset [units], in ``nominal`` and ``predicted``.
    """

    channel: str
    t_s: np.ndarray
    command: np.ndarray
    nominal: np.ndarray
    predicted: np.ndarray
    measured: np.ndarray
    ranges: list[tuple[int, int]]
    units: str
    offset: float = 0.0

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
    mass_kg : float or None [kg]
        None when unknown (the thrust model is then per unit mass).
    log : Path or None
    traces : dict[str, Trace]
        Signals for :mod:`hexaid.ident.plots`.
    other_loops : dict[str, ChannelDelays]
        Per axis the loop identified but not chosen (``channels[axis].loop`` is the one the
        log resolves best).
    """

    thrust: ThrustModel
    channels: dict[str, ChannelDelays]
    segments: list[tuple[float, float]]
    selection: Segments
    attitude_model: AttitudeModel
    warnings: list[str]
    grid_rate_hz: float
    mass_kg: float | None
    log: Path | None = None
    traces: dict[str, Trace] = field(default_factory=dict, repr=False)
    other_loops: dict[str, ChannelDelays] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """DESIGN.md's ident JSON (``thrust`` and ``channels``) plus context keys."""
        return {
            "thrust": self.thrust.to_dict(),
            "channels": {k: v.to_dict() for k, v in self.channels.items()},
            "segments": [list(s) for s in self.segments],
            "selection": self.selection.to_dict(),
            "attitude_model": self.attitude_model.to_dict(),
            "warnings": list(self.warnings),
            "warning_records": notice_records(self.warnings),
            "grid_rate_hz": self.grid_rate_hz,
            "mass_kg": self.mass_kg,
            "log": None if self.log is None else str(self.log),
            "other_loops": {k: v.to_dict() for k, v in self.other_loops.items()},
        }

    def to_pandas(self):
        """One row per channel: delays [s] and their 95 % intervals."""
        import pandas as pd

        rows = []
        for name, c in self.channels.items():
            row = {"channel": name, "T_n": c.T_n_s, "T_p": c.T_p_s, "T_d": c.T_d_s,
                   "T_d_direct": c.T_d_direct_s, "fit_percent": c.fit_percent}
            for k, (lo, hi) in c.ci95.items():
                row[f"{k}_lo"], row[f"{k}_hi"] = lo, hi
            rows.append(row)
        return pd.DataFrame(rows).set_index("channel")

    def to_vehicle(self, vehicle: Vehicle | None = None) -> Vehicle:
        """``vehicle`` with everything identified filled in, for replay, tau and report.

        ``thrust.T_th``, ``thrust.zeta``, ``thrust.scale_N`` (with a mass) and
        ``thrust.scale_mps2``, the thrust PID where it was fitted (the vehicle gives none),
        ``[delays]`` (T_d of eq. 25 per channel, clamped at 0), the attitude models where
        the vehicle file gives none (fitted gains, or the cascade built from the log's
        parameters) and where each model came from; provenance
        comments (source log, date, 95 % intervals, reliability).  Channels the log
        could not identify keep the vehicle's value.
        """
        vehicle = vehicle if vehicle is not None else Vehicle()
        delays = dict(vehicle.delays_s)
        for name, c in self.channels.items():
            if np.isfinite(c.T_d_s):
                delays[name] = max(float(c.T_d_s), 0.0)
            elif np.isfinite(c.T_d_direct_s):
                delays[name] = max(float(c.T_d_direct_s), 0.0)
        scale = float(vehicle_thrust_scale_n(self.thrust))      # units of the fit
        m = self.mass_kg
        scale_mps2 = scale / (m or 1.0)
        am = self.attitude_model
        changes: dict = {}
        sources = dict(vehicle.model_sources)
        models = dict(vehicle.attitude_models)
        for ax in ("roll", "pitch"):
            if getattr(vehicle, ax) is not None or ax in vehicle.attitude_models:
                sources.setdefault(ax, "vehicle file")
                continue
            src = am.sources.get(ax, "")
            if ax in am.models:
                models[ax] = am.models[ax]
            elif am.pids.get(ax) is not None:
                changes[ax] = am.pids[ax]
            else:
                continue
            sources[ax] = src
        sources["thrust"] = ("fitted (T_th, zeta); scale from g / hover thrust"
                             if scale != float(self.thrust.K) else "fitted")
        if self.thrust.pid_fitted and vehicle.thrust_pid is None:
            # T_th and ζ are then the rotor's inside the fitted loop (eq. 15): the model
            # needs that loop
            changes["thrust_pid"] = self.thrust.pid
            sources["thrust"] += "; thrust PID fitted from the log (eq. 15)"
        return vehicle.replace(
            T_th_s=float(self.thrust.T_th_s), zeta=float(self.thrust.zeta),
            thrust_scale_n=scale if m is not None else vehicle.thrust_scale_n,
            thrust_scale_mps2=scale_mps2, delays_s=delays, attitude_models=models,
            model_sources=sources, provenance=tuple(self.provenance()), **changes)

    def provenance(self) -> list[str]:
        """Comment lines for a saved vehicle file: source log, date, estimates with their
        95 % intervals and whether each is reliable."""
        import datetime

        th = self.thrust
        # the log's date, not the time of writing: same input, same file (issue 14)
        try:
            mtime = datetime.datetime.fromtimestamp(Path(self.log).stat().st_mtime,
                                                    datetime.timezone.utc)
            dated = f" (log file dated {mtime.strftime('%Y-%m-%d %H:%M UTC')})"
        except (OSError, TypeError, ValueError, OverflowError):
            dated = ""
        out = [f"written by hexaid ident from {self.log if self.log else 'a flight'}{dated}",
               f"segments [s]: {', '.join(f'{a:.1f}-{b:.1f}' for a, b in self.segments)}"]
        ci = th.ci95
        mass = f"{self.mass_kg:g} kg" if self.mass_kg is not None else "unknown (per unit mass)"
        k_ci = [v / (self.mass_kg or 1.0) for v in ci.get("K", (np.nan, np.nan))]
        out.append(f"mass: {mass}; thrust K_mps2 = {th.K_mps2:.4g} [{k_ci[0]:.4g} .. {k_ci[1]:.4g}]"
                   f" m/s2 per unit, T_th = {th.T_th_s:.4g} s [{ci['T_th'][0]:.4g} .. "
                   f"{ci['T_th'][1]:.4g}], zeta = {th.zeta:.4g} [{ci['zeta'][0]:.4g} .. "
                   f"{ci['zeta'][1]:.4g}] (95 %)")
        out.append(f"thrust model {'reliable' if th.reliable else 'NOT reliable'}: {th.why}")
        for name, c in self.channels.items():
            lo, hi = c.ci95.get("T_d", (np.nan, np.nan))
            out.append(f"{name} ({c.loop} loop): T_d = {c.T_d_s:.4g} s [{lo:.4g} .. {hi:.4g}] (95 %), "
                       f"{'reliable' if c.reliable else 'NOT reliable'}: {c.why}")
        am = self.attitude_model
        for ax in ("roll", "pitch"):
            if am.sources.get(ax):
                out.append(f"attitude model {ax}: {am.sources[ax]}")
        return [" ".join(line.split()) for line in out]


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
