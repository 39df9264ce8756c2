"""Plain JSON from hexaid's results: numbers, arrays, paths (NaN and inf become null).

Floats are written with the digits they mean, not their binary noise: every float is
rounded to :data:`SIGNIFICANT_DIGITS` significant digits (``39.995999999999995`` -> ``39.996``,
``0.30000000000000004`` -> ``0.3``; a relative change below 1e-15, far under any
measurement here), and a rate (a key ending in ``rate_hz``) to 0.01 Hz.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["to_jsonable", "SIGNIFICANT_DIGITS", "RATE_DECIMALS"]

#: significant digits of every float written
SIGNIFICANT_DIGITS = 15
#: decimals of a rate [Hz] (keys ending in ``rate_hz``)
RATE_DECIMALS = 2


def _float(f: float, key: str | None) -> float | None:
    if not math.isfinite(f):
        return None
    if key is not None and key.endswith("rate_hz"):
        return round(f, RATE_DECIMALS)
    return float(f"{f:.{SIGNIFICANT_DIGITS}g}")


def to_jsonable(obj: Any, _key: str | None = None) -> Any:
    """Numbers, arrays and dataclass-like dicts as plain JSON.

    NaN and infinity become null; floats are rounded as the module docstring says.

    Examples
    --------
    >>> to_jsonable({"duration_s": 39.995999999999995, "rate_hz": 249.99612, "x": float("nan")})
    {'duration_s': 39.996, 'rate_hz': 250.0, 'x': None}
    """
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v, str(k)) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v, _key) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist(), _key)
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (np.floating, float)):
        return _float(float(obj), _key)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj
