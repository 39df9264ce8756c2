"""``hexaid info`` warns when a log holds nothing hexaid can use (issue 17)."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

from conftest import real_file

from hexaid.cli import main

SAMPLES = Path(__file__).resolve().parents[1] / "data" / "samples"


def _info(path: Path) -> dict:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["info", str(path), "--json", "-"]) == 0
    return json.loads(buf.getvalue())


def test_a_log_with_no_usable_channel_warns():
    doc = _info(real_file("rosbag2/talker.mcap"))      # a ROS 2 chatter bag: strings only
    assert doc["channels"] == {}
    assert any(w.startswith("no usable channel: hexaid found none of its signals")
               for w in doc["warnings"])


def test_a_log_without_the_replay_channels_says_which():
    doc = _info(real_file("impulse-response/log1.ulg"))
    assert "attitude" not in doc["channels"]
    assert "no attitude channel: the DOB replay and the report need accel, attitude, " \
        "attitude_sp, thrust_sp" in doc["warnings"]


def test_a_complete_log_has_no_such_warning():
    doc = _info(SAMPLES / "tether")
    assert not [w for w in doc["warnings"] if w.startswith("no ")]
