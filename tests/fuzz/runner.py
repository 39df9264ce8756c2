"""Run one fuzz case in-process through :func:`hexaid.cli.main` and check the invariants."""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import shutil
import signal
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from .cases import Case

__all__ = ["Outcome", "run_case", "rss_mb", "TMP_MARKERS"]

#: names of hexaid's temporary files: none may be left behind
TMP_MARKERS = (".hexaid-tmp-", ".hexaid-probe-")


class CaseTimeout(BaseException):
    """Raised by SIGPROF inside the case (a BaseException: the CLI catches Exception)."""


@dataclass
class Outcome:
    """What one case did and which invariants it broke (``problems`` empty: all held)."""

    index: int
    command: str
    source: str
    mutation: str
    argv: list[str]
    rc: int | None = None
    elapsed_s: float = 0.0
    peak_rss_mb: float = 0.0
    message: str = ""
    problems: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


def rss_mb() -> float:
    """This process' resident memory [MB] (Linux /proc)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        return 0.0


class _Watch(threading.Thread):
    """Samples the resident memory every 10 ms; ``on_limit`` is called once above the limit."""

    def __init__(self, limit_mb: float, on_limit=None) -> None:
        super().__init__(daemon=True)
        self.limit_mb, self.on_limit, self.peak = limit_mb, on_limit, 0.0
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            r = rss_mb()
            self.peak = max(self.peak, r)
            if r > self.limit_mb and self.on_limit is not None:
                self.on_limit(r)
                self.on_limit = None
            self._halt.wait(0.01)

    def stop(self) -> float:
        self._halt.set()
        self.join()
        return max(self.peak, rss_mb())


def _sha(p: Path) -> str | None:
    try:
        with open(p, "rb") as fh:
            return hashlib.file_digest(fh, "sha256").hexdigest()
    except OSError:
        return None


def _listing(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


#: imported before the first case, so that a timeout cannot interrupt (and poison) an import
PRELOAD = ("scipy.signal", "scipy.optimize", "scipy.interpolate", "control", "pandas",
           "matplotlib.figure", "matplotlib.backends.backend_agg", "pyulog", "pymavlink.mavutil",
           "pymavlink.DFReader", "mcap.reader", "hexaid.ident", "hexaid.dob", "hexaid.report",
           "hexaid.analysis", "hexaid.io.loadcell", "hexaid.report.html", "hexaid.report.figures")


def preload() -> None:
    """Import the heavy libraries once (see :data:`PRELOAD`)."""
    import importlib

    for name in PRELOAD:
        with contextlib.suppress(ImportError):
            importlib.import_module(name)


def run_case(case: Case, root: Path, timeout_s: float = 60.0, mem_limit_mb: float = 2048.0,
             on_memory_limit=None) -> Outcome:
    """Run ``case`` in a fresh folder under ``root`` and check every invariant.

    Parameters
    ----------
    case : Case
    root : Path
        Scratch folder; the case folder is removed afterwards.
    timeout_s : float [s]
        CPU-time limit of the case (SIGPROF: user + system time of this process, so that
        a loaded machine does not turn slowness into a "hang"; the campaign adds a
        wall-clock limit per case in the parent).
    mem_limit_mb : float [MB]
        Resident-memory limit; over it is a problem (and ``on_memory_limit(rss_mb)`` is
        called from the watching thread: the campaign's workers exit there).
    """
    from hexaid.cli import main

    folder = root / f"case{case.index}"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    argv, inputs = case.materialise(folder)
    before = {p: _sha(p) for p in inputs}
    listing0 = _listing(folder)
    out = Outcome(case.index, case.command, case.source, case.mutation, argv)
    cwd = os.getcwd()
    stdout, stderr = io.StringIO(), io.StringIO()

    def alarm(signum, frame):
        raise CaseTimeout()

    preload()
    old = signal.signal(signal.SIGPROF, alarm)
    watch = _Watch(mem_limit_mb, on_memory_limit)
    watch.start()
    t0 = time.monotonic()
    try:
        os.chdir(folder)
        signal.setitimer(signal.ITIMER_PROF, timeout_s)
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            out.rc = main(argv)
    except CaseTimeout:
        out.problems.append(f"timeout: still running after {timeout_s:g} s of CPU time")
    except BaseException as exc:  # noqa: BLE001 - anything escaping main is a finding
        out.problems.append(f"escaped main: {type(exc).__name__}: {exc}")
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0)
        signal.signal(signal.SIGPROF, old)
        out.elapsed_s = time.monotonic() - t0
        out.peak_rss_mb = watch.stop()
        os.chdir(cwd)
    err = stderr.getvalue()
    text = stdout.getvalue() + err
    errors = [ln for ln in err.splitlines() if ln.startswith("hexaid: error:")]
    out.message = (errors[-1] if errors else "")[:400]
    if out.rc is not None and out.rc not in (0, 1, 2):
        out.problems.append(f"exit {out.rc}: {[ln for ln in err.splitlines()][-1:]}")
    if "Traceback" in text:
        out.problems.append("traceback in the output")
    if out.peak_rss_mb > mem_limit_mb:
        out.problems.append(f"memory: {out.peak_rss_mb:.0f} MB resident")
    for p, h in before.items():
        if not p.exists():
            out.problems.append(f"input deleted: {p.name}")
        elif _sha(p) != h:
            out.problems.append(f"input changed: {p.name}")
    after = _listing(folder)
    left = sorted(n for n in after if any(m in n for m in TMP_MARKERS))
    if left:
        out.problems.append(f"temporary files left: {left[:3]}")
    if out.rc == 2:
        new = sorted(after - listing0)
        if new:
            out.problems.append(f"exit 2 but new files: {new[:3]}")
        if len(errors) != 1:
            out.problems.append(f"exit 2 with {len(errors)} error lines")
        elif not _names_something(out.message, folder):
            out.problems.append("exit-2 message names no file or option")
    if case.expect_refusal and out.rc != 2:
        out.problems.append("an output named an input and was not refused")
    shutil.rmtree(folder, ignore_errors=True)
    return out


def _names_something(msg: str, folder: Path) -> bool:
    """The message names a file (the case folder, /proc, /dev) or an option."""
    return (str(folder) in msg or " --" in msg or msg.startswith("hexaid: error: hexaid")
            or "/proc/" in msg or "/dev/" in msg or "--" in msg.split(":")[1])
