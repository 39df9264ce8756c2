"""A few hundred seeded fuzz cases over info, ident, replay, tau and report (issue 14).

Every case must exit 0, 1 or 2 without a traceback, leave its inputs unchanged and nothing
partial behind, and an exit-2 message must be one line naming a file or an option
(tests/fuzz/runner.py).  The full campaign: ``python -m tests.fuzz --cases 10000``
(docs/reliability.md).
"""

from __future__ import annotations

import collections

import pytest
from fuzz import make_case, run_case, sources

N_CASES = 240
BATCH = 40


@pytest.fixture(scope="module")
def srcs():
    return sources()


@pytest.mark.parametrize("start", range(0, N_CASES, BATCH))
def test_fuzz_cases_keep_every_invariant(srcs, tmp_path, start):
    seen = collections.Counter()
    bad = []
    for i in range(start, start + BATCH):
        o = run_case(make_case(2024, i, srcs, quick=True), tmp_path, timeout_s=60.0)
        seen[(o.command, o.rc)] += 1
        if o.problems:
            bad.append((o.index, o.command, o.source, o.mutation, o.argv, o.problems, o.message))
    assert bad == []
    assert sum(seen.values()) == BATCH
