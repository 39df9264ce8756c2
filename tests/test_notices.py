"""Data-quality warnings as data: the Notice record, its DataQualityWarning, its JSON records,
and that every code hexaid produces is a known one."""

from __future__ import annotations

import ast
import contextlib
import io
import json
import pickle
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import real_file

from hexaid.cli import main
from hexaid.errors import CODES, DataQualityWarning, Notice, notice, notice_records, prefixed
from hexaid.io.loadcell import read_loadcell

PACKAGE = Path(__file__).resolve().parents[1] / "hexaid"


def test_a_notice_is_its_text_with_a_code_and_cannot_change():
    n = Notice("gap", "accel: 2 dropouts", channel="accel", seconds=3)
    assert n == "accel: 2 dropouts" and "dropouts" in n and json.dumps([n]) == '["accel: 2 dropouts"]'
    assert (n.code, n.channel, n.seconds, n.message) == ("gap", "accel", 3.0, "accel: 2 dropouts")
    assert type(n.message) is str
    with pytest.raises(AttributeError):
        n.code = "other"
    back = pickle.loads(pickle.dumps(n))            # across the process pool
    assert isinstance(back, Notice) and back.to_dict() == n.to_dict()
    p = prefixed("import: ", n)
    assert p == "import: accel: 2 dropouts" and (p.code, p.channel, p.seconds) == ("gap", "accel", 3.0)
    assert prefixed("x: ", "plain") == "x: plain"
    with pytest.raises(ValueError, match="unknown warning code"):
        Notice("no-such-code", "text")


def test_notice_issues_a_data_quality_warning_carrying_the_record():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        n = notice("time-jump", "load cell jumps", channel="load cell", seconds=1.5)
    (w,) = caught
    assert issubclass(w.category, DataQualityWarning) and w.message.notice is n
    assert notice_records([n, "plain text"]) == [
        {"code": "time-jump", "message": "load cell jumps", "channel": "load cell", "seconds": 1.5},
        {"code": None, "message": "plain text", "channel": None, "seconds": None}]


def _csv_without_units(path: Path) -> Path:
    t = np.arange(0.0, 2.0, 0.01)
    path.write_text("time,tension\n" + "".join(f"{a:.2f},{5.0 + a:.3f}\n" for a in t))
    return path


def test_api_users_get_the_import_warnings_as_data_quality_warnings(tmp_path):
    with pytest.warns(DataQualityWarning) as rec:
        lc = read_loadcell(_csv_without_units(tmp_path / "lc.csv"))
    issued = [w.message.notice for w in rec if issubclass(w.category, DataQualityWarning)]
    assert [n.code for n in issued] == [w.code for w in lc.warnings] == ["unit-assumed"] * 2
    assert list(issued) == lc.warnings


def test_the_cli_lists_the_codes_beside_the_warnings_and_prints_nothing_twice(tmp_path):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["info", str(_csv_without_units(tmp_path / "lc.csv")), "--json", "-"])
    assert rc == 0
    doc = json.loads(out.getvalue())
    assert [r["message"] for r in doc["warning_records"]] == doc["warnings"]
    assert [r["code"] for r in doc["warning_records"]] == ["unit-assumed"] * 2
    assert "DataQualityWarning" not in err.getvalue()


def test_every_code_in_the_package_is_a_known_one():
    used = set()
    for f in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if (isinstance(node, ast.Call) and getattr(node.func, "id", None) in ("notice", "Notice")
                    and node.args and isinstance(node.args[0], ast.Constant)):
                used.add(node.args[0].value)
    assert used and used <= set(CODES), used - set(CODES)
    assert len(used) >= 20


def _plain_text_warnings(tree: ast.AST) -> list[int]:
    """Lines where a string (not a Notice) is appended to a list named ``warnings`` or ``warns``."""
    def named(node) -> str:
        return node.attr if isinstance(node, ast.Attribute) else getattr(node, "id", "")

    bad = []
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                and node.func.attr == "append" and named(node.func.value) in ("warnings", "warns")
                and node.args and isinstance(node.args[0], (ast.JoinedStr, ast.Constant, ast.BinOp))):
            bad.append(node.lineno)
    return bad


def test_no_warning_is_produced_as_plain_text():
    assert _plain_text_warnings(ast.parse('warnings.append(f"x {1}")\nctx.warns.append("y")\n'
                                          'warnings.append(notice("gap", "z"))')) == [1, 2]
    found = {str(f.relative_to(PACKAGE)): lines for f in PACKAGE.rglob("*.py")
             if (lines := _plain_text_warnings(ast.parse(f.read_text())))}
    assert not found, found


@pytest.mark.parametrize("rel", ["pj-official-plugins/test_bad_schema.mcap", "mavlink-logs",
                                 "toopazo/log_84_2019-5-30-14-41-30.ulg"])
def test_every_warning_of_a_real_log_has_a_code(rel):
    path = real_file(rel)
    if path.is_dir():
        path = sorted(path.glob("*.tlog"))[0]
    out = io.StringIO()
    with contextlib.redirect_stdout(out), warnings.catch_warnings():
        warnings.simplefilter("ignore", DataQualityWarning)
        rc = main(["info", str(path), "--json", "-"])
    assert rc == 0
    records = json.loads(out.getvalue())["warning_records"]
    assert records, "these logs all have warnings"
    assert [r["message"] for r in records if r["code"] is None] == []
