"""PID gains of one loop (eq. 14, 15)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["PID"]


@dataclass(frozen=True)
class PID:
    """PID gains of one loop (eq. 14 / 15): ``C(s) = (D s² + P s + I) / s``."""

    P: float
    I: float = 0.0
    D: float = 0.0
