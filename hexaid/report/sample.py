"""The bundled sample flight that ``hexaid report`` runs on when given no LOG."""

from __future__ import annotations

from pathlib import Path

from hexaid.errors import InputError

__all__ = ["SAMPLE_RELATIVE", "find_sample"]

#: the sample flight folder, relative to the repository root
SAMPLE_RELATIVE = Path("data") / "samples" / "tether"


def find_sample(cwd: str | Path | None = None) -> Path:
    """``data/samples/tether`` in the current folder, else beside the package's source tree.

    Raises
    ------
    InputError
        Neither exists (an installed package without the repository).
    """
    here = Path.cwd() if cwd is None else Path(cwd)
    tried = [here / SAMPLE_RELATIVE]
    import hexaid

    tried.append(Path(hexaid.__file__).resolve().parents[1] / SAMPLE_RELATIVE)
    for p in tried:
        if p.is_dir():
            return p
    raise InputError("no LOG given and the bundled sample flight is not there (looked in "
                     + ", ".join(str(p) for p in tried) + "): run from the repository root or "
                     "give a LOG or flight folder")
