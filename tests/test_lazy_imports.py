"""Start-up imports: each command imports only the libraries it uses (issue 18).

Every case runs the command in a fresh interpreter (the modules a test process already
holds would hide an import) and lists which of the heavy libraries ended up in
``sys.modules``; ``python -X importtime`` in ``benchmarks/`` says what each one costs
(scipy alone about 0.4-0.9 s, python-control with matplotlib about 2 s).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "data" / "samples"
HEAVY = ("numpy", "scipy", "pandas", "matplotlib", "control", "pyulog", "pymavlink", "mcap",
         "pyarrow", "dask")

_CHILD = """
import json, sys
from hexaid.cli import main
argv = json.loads(sys.argv[1])
rc = main(argv) if argv is not None else 0
sys.stdout.write("@@" + json.dumps([rc, sorted(m for m in HEAVY if m in sys.modules)]) + "\\n")
"""


def _loaded(argv: list[str] | None) -> tuple[int, set[str]]:
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    code = f"HEAVY = {HEAVY!r}\n" + _CHILD
    out = subprocess.run([sys.executable, "-c", code, json.dumps(argv)], capture_output=True,
                         text=True, env=env, cwd=ROOT, timeout=300)
    line = [x for x in out.stdout.splitlines() if x.startswith("@@")]
    assert line, out.stderr[-2000:]
    rc, mods = json.loads(line[-1][2:])
    return rc, set(mods)


def test_cli_module_and_help_import_no_heavy_library():
    assert _loaded(None) == (0, set())
    assert _loaded(["--help"]) == (0, set())
    assert _loaded(["replay", "--help"]) == (0, set())


@pytest.mark.parametrize("argv, allowed", [
    # the replay: numpy and the ULog reader only (no scipy, pandas, matplotlib, control)
    (["replay", "{samples}/circle", "--out", "{tmp}/d.csv"], {"numpy", "pyulog"}),
    # Parquet: pyarrow, still no pandas
    (["replay", "{samples}/circle", "--out", "{tmp}/d.parquet"], {"numpy", "pyulog", "pyarrow"}),
    (["info", "{samples}/circle"], {"numpy", "pyulog"}),
    # identification: scipy's optimiser, no python-control (nor the matplotlib it imports)
    (["ident", "{samples}/ident"], {"numpy", "scipy", "pyulog"}),
    (["tau", "--td", "0.1"], {"numpy", "scipy"}),
    # a ULog simulation: no tlog / MCAP writer libraries
    (["simulate", "circle", "--format", "ulog", "--out", "{tmp}/s", "--duration", "3"],
     {"numpy", "scipy", "control", "matplotlib"}),
])
def test_command_imports_only_what_it_uses(argv, allowed, tmp_path):
    argv = [a.format(tmp=tmp_path, samples=SAMPLES) for a in argv]
    rc, mods = _loaded(argv)
    assert rc == 0
    assert mods <= allowed, f"{argv[0]} imported {sorted(mods - allowed)}"
    assert "numpy" in mods      # the check itself sees imports
