"""Start-up settings of the command-line process that do not change any result.

:func:`skip_scipy_array_api_notes`: SciPy (the releases with ``xp_capabilities``; 1.17 here)
writes an "Array API Standard Support" note into the docstring of every function it
decorates with ``xp_capabilities``, while its modules are imported: it parses the docstring
with its numpydoc scraper, appends a table and renders it again.  On the 2-core benchmark
machine that is about 0.45 CPU-s of the 1.9 CPU-s that importing ``scipy.signal``,
``scipy.stats``, ``scipy.interpolate``, ``scipy.optimize`` and ``scipy.special`` takes, in
every process that imports them (the report's main process and its worker import different
halves).  A command-line run never reads those docstrings, so the command line skips the
note: the functions keep their own docstrings (leading blank space stripped, the note
missing) and compute exactly what they computed.  A notebook or any other ``import hexaid``
is not affected: only :func:`hexaid.cli.main` calls it.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys

__all__ = ["skip_scipy_array_api_notes", "ARRAY_API_MODULE"]

#: the SciPy module whose ``xp_capabilities`` decorator writes the note, through its
#: module-level name ``FunctionDoc`` (``scipy._lib._docscrape.FunctionDoc``)
ARRAY_API_MODULE = "scipy._lib._array_api"


class _DocstringAsIs(dict):
    """Stands in for ``FunctionDoc`` in :data:`ARRAY_API_MODULE`: its ``Notes`` take the
    note and drop it, and ``str()`` gives back a first line (the decorator cuts the
    signature line off) and the function's own docstring."""

    def __init__(self, func) -> None:
        super().__init__(Notes=[])
        self._doc = getattr(func, "__doc__", None) or ""

    def __str__(self) -> str:
        return "\n" + self._doc


class _PatchingLoader(importlib.abc.Loader):
    """The module's own loader, then ``FunctionDoc`` replaced (when the module has it)."""

    def __init__(self, loader) -> None:
        self._loader = loader

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module) -> None:
        self._loader.exec_module(module)
        if hasattr(module, "FunctionDoc"):
            module.FunctionDoc = _DocstringAsIs

    def __getattr__(self, name):          # anything else a loader offers: the original's
        return getattr(self._loader, name)


class _ArrayApiFinder(importlib.abc.MetaPathFinder):
    """Finds :data:`ARRAY_API_MODULE` once (by the other finders) and hands it to
    :class:`_PatchingLoader`; takes itself off ``sys.meta_path`` then."""

    def find_spec(self, name, path, target=None):
        if name != ARRAY_API_MODULE:
            return None
        try:
            sys.meta_path.remove(self)
        except ValueError:
            pass
        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None:
            return spec
        spec.loader = _PatchingLoader(spec.loader)
        return spec


def skip_scipy_array_api_notes() -> bool:
    """Make SciPy skip writing its array-API notes into docstrings when it is imported in
    this process (and the processes forked from it); returns whether it put its hook in
    place (False when SciPy's module is imported already, too late, or the hook is there).

    Nothing is imported here: the hook waits on ``sys.meta_path`` until something imports
    SciPy.  See the module docstring for what it saves and why the results are the same.
    """
    if ARRAY_API_MODULE in sys.modules or any(isinstance(f, _ArrayApiFinder) for f in sys.meta_path):
        return False
    sys.meta_path.insert(0, _ArrayApiFinder())
    return True
