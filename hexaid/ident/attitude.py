"""The nominal attitude model Λ_n,a (eq. 14): from the vehicle file, or fitted from data.

With the vehicle file's angle PID gains and inertia, Λ_n,a is eq. 14 exactly.  Without
them, effective gains are fitted by output error together with the delay and an offset,
``φ(t) = Λ_n,a(P, I, D, J) e^{-s T_d} φ_d(t) + c`` (only ``P/J, I/J, D/J`` matter; J is
the vehicle file's), and the result says so: T_n then depends on the fitted gains.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hexaid.core.models import nominal_attitude_coeffs
from hexaid.core.pid import PID
from hexaid.ident.fit import COARSE_S, Z95, FitResult, coarse_starts, output_error_fit
from hexaid.ident.lti import packed_residuals
from hexaid.ident.segments import Segments
from hexaid.ident.signals import IdentSignals
from hexaid.io.vehicle import ModelTF

__all__ = ["AttitudeModel", "attitude_tf", "fit_attitude_gains", "gains_ci", "ATTITUDE_AXES"]

ATTITUDE_AXES = {"roll": 0, "pitch": 1}


def attitude_tf(pid: PID, inertia_kg_m2: float, rotor: tuple | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """``(num, den)`` of eq. 14: ``(D s² + P s + I) / (J s³ + D s² + P s + I)``; with
    ``rotor`` the torque goes through that rotor lag
    (:func:`hexaid.core.models.nominal_attitude_coeffs`)."""
    if rotor is not None:
        return nominal_attitude_coeffs(pid, inertia_kg_m2, rotor)
    num = np.trim_zeros(np.array([pid.D, pid.P, pid.I], dtype=np.float64), "f")
    den = np.array([inertia_kg_m2, pid.D, pid.P, pid.I], dtype=np.float64)
    return (num if num.size else np.array([0.0])), den


@dataclass(frozen=True)
class AttitudeModel:
    """The attitude gains used for Λ_n,a.

    Attributes
    ----------
    pids : dict[str, PID or None]
        ``roll`` / ``pitch`` angle PID -> torque gains [N m/rad, N m/(rad s), N m s/rad]
        (None when the log has no attitude channels).
    inertia_kg_m2 : dict[str, float] [kg m²]
    fitted : dict[str, bool]
        True when the gains were fitted from the data (the vehicle file had none).
    ci95 : dict[str, dict[str, tuple[float, float]]]
        95 % intervals of fitted gains ``P``, ``I``, ``D`` per axis.
    source : str
        A summary of ``sources``.
    sources : dict[str, str]
        Per axis where its model came from: ``"vehicle file"``, ``"log parameters"`` (the
        autopilot's cascade), ``"fitted"``.
    models : dict[str, ModelTF]
        Per axis a model that is not eq. 14 (the cascade built from the log's
        parameters); it replaces ``pids[axis]`` in :meth:`tf`.
    details : dict[str, dict]
        Per axis what the model was built from (parameters, identified effectiveness).
    """

    pids: dict[str, PID | None]
    inertia_kg_m2: dict[str, float]
    fitted: dict[str, bool]
    ci95: dict[str, dict[str, tuple[float, float]]] = field(default_factory=dict)
    source: str = ""
    sources: dict[str, str] = field(default_factory=dict)
    models: dict[str, ModelTF] = field(default_factory=dict)
    details: dict[str, dict] = field(default_factory=dict)

    @property
    def roll(self) -> PID | None:
        return self.pids.get("roll")

    @property
    def pitch(self) -> PID | None:
        return self.pids.get("pitch")

    def tf(self, axis: str) -> tuple[np.ndarray, np.ndarray]:
        """``(num, den)`` of Λ_n,a for ``axis``."""
        if axis in self.models:
            m = self.models[axis]
            return np.asarray(m.num, dtype=np.float64), np.asarray(m.den, dtype=np.float64)
        pid = self.pids[axis]
        if pid is None:
            raise ValueError(f"no attitude model for {axis}")
        return attitude_tf(pid, self.inertia_kg_m2[axis])

    def to_dict(self) -> dict:
        return {
            "source": self.source,
            "inertia_kg_m2": dict(self.inertia_kg_m2),
            "axes": {ax: {"pid": None if p is None else vars(p), "fitted": self.fitted.get(ax, False),
                          "ci95": {k: list(v) for k, v in self.ci95.get(ax, {}).items()},
                          "source": self.sources.get(ax, ""),
                          "structure": self.models[ax].structure if ax in self.models else
                          ("eq. 14 angle PID -> torque" if p is not None else ""),
                          **({"model": self.details[ax]} if ax in self.details else {})}
                     for ax, p in self.pids.items()},
        }


def fit_attitude_gains(sig: IdentSignals, segs: Segments, axis: str, inertia_kg_m2: float,
                       delay0_s: float = 0.05) -> tuple[PID, float, float, FitResult]:
    """Fit effective PID gains, the delay and an offset of one attitude axis.

    Parameters
    ----------
    sig : IdentSignals
    segs : Segments
    axis : {"roll", "pitch"}
    inertia_kg_m2 : float [kg m²]
    delay0_s : float [s]
        Starting delay.

    Returns
    -------
    pid : PID
    T_d_s : float [s]
    offset_rad : float [rad]
    fit : FitResult
        Parameters ``[P/J, I/J, D/J, T_d, offset]``.
    """
    u, y = sig.command(axis), sig.response(axis)
    fs = sig.fs_hz

    def make_fun(ranges=None):
        def model(x):
            p, i, d, Td, c = x
            return np.array([d, p, i]), np.array([1.0, d, p, i]), Td, 1.0, c
        fun, _, lengths = packed_residuals(u, y, fs, segs.runs, ranges, model)
        return fun, lengths

    starts = [[20.0, 7.0, 5.0, delay0_s, 0.0], [60.0, 20.0, 10.0, delay0_s, 0.0],
              [8.0, 2.0, 2.0, delay0_s, 0.0]]
    lo = [1e-3, 0.0, 0.0, 0.0, -np.inf]
    hi = [1e4, 1e4, 1e3, 0.5, np.inf]
    scale = [10.0, 5.0, 2.0, 0.05, 0.01]
    # a long log: the starts on a spread subset, then polished on all the data
    starts = coarse_starts(make_fun, starts, lo, hi, scale, segs.ranges, int(COARSE_S * fs))
    fun, lengths = make_fun()
    fr = output_error_fit(fun, starts, lo, hi, scale, lengths)
    J = inertia_kg_m2
    p, i, d, Td, c = fr.x
    return PID(float(p * J), float(i * J), float(d * J)), float(Td), float(c), fr


def gains_ci(fr: FitResult, inertia_kg_m2: float) -> dict[str, tuple[float, float]]:
    """95 % intervals of the fitted ``P``, ``I``, ``D`` [gain units] from a
    :func:`fit_attitude_gains` result."""
    J = inertia_kg_m2
    return {k: (float((v - Z95 * s) * J), float((v + Z95 * s) * J))
            for k, v, s in zip(("P", "I", "D"), fr.x[:3], fr.std[:3])}
