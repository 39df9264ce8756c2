"""The Q-filter (eq. 11) and the nominal models Λ_n,a (eq. 14) and Λ_n,t (eq. 15).

``qfilter``, ``nominal_attitude`` and ``nominal_thrust`` return
:class:`control.TransferFunction` objects in continuous time.  Each has a ``*_coeffs``
twin returning the same transfer function as a ``(num, den)`` pair of coefficient arrays
(descending powers of s): the replay works on those, so that a ``hexaid replay`` run does
not pay python-control's import (about 2 s, most of it matplotlib) at start-up.
Functions that take a transfer function accept either form.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence, Union

import numpy as np

from hexaid.core.pid import PID
from hexaid.errors import InputError

if TYPE_CHECKING:
    import control

__all__ = [
    "Coeffs",
    "coefficients",
    "qfilter",
    "qfilter_coeffs",
    "nominal_attitude",
    "nominal_attitude_coeffs",
    "nominal_thrust",
    "nominal_thrust_coeffs",
    "rotor_lag_coeffs",
    "relative_degree",
    "check_q_lambda_proper",
    "vehicle_attitude_coeffs",
]

#: a continuous SISO transfer function as ``(num, den)``, descending powers of s
Coeffs = tuple[np.ndarray, np.ndarray]
TFLike = Union["control.TransferFunction", Coeffs]


def coefficients(sys: TFLike) -> Coeffs:
    """``(num, den)`` of a SISO :class:`control.TransferFunction` or of a ``(num, den)`` pair,
    leading zeros removed."""
    if isinstance(sys, tuple):
        num, den = sys
    else:
        num, den = sys.num[0][0], sys.den[0][0]
    num = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)).ravel(), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)).ravel(), "f")
    return (num if num.size else np.zeros(1)), den


def _tf(c: Coeffs):
    import control

    return control.tf(list(c[0]), list(c[1]))


def qfilter_coeffs(tau_s: float, a: Sequence[float] = (1.0, 2.0),
                   b: Sequence[float] | None = None) -> Coeffs:
    """:func:`qfilter` as ``(num, den)``."""
    if not tau_s > 0:
        raise InputError(f"Q-filter tau_s={tau_s} must be positive")
    a = [float(x) for x in a]
    b = [a[0]] if b is None else [float(x) for x in b]
    if len(a) < 1:
        raise InputError("Q-filter needs at least one denominator coefficient a_0")
    if not np.isclose(b[0], a[0]):
        raise InputError(f"Q-filter b_0={b[0]} must equal a_0={a[0]} so that Q(0) = 1")
    if len(b) - 1 >= len(a):
        raise InputError(
            f"Q-filter numerator order k={len(b) - 1} must be below the denominator order l={len(a)}"
        )
    den_asc = a + [1.0]                     # coefficients of (τs)^0 .. (τs)^l
    den = np.array([c * tau_s**i for i, c in enumerate(den_asc)][::-1])
    num = np.array([c * tau_s**i for i, c in enumerate(b)][::-1])
    return num, den


def qfilter(tau_s: float, a: Sequence[float] = (1.0, 2.0), b: Sequence[float] | None = None
            ) -> "control.TransferFunction":
    """The Q-filter of eq. 11.

    ``Q(s) = (b_k (τs)^k + ... + b_0) / ((τs)^l + a_{l-1} (τs)^{l-1} + ... + a_0)``

    Parameters
    ----------
    tau_s : float [s]
        Time constant τ.
    a : sequence of float
        ``[a_0, a_1, ..., a_{l-1}]``; the order is ``l = len(a)`` (leading coefficient 1).
        Default ``[1, 2]``: ``Q = 1 / ((τs)² + 2 τs + 1)``, the paper's choice.
    b : sequence of float, optional
        ``[b_0, ..., b_k]``; default ``[a_0]``.  ``b_0`` must equal ``a_0`` (Q(0) = 1).

    Examples
    --------
    >>> Q = qfilter(0.25)
    >>> float(abs(Q(0)))
    1.0
    """
    return _tf(qfilter_coeffs(tau_s, a, b))


def rotor_lag_coeffs(T_th_s: float, zeta: float) -> Coeffs:
    """The rotor lag of eq. 15, ``1 / (T² s² + 2ζ T s + 1)``, as ``(num, den)``: the lag of
    the motors' thrust behind their command (:func:`nominal_thrust` without a PID)."""
    return nominal_thrust_coeffs(T_th_s, zeta)


def nominal_attitude_coeffs(pid: PID, inertia_kg_m2: float, rotor: Coeffs | None = None
                            ) -> Coeffs:
    """:func:`nominal_attitude` as ``(num, den)``."""
    if inertia_kg_m2 <= 0:
        raise InputError(f"inertia {inertia_kg_m2} must be positive")
    num = np.array([pid.D, pid.P, pid.I])
    if rotor is None:
        return coefficients((num, np.array([inertia_kg_m2, pid.D, pid.P, pid.I])))
    nr, dr = coefficients(rotor)
    cl = np.polymul(num, nr)                                   # C L s
    return coefficients((cl, np.polyadd(np.polymul([inertia_kg_m2, 0.0, 0.0, 0.0], dr), cl)))


def nominal_attitude(pid: PID, inertia_kg_m2: float, rotor: Coeffs | None = None
                     ) -> "control.TransferFunction":
    """Λ_n,a of eq. 14: ``(D s² + P s + I) / (J s³ + D s² + P s + I)`` (angle -> angle).

    With ``rotor`` (``(num, den)`` of a rotor lag ``L``, e.g. :func:`rotor_lag_coeffs`) the
    torque reaches the body through the motors, ``J s² φ = L τ``:
    ``C L / (J s² + C L)`` with ``C = (D s² + P s + I) / s``.  Eq. 14 (the paper's model,
    and the replay's) has no rotor lag.
    """
    return _tf(nominal_attitude_coeffs(pid, inertia_kg_m2, rotor))


def nominal_thrust_coeffs(T_th_s: float, zeta: float, pid: PID | None = None,
                          gain: float = 1.0) -> Coeffs:
    """:func:`nominal_thrust` as ``(num, den)``."""
    if not (T_th_s > 0 and zeta > 0):
        raise InputError(f"thrust model T_th={T_th_s}, zeta={zeta} must be positive")
    T = T_th_s
    if pid is None:
        return np.array([float(gain)]), np.array([T * T, 2 * zeta * T, 1.0])
    return coefficients((np.array([pid.D, pid.P, pid.I]),
                         np.array([T * T, 2 * zeta * T + pid.D, pid.P + 1.0, pid.I])))


def nominal_thrust(T_th_s: float, zeta: float, pid: PID | None = None, gain: float = 1.0
                   ) -> "control.TransferFunction":
    """Λ_n,t of eq. 15, or the open-loop rotor lag when there is no thrust PID.

    With a PID: ``(D s² + P s + I) / (T² s³ + (2ζT + D) s² + (P + 1) s + I)``.
    Without: ``gain / (T² s² + 2ζ T s + 1)`` (MATLAB ``procest`` P2DU without its delay).
    """
    return _tf(nominal_thrust_coeffs(T_th_s, zeta, pid, gain))


def vehicle_attitude_coeffs(vehicle, axis: str) -> Coeffs | None:
    """Λ_n,a of ``axis`` (``"roll"``, ``"pitch"``) from a vehicle description, or None.

    Eq. 14 with the vehicle's angle PID when it has one; otherwise the model it carries as
    a transfer function (:class:`hexaid.io.vehicle.ModelTF`: e.g. the autopilot's cascade
    built from the log's parameters by ``hexaid ident --save-vehicle``).
    """
    pid = vehicle.attitude_pid[axis]
    if pid is not None:
        j = vehicle.inertia_kg_m2[0 if axis == "roll" else 1]
        return nominal_attitude_coeffs(pid, j)
    m = vehicle.attitude_models.get(axis)
    if m is None:
        return None
    return coefficients((np.asarray(m.num, dtype=float), np.asarray(m.den, dtype=float)))


def relative_degree(sys: TFLike) -> int:
    """Denominator order minus numerator order of a SISO transfer function."""
    num, den = coefficients(sys)
    return int(len(den) - len(num))


def check_q_lambda_proper(Q: TFLike, nominal: TFLike, channel: str = "") -> None:
    """Raise :class:`InputError` unless ``Q Λ_n⁻¹`` is proper (``l >= k + r``, eq. 11)."""
    rq, rn = relative_degree(Q), relative_degree(nominal)
    if rq < rn:
        name = f" for the {channel} channel" if channel else ""
        raise InputError(
            f"Q-filter relative degree l-k={rq} is below the nominal model's relative degree "
            f"r={rn}{name}: Q Λ_n^-1 would be improper (eq. 11 needs l >= k + r)"
        )
