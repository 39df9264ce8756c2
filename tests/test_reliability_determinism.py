"""Same input, same output (issue 14): the replay CSV, report.json, the saved vehicle file
and the JSON results are byte for byte the same across runs -- here one run in this
process and one in a fresh interpreter with another hash seed (JUnit's timestamp aside)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

from hexaid.cli import main

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "data" / "samples"


def _commands(tmp: Path) -> list[list[str]]:
    t, i = tmp / "tether", tmp / "ident"
    return [
        ["replay", str(t), "--out", str(tmp / "out" / "d.csv"), "--json", str(tmp / "out" / "r.json")],
        ["ident", str(i), "--save-vehicle", str(tmp / "out" / "v.toml"), "--json",
         str(tmp / "out" / "i.json")],
        ["report", str(t), "--out", str(tmp / "out" / "rep"), "--json", str(tmp / "out" / "rj.json")],
    ]


def _outputs(tmp: Path) -> dict[str, bytes]:
    out = {}
    for p in sorted((tmp / "out").rglob("*")):
        if p.is_file():
            data = p.read_bytes()
            if p.name == "junit.xml":
                data = re.sub(rb'timestamp="[^"]*"', b'timestamp=""', data)
            out[str(p.relative_to(tmp))] = data
    return out


def test_outputs_are_byte_for_byte_identical_across_runs(tmp_path):
    for name in ("tether", "ident"):
        shutil.copytree(SAMPLES / name, tmp_path / name)
    for argv in _commands(tmp_path):
        assert main(argv) in (0, 1), argv
    first = _outputs(tmp_path)
    assert {"out/d.csv", "out/v.toml", "out/rep/report.json", "out/rep/junit.xml",
            "out/rep/report.html", "out/i.json", "out/r.json", "out/rj.json"} <= set(first)
    shutil.rmtree(tmp_path / "out")
    code = ("import sys; from hexaid.cli import main\n"
            f"for argv in {_commands(tmp_path)!r}:\n"
            "    assert main(argv) in (0, 1), argv\n")
    env = dict(os.environ, PYTHONHASHSEED="12345", MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=tmp_path,
                   capture_output=True)
    second = _outputs(tmp_path)
    assert set(second) == set(first)
    differ = [k for k in first if first[k] != second[k]]
    detail = {k: _json_differences(first[k], second[k]) for k in differ if k.endswith(".json")}
    assert differ == [], (differ, detail)


def _json_differences(a: bytes, b: bytes) -> list[str]:
    """The JSON paths whose values differ between two runs (for the failure message)."""
    import json

    found: list[str] = []

    def walk(x, y, path):
        if isinstance(x, dict) and isinstance(y, dict):
            for k in sorted(set(x) | set(y)):
                walk(x.get(k), y.get(k), f"{path}/{k}")
        elif isinstance(x, list) and isinstance(y, list) and len(x) == len(y):
            for i, (u, v) in enumerate(zip(x, y)):
                walk(u, v, f"{path}[{i}]")
        elif x != y:
            found.append(f"{path}: {x!r} != {y!r}")

    walk(json.loads(a), json.loads(b), "")
    return found[:20]
