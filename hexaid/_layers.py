"""The layers of the package, lowest first, and the checker of its import contract.

The one place the layering is written down (``docs/architecture.md`` shows the same table;
``tests/test_layers.py`` checks the package against it and that the two agree).  Each
layer holds one or more *units* (a unit: module prefixes that change together).  A module
may import

- any module of its own unit,
- any module of a lower layer,

and nothing else: not a unit beside it in the same layer (``report`` and ``sim`` are
independent), not a higher layer.  Every import counts, at module level or inside a
function, under ``if TYPE_CHECKING`` too: a deferred import is still a dependency.  No
import cycle between modules is allowed, within a unit either.
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Mapping

__all__ = ["LAYERS", "import_graph", "check_imports", "layer_of"]

#: (layer name, units); a unit is a tuple of module prefixes (a prefix covers its submodules)
LAYERS: tuple[tuple[str, tuple[tuple[str, ...], ...]], ...] = (
    ("base", (("hexaid.errors", "hexaid.progress", "hexaid.parallel", "hexaid.jsonable",
               "hexaid.plotting", "hexaid._layers", "hexaid.__init__"),)),
    ("core", (("hexaid.core",),)),
    ("io", (("hexaid.io",),)),
    ("ident", (("hexaid.ident",),)),
    ("dob", (("hexaid.dob",),)),
    ("analysis", (("hexaid.analysis",),)),
    ("report, sim", (("hexaid.report",), ("hexaid.sim",))),
    ("batch", (("hexaid.batch",),)),
    ("cli", (("hexaid.cli", "hexaid.__main__"),)),
)


def _covers(prefix: str, module: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def layer_of(module: str, layers=LAYERS) -> tuple[int, int] | None:
    """``(layer index, unit index)`` of a module (``hexaid.__init__`` is the package's own
    ``__init__``), or None when no unit covers it."""
    for li, (_, units) in enumerate(layers):
        for ui, unit in enumerate(units):
            if any(_covers(p, module) for p in unit):
                return li, ui
    return None


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__" and len(parts) > 2:   # the top package keeps "__init__"
        parts = parts[:-1]
    return ".".join(parts)


def import_graph(package_dir: str | Path) -> dict[str, set[str]]:
    """Every import of one package to its own modules, by module.

    Parameters
    ----------
    package_dir : path
        The package's folder (e.g. ``hexaid/``).

    Returns
    -------
    dict
        module name -> the package's modules it imports (anywhere in its code, relative
        imports resolved; ``from pkg import name`` counts as an import of ``pkg.name`` when
        that is a module, else of ``pkg``).  The package's own ``__init__`` is
        ``<package>.__init__``; a subpackage's ``__init__`` is the subpackage's name.
    """
    root = Path(package_dir).resolve()
    top = root.name
    files = {_module_name(p, root): p for p in sorted(root.rglob("*.py"))}
    known = set(files)

    def resolve(name: str) -> str | None:
        if name == top:
            return f"{top}.__init__"
        while name and name not in known:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {}
    for mod, path in files.items():
        is_pkg = path.name == "__init__.py"
        here = (top if mod == f"{top}.__init__" else mod) if is_pkg else mod.rpartition(".")[0]
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = here.split(".")[: len(here.split(".")) - (node.level - 1)]
                    src = ".".join(base + ([node.module] if node.module else []))
                else:
                    src = node.module or ""
                names = [f"{src}.{a.name}" if f"{src}.{a.name}" in known else src for a in node.names]
            else:
                continue
            for name in names:
                if name == top or name.startswith(top + "."):
                    target = resolve(name)
                    if target and target != mod:
                        deps.add(target)
        graph[mod] = deps
    return graph


def _cycles(graph: Mapping[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph.get(start, ()))))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on.add(start)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def check_imports(graph: Mapping[str, set[str]], layers=LAYERS) -> list[str]:
    """The breaches of the contract in an import graph, one line each (empty: it holds).

    Parameters
    ----------
    graph : mapping
        module -> modules it imports (:func:`import_graph`).
    layers : the layer table (default :data:`LAYERS`)

    Returns
    -------
    list of str
        A module no unit covers; an import into a higher layer or into a unit beside
        the importer's; each import cycle (its modules).
    """
    names = [n for n, _ in layers]
    problems = []
    for mod in sorted(graph):
        where = layer_of(mod, layers)
        if where is None:
            problems.append(f"{mod}: in no layer (add it to hexaid/_layers.py LAYERS)")
            continue
        for dep in sorted(graph[mod]):
            there = layer_of(dep, layers)
            if there is None or there == where or there[0] < where[0]:
                continue
            what = "a higher layer" if there[0] > where[0] else "a unit beside its own"
            problems.append(f"{mod} ({names[where[0]]}) imports {dep} ({names[there[0]]}): {what}")
    for comp in _cycles(graph):
        problems.append(f"import cycle: {' -> '.join(comp)}")
    return problems
