"""Shared test helpers: the real third-party logs in ``../shared/data/real``.

``real_file("pyulog/sample.ulg")`` returns the path or skips the test when the shared
folder is absent; ``real_params("*/*.ulg")`` gives ``pytest.param`` s for parametrize (one
skipped param when absent).  The files are never copied into the repository.
"""

from __future__ import annotations

from pathlib import Path

import pytest

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
_ABSENT = f"real third-party data not available ({REAL} is absent)"


def real_file(rel: str) -> Path:
    """Path of ``REAL / rel``; skips the calling test when it is not there."""
    p = REAL / rel
    if not p.exists():
        pytest.skip(_ABSENT if not REAL.is_dir() else f"{p} is absent")
    return p


def real_params(pattern: str) -> list:
    """``pytest.param`` s of the files matching ``pattern`` under REAL, ids relative."""
    files = sorted(REAL.glob(pattern)) if REAL.is_dir() else []
    if not files:
        return [pytest.param(None, marks=pytest.mark.skip(reason=_ABSENT), id="absent")]
    return [pytest.param(f, id=str(f.relative_to(REAL))) for f in files]


@pytest.fixture
def real_data() -> Path:
    """The folder of real third-party logs (skips when absent)."""
    if not REAL.is_dir():
        pytest.skip(_ABSENT)
    return REAL
