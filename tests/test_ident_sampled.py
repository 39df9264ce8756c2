"""Setpoints logged below the rate the controller computes them at are samples of a faster
signal: interpolated, not held (hexaid.ident.signals.sampled_setpoint).

PX4's logger writes a topic at most once per logging interval, the latest message at that
moment (10 Hz for vehicle_attitude_setpoint, about 31 Hz for vehicle_rates_setpoint by
default).  Holding such samples lags the setpoint the loops really followed by half a log
period (50 ms at 10 Hz), and the identified delay comes out that much too small, negative
on real logs.  The truth here is the simulator's injected transport delay."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from conftest import real_file

import hexaid.ident.signals as signals
from hexaid.cli.common import vehicle_or_default
from hexaid.ident import identify
from hexaid.io.read import read_flight

#: PX4's default logging intervals [s] of the topics behind these channels
_INTERVALS = {"attitude_sp": 0.100, "rates_sp": 0.030, "attitude": 0.030}


def _px4_logger(ch, interval_s: float, rng) -> object:
    """``ch`` as PX4's logger records it: waking every 4-6 ms, it writes the latest sample
    once ``interval_s`` has passed since its last write."""
    t, keep, last, wake = ch.t_s, [], -1e9, float(ch.t_s[0])
    while wake < t[-1]:
        wake += rng.uniform(0.004, 0.006)
        if wake - last >= interval_s:
            i = int(np.searchsorted(t, wake, side="right")) - 1
            if i >= 0 and (not keep or i != keep[-1]):
                keep.append(i)
                last = wake
    keep = np.asarray(keep)
    return dataclasses.replace(ch, t_s=t[keep], values=ch.values[keep])


@pytest.fixture(scope="module")
def default_rate_flight(tmp_path_factory):
    from hexaid.sim.folder import simulate_folder

    folder = simulate_folder("ident", "ulog", tmp_path_factory.mktemp("px4") / "f", seed=5,
                             duration_s=40.0, profile="px4")
    flight = read_flight(folder / "flight.ulg")
    rng = np.random.default_rng(0)
    chans = dict(flight.channels)
    for name, interval in _INTERVALS.items():
        chans[name] = _px4_logger(chans[name], interval, rng)
    sp = chans["attitude_sp"]              # thrust and attitude setpoints: one topic
    thr = flight.channels["thrust_sp"]
    chans["thrust_sp"] = dataclasses.replace(thr, t_s=sp.t_s,
                                             values=np.interp(sp.t_s, thr.t_s, thr.values))
    truth = json.loads((folder / "truth.json").read_text())["delays_s"]
    return flight, dataclasses.replace(flight, channels=chans), truth


def _attitude_loop(ident, axis):
    for c in (ident.channels[axis], ident.other_loops.get(axis)):
        if c is not None and c.loop == "attitude":
            return c
    raise AssertionError(f"no attitude-loop delay for {axis}")


def test_the_evidence_for_sampled_setpoints(default_rate_flight):
    full, logged, _truth = default_rate_flight
    for name in ("attitude_sp", "rates_sp", "thrust_sp"):
        assert not signals.sampled_setpoint(full, full.channel(name))        # 250 Hz, even
        assert signals.sampled_setpoint(logged, logged.channel(name))        # 10 / 31 Hz
    events = read_flight(real_file("pyulog/sample_px4_events.ulg"))         # 40/48/56 ms
    assert signals.sampled_setpoint(events, events.channel("attitude_sp"))


def test_default_logging_rates_give_the_true_attitude_delay(default_rate_flight, monkeypatch):
    _full, logged, truth = default_rate_flight
    vehicle = vehicle_or_default(None, None)
    ident = identify(logged, vehicle)
    for axis in ("roll", "pitch"):
        c = _attitude_loop(ident, axis)
        assert c.T_d_s == pytest.approx(truth[axis], abs=0.006), axis     # 43.7 ms injected
    # held, as before: the delay comes out about half the 100 ms log period short
    monkeypatch.setattr(signals, "sampled_setpoint", lambda flight, channel: False)
    held = identify(logged, vehicle)
    for axis in ("roll", "pitch"):
        assert _attitude_loop(held, axis).T_d_s < truth[axis] - 0.03, axis
