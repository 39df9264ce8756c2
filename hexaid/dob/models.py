"""The Q-filter (eq. 11) and the nominal models Λ_n,a (eq. 14) and Λ_n,t (eq. 15).

All return :class:`control.TransferFunction` objects in continuous time.
"""

from __future__ import annotations

from typing import Sequence

import control
import numpy as np

from hexaid.errors import InputError
from hexaid.io.vehicle import PID

__all__ = [
    "qfilter",
    "nominal_attitude",
    "nominal_thrust",
    "relative_degree",
    "check_q_lambda_proper",
]


def qfilter(tau_s: float, a: Sequence[float] = (1.0, 2.0), b: Sequence[float] | None = None
            ) -> control.TransferFunction:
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
    den = [c * tau_s**i for i, c in enumerate(den_asc)][::-1]
    num = [c * tau_s**i for i, c in enumerate(b)][::-1]
    return control.tf(num, den)


def nominal_attitude(pid: PID, inertia_kg_m2: float) -> control.TransferFunction:
    """Λ_n,a of eq. 14: ``(D s² + P s + I) / (J s³ + D s² + P s + I)`` (angle -> angle)."""
    if inertia_kg_m2 <= 0:
        raise InputError(f"inertia {inertia_kg_m2} must be positive")
    num = [pid.D, pid.P, pid.I]
    den = [inertia_kg_m2, pid.D, pid.P, pid.I]
    return control.tf(np.trim_zeros(num, "f") or [0.0], den)


def nominal_thrust(T_th_s: float, zeta: float, pid: PID | None = None, gain: float = 1.0
                   ) -> control.TransferFunction:
    """Λ_n,t of eq. 15, or the open-loop rotor lag when there is no thrust PID.

    With a PID: ``(D s² + P s + I) / (T² s³ + (2ζT + D) s² + (P + 1) s + I)``.
    Without: ``gain / (T² s² + 2ζ T s + 1)`` (MATLAB ``procest`` P2DU without its delay).
    """
    if not (T_th_s > 0 and zeta > 0):
        raise InputError(f"thrust model T_th={T_th_s}, zeta={zeta} must be positive")
    T = T_th_s
    if pid is None:
        return control.tf([gain], [T * T, 2 * zeta * T, 1.0])
    num = np.trim_zeros([pid.D, pid.P, pid.I], "f")
    den = [T * T, 2 * zeta * T + pid.D, pid.P + 1.0, pid.I]
    return control.tf(list(num) or [0.0], den)


def relative_degree(sys: control.TransferFunction) -> int:
    """Denominator order minus numerator order of a SISO transfer function."""
    num = np.trim_zeros(np.atleast_1d(np.squeeze(sys.num[0][0])), "f")
    den = np.trim_zeros(np.atleast_1d(np.squeeze(sys.den[0][0])), "f")
    return int(len(den) - len(num))


def check_q_lambda_proper(Q: control.TransferFunction, nominal: control.TransferFunction,
                          channel: str = "") -> None:
    """Raise :class:`InputError` unless ``Q Λ_n⁻¹`` is proper (``l >= k + r``, eq. 11)."""
    rq, rn = relative_degree(Q), relative_degree(nominal)
    if rq < rn:
        name = f" for the {channel} channel" if channel else ""
        raise InputError(
            f"Q-filter relative degree l-k={rq} is below the nominal model's relative degree "
            f"r={rn}{name}: Q Λ_n^-1 would be improper (eq. 11 needs l >= k + r)"
        )
