"""``hexaid info``: every topic with pyulog's counts, channels, warnings, exit codes."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest
from conftest import real_file, real_params
from pyulog import ULog

from hexaid.cli import main
from hexaid.cli.info import format_table

ULOGS = real_params("*/*.ulg")


def _cli(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("path", ULOGS)
def test_info_json_lists_every_topic_with_pyulog_counts(path):
    rc, out, err = _cli(["info", str(path), "--json", "-"])
    assert rc == 0 and err == ""
    doc = json.loads(out)
    assert doc["format"] == "ulog"
    with contextlib.redirect_stdout(io.StringIO()):
        ulog = ULog(str(path))
    want: dict[str, dict[str, int]] = {}
    for d in ulog.data_list:
        want.setdefault(d.name, {})[str(d.multi_id)] = len(d.data["timestamp"])
    assert sorted(doc["topics"]) == sorted(want)
    for name, inst in want.items():
        t = doc["topics"][name]
        assert t["instances"] == inst, name
        assert t["count"] == sum(inst.values()), name
        assert t["rate_hz"] >= 0
    span_s = (ulog.last_timestamp - ulog.start_timestamp) * 1e-6
    implausible = [w for w in doc["warnings"] if w.startswith("the log's own time span")]
    if implausible:
        # sample_log_small: one outlying record at 1174 s, the channels end at 6.5 s
        assert f"({span_s:.2f} s)" in implausible[0]
        assert doc["duration_s"] < span_s
        assert f"{doc['duration_s']:.3f} s" in implausible[0]
    else:
        assert doc["duration_s"] == pytest.approx(span_s)
    for name, ch in doc["channels"].items():
        assert set(ch) >= {"source", "count", "rate_hz"}
        topic = ch["source"].lstrip("-").split(".")[0]
        assert topic in want, (name, ch["source"])
        assert ch["count"] >= 1
    assert isinstance(doc["warnings"], list)


def test_table_on_terminal_and_json_to_file(tmp_path):
    path = real_file("pyulog/sample_px4_events.ulg")
    dest = tmp_path / "out" / "info.json"
    dest.parent.mkdir()
    rc, out, err = _cli(["info", str(path), "--json", str(dest)])
    assert rc == 0 and err == ""
    doc = json.loads(dest.read_text())
    assert len(doc["topics"]) == 65  # SOURCES.md: 65 topics
    # the table lists every topic and channel
    assert out == format_table(doc)
    for name in doc["topics"]:
        assert f"  {name} " in out
    assert "telemetry_status" in out and "0:31 1:31 2:31 3:31" in out
    assert "-vehicle_attitude_setpoint.thrust_body[2]" in out
    # attitude at ~21 Hz: the rate check names SDLOG_PROFILE bits 3 and 4 and this log's value
    assert [r["message"] for r in doc["warning_records"]] == doc["warnings"]
    (w,) = [r["message"] for r in doc["warning_records"] if r["code"] == "rate-too-low"]
    assert "attitude 20.8 Hz" in w and "SDLOG_PROFILE=131, use 155" in w
    assert "accel " not in w  # sensor_combined at 250 Hz is fast enough


def test_flight_folder_with_loadcell(tmp_path):
    src = real_file("pyulog/sample.ulg")
    folder = tmp_path / "flight"
    folder.mkdir()
    (folder / "log.ulg").symlink_to(src)
    t = np.arange(20) * 0.02
    (folder / "loadcell.csv").write_text(
        "time_s,tension_N\n" + "".join(f"{float(a)!r},{float(2.0 * a)!r}\n" for a in t))
    rc, out, err = _cli(["info", str(folder), "--json", "-"])
    assert rc == 0 and err == ""
    doc = json.loads(out)
    assert doc["topics"]["sensor_combined"]["count"] == 17070
    assert doc["loadcell"]["count"] == 20
    assert doc["loadcell"]["rate_hz"] == pytest.approx(50.0)
    # an unreadable load cell does not hide the log: it becomes a warning
    (folder / "loadcell.csv").write_text("a,b\n1,2\n")
    rc, out, err = _cli(["info", str(folder), "--json", "-"])
    doc = json.loads(out)
    assert rc == 0 and "loadcell" not in doc
    assert any(w.startswith("load cell:") and "'a', 'b'" in w for w in doc["warnings"])
    # a second log makes the folder ambiguous
    (folder / "other.ulg").symlink_to(src)
    rc, out, err = _cli(["info", str(folder)])
    assert rc == 2 and "several logs" in err and len(err.strip().splitlines()) == 1


def test_instance_only_for_ulog_and_non_log_files(tmp_path):
    tlog = real_file("mavlink-logs/20211125-124019.tlog")
    rc, _out, err = _cli(["info", str(tlog), "--instance", "1"])
    assert rc == 2 and "--instance applies to ULog" in err
    txt = tmp_path / "readme.txt"
    txt.write_text("hello")
    rc, _out, err = _cli(["info", str(txt)])
    assert rc == 2 and "unknown log format" in err and str(txt) in err
    assert len(err.strip().splitlines()) == 1
    rc, _out, err = _cli(["info", str(tmp_path / "nope.ulg")])
    assert rc == 2 and "no such file" in err
