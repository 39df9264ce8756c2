"""Shared test helpers: the real third-party logs in ``../shared/data/real``.

``real_file("pyulog/sample.ulg")`` returns the path or skips the test when the shared
folder is absent; ``real_params("*/*.ulg")`` gives ``pytest.param`` s for parametrize (one
skipped param when absent).  The files are never copied into the repository.
"""

from __future__ import annotations

import os
from pathlib import Path

from hexaid.parallel import single_threaded_blas

# OpenBLAS on one thread, as the command line runs it (issue 18: its threads cost far more
# than hexaid's thin linear algebra; one test went from 50 s to 9 s); before numpy loads
single_threaded_blas()

import numpy as np  # noqa: E402
import pytest  # noqa: E402

#: ../shared/data/real beside the checkout, or $HEXAID_REAL_DATA (e.g. from a git worktree)
REAL = Path(os.environ.get("HEXAID_REAL_DATA")
            or Path(__file__).resolve().parents[2] / "shared" / "data" / "real")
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


def assert_flights_equal(a, b, skip_info: tuple[str, ...] = ()) -> None:
    """Two Flights are the same: channels (names and order, sources, units, dtypes, values
    bit for bit), topics, params (and their order), info (but ``skip_info``), warnings,
    duration, start time and format."""
    assert list(a.channels) == list(b.channels)
    for k, ca in a.channels.items():
        cb = b.channels[k]
        assert (ca.source, ca.units) == (cb.source, cb.units)
        assert ca.t_s.dtype == cb.t_s.dtype and ca.values.dtype == cb.values.dtype
        np.testing.assert_array_equal(ca.t_s, cb.t_s)
        np.testing.assert_array_equal(ca.values, cb.values)
    assert list(a.topics.items()) == list(b.topics.items())
    assert a.params == b.params and list(a.params) == list(b.params)
    assert ({k: v for k, v in a.info.items() if k not in skip_info}
            == {k: v for k, v in b.info.items() if k not in skip_info})
    assert a.warnings == b.warnings
    assert (a.duration_s, a.start_time_utc, a.format) == (b.duration_s, b.start_time_utc,
                                                          b.format)
