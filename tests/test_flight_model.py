"""The Flight model (interpolation, resampling, pandas) and the vehicle file round trip."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hexaid.core.pid import PID
from hexaid.errors import InputError, LogFormatError, MissingSignalError
from hexaid.io.flight import Channel, Flight, clean_time_base, find_gaps
from hexaid.io.vehicle import Vehicle


def _flight(**channels) -> Flight:
    return Flight(path="x.ulg", format="ulog", channels=channels)


def test_channel_interp_linear_and_held_at_ends():
    ch = Channel("thrust_sp", [0.0, 1.0, 2.0], [0.0, 10.0, 40.0], "s.t", "normalized")
    np.testing.assert_allclose(ch.interp(np.array([-1.0, 0.25, 1.5, 3.0])),
                               [0.0, 2.5, 25.0, 40.0])
    assert ch.rate_hz == pytest.approx(1.0)
    v3 = Channel("position", [0.0, 2.0], [[0, 0, 0], [2, -4, 6]], "p", "m")
    np.testing.assert_allclose(v3.interp(np.array([0.5])), [[0.5, -1.0, 1.5]])
    sub = ch.between(0.5, 2.0)
    assert sub.t_s.tolist() == [1.0] and sub.values.tolist() == [10.0]
    with pytest.raises(ValueError, match="does not match"):
        Channel("accel", [0.0, 1.0], np.zeros((3, 3)), "a")


def test_quaternion_interp_is_sign_continuous_and_unit():
    # identity, then 90 deg about z stored with the opposite sign (same rotation)
    q1 = -np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])
    ch = Channel("attitude", [0.0, 1.0], [[1.0, 0, 0, 0], q1], "q", "1")
    mid = ch.interp(np.array([0.5]))[0]
    np.testing.assert_allclose(mid, [math.cos(math.pi / 8), 0, 0, math.sin(math.pi / 8)],
                               atol=1e-12)
    assert np.linalg.norm(mid) == pytest.approx(1.0)


def test_resample_on_common_span_and_explicit_grid():
    t_a = np.arange(0.0, 2.0001, 0.01)               # 100 Hz, 0..2 s
    t_b = np.arange(0.5, 3.0001, 0.02)               # 50 Hz, 0.5..3 s
    a = Channel("thrust_sp", t_a, 3.0 * t_a, "a", "normalized")
    b = Channel("position", t_b, np.stack([t_b, -t_b, 2 * t_b], 1), "b", "m")
    fl = _flight(thrust_sp=a, position=b)
    t, vals = fl.resample(["thrust_sp", "position"])
    assert t[0] == pytest.approx(0.5) and t[-1] == pytest.approx(2.0)
    assert np.diff(t) == pytest.approx(np.full(t.size - 1, 0.01))
    np.testing.assert_allclose(vals["thrust_sp"], 3.0 * t, atol=1e-12)
    np.testing.assert_allclose(vals["position"][:, 1], -t, atol=1e-12)
    t2, vals2 = fl.resample(["position"], t_s=np.array([1.0, 1.01]))
    np.testing.assert_allclose(vals2["position"], [[1.0, -1.0, 2.0], [1.01, -1.01, 2.02]])
    t3, _ = fl.resample(["thrust_sp"], rate_hz=4.0, t0_s=0.0, t1_s=1.0)
    np.testing.assert_allclose(t3, [0.0, 0.25, 0.5, 0.75, 1.0])
    with pytest.raises(InputError, match="rate_hz"):
        fl.resample(["thrust_sp"], rate_hz=-1.0)
    late = Channel("velocity", [5.0, 6.0], np.zeros((2, 3)), "v", "m/s")
    with pytest.raises(MissingSignalError, match="do not overlap"):
        _flight(thrust_sp=a, velocity=late).resample(["thrust_sp", "velocity"])


def test_to_pandas_columns_and_missing_channel():
    t = np.arange(0.0, 1.0001, 0.1)
    fl = _flight(
        accel=Channel("accel", t, np.stack([t, t, -9.8 + 0 * t], 1), "a", "m/s^2"),
        attitude=Channel("attitude", t, np.tile([1.0, 0, 0, 0], (t.size, 1)), "q", "1"),
        position=Channel("position", t, np.zeros((t.size, 3)), "p", "m"),
    )
    df = fl.to_pandas()
    assert list(df.columns) == ["accel_x", "accel_y", "accel_z", "attitude_w", "attitude_x",
                                "attitude_y", "attitude_z", "position_n", "position_e",
                                "position_d"]
    assert df.index.name == "t_s" and len(df) == t.size
    assert df["accel_z"].to_numpy() == pytest.approx(np.full(t.size, -9.8))
    with pytest.raises(MissingSignalError, match="x.ulg.*no 'gyro' channel"):
        fl.channel("gyro")
    s = fl.summary()
    assert s["channels"]["accel"] == {"source": "a", "count": 11, "rate_hz": pytest.approx(10.0),
                                      "units": "m/s^2"}


def test_clean_time_base_and_gaps():
    w: list[str] = []
    t, v = clean_time_base("x", np.array([0.0, 2.0, 1.0, 1.0, np.nan, 3.0]),
                           np.array([0.0, 2.0, 1.0, 9.0, 5.0, np.inf]), w)
    assert t.tolist() == [0.0, 1.0, 2.0] and v.tolist() == [0.0, 1.0, 2.0]
    assert [(x.code, x.channel) for x in w] == [("samples-dropped", "x")] * 2   # non-finite, repeated
    gaps: list[str] = []
    find_gaps("y", np.r_[np.arange(0, 1, 0.01), np.arange(2, 3, 0.01)], gaps)
    assert len(gaps) == 1 and "1 dropouts" in gaps[0] and "t=0.99 s" in gaps[0]


def test_vehicle_toml_round_trip(tmp_path):
    v = Vehicle(name="hexa", mass_kg=2.1, inertia_kg_m2=(0.03, 0.031, 0.05),
                roll=PID(0.6, 0.2, 0.15), pitch=PID(0.65, 0.25, 0.1),
                thrust_pid=PID(1.0, 2.0, 0.0), T_th_s=0.05, zeta=0.7, thrust_scale_n=48.0,
                delays_s={"roll": 0.1, "thrust": 0.012}, tau_s=0.3, q_a=(1.0, 2.0),
                tether_anchor_ned_m=(6.0, 0.0, 0.0))
    path = v.save(tmp_path / "vehicle.toml")
    back = Vehicle.load(path)
    assert back.source == path
    assert dataclasses.replace(back, source=None) == v
    # the DESIGN.md example reads as written
    design = tmp_path / "design.toml"
    design.write_text('name = "hexa"\nmass_kg = 2.1\ninertia_kg_m2 = [0.03, 0.03, 0.05]\n'
                      "[attitude.roll]\nP = 0.6\nI = 0.2\nD = 0.15\n"
                      "[thrust]\nP = 1.0\nI = 2.0\nD = 0.0\nT_th = 0.05\nzeta = 0.7\n"
                      "[dob]\ntau = 0.25\na = [1.0, 2.0]\n"
                      "[tether]\ndirection_ned = [3, 0, 4]\n")
    d = Vehicle.load(design)
    assert d.roll == PID(0.6, 0.2, 0.15) and d.pitch is None
    assert d.thrust_pid == PID(1.0, 2.0, 0.0) and d.T_th_s == 0.05
    assert d.tether_direction_ned == pytest.approx((0.6, 0.0, 0.8))
    assert d.thrust_scale_n is None and d.delays_s == {}


def test_vehicle_file_errors(tmp_path):
    p = tmp_path / "v.toml"
    p.write_text('name = "x"\n')
    assert Vehicle.load(p).mass_kg is None          # the mass is optional (per unit mass)
    back = Vehicle.from_dict(__import__("tomllib").loads(Vehicle.load(p).to_toml()))
    assert back.mass_kg is None
    p.write_text("mass_kg = -1\n")
    with pytest.raises(InputError, match=r"mass_kg = -1 is out of range \(allowed \(0, 1000\] kg\)"):
        Vehicle.load(p)
    p.write_text("mass_kg = [\n")
    with pytest.raises(LogFormatError, match="not valid TOML"):
        Vehicle.load(p)
    with pytest.raises(InputError, match="not found"):
        Vehicle.load(tmp_path / "missing.toml")
