"""The identification JSON's keys against docs/json.md, which lists every one of them."""

from __future__ import annotations

import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "json.md"
#: the parts of a key path that name a channel or an axis, as docs/json.md writes them
_NAMED = ((re.compile(r"^(channels|other_loops)\.[a-z_]+(?=\.|$)"), r"\1.<ch>"),
          (re.compile(r"\.axes\.[a-z_]+(?=\.|$)"), ".axes.<axis>"))


def key_paths(obj, prefix: str = "") -> set[str]:
    """Every leaf's dotted path in ``obj`` (lists of objects as ``name[]``; other lists,
    empty objects and scalars are leaves), with channel and axis names as ``<ch>`` and
    ``<axis>``."""
    if isinstance(obj, dict) and obj:
        out: set[str] = set()
        for k, v in obj.items():
            out |= key_paths(v, f"{prefix}.{k}" if prefix else str(k))
        return out
    if isinstance(obj, list) and obj and all(isinstance(v, dict) for v in obj):
        return set().union(*(key_paths(v, prefix + "[]") for v in obj))
    for pattern, name in _NAMED:
        prefix = pattern.sub(name, prefix)
    return {prefix}


def documented() -> set[str]:
    """The key paths docs/json.md names in backquotes (``a.b.*`` covers all below ``a.b``;
    ``a.b.P``, ``.I`` lists siblings of ``a.b.P``)."""
    text = DOC.read_text(encoding="utf-8")
    out: set[str] = set()
    for quoted in re.findall(r"`([^`\s]+)`", text):
        if quoted.startswith("."):
            continue
        out.add(quoted)
    # ".I", ".D" after a full path: the full path's siblings
    for full, rest in re.findall(r"`([A-Za-z0-9_<>.\[\]]+\.[A-Za-z0-9_]+)`((?:, `\.[A-Za-z0-9_]+`)+)", text):
        parent = full.rsplit(".", 1)[0]
        out |= {parent + s for s in re.findall(r"`(\.[A-Za-z0-9_]+)`", rest)}
    return out


def undocumented(obj) -> list[str]:
    """The key paths of ``obj`` (an identification's JSON) docs/json.md does not list."""
    doc = documented()
    wild = [d[:-1] for d in doc if d.endswith(".*")]

    return sorted(p for p in key_paths(obj) if p not in doc and not any(p.startswith(w) for w in wild))
