"""The fuzz campaign: ``python -m tests.fuzz --cases N --seed S [--jobs J] [--log FILE]``.

Each job is a worker process (``python -m tests.fuzz --worker``) that runs cases in-process
(:func:`tests.fuzz.runner.run_case`) and answers one JSON line per case.  The parent kills a
worker that does not answer within the hard limit (a hang in C code, past SIGALRM) or that
exits on the memory limit, records the case as such and starts a new worker.  At the end
it prints the counts (per command, per exit code, per problem) as JSON.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import queue
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

EXIT_MEMORY = 99


def _worker(seed: int, timeout_s: float, mem_mb: float, quick: bool = False) -> int:
    import resource

    from .cases import make_case, sources
    from .runner import run_case

    soft = int(4 * mem_mb * 2**20)          # address-space cap: far above the RSS limit
    resource.setrlimit(resource.RLIMIT_AS, (soft, soft))
    srcs = sources()
    root = Path(tempfile.mkdtemp(prefix="hexaid-fuzz-"))
    out = sys.stdout
    sys.stdout = open(os.devnull, "w")       # stray prints must not break the protocol

    def over(rss):
        out.write(json.dumps({"memory_mb": rss}) + "\n")
        out.flush()
        os._exit(EXIT_MEMORY)

    for line in sys.stdin:
        index = int(line)
        res = run_case(make_case(seed, index, srcs, quick), root, timeout_s, mem_mb, over).to_dict()
        out.write(json.dumps(res) + "\n")
        out.flush()
        if any(p.startswith(("timeout", "escaped")) for p in res["problems"]):
            return 0   # interrupted mid-computation: module state may be damaged; restart
    return 0


class _Slot:
    """One worker process and the case it runs."""

    def __init__(self, args) -> None:
        self.args = args
        self.proc: subprocess.Popen | None = None
        self.lines: queue.Queue = queue.Queue()

    def start(self) -> None:
        cmd = [sys.executable, "-m", "tests.fuzz", "--worker", "--seed", str(self.args.seed),
               "--timeout", str(self.args.timeout), "--mem-mb", str(self.args.mem_mb)]
        cmd += ["--quick"] if self.args.quick else []
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, text=True, bufsize=1,
                                     cwd=Path(__file__).resolve().parents[2])
        self.lines = queue.Queue()
        proc, lines = self.proc, self.lines
        threading.Thread(target=lambda: [lines.put(ln) for ln in proc.stdout] + [lines.put(None)],
                         daemon=True).start()

    def run(self, index: int) -> dict:
        if self.proc is None or self.proc.poll() is not None:
            self.start()
        self.proc.stdin.write(f"{index}\n")
        self.proc.stdin.flush()
        hard = self.args.wall
        try:
            line = self.lines.get(timeout=hard)
        except queue.Empty:
            line = "hang"
        if line is None or line == "hang" or '"memory_mb"' in line:
            what = {None: "worker died", "hang": f"hang: no answer after {hard:g} s"}.get(line)
            if what is None:
                what = f"memory: {json.loads(line)['memory_mb']:.0f} MB resident (worker stopped)"
            self.proc.kill()
            self.proc.wait()
            self.proc = None
            return {"index": index, "rc": None, "problems": [what]}
        res = json.loads(line)
        if any(p.startswith(("timeout", "escaped")) for p in res.get("problems", [])):
            try:                       # the worker exits after such a case: wait for it
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
            self.proc = None
        return res


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.fuzz", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cases", type=int, default=300)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--start", type=int, default=0, help="first case index")
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--timeout", type=float, default=60.0, help="CPU time per case [s]")
    p.add_argument("--wall", type=float, default=300.0,
                   help="wall-clock limit per case [s] (a hang in C code; the worker is killed)")
    p.add_argument("--mem-mb", type=float, default=2048.0, help="resident memory limit [MB]")
    p.add_argument("--log", default=None, help="append every outcome as a JSON line here")
    p.add_argument("--quick", action="store_true",
                   help="the test suite's cases: analysed logs cut to a few seconds of flight")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    os.environ.setdefault("MPLBACKEND", "Agg")
    if a.worker:
        return _worker(a.seed, a.timeout, a.mem_mb, a.quick)
    todo: queue.Queue = queue.Queue()
    for i in range(a.start, a.start + a.cases):
        todo.put(i)
    results: list[dict] = []
    lock = threading.Lock()
    log = open(a.log, "a") if a.log else None
    t0 = time.monotonic()

    def drive() -> None:
        slot = _Slot(a)
        while True:
            try:
                i = todo.get_nowait()
            except queue.Empty:
                break
            r = slot.run(i)
            with lock:
                results.append(r)
                if log:
                    log.write(json.dumps(r) + "\n")
                    log.flush()
                if r.get("problems"):
                    print(json.dumps({k: r.get(k) for k in ("index", "command", "source",
                                                            "mutation", "argv", "rc",
                                                            "problems", "message")}),
                          file=sys.stderr, flush=True)
        if slot.proc is not None:
            slot.proc.stdin.close()
            slot.proc.wait()

    threads = [threading.Thread(target=drive) for _ in range(max(1, a.jobs))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    print(json.dumps(summarise(results, time.monotonic() - t0, a), indent=2))
    return 1 if any(r.get("problems") for r in results) else 0


def summarise(results: list[dict], elapsed_s: float, a) -> dict:
    """Counts per command and exit code, the problems, the largest time and memory."""
    per = collections.defaultdict(collections.Counter)
    problems = collections.Counter()
    for r in results:
        per[r.get("command", "?")][str(r.get("rc"))] += 1
        for pr in r.get("problems") or []:
            problems[pr.split(":")[0]] += 1
    return {
        "command": f"python -m tests.fuzz --cases {a.cases} --seed {a.seed} --start {a.start} "
                   f"--jobs {a.jobs} --timeout {a.timeout:g} --wall {a.wall:g} --mem-mb {a.mem_mb:g}"
                   + (" --quick" if a.quick else ""),
        "cases": len(results), "elapsed_s": round(elapsed_s, 1),
        "per_command_exit_codes": {k: dict(v) for k, v in sorted(per.items())},
        "cases_with_problems": sum(1 for r in results if r.get("problems")),
        "problems": dict(problems),
        "max_elapsed_s": max((r.get("elapsed_s", 0.0) for r in results), default=0.0),
        "max_peak_rss_mb": max((r.get("peak_rss_mb", 0.0) for r in results), default=0.0),
    }


if __name__ == "__main__":
    sys.exit(main())
