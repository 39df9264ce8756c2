"""Field-by-field validation of a vehicle file (the TOML document, before it is used).

:func:`check_vehicle_doc` checks every key hexaid knows for its type (a number, not a
boolean or a string), for being finite and for its physical range; the error names the
file, the key, the value and the allowed range.  Keys it does not know are left to the
reader (only a non-finite number among them is refused).
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from hexaid.errors import InputError

__all__ = ["check_vehicle_doc", "RANGES", "stable_q_denominator"]

#: key -> (low, high, low inclusive, high inclusive, unit) of the allowed values
RANGES: dict[str, tuple[float, float, bool, bool, str]] = {
    "mass_kg": (0.0, 1000.0, False, True, "kg"),
    "inertia_kg_m2": (0.0, 1000.0, False, True, "kg m²"),
    "attitude.*.P": (0.0, math.inf, True, False, ""),
    "attitude.*.I": (0.0, math.inf, True, False, ""),
    "attitude.*.D": (0.0, math.inf, True, False, ""),
    "thrust.P": (0.0, math.inf, True, False, ""),
    "thrust.I": (0.0, math.inf, True, False, ""),
    "thrust.D": (0.0, math.inf, True, False, ""),
    "thrust.T_th": (1e-3, 1.0, True, True, "s"),
    "thrust.zeta": (0.05, 5.0, True, True, ""),
    "thrust.scale_N": (0.0, 1e5, False, True, "N"),
    "delays.*": (0.0, 1.0, True, True, "s"),
    "dob.tau": (0.0, 60.0, False, True, "s"),
    "tether.anchor_ned_m": (-1e4, 1e4, True, True, "m"),
    "tether.direction_ned": (-1e6, 1e6, True, True, ""),
}


def _range_text(key: str) -> str:
    lo, hi, lo_in, hi_in, unit = RANGES[key]
    left = f"{'>=' if lo_in else '>'} {lo:g}"
    if math.isinf(hi):
        return f"{left}{' ' + unit if unit else ''}"
    return f"{'[' if lo_in else '('}{lo:g}, {hi:g}{']' if hi_in else ')'}{' ' + unit if unit else ''}"


def stable_q_denominator(a: list[float]) -> bool:
    """True when ``(τs)^l + a_{l-1} (τs)^{l-1} + ... + a_0`` has every root in the open left
    half-plane and ``a_0 > 0`` (Q(0) = 1 with ``b_0 = a_0``)."""
    if not a or not a[0] > 0:
        return False
    roots = np.roots([1.0] + [float(x) for x in reversed(a)])
    return bool(np.all(roots.real < 0))


def _fail(where: str | None, key: str, value: Any, problem: str) -> None:
    """Raise the one-line :class:`InputError` ``key = value problem``."""
    raise InputError(f"{key} = {value!r} {problem}", path=where)


def _number(where: str | None, key: str, value: Any, rng: str | None) -> float:
    """``value`` as a finite float inside the :data:`RANGES` entry ``rng`` (None: any)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(where, key, value, "is not a number" + (f" (allowed {_range_text(rng)})" if rng else ""))
    v = float(value)
    if not math.isfinite(v):
        _fail(where, key, value, "is not finite" + (f" (allowed {_range_text(rng)})" if rng else ""))
    if rng is not None:
        lo, hi, lo_in, hi_in, _ = RANGES[rng]
        ok = (v >= lo if lo_in else v > lo) and (v <= hi if hi_in else v < hi)
        if not ok:
            _fail(where, key, value, f"is out of range (allowed {_range_text(rng)})")
    return v


def _vector(where: str | None, key: str, value: Any, n: int, rng: str) -> list[float]:
    """``value`` as a list of ``n`` numbers, each checked by :func:`_number`."""
    if not isinstance(value, list) or len(value) != n:
        _fail(where, key, value, f"must be a list of {n} numbers")
    return [_number(where, key, x, rng) for x in value]


def _section(where: str | None, doc: dict, name: str) -> dict:
    """The table ``[name]`` of ``doc`` ({} when absent)."""
    sec = doc.get(name, {})
    if sec is None:
        return {}
    if not isinstance(sec, dict):
        _fail(where, name, sec, "must be a table ([" + name + "])")
    return sec


def check_vehicle_doc(doc: dict[str, Any], where: str | None) -> None:
    """Refuse a vehicle document with a value of the wrong type, not finite or out of range.

    Parameters
    ----------
    doc : dict
        The parsed TOML.
    where : str or None
        The file, for the message.

    Raises
    ------
    InputError
        ``vehicle.toml: thrust.T_th = 1000000000.0 is out of range (allowed [0.001, 1] s)``.
    """
    if "name" in doc and not isinstance(doc["name"], str):
        _fail(where, "name", doc["name"], "is not a string")
    if "mass_kg" in doc:
        _number(where, "mass_kg", doc["mass_kg"], "mass_kg")
    if "inertia_kg_m2" in doc:
        _vector(where, "inertia_kg_m2", doc["inertia_kg_m2"], 3, "inertia_kg_m2")
    for ax, sec in _section(where, doc, "attitude").items():
        if not isinstance(sec, dict):
            _fail(where, f"attitude.{ax}", sec, "must be a table")
        for k in ("P", "I", "D"):
            if k in sec:
                _number(where, f"attitude.{ax}.{k}", sec[k], f"attitude.*.{k}")
    thr = _section(where, doc, "thrust")
    for k in ("P", "I", "D", "T_th", "zeta", "scale_N"):
        if k in thr:
            _number(where, f"thrust.{k}", thr[k], f"thrust.{k}")
    for k, v in _section(where, doc, "delays").items():
        _number(where, f"delays.{k}", v, "delays.*")
    _check_dob(where, _section(where, doc, "dob"))
    teth = _section(where, doc, "tether")
    if "anchor_ned_m" in teth:
        _vector(where, "tether.anchor_ned_m", teth["anchor_ned_m"], 3, "tether.anchor_ned_m")
    if "direction_ned" in teth:
        d = _vector(where, "tether.direction_ned", teth["direction_ned"], 3, "tether.direction_ned")
        if not any(d):
            _fail(where, "tether.direction_ned", teth["direction_ned"], "must not be zero")
    _finite_everywhere(doc, "", lambda key, value, problem: _fail(where, key, value, problem))


def _check_dob(where: str | None, dob: dict) -> None:
    """The ``[dob]`` table: ``tau`` in range, ``a`` a stable Q-filter denominator."""
    if "tau" in dob:
        _number(where, "dob.tau", dob["tau"], "dob.tau")
    if "a" in dob:
        a = dob["a"]
        if not isinstance(a, list) or not a:
            _fail(where, "dob.a", a, "must be a list of numbers a0, a1, ...")
        coeffs = [_number(where, "dob.a", x, None) for x in a]
        if not stable_q_denominator(coeffs):
            _fail(where, "dob.a", a, "is not a stable Q-filter denominator (a0 > 0 and every "
                  "root of (τs)^l + ... + a1 τs + a0 in the left half-plane; e.g. [1.0, 2.0])")


def _finite_everywhere(node: Any, prefix: str, fail: Callable[[str, Any, str], None]) -> None:
    """Any float anywhere in the document (known key or not) must be finite."""
    if isinstance(node, dict):
        for k, v in node.items():
            _finite_everywhere(v, f"{prefix}{k}" if not prefix else f"{prefix}.{k}", fail)
    elif isinstance(node, list):
        for v in node:
            _finite_everywhere(v, prefix, fail)
    elif isinstance(node, float) and not math.isfinite(node):
        fail(prefix, node, "is not finite")
