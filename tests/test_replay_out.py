"""``hexaid replay --out``: the contract's CSV columns, ``--columns all``, the units sidecar
and the Parquet round trip, against the replay computed in-process (issues 17, 18)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from hexaid.cli import main
from hexaid.dob import complete_vehicle, replay
from hexaid.dob.replay import column_unit
from hexaid.io import Vehicle, read_flight
from hexaid.io.csvout import columns_to_csv, units_sidecar, write_table

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "samples" / "circle"
TAUS = (0.25, 0.1)


@pytest.fixture(scope="module")
def sample_replay():
    """The in-process replay the CLI must write: ``(rep, force replay)``."""
    fl = read_flight(SAMPLE / "flight.ulg")
    veh = Vehicle.load(SAMPLE / "vehicle.toml")
    veh = complete_vehicle(fl, veh, "dob").vehicle
    return replay(fl, veh, tau_s=list(TAUS), mode="dob")


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path) as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def _cli(tmp_path: Path, name: str, *extra: str) -> Path:
    out = tmp_path / name
    assert main(["replay", str(SAMPLE), "--tau", *map(str, TAUS), "--out", str(out),
                 "--json", str(tmp_path / "r.json"), *extra]) == 0
    return out


def test_csv_holds_the_contract_columns_by_default(tmp_path, sample_replay):
    rep = sample_replay
    out = _cli(tmp_path, "d.csv")
    head, data = _read_csv(out)
    assert head == ["t", "d_n", "d_e", "d_d", "d_n@tau=0.1", "d_e@tau=0.1", "d_d@tau=0.1"]
    assert data.shape == (rep.t_s.size, 7)
    # 6 significant digits of d̂, t to the µs
    np.testing.assert_allclose(data[:, 0], rep.t_s, rtol=0, atol=5e-7)
    np.testing.assert_allclose(data[:, 1:4], rep.d_hat_mps2[0], rtol=5e-6, atol=1e-300)
    np.testing.assert_allclose(data[:, 4:7], rep.d_hat_mps2[1], rtol=5e-6, atol=1e-300)
    units = json.loads(units_sidecar(out).read_text())
    assert units_sidecar(out).name == "d.units.json"
    assert list(units["columns"]) == head
    assert units["columns"]["t"]["unit"] == "s"
    assert {units["columns"][c]["unit"] for c in head[1:]} == {"m/s^2"}
    assert "tau 0.1 s" in units["columns"]["d_e@tau=0.1"]["description"]
    assert units["tau_s"] == list(TAUS) and units["mode"] == "dob"


def test_csv_columns_all(tmp_path, sample_replay):
    rep = sample_replay
    head, data = _read_csv(_cli(tmp_path, "all.csv", "--columns", "all"))
    assert head == ["t", "d_n", "d_e", "d_d", "f_n", "f_e", "f_d", "cmd_n", "cmd_e", "cmd_d",
                    "cmd_dob_n", "cmd_dob_e", "cmd_dob_d",
                    "d_n@tau=0.1", "d_e@tau=0.1", "d_d@tau=0.1"]
    np.testing.assert_allclose(data[:, 4:7], rep.mass_kg * rep.d_hat_mps2[0], rtol=5e-6)
    np.testing.assert_allclose(data[:, 7:10], rep.accel_cmd_mps2, rtol=5e-6, atol=1e-300)
    np.testing.assert_allclose(data[:, 10:13], rep.accel_cmd_dob_mps2[0], rtol=5e-6, atol=1e-300)
    assert column_unit("f_e") == ("N", "estimated force m d̂, NED axis e")


def test_parquet_round_trip(tmp_path, sample_replay):
    import pandas as pd
    import pyarrow.parquet as pq

    rep = sample_replay
    out = _cli(tmp_path, "d.parquet", "--columns", "all")
    df = pd.read_parquet(out)
    want = rep.table("all")
    assert list(df.columns) == list(want)
    for name, col in want.items():      # bit for bit: no text in between
        assert df[name].to_numpy().dtype == np.float64
        np.testing.assert_array_equal(df[name].to_numpy(), col)
    schema = pq.read_schema(out)
    assert schema.field("t").metadata[b"unit"] == b"s"
    assert schema.field("f_d").metadata[b"unit"] == b"N"
    assert json.loads(schema.metadata[b"hexaid"])["tau_s"] == list(TAUS)
    assert not units_sidecar(out).exists()


def test_to_pandas_is_indexed_by_t_s_like_every_time_series(sample_replay):
    """``Replay.to_pandas`` as Flight/LoadCell/Trace: index ``t_s`` [s], no column ``t``
    (the CSV keeps the contract's ``t``)."""
    from hexaid.io.loadcell import read_loadcell

    rep = sample_replay
    df = rep.to_pandas()
    assert df.index.name == "t_s" and "t" not in df.columns
    np.testing.assert_array_equal(df.index.to_numpy(), rep.t_s)
    assert list(df.columns)[:6] == ["d_n", "d_e", "d_d", "f_n", "f_e", "f_d"]
    np.testing.assert_array_equal(df["d_e"].to_numpy(), rep.d_hat_mps2[0, :, 1])
    np.testing.assert_array_equal(df["d_d@tau=0.1"].to_numpy(), rep.d_hat_mps2[1, :, 2])
    np.testing.assert_allclose(df["f_n"].to_numpy(), 2.1 * rep.d_hat_mps2[0, :, 0], rtol=1e-12)
    assert list(rep.table("contract"))[:4] == ["t", "d_n", "d_e", "d_d"]
    fl = read_flight(SAMPLE / "flight.ulg")
    assert fl.to_pandas(["accel"]).index.name == "t_s"
    lc = read_loadcell(SAMPLE.parent / "tether" / "loadcell.csv")
    assert lc.to_pandas().index.name == "t_s"


def test_time_keeps_microseconds_after_an_hour(tmp_path):
    """``%.6g`` would print 3600.004 as 3600 (duplicate times); ``t`` keeps µs."""
    t = 3600.0 + 0.004 * np.arange(5)
    d = np.array([1e-9, -0.5, 123456.0, np.nan, 2.0])
    out = tmp_path / "x.csv"
    write_table(out, {"t": t, "d_n": d}, {"t": ("s", "time"), "d_n": ("m/s^2", "d")},
                formats={"t": "%.10g"})
    lines = out.read_text().splitlines()
    assert lines == ["t,d_n", "3600,1e-09", "3600.004,-0.5", "3600.008,123456", "3600.012,",
                     "3600.016,2"]     # NaN as an empty field, as pandas writes it


def test_columns_to_csv_refuses_names_that_need_quoting():
    assert columns_to_csv(['a,"b"'], [np.zeros(2)]) is None
