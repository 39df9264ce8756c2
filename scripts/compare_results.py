#!/usr/bin/env python3
"""Digest every result hexaid produces, to show that a change leaves them bit for bit the same.

``python scripts/compare_results.py --out digest.json`` runs ``info``, ``ident
--save-vehicle``, ``replay --out CSV``, ``tau`` and ``report`` (JSON outputs, the d̂ CSV
and its units file, the saved vehicle file, the report folder) on every folder of
``data/samples``, on two short simulated flights written as tlog and MCAP (the simulator's
files are digested too) and on a few public real logs (ULog, tlog, DataFlash .bin, MCAP
from ``$HEXAID_REAL_DATA``, default ``../shared/data/real``), and writes one sha256 per
output, per exit code and per console stream. ``--compare digest.json`` runs the same and
lists every output whose digest differs (exit 1), or says that all are identical (exit 0).

Each command runs in a fresh ``python -m hexaid`` process on a snapshot of the code and
samples under ``--root`` (default: this checkout; copied first, so the checkout may change
while the script runs), so the digest of another checkout is taken by pointing ``--root``
at it. Text outputs are hashed with the checkout and work-folder paths replaced by
``<ROOT>``/``<WORK>`` and JUnit's ``timestamp``/``time`` attributes masked, so two
checkouts of the same code give the same digest.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import functools
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

#: Real logs (relative to the real-data folder): ULog airborne and on the ground, tlog, .bin, MCAP.
REAL_LOGS = (
    "pyulog/sample_px4_events.ulg",
    "toopazo/log_84_2019-5-30-14-41-30.ulg",
    "toopazo/log_77_2019-5-30-13-52-00.ulg",
    "mavlink-logs/2021-12-08-14-59-44.tlog",
    "methodic-configurator/backend_log_80k.bin",
    "pj-official-plugins/test_publish_vs_log_time.mcap",
)

#: Simulated flights: (name, scenario, format, seed, duration [s]).
SIMULATED = (
    ("sim_tlog", "ident", "tlog", 4, 14.0),
    ("sim_mcap", "tether", "mcap", 5, 10.0),
)

_JUNIT_MASK = re.compile(rb'\b(timestamp|time)="[^"]*"')
_TEXT_SUFFIXES = {".json", ".csv", ".toml", ".html", ".xml", ".txt", ".md", ".svg", ""}


def _digest(data: bytes, masks: list[tuple[bytes, bytes]], junit: bool = False) -> str:
    for old, new in masks:
        data = data.replace(old, new)
    if junit:
        data = _JUNIT_MASK.sub(rb'\1="*"', data)
    return hashlib.sha256(data).hexdigest()


def _file_digests(folder: Path, masks: list[tuple[bytes, bytes]]) -> dict[str, str]:
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            data = p.read_bytes()
            text = p.suffix.lower() in _TEXT_SUFFIXES
            out[p.relative_to(folder).as_posix()] = _digest(
                data, masks if text else [], junit=p.suffix.lower() == ".xml")
    return out


class Runner:
    """Run ``python -m hexaid`` commands on the code of ``root`` in ``work``."""

    def __init__(self, root: Path, work: Path, verbose: bool):
        self.root, self.work, self.verbose = root, work, verbose
        self.masks = [(str(root).encode(), b"<ROOT>"), (str(work).encode(), b"<WORK>")]
        self.env = dict(os.environ, PYTHONPATH=str(root), MPLBACKEND="Agg", HEXAID_JOBS="1",
                        PYTHONHASHSEED="0")
        self.results: dict[str, dict] = {}

    def run(self, key: str, args: list[str], outdir: Path | None = None) -> int:
        """Run one command; digest its exit code, stdout, stderr and the files it wrote in outdir."""
        t0 = time.monotonic()
        if outdir is not None:
            outdir.mkdir(parents=True, exist_ok=True)
        p = subprocess.run([sys.executable, "-m", "hexaid", *args], cwd=self.work, env=self.env,
                           capture_output=True, timeout=900)
        entry = {"exit": p.returncode, "stdout": _digest(p.stdout, self.masks),
                 "stderr": _digest(p.stderr, self.masks)}
        if outdir is not None:
            for name, h in _file_digests(outdir, self.masks).items():
                entry[name] = h
        self.results[key] = entry
        if self.verbose:
            print(f"{time.monotonic() - t0:6.1f} s  exit {p.returncode}  {key}", file=sys.stderr)
        return p.returncode


def _chain(r: Runner, key: str, log: str, *, report: bool, vehicle_from_ident: bool) -> None:
    """info, ident --save-vehicle, replay --out, tau (and report) on one log or folder."""
    out = r.work / key
    r.run(f"{key}/info", ["info", log, "--json", str(out / "info" / "info.json")], out / "info")
    d = out / "ident"
    rc = r.run(f"{key}/ident", ["ident", log, "--json", str(d / "ident.json"),
                                "--save-vehicle", str(d / "vehicle.toml")], d)
    veh = ["--vehicle", str(d / "vehicle.toml")] if vehicle_from_ident and rc == 0 else []
    d = out / "replay"
    r.run(f"{key}/replay", ["replay", log, *veh, "--columns", "all", "--out", str(d / "d_hat.csv"),
                            "--json", str(d / "replay.json")], d)
    d = out / "tau"
    r.run(f"{key}/tau", ["tau", log, *veh, "--json", str(d / "tau.json")], d)
    if report:
        d = out / "report"
        r.run(f"{key}/report", ["report", log, "--out", str(d / "out"),
                                "--json", str(d / "report.json")], d)


def _simulated(r: Runner, name: str, scen: str, fmt: str, seed: int, dur: float) -> None:
    """Simulate a short flight (its files digested), then the whole chain on it."""
    d = r.work / name / "flight"
    r.run(f"{name}/simulate", ["simulate", scen, "--format", fmt, "--seed", str(seed),
                               "--duration", str(dur), "--out", str(d)], d)
    for f in d.rglob("*"):  # the saved vehicle file names the log's date: fix it
        os.utime(f, (1.7e9, 1.7e9))
    _chain(r, name, str(d), report=True, vehicle_from_ident=False)


def collect(root: Path, real: Path | None, verbose: bool, jobs: int) -> dict:
    """Run every case on the code of ``root`` (``jobs`` flights at a time); return
    {command: {output: sha256}}."""
    with tempfile.TemporaryDirectory(prefix="hexaid-compare-") as tmp:
        code = Path(tmp) / "code"       # a snapshot: the checkout may change while this runs
        skip = shutil.ignore_patterns("__pycache__", "*.pyc")
        shutil.copytree(root / "hexaid", code / "hexaid", ignore=skip)
        shutil.copytree(root / "data" / "samples", code / "data" / "samples", ignore=skip)
        for f in (code / "data").rglob("*"):   # the saved vehicle file names the log's date
            os.utime(f, (1.7e9, 1.7e9))
        root = code
        r = Runner(root, Path(tmp) / "work", verbose)
        r.work.mkdir()
        todo = [lambda: r.run("tau/td", ["tau", "--td", "0.1", "--td-ci95", "0.08", "0.12", "--json",
                                         str(r.work / "tau_td" / "tau.json")], r.work / "tau_td")]
        for folder in sorted((root / "data" / "samples").iterdir()):
            if folder.is_dir():
                todo.append(functools.partial(_chain, r, f"samples/{folder.name}", str(folder),
                                              report=(folder / "loadcell.csv").exists(),
                                              vehicle_from_ident=False))
        todo += [functools.partial(_simulated, r, *case) for case in SIMULATED]
        if real is not None:
            todo += [functools.partial(_chain, r, f"real/{rel}", str(real / rel), report=False,
                                       vehicle_from_ident=rel.startswith("toopazo/log_84"))
                     for rel in REAL_LOGS if (real / rel).exists()]
        else:
            print("compare_results: no real logs found (--real); only samples and simulated flights",
                  file=sys.stderr)
        with concurrent.futures.ThreadPoolExecutor(max_workers=jobs) as pool:
            for fut in [pool.submit(job) for job in todo]:
                fut.result()
        return r.results


def _real_default() -> Path | None:
    for cand in (os.environ.get("HEXAID_REAL_DATA"), HERE.parent / "shared" / "data" / "real",
                 HERE.parents[1] / "shared" / "data" / "real"):
        if cand and Path(cand).is_dir():
            return Path(cand).resolve()
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=HERE, help="checkout whose code is run (default: this one)")
    ap.add_argument("--real", type=Path, default=_real_default(),
                    help="folder of the public real logs (default: $HEXAID_REAL_DATA or ../shared/data/real)")
    ap.add_argument("--jobs", type=int, default=2, help="flights run at a time (default 2)")
    ap.add_argument("--out", type=Path, help="write the digest here")
    ap.add_argument("--compare", type=Path, metavar="DIGEST", help="compare against this digest")
    ap.add_argument("-q", "--quiet", action="store_true")
    a = ap.parse_args(argv)
    t0 = time.monotonic()
    results = collect(a.root.resolve(), a.real.resolve() if a.real else None, not a.quiet, a.jobs)
    if a.out:
        a.out.write_text(json.dumps({"cases": results}, indent=1, sort_keys=True) + "\n")
    n = sum(len(v) for v in results.values())
    print(f"{len(results)} commands, {n} digests in {time.monotonic() - t0:.0f} s", file=sys.stderr)
    if a.compare is None:
        return 0
    ref = json.loads(a.compare.read_text())["cases"]
    diffs = []
    for key in sorted(set(ref) | set(results)):
        old, new = ref.get(key, {}), results.get(key, {})
        for name in sorted(set(old) | set(new)):
            if old.get(name) != new.get(name):
                diffs.append(f"{key}: {name}: {old.get(name, 'missing')} -> {new.get(name, 'missing')}")
    for line in diffs:
        print(line)
    print(f"{'DIFFERENT' if diffs else 'identical'}: {len(diffs)} of {n} digests differ from {a.compare}")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
