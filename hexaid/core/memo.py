"""A value made once per key in a memo the caller owns (no module-level state)."""

from __future__ import annotations

from typing import Any, Callable, Hashable

__all__ = ["kept"]


def kept(memo: dict | None, key: Hashable, make: Callable[[], Any]) -> Any:
    """``memo[key]``, made by ``make()`` (no arguments) the first time; ``make()`` at each
    call when ``memo`` is None (nothing kept)."""
    if memo is None:
        return make()
    if key not in memo:
        memo[key] = make()
    return memo[key]
