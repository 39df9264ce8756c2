"""The vehicle file's thrust scale from a flight that barely excites the thrust channel."""

from __future__ import annotations

import pytest

from hexaid.ident import identify
from hexaid.io import Vehicle, read_flight
from hexaid.sim.folder import simulate_folder


def test_tether_only_flight_takes_scale_from_hover_thrust(tmp_path):
    folder = simulate_folder("tether", "ulog", tmp_path / "t", seed=11, duration_s=30.0)
    base = Vehicle.load(folder / "vehicle.toml")
    assert base.thrust_scale_n is None
    ident = identify(read_flight(folder / "flight.ulg"), base)
    veh = ident.to_vehicle(base)
    # the simulator's K is 45 N; its hover-thrust estimate carries 0.2 % noise
    assert veh.thrust_scale_n == pytest.approx(45.0, rel=0.01)
    if abs(ident.thrust.K / 45.0 - 1) > 0.2 or ident.thrust.fit_percent < 50:
        assert any("taken from g / hover thrust" in w for w in ident.warnings)
    else:   # a well-supported fit is kept as it is
        assert veh.thrust_scale_n == ident.thrust.K


def test_long_logs_use_the_most_excited_windows_up_to_the_cap():
    from pathlib import Path

    from hexaid.ident.segments import SegmentOptions, select_segments
    from hexaid.ident.signals import prepare_signals

    folder = Path(__file__).resolve().parents[1] / "data" / "samples" / "ident"
    veh = Vehicle.load(folder / "vehicle.toml")
    sig = prepare_signals(read_flight(folder / "flight.ulg"), veh.mass_kg)
    full = select_segments(sig)
    capped = select_segments(sig, opts=SegmentOptions(max_total_s=10.0))
    length = lambda segs: sum(b - a for a, b in segs.intervals_s)  # noqa: E731
    assert length(full) > 20.0
    assert 9.9 <= length(capped) <= 15.0          # whole 5 s windows, the budget reached
    assert any("most excited" in n for n in capped.notes)
    # every capped window lies inside the uncapped selection
    for a, b in capped.intervals_s:
        assert any(a >= c - 1e-9 and b <= d + 1e-9 for c, d in full.intervals_s)
