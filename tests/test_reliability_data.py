"""Corruption is visible and work stays bounded (issues 14 and 15 item 6): implausible
timestamps, clock jumps, old DataFlash logs, vehicles that are no multirotor, degenerate
fits, numeric warnings."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import struct
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import real_file

from hexaid.cli import main
from hexaid.errors import InputError
from hexaid.io.airframe import mav_type, require_multirotor
from hexaid.io.flight import Channel, Flight
from hexaid.io.loadcell import read_loadcell
from hexaid.io.read import read_flight
from hexaid.io.timecheck import drop_time_outliers, utc_from_epoch

SAMPLES = Path(__file__).resolve().parents[1] / "data" / "samples"


# --------------------------------------------------------------------------- timestamps
def _flight(channels: dict[str, tuple[np.ndarray, np.ndarray]], duration_s: float) -> Flight:
    return Flight(path=Path("x.ulg"), format="ulog", duration_s=duration_s,
                  channels={k: Channel(k, t, v, "src") for k, (t, v) in channels.items()})


def test_isolated_corrupt_timestamps_are_dropped_with_a_warning():
    t = np.arange(0.0, 60.0, 0.004)
    bad = np.concatenate([t, [5e12, 5.000001e12]])           # two corrupt records at the end
    f = _flight({"accel": (t, np.zeros((t.size, 3))),
                 "thrust_sp": (bad, np.linspace(0, 1, bad.size))}, duration_s=5e12)
    g = drop_time_outliers(f)
    assert len(g.channels["thrust_sp"]) == t.size and len(g.channels["accel"]) == t.size
    np.testing.assert_array_equal(g.channels["thrust_sp"].t_s, t)
    assert g.duration_s == pytest.approx(t[-1])
    dropped = [w for w in g.warnings if getattr(w, "code", None) == "implausible-timestamps"]
    assert [(w.channel, w.seconds) for w in dropped] == [("thrust_sp", 5e12), (None, None)]
    assert "dropped 2 samples" in dropped[0] and "channels: 59.996 s" in dropped[1]
    assert drop_time_outliers(g) is g                            # nothing more to drop


def test_a_real_gap_within_the_flight_is_kept():
    t = np.concatenate([np.arange(0.0, 30.0, 0.01), np.arange(330.0, 360.0, 0.01)])  # 300 s
    f = _flight({"accel": (t, np.zeros((t.size, 3)))}, duration_s=360.0)
    assert drop_time_outliers(f) is f


def test_wall_clock_stamps_out_of_range_are_none():
    assert utc_from_epoch(1.7e9).year == 2023
    for bad in (1.8e16, -5.0, float("nan"), 5e8, 1e20):     # 1.8e16 s: year 584240
        assert utc_from_epoch(bad) is None


def _flip_until(src: Path, dest: Path, predicate, tries: int = 200) -> Flight:
    """Flip bytes of ``src`` (seeded) until ``predicate(raw importer result)``."""
    from hexaid.io.read import _read, sniff_format

    data = src.read_bytes()
    rng = np.random.default_rng(0)
    for _ in range(tries):
        b = bytearray(data)
        for p in rng.integers(0, len(b), 5):
            b[int(p)] ^= 1 << int(rng.integers(0, 8))
        dest.write_bytes(bytes(b))
        try:
            raw = _read(dest, sniff_format(dest), {})
        except InputError:
            continue
        if predicate(raw):
            return raw
    pytest.skip("no flip pattern found")


def test_dataflash_with_flipped_bytes_reports_no_absurd_duration(tmp_path):
    src = real_file("methodic-configurator/backend_log_80k.bin")
    raw = _flip_until(src, tmp_path / "m.bin", lambda f: f.duration_s > 1e9)
    assert raw.duration_s > 1e9                     # what the importer alone reads (years)
    f = read_flight(tmp_path / "m.bin")
    assert f.duration_s < 1.0                       # the 0.41 s of the log's channels
    assert any(getattr(w, "code", None) == "implausible-timestamps" for w in f.warnings)
    rc = main(["info", str(tmp_path / "m.bin"), "--json", str(tmp_path / "i.json")])
    assert rc == 0
    info = json.loads((tmp_path / "i.json").read_text())
    assert info["duration_s"] < 1.0
    assert "implausible-timestamps" in [r["code"] for r in info["warning_records"]]


def test_ulog_with_corrupt_timestamps_identifies_without_huge_allocation(tmp_path):
    """Records at ~5e12 s in a 30 s flight (issue 15): ident runs on the flight."""
    import tracemalloc

    from hexaid.sim.write_ulog import write_ulog  # noqa: F401 - the writer exists

    src = SAMPLES / "ident"
    f = read_flight(src / "flight.ulg")
    ch = f.channels["thrust_sp"]
    t = np.concatenate([ch.t_s, [5.2e12]])
    v = np.concatenate([ch.values, ch.values[-1:]])
    bad = dataclasses.replace(f, channels={**f.channels, "thrust_sp": Channel(
        "thrust_sp", t, v, ch.source, ch.units)}, duration_s=5.2e12)
    g = drop_time_outliers(bad)
    from hexaid.ident import identify
    from hexaid.io.vehicle import Vehicle

    tracemalloc.start()
    ident = identify(g, Vehicle.load(src / "vehicle.toml"))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 1.5e9
    truth = json.loads((src / "truth.json").read_text())
    assert ident.channels["roll"].T_d_s == pytest.approx(truth["delays_s"]["roll"], abs=0.004)


def test_load_cell_with_a_clock_jump_keeps_the_longest_stretch(tmp_path):
    text = (SAMPLES / "tether" / "loadcell.csv").read_text().splitlines()
    rows = text[1:]
    k = int(0.7 * len(rows))
    jumped = [text[0]] + rows[:k] + [f"{float(r.split(',')[0]) + 3e6:.4f},{r.split(',')[1]}"
                                     for r in rows[k:]]
    p = tmp_path / "lc.csv"
    p.write_text("\n".join(jumped) + "\n")
    lc = read_loadcell(p)
    assert len(lc) == k
    assert lc.t_s[-1] - lc.t_s[0] < 100.0
    (jump,) = [w for w in lc.warnings if getattr(w, "code", None) == "time-jump"]
    assert "(largest 3e+06 s)" in jump and jump.seconds == pytest.approx(lc.t_s[0])
    gap = [text[0]] + rows[:k] + [f"1e9,{rows[k].split(',')[1]}"] + rows[k:]
    p.write_text("\n".join(gap) + "\n")
    lc = read_loadcell(p)
    assert abs(lc.rate_hz - 100.0) < 1.0 and len(lc) == len(rows)
    summary = lc.summary()
    assert summary["duration_s"] < 100.0
    assert any(getattr(w, "code", None) == "time-jump" for w in summary["warnings"])


def test_report_with_a_load_cell_clock_jump_stays_small(tmp_path, capfd):
    import resource

    f = tmp_path / "F"
    shutil.copytree(SAMPLES / "tether", f)
    text = (f / "loadcell.csv").read_text().splitlines()
    rows = text[1:]
    k = int(0.8 * len(rows))
    rows = rows[:k] + [f"{float(r.split(',')[0]) + 3e6:.4f},{r.split(',')[1]}" for r in rows[k:]]
    (f / "loadcell.csv").write_text("\n".join([text[0]] + rows) + "\n")
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    rc = main(["report", str(f), "--out", str(tmp_path / "r")])
    grew_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert rc in (0, 1)
    assert grew_mb < 1000
    rj = json.loads((tmp_path / "r" / "report.json").read_text())
    assert any(r["code"] == "time-jump" and r["channel"] == "load cell" and "jumps 1 time(s)" in r["message"]
               for r in rj["warning_records"])


# --------------------------------------------------------------------------- pathological files
@pytest.mark.parametrize("name", ["flight.ulg", "flight.tlog", "flight.bin", "flight.mcap"])
def test_4_gib_sparse_file_of_zeros_is_refused_or_read_in_seconds(tmp_path, name, capfd):
    head = (SAMPLES / "ident" / "flight.ulg").read_bytes()[:4096] if name.endswith(".ulg") \
        else b""
    p = tmp_path / name
    p.write_bytes(head)
    with open(p, "r+b") as fh:
        fh.truncate(4 << 30)
    t0 = time.monotonic()
    rc = main(["info", str(p)])
    elapsed = time.monotonic() - t0
    _, err = capfd.readouterr()
    assert rc == 2 and str(p) in err and err.count("\n") == 1, err
    assert elapsed < 20.0


def test_dev_zero_as_a_tlog(capfd):
    rc = main(["ident", "/dev/zero"])
    _, err = capfd.readouterr()
    assert rc == 2 and "/dev/zero: the log is a device" in err


def test_non_utf8_folder_name(tmp_path, capfd):
    import os

    raw = os.fsencode(str(tmp_path)) + b"/fl\xffight"
    os.mkdir(raw)
    folder = os.fsdecode(raw)
    shutil.copy(SAMPLES / "tether" / "vehicle.toml", folder)
    shutil.copy(SAMPLES / "tether" / "loadcell.csv", folder)
    (Path(folder) / "flight.ulg").write_bytes(b"not a log")
    rc = main(["report", folder, "--out", str(tmp_path / "r")])
    _, err = capfd.readouterr()
    assert rc == 2 and "Traceback" not in err and err.count("\n") == 1


# --------------------------------------------------------------------------- DataFlash TimeMS
def _dataflash_timems(path: Path, n: int = 200) -> dict:
    """A minimal ArduCopter 3.2-style DataFlash log (TimeMS, ThrIn/ThrOut 0-1000)."""
    def fmt(mid, name, f, cols):
        size = 3 + struct.calcsize("<" + f)
        return b"\xa3\x95\x80" + struct.pack("<BB4s16s64s", mid, size, name.encode(),
                                             f.encode(), cols.encode())

    out = bytearray(b"\xa3\x95\x80" + struct.pack("<BB4s16s64s", 128, 89, b"FMT", b"BBnNZ",
                                                  b"Type,Length,Name,Format,Columns"))
    out += fmt(129, "IMU", "Iffffff", "TimeMS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ")
    out += fmt(130, "ATT", "Iffffff", "TimeMS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw")
    out += fmt(131, "CTUN", "Iff", "TimeMS,ThrIn,ThrOut")
    truth = {"t_ms": [], "gyr_x": [], "thr_in": [], "thr_out": []}
    for k in range(n):
        t = 1000 + 20 * k
        out += b"\xa3\x95\x81" + struct.pack("<Iffffff", t, 0.01 * k, 0, 0, 0.1, 0, -9.81)
        truth["t_ms"].append(t)
        truth["gyr_x"].append(np.float32(0.01 * k))
        if k % 2 == 0:
            out += b"\xa3\x95\x82" + struct.pack("<Iffffff", t, 1.0, 2.0, 0.0, 0.5, 10.0, 11.0)
            out += b"\xa3\x95\x83" + struct.pack("<Iff", t, 500.0 + k, 520.0 + k)
            truth["thr_in"].append(500.0 + k)
            truth["thr_out"].append(520.0 + k)
    path.write_bytes(bytes(out))
    return truth


def test_arducopter_timems_dataflash_is_read(tmp_path):
    p = tmp_path / "old.bin"
    truth = _dataflash_timems(p)
    f = read_flight(p)
    t_ms = np.array(truth["t_ms"], dtype=float)
    np.testing.assert_allclose(f.channels["gyro"].t_s, (t_ms - t_ms[0]) * 1e-3, atol=1e-12)
    np.testing.assert_array_equal(f.channels["gyro"].values[:, 0], truth["gyr_x"])
    # the thrust command is the throttle out (ThrOut in 3.2), 0..1000 -> 0..1
    np.testing.assert_allclose(f.channels["thrust_sp"].values, np.array(truth["thr_out"]) / 1e3)
    assert f.channels["thrust_sp"].source.startswith("CTUN.ThO / 1000")
    assert "hover_thrust" not in f.channels                  # 3.2 logs have no ThH
    assert f.duration_s == pytest.approx((t_ms[-1] - t_ms[0]) * 1e-3)
    assert any("TimeMS" in w for w in f.warnings)
    # pymavlink reads the same messages and times
    from pymavlink import DFReader

    r = DFReader.DFReader_binary(str(p))
    ts = []
    while (m := r.recv_match(type="IMU")) is not None:
        ts.append(m.TimeMS)
    assert ts == truth["t_ms"]


# --------------------------------------------------------------------------- not a multirotor
@pytest.mark.parametrize("cmd", ["ident", "replay", "tau", "report"])
def test_fixed_wing_tlog_is_refused_but_info_works(cmd, tmp_path, capfd):
    log = real_file("UAVLogViewer/vtol.tlog")      # HEARTBEAT type 1: an ArduPlane
    argv = [cmd, str(log), "--vehicle", str(SAMPLES / "tether" / "vehicle.toml")]
    if cmd == "report":
        argv += ["--loadcell", str(SAMPLES / "tether" / "loadcell.csv"), "--out",
                 str(tmp_path / "r")]
    if cmd == "tau":
        shutil.copy(log, tmp_path / "f.tlog")
        argv = ["tau", str(tmp_path / "f.tlog")]
    rc = main(argv)
    _, err = capfd.readouterr()
    assert rc == 2 and err.count("\n") == 1
    assert "not a multirotor (MAV_TYPE 1: fixed wing)" in err and "vtol.tlog" in err or \
        "f.tlog" in err
    assert main(["info", str(log), "--json", "-"]) == 0


def test_vehicle_type_from_params_and_firmware():
    f = Flight(path=Path("p.ulg"), format="ulog", channels={}, params={"MAV_TYPE": 1})
    assert mav_type(f) == 1
    with pytest.raises(InputError, match="not a multirotor .MAV_TYPE 1: fixed wing"):
        require_multirotor(f)
    for typ in (2, 13, 14, 22):                     # quad, hexa, octo, VTOL: analysed
        assert require_multirotor(dataclasses.replace(f, params={"MAV_TYPE": typ})) is not None
    rover = Flight(path=Path("r.bin"), format="bin", channels={},
                   info={"ver_sw": "ArduRover V4.5.0"})
    with pytest.raises(InputError, match="MAV_TYPE 10: ground rover"):
        require_multirotor(rover)


# --------------------------------------------------------------------------- degenerate fits
def test_a_singular_fit_names_what_is_missing(monkeypatch):
    import importlib

    from hexaid.io.vehicle import Vehicle

    idm = importlib.import_module("hexaid.ident.identification")

    rng = np.random.default_rng(0)
    t = np.arange(0.0, 40.0, 0.004)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (t.size, 1))
    f = Flight(path=Path("hover.ulg"), format="ulog", duration_s=40.0, channels={
        "thrust_sp": Channel("thrust_sp", t, 0.5 + 3e-4 * rng.standard_normal(t.size), "x"),
        "accel": Channel("accel", t, np.column_stack([0 * t, 0 * t, -9.81 + 0 * t]), "x"),
        "attitude": Channel("attitude", t, q, "x", "1"),
        "attitude_sp": Channel("attitude_sp", t, q, "x", "1")})

    def singular(*a, **k):
        raise np.linalg.LinAlgError("Singular matrix")

    monkeypatch.setattr(idm, "fit_thrust", singular)
    with pytest.raises(InputError) as info:
        idm.identify(f, Vehicle.load(SAMPLES / "ident" / "vehicle.toml"))
    msg = info.value.one_line()
    assert "Singular" not in msg
    assert msg.startswith("hover.ulg: cannot identify this flight: the thrust command varies "
                          "by 0.") and "% over the flight: no excitation" in msg
    assert "the roll setpoint varies by 0.00 deg" in msg


@pytest.mark.parametrize("error", [ValueError("operands could not be broadcast"),
                                   np.linalg.LinAlgError("Singular matrix")])
def test_a_fit_error_on_excited_data_is_a_bug_unless_numerical(monkeypatch, error):
    """On a flight that is excited, a ValueError inside a fit propagates (exit 3, a bug);
    a singular matrix is still degenerate data (exit 2, one line)."""
    import importlib

    from hexaid.ident.excitation import excitation_problems
    from hexaid.io import read_flight
    from hexaid.io.vehicle import Vehicle

    idm = importlib.import_module("hexaid.ident.identification")
    flight = read_flight(SAMPLES / "ident" / "flight.ulg")
    assert excitation_problems(flight) == []

    def failing(*a, **k):
        raise error

    monkeypatch.setattr(idm, "fit_thrust", failing)
    vehicle = Vehicle.load(SAMPLES / "ident" / "vehicle.toml")
    if not isinstance(error, np.linalg.LinAlgError):        # LinAlgError is a ValueError
        with pytest.raises(ValueError, match="broadcast"):
            idm.identify(flight, vehicle)
    else:
        with pytest.raises(InputError) as info:
            idm.identify(flight, vehicle)
        msg = info.value.one_line()
        assert "flight.ulg: cannot identify this flight: the in-air data do not determine" in msg
        assert "Singular" not in msg


def test_numeric_warnings_become_one_line_warnings(monkeypatch, capfd, tmp_path):
    import hexaid.cli.info as info

    real_run = info.run

    def noisy(args):
        np.log(np.zeros(3))                         # RuntimeWarning: divide by zero
        return real_run(args)

    monkeypatch.setattr(info, "run", noisy)
    rc = main(["info", str(SAMPLES / "ident"), "--json", str(tmp_path / "i.json")])
    _, err = capfd.readouterr()
    assert rc == 0
    assert "RuntimeWarning" not in err
    lines = [ln for ln in err.splitlines() if "numeric problem" in ln]
    assert len(lines) == 1 and lines[0].startswith("hexaid: warning: numeric problem in the "
                                                   "computation (divide by zero")
    doc = json.loads((tmp_path / "i.json").read_text())
    assert "numeric-problem" in [r["code"] for r in doc["warning_records"]]


def test_batch_refuses_a_fixed_wing_flight_in_its_row(tmp_path):
    """batch: a fixed-wing log among multirotor flights is that flight's error (stage
    "read", the vehicle type named), not an identification of a plane."""
    from hexaid.batch.discover import discover_flights
    from hexaid.batch.flight import process_flight

    d = tmp_path / "plane"
    d.mkdir()
    shutil.copy(real_file("UAVLogViewer/vtol.tlog"), d / "flight.tlog")
    (spec,) = discover_flights(tmp_path)
    res = process_flight(spec)
    assert res.status == "error" and list(res.errors) == ["read"]
    assert "not a multirotor (MAV_TYPE 1: fixed wing)" in res.errors["read"]
    assert res.row["format"] == "tlog" and math.isnan(res.row["K_N"])


# --------------------------------------------------------------------------- sample values
def test_physically_impossible_values_are_dropped_with_a_warning():
    from hexaid.io.valuecheck import drop_value_outliers

    t = np.arange(0.0, 20.0, 0.004)
    thrust = np.full(t.size, 0.46)
    thrust[[100, 2000]] = [1.6e38, np.inf]                      # exponent bit flips
    accel = np.tile([0.0, 0.0, -9.81], (t.size, 1))
    accel[300, 1] = -3e31
    f = _flight({"thrust_sp": (t, thrust), "accel": (t, accel)}, duration_s=20.0)
    g = drop_value_outliers(f)
    assert len(g.channels["thrust_sp"]) == t.size - 2 and len(g.channels["accel"]) == t.size - 1
    assert np.all(g.channels["thrust_sp"].values == 0.46)
    np.testing.assert_array_equal(g.channels["accel"].t_s, np.delete(t, 300))
    assert any(w.startswith("thrust_sp: dropped 2 samples with physically impossible values "
                            "(up to 1.6e+38; the limit is 10 normalized; first at t=0.40 s")
               for w in g.warnings)
    assert any(w.startswith("accel: dropped 1 samples") and "limit is 1000" in w for w in g.warnings)
    assert drop_value_outliers(g) is g                           # nothing more to drop


@pytest.mark.parametrize("rel", ["impulse-response/log1.ulg", "pyulog/sample_px4_events.ulg",
                                 "mavlink-logs/20211202-132614.tlog",
                                 "methodic-configurator/backend_log_80k.bin"])
def test_real_logs_lose_no_sample_to_the_value_limits(rel):
    """The limits sit far beyond any sensor's range: real flights are untouched."""
    from hexaid.io.read import _read, sniff_format
    from hexaid.io.valuecheck import drop_value_outliers

    path = real_file(rel)
    raw = drop_time_outliers(_read(path, sniff_format(path), {}))
    assert drop_value_outliers(raw) is raw


def test_one_corrupt_thrust_sample_does_not_wreck_the_identification(tmp_path, capsys):
    """A bit flip turning one logged thrust setpoint into 1.6e38 (a fuzz case that cost a
    hopeless, 8454-simulation thrust fit) is dropped; the fit is that of the clean log."""
    from pyulog import ULog

    src = SAMPLES / "ident" / "flight.ulg"
    raw = bytearray(src.read_bytes())
    v = ULog(str(src), ["vehicle_attitude_setpoint"]).get_dataset(
        "vehicle_attitude_setpoint").data["thrust_body[2]"]
    i = next(i for i in range(4000, v.size) if raw.count(np.float32(v[i]).tobytes()) == 1)
    at = raw.find(np.float32(v[i]).tobytes())
    raw[at:at + 4] = np.float32(-1.6e38).tobytes()
    bad = tmp_path / "flight.ulg"
    bad.write_bytes(bytes(raw))
    shutil.copy(SAMPLES / "ident" / "vehicle.toml", tmp_path / "vehicle.toml")
    assert main(["ident", str(tmp_path), "--json", str(tmp_path / "bad.json")]) == 0
    assert main(["ident", str(SAMPLES / "ident"), "--json", str(tmp_path / "good.json")]) == 0
    capsys.readouterr()
    bad_j = json.loads((tmp_path / "bad.json").read_text())
    good_j = json.loads((tmp_path / "good.json").read_text())
    assert any("thrust_sp: dropped 1 samples with physically impossible values" in w
               for w in bad_j["warnings"])
    assert bad_j["thrust"]["reliable"] and good_j["thrust"]["reliable"]
    for key in ("K_mps2", "T_th", "zeta"):
        assert bad_j["thrust"][key] == pytest.approx(good_j["thrust"][key], rel=0.01)


@pytest.mark.parametrize("command", ["ident", "tau"])
def test_ident_and_tau_list_the_logs_own_truncation_warning(tmp_path, capsys, command):
    cut = tmp_path / "flight.ulg"
    cut.write_bytes((SAMPLES / "ident" / "flight.ulg").read_bytes()[:2_000_000])
    shutil.copy(SAMPLES / "ident" / "vehicle.toml", tmp_path / "vehicle.toml")
    assert main([command, str(cut), "--json", str(tmp_path / "o.json")]) == 0
    out = capsys.readouterr().out
    warns = json.loads((tmp_path / "o.json").read_text())["warnings"]
    assert warns[0].startswith("file is truncated: the message at byte 1999976 runs past the end")
    assert "warning: file is truncated" in out
