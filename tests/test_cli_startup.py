"""The command line's start-up settings (hexaid.cli.startup): SciPy's array-API docstring
notes skipped, nothing else changed.

Each case runs in a fresh interpreter: the test process has SciPy imported already, which
is exactly the case where the hook can no longer act.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

_CHILD = """
import json, sys
hook = sys.argv[1] == "hook"
if hook:
    from hexaid.cli.startup import skip_scipy_array_api_notes
    first, again = skip_scipy_array_api_notes(), skip_scipy_array_api_notes()
    scipy_before = "scipy" in sys.modules
elif sys.argv[1] == "cli":
    from hexaid.cli import main
    main(["--help"])
    first = again = None
    scipy_before = "scipy" in sys.modules
else:
    first = again = scipy_before = None
import numpy as np
import scipy.signal, scipy.stats, scipy.interpolate
import scipy._lib._array_api as xa
rng = np.random.default_rng(7)
x = rng.standard_normal(5000)
b, a = scipy.signal.butter(4, 0.1)
y = scipy.signal.lfilter(b, a, x)
z = scipy.signal.filtfilt(b, a, x)
docs = {f.__name__: f.__doc__ or "" for f in (scipy.signal.lfilter, scipy.signal.filtfilt,
                                              scipy.stats.scoreatpercentile)}
print("@@" + json.dumps({
    "first": first, "again": again, "scipy_before": scipy_before,
    "stand_in": xa.FunctionDoc.__name__,
    "has_decorator": hasattr(xa, "xp_capabilities"),
    "numbers": [y.tobytes().hex()[:4000], z.tobytes().hex()[:4000], float(np.sum(y)), float(np.sum(z))],
    "notes": {k: "Array API Standard Support" in v for k, v in docs.items()},
    "summaries": {k: v.strip().splitlines()[0] if v.strip() else "" for k, v in docs.items()},
}))
"""


def _run(mode: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", _CHILD, mode], capture_output=True, text=True,
                         env=env, cwd=ROOT, timeout=300)
    line = [x for x in out.stdout.splitlines() if x.startswith("@@")]
    assert line, out.stderr[-2000:]
    return json.loads(line[-1][2:])


def test_scipy_computes_the_same_and_keeps_its_docstrings_without_the_notes():
    plain, hooked = _run("plain"), _run("hook")
    if not plain["has_decorator"] or not any(plain["notes"].values()):
        pytest.skip("this SciPy writes no array-API notes (no xp_capabilities): nothing to skip")
    # the hook imports nothing itself, goes in once, and replaces the scraper
    assert hooked["first"] is True and hooked["again"] is False
    assert hooked["scipy_before"] is False
    assert hooked["stand_in"] == "_DocstringAsIs"
    assert plain["stand_in"] == "FunctionDoc"
    # the same numbers, bit for bit
    assert hooked["numbers"] == plain["numbers"]
    # the notes are gone where SciPy wrote them; each docstring keeps its own summary line
    assert not any(hooked["notes"].values())
    assert hooked["summaries"] == plain["summaries"]
    assert all(hooked["summaries"].values())


def test_the_command_line_sets_the_hook_first():
    cli = _run("cli")
    if not cli["has_decorator"]:
        pytest.skip("this SciPy has no xp_capabilities: nothing to skip")
    assert cli["scipy_before"] is False
    assert cli["stand_in"] == "_DocstringAsIs"
    assert cli["numbers"] == _run("plain")["numbers"]


def test_the_hook_stands_aside_once_scipy_is_imported():
    import scipy.signal  # noqa: F401  (this process: SciPy is there before the hook)

    from hexaid.cli.startup import skip_scipy_array_api_notes

    before = list(sys.meta_path)
    assert skip_scipy_array_api_notes() is False
    assert sys.meta_path == before
