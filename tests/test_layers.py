"""The import contract: no module imports a higher layer or a unit beside its own, no cycle.

The layers are written down once, in ``hexaid/_layers.py`` (``docs/architecture.md`` shows
the same table, checked here).  The checker walks every import of every module with
``ast`` (function-level and ``TYPE_CHECKING`` imports included).
"""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import hexaid
from hexaid._layers import LAYERS, check_imports, import_graph, layer_of

PACKAGE = Path(hexaid.__file__).resolve().parent
DOCS = Path(__file__).resolve().parents[1] / "docs" / "architecture.md"   # the checkout's


def test_the_package_holds_the_contract():
    graph = import_graph(PACKAGE)
    assert len(graph) > 90                    # every module was read
    assert "hexaid.core.rotations" in graph["hexaid.io.ulog"]   # imported inside a function
    assert check_imports(graph) == []


def test_core_imports_nothing_above_the_base():
    graph = import_graph(PACKAGE)
    core = {m: ds for m, ds in graph.items() if m.startswith("hexaid.core")}
    assert {"hexaid.core.frames", "hexaid.core.rotations", "hexaid.core.pid", "hexaid.core.models",
            "hexaid.core.cascade"} <= set(core)
    for mod, deps in core.items():
        for dep in deps:
            assert layer_of(dep)[0] <= layer_of("hexaid.core")[0], (mod, dep)


def _write(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(textwrap.dedent(text))
    return root


def test_the_checker_fails_on_each_kind_of_breach(tmp_path):
    """A synthetic package with one breach of each kind: each is named, nothing else."""
    pkg = _write(tmp_path / "hexaid", {
        "__init__.py": "from hexaid.errors import HexaidError\n",
        "errors.py": "class HexaidError(Exception):\n    pass\n",
        "core/__init__.py": "",
        # a lower layer importing a higher one, hidden inside a function
        "core/rot.py": """\
            def f():
                from hexaid.io.reader import read
                return read
            """,
        "io/__init__.py": "",
        "io/reader.py": "from hexaid.core import rot\n\ndef read():\n    return rot\n",
        # a unit importing the unit beside it (report and sim share a layer), type-only
        "report/__init__.py": "",
        "report/build.py": """\
            from typing import TYPE_CHECKING
            if TYPE_CHECKING:
                from hexaid.sim.core import SimResult
            """,
        "sim/__init__.py": "",
        "sim/core.py": "from hexaid.io import reader\n",
        # a cycle inside one unit, through a relative import
        "batch/__init__.py": "",
        "batch/flight.py": "from hexaid.batch.summary import COLUMNS\n",
        "batch/summary.py": "from . import flight\nCOLUMNS = ()\n",
        # a package that is in no layer
        "extras/__init__.py": "",
        "extras/tool.py": "import hexaid.errors\n",
    })
    graph = import_graph(pkg)
    assert graph["hexaid.core.rot"] == {"hexaid.io.reader"}
    assert graph["hexaid.batch.summary"] == {"hexaid.batch.flight"}
    assert graph["hexaid.__init__"] == {"hexaid.errors"}
    problems = check_imports(graph)
    assert problems == [
        "hexaid.core.rot (core) imports hexaid.io.reader (io): a higher layer",
        "hexaid.extras: in no layer (add it to hexaid/_layers.py LAYERS)",
        "hexaid.extras.tool: in no layer (add it to hexaid/_layers.py LAYERS)",
        "hexaid.report.build (report, sim) imports hexaid.sim.core (report, sim): a unit beside its own",
        "import cycle: hexaid.batch.flight -> hexaid.batch.summary",
        "import cycle: hexaid.core.rot -> hexaid.io.reader",
    ]
    # the same package with the breaches removed holds the contract
    _write(pkg, {"core/rot.py": "X = 1\n", "report/build.py": "from hexaid.io import reader\n",
                 "batch/summary.py": "COLUMNS = ()\n"})
    for p in (pkg / "extras").iterdir():
        p.unlink()
    (pkg / "extras").rmdir()
    assert check_imports(import_graph(pkg)) == []


def test_the_checker_on_the_graph_of_the_issue():
    """The import graph issue 19 found (before hexaid.core): every breach is reported."""
    graph = {
        "hexaid.io.mavlink": {"hexaid.dob.geometry"},
        "hexaid.dob.geometry": set(),
        "hexaid.dob.models": {"hexaid.io.vehicle"},
        "hexaid.io.vehicle": set(),
        "hexaid.ident.thrust": {"hexaid.dob.models"},
        "hexaid.dob.setup": {"hexaid.ident.signals"},
        "hexaid.ident.signals": set(),
    }
    assert check_imports(graph) == [
        "hexaid.ident.thrust (ident) imports hexaid.dob.models (dob): a higher layer",
        "hexaid.io.mavlink (io) imports hexaid.dob.geometry (dob): a higher layer",
    ]


def test_docs_show_the_same_layers():
    """docs/architecture.md's layer table lists the layers and units of LAYERS, top first."""
    text = DOCS.read_text()
    block = text.split("<!-- layers -->")[1].split("<!-- /layers -->")[0]
    rows = [r for r in block.strip().splitlines()[2:] if r.startswith("|")]
    shown = []
    for r in rows:
        cells = [c.strip() for c in r.strip("|").split("|")]
        units = tuple(tuple(re.findall(r"`([^`]+)`", u)) for u in cells[1].split(";"))
        shown.append((cells[0], units))
    assert shown[::-1] == [(name, units) for name, units in LAYERS]
