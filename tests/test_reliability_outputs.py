"""Outputs that cannot hurt (issue 14): no output overwrites or deletes an input or any file
hexaid does not own; unusable destinations exit 2 with one line; nothing partial is left."""

from __future__ import annotations

import errno
import hashlib
import os
import shutil
from pathlib import Path

import pytest

from hexaid.cli import main
from hexaid.errors import InputError
from hexaid.io.atomic import atomic_write_files, atomic_write_text

SAMPLES = Path(__file__).resolve().parents[1] / "data" / "samples"


def _hashes(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture
def flight(tmp_path) -> Path:
    """A copy of the tether sample flight folder, plus an unrelated file of the user's."""
    f = tmp_path / "F"
    shutil.copytree(SAMPLES / "tether", f)
    (f / "notes.txt").write_text("the user's own notes\n")
    return f


def _run(argv, capfd) -> tuple[int, str]:
    rc = main([str(a) for a in argv])
    out, err = capfd.readouterr()
    assert "Traceback" not in err + out
    return rc, err


def _one_line(err: str, *needles: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("argv", [
    ["report", "{F}", "--out", "{F}"],
    ["report", "{F}", "--out", "{T}"],           # the folder that holds the flight folder
    ["report", "{F}/flight.ulg", "--out", "{F}"],
    ["replay", "{F}", "--out", "{F}/flight.ulg"],
    ["replay", "{F}", "--json", "{F}/loadcell.csv"],
    ["ident", "{F}", "--json", "{F}/vehicle.toml"],
    ["ident", "{F}", "--save-vehicle", "{F}/vehicle.toml"],
    ["ident", "{F}", "--plot", "{F}"],
    ["info", "{F}", "--json", "{F}/flight.ulg"],
    ["replay", "{F}", "--out", "{T}/d.csv", "--json", "{T}/d.csv"],
    ["batch", "{T}", "--out", "{T}"],
    ["batch", "{F}", "--out", "{T}"],
], ids=lambda a: " ".join(a))
def test_an_output_over_an_input_is_refused_and_nothing_changes(flight, capfd, argv):
    before = _hashes(flight.parent)
    argv = [a.format(F=flight, T=flight.parent) for a in argv]
    rc, err = _run(argv, capfd)
    assert rc == 2
    opt = next(a for a in argv if a.startswith("--") and a != "--vehicle")
    _one_line(err, opt)
    assert _hashes(flight.parent) == before


def test_report_out_dot_over_a_flight_folder(flight, capfd, monkeypatch):
    monkeypatch.chdir(flight)
    before = _hashes(flight)
    rc, err = _run(["report", ".", "--out", "."], capfd)
    assert rc == 2
    _one_line(err, "--out", "holds the input")
    assert _hashes(flight) == before


def test_report_into_an_existing_folder_keeps_the_users_files(flight, tmp_path, capfd):
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("keep me")
    (out / "sub").mkdir()
    (out / "sub" / "deep.txt").write_text("and me")
    (out / "report.json").write_text("an old report")
    rc, _ = _run(["report", flight, "--out", out], capfd)
    assert rc == 0
    assert sorted(p.name for p in out.iterdir()) == ["junit.xml", "mine.txt", "report.html",
                                                      "report.json", "sub"]
    assert (out / "mine.txt").read_text() == "keep me"
    assert (out / "sub" / "deep.txt").read_text() == "and me"
    assert (out / "report.json").read_text().startswith("{")
    assert [p.name for p in tmp_path.rglob(".*")] == []    # no temporary left


@pytest.mark.parametrize("cmd", [["info", "{F}"], ["replay", "{F}"], ["ident", "{F}"]])
@pytest.mark.parametrize("dest,needle", [
    ("", "empty path"),
    ("{T}", "is a folder"),
    ("/proc/hexaid.json", "cannot write here"),
    ("/dev/null", "regular files only"),
    ("{F}/notes.txt/x.json", "not a folder"),
])
def test_unusable_json_destination_exits_2(flight, capfd, cmd, dest, needle):
    before = _hashes(flight.parent)
    argv = [a.format(F=flight, T=flight.parent) for a in cmd]
    rc, err = _run(argv + ["--json", dest.format(F=flight, T=flight.parent)], capfd)
    assert rc == 2
    _one_line(err, "--json", needle)
    assert _hashes(flight.parent) == before


@pytest.mark.parametrize("dest", ["", "{F}/notes.txt", "/proc/hexaid-report"])
def test_unusable_report_folder_exits_2_and_leaves_nothing(flight, capfd, dest, tmp_path,
                                                           monkeypatch):
    monkeypatch.chdir(tmp_path)
    before = _hashes(tmp_path)
    rc, err = _run(["report", flight, "--out", dest.format(F=flight)], capfd)
    assert rc == 2
    _one_line(err, "--out")
    assert _hashes(tmp_path) == before
    assert [p.name for p in tmp_path.rglob(".*")] == []


def test_full_disk_leaves_no_temporary(tmp_path, monkeypatch):
    import hexaid.io.atomic as atomic

    real_fdopen = os.fdopen

    class Full:
        def __init__(self, fd, mode):
            self.fh = real_fdopen(fd, mode)

        def __enter__(self):
            return self

        def __exit__(self, *a):
            self.fh.close()

        def write(self, data):
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(atomic.os, "fdopen", Full)
    with pytest.raises(InputError, match="No space left on device"):
        atomic_write_text(tmp_path / "new" / "deeper" / "x.json", "{}")
    assert list(tmp_path.iterdir()) == []           # no temporary, no folder created
    (tmp_path / "old.csv").write_text("previous")
    with pytest.raises(InputError, match="No space left"):
        atomic_write_files(tmp_path, {"old.csv": "new", "b.csv": "b"})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.csv"]
    assert (tmp_path / "old.csv").read_text() == "previous"


def test_fifo_device_and_socket_inputs_are_refused_before_opening(tmp_path, capfd):
    import socket

    os.mkfifo(tmp_path / "flight.ulg")
    rc, err = _run(["info", tmp_path / "flight.ulg"], capfd)   # would block forever if opened
    assert rc == 2
    _one_line(err, "flight.ulg", "FIFO")
    rc, err = _run(["info", "/dev/zero"], capfd)
    assert rc == 2
    _one_line(err, "/dev/zero", "device")
    sock = socket.socket(socket.AF_UNIX)
    try:
        sock.bind(str(tmp_path / "s.tlog"))
        rc, err = _run(["ident", tmp_path / "s.tlog"], capfd)
        assert rc == 2
        _one_line(err, "s.tlog", "socket")
    finally:
        sock.close()
    log = tmp_path / "G"
    shutil.copytree(SAMPLES / "tether", log)
    (log / "loadcell.csv").unlink()
    os.mkfifo(log / "loadcell.csv")                        # a FIFO beside the log
    rc, err = _run(["report", log, "--out", tmp_path / "r"], capfd)
    assert rc == 2
    _one_line(err, "loadcell.csv", "FIFO")


def test_a_bug_exits_3_with_the_traceback_saved(monkeypatch, capfd, tmp_path):
    import hexaid.cli.info as info

    def boom(args):
        return 1 // 0

    monkeypatch.setattr(info, "run", boom)
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.delenv("HEXAID_DEBUG", raising=False)
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)
    rc, err = _run(["info", SAMPLES / "tether"], capfd)
    assert rc == 3
    line = _one_line(err, "internal error", "ZeroDivisionError")
    saved = Path(line.split("saved to ")[1].split(";")[0])
    assert saved.parent == tmp_path and "1 // 0" in saved.read_text()


def test_a_file_the_system_refuses_exits_2_naming_it(monkeypatch, capfd):
    import hexaid.cli.info as info

    def denied(args):
        raise PermissionError(13, "Permission denied", "/some/where/flight.ulg")

    monkeypatch.setattr(info, "run", denied)
    rc, err = _run(["info", SAMPLES / "tether"], capfd)
    assert rc == 2
    _one_line(err, "/some/where/flight.ulg", "Permission denied")


def test_numeric_warnings_of_a_report_reach_report_json(flight, tmp_path, monkeypatch, capfd):
    """A numpy RuntimeWarning raised while the report is built is in report.json, the
    --json result and on stderr, once each (issue 14: numeric warnings not only on stderr)."""
    import json

    import numpy as np

    import hexaid.report as rep

    real = rep.build_report

    def build_with_a_warning(*a, **k):
        np.log(np.zeros(1))                     # divide by zero encountered in log
        return real(*a, **k)

    monkeypatch.setattr(rep, "build_report", build_with_a_warning)
    out, js = tmp_path / "rep", tmp_path / "r.json"
    rc, err = _run(["report", flight, "--out", out, "--json", js], capfd)
    assert rc == 0
    wanted = [w for w in json.loads((out / "report.json").read_text())["warnings"]
              if "divide by zero encountered in log" in w]
    assert len(wanted) == 1 and wanted[0].startswith("numeric problem in the computation")
    assert wanted == [w for w in json.loads(js.read_text())["warnings"] if "divide by zero" in w]
    assert err.count("divide by zero encountered in log") == 1


def test_numeric_warnings_leave_out_unclosed_files_of_others():
    """An unclosed file collected during a command (a caller's, another test's) is no
    warning about the command's numbers; a numpy RuntimeWarning is."""
    import warnings

    import numpy as np

    from hexaid.cli.common import numeric_warnings

    with numeric_warnings() as caught:
        warnings.warn("unclosed file <_io.BufferedReader name='x.tlog'>", ResourceWarning,
                      stacklevel=1)
        np.log(np.zeros(1))
    assert len(caught) == 1 and "divide by zero encountered in log" in caught[0]


def _unwritable_folder() -> Path | None:
    """An existing folder this process cannot create files in, even as root (sysfs)."""
    import tempfile

    for cand in (Path("/sys/fs"), Path("/sys"), Path("/proc/sys")):
        if not cand.is_dir():
            continue
        try:
            fd, tmp = tempfile.mkstemp(dir=cand)
        except OSError:
            return cand
        os.close(fd)
        os.unlink(tmp)
    return None


@pytest.mark.parametrize("argv", [
    ["info", "{S}/tether", "--json", "{RO}/i.json"],
    ["ident", "{S}/ident", "--json", "{RO}/i.json"],
    ["ident", "{S}/ident", "--save-vehicle", "{RO}/v.toml"],
    ["replay", "{S}/tether", "--out", "{RO}/d.csv"],
    ["tau", "--td", "0.05", "--plot", "{RO}/fig7.png"],
    ["report", "{S}/tether", "--out", "{RO}/rep"],
], ids=lambda a: " ".join(a[:1] + a[2:3]))
def test_a_destination_the_system_refuses_exits_2_naming_it(argv, capfd):
    """A real unwritable destination (tests run as root, where chmod does not stop a
    write; sysfs refuses every process): exit 2, one line naming the path, nothing made."""
    ro = _unwritable_folder()
    if ro is None:
        pytest.skip("no folder on this machine refuses file creation to this process")
    before = sorted(p.name for p in ro.iterdir())
    args = [a.replace("{S}", str(SAMPLES)).replace("{RO}", str(ro)) for a in argv]
    rc, err = _run(args, capfd)
    assert rc == 2
    line = _one_line(err, str(ro))
    assert "denied" in line.lower() or "read-only" in line.lower() or "cannot" in line.lower()
    assert sorted(p.name for p in ro.iterdir()) == before
