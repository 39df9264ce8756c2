"""Help texts (issue 17): plain text, every option with help and its default."""

from __future__ import annotations

import argparse
import contextlib
import io
import re

import pytest

from hexaid.cli import COMMANDS, build_parser, main


def _subparsers(parser):
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            return a.choices
    return {}


@pytest.fixture(scope="module")
def helps():
    out = {}
    for name in COMMANDS:
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            assert main([name, "--help"]) == 0
        out[name] = buf.getvalue()
    return out


def test_every_command_has_a_parser():
    assert set(_subparsers(build_parser())) == set(COMMANDS)


@pytest.mark.parametrize("name", COMMANDS)
def test_help_is_plain_text(helps, name):
    text = helps[name]
    assert "``" not in text and "%%" not in text, text
    assert not re.search(r":(func|class|meth|mod|data|attr):`", text), text


@pytest.mark.parametrize("name", COMMANDS)
def test_every_option_has_help_and_its_default(name):
    sp = _subparsers(build_parser())[name]
    fmt = sp._get_formatter()
    for a in sp._actions:
        if isinstance(a, (argparse._HelpAction, argparse._VersionAction)):
            continue
        assert a.help, (name, a.dest)
        shown = fmt._expand_help(a) if a.help else ""
        if a.option_strings and a.default not in (None, False, argparse.SUPPRESS):
            assert "default" in shown, (name, a.option_strings, shown)
            assert str(a.default) in shown or "default:" not in shown, (name, shown)


def test_plain_text_rules():
    from hexaid.cli.helptext import plain_text

    assert plain_text("``a`` :func:`~x.y` :class:`Z` `q` 5 %%") == "a x.y Z q 5 %"
    assert plain_text("no markup, 50% said") == "no markup, 50% said"


def test_simulate_takes_json(tmp_path):
    import json

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["simulate", "ident", "--duration", "2", "--out", str(tmp_path / "f"),
                     "--json", "-"]) == 0
    doc = json.loads(buf.getvalue())           # stdout is the JSON only
    assert doc["scenario"] == "ident" and doc["seed"] == 0 and doc["duration_s"] == 2.0
    assert doc["files"] == ["flight.ulg", "truth.json", "vehicle.toml"]
    truth = json.loads((tmp_path / "f" / "truth.json").read_text())
    assert truth["duration_s"] == doc["duration_s"]


def test_the_console_script_ends_at_once_with_its_output_whole(tmp_path):
    """``python -m hexaid`` leaves by ``os._exit`` when nothing else runs: the exit code is
    the command's and its output, piped (block-buffered), arrives whole."""
    import json
    import os
    import subprocess
    import sys
    import threading
    from pathlib import Path

    from hexaid.cli import _nothing_running

    sample = Path(__file__).resolve().parents[1] / "data" / "samples" / "ident" / "flight.ulg"
    run = [sys.executable, "-m", "hexaid", "info", str(sample), "--json", "-"]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    out = subprocess.run(run, capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout)["topics"]
    bad = subprocess.run(run[:4] + [str(tmp_path / "none.ulg")], capture_output=True, text=True,
                         env=env, timeout=120)
    assert bad.returncode == 2 and bad.stderr.startswith("hexaid: error:")
    stop = threading.Event()
    worker = threading.Thread(target=stop.wait)
    worker.start()
    try:
        assert not _nothing_running()       # a thread still runs: the normal exit
    finally:
        stop.set()
        worker.join()
