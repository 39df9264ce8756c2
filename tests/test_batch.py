"""hexaid batch over a fleet of 20 simulated flights, 10 of them deliberately broken (issue 9).

The fleet is made once per session: 10 good flights of 10 s (7 identification flights,
3 tether flights with a load cell; ULog, tlog and MCAP; two vehicle names) and 10 broken
ones (truncated ULog, MCAP and tlog, an empty tlog, two files that are no logs, a
load-cell CSV with bad columns, a missing, an unreadable and an invalid vehicle file).
Every batch (``--jobs 1`` through the CLI over all 20; a ``jobs=2`` process pool over
vehicle a's flights and the broken ones; a Dask ``LocalCluster`` over vehicle b's, in
ULog, tlog and MCAP) must give, flight by flight, the numbers of the single library calls
(``identify``, ``replay``, ``tau_range``, ``build_report``) exactly, and the broken
flights' rows must hold the error that the single call raises, on one line.
"""

from __future__ import annotations

import io
import json
import math
import multiprocessing
import shutil
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hexaid.batch import (
    COLUMNS,
    BatchOptions,
    FlightSpec,
    discover_flights,
    plot_trends,
    process_flight,
    run_batch,
    summary_table,
    trends,
)
from hexaid.batch.flight import FlightResult, summary_row
from hexaid.batch.runner import BatchResult
from hexaid.cli import main
from hexaid.errors import HexaidError, InputError
from hexaid.io import Vehicle, read_flight
from hexaid.io.loadcell import read_loadcell

DURATION_S = 10.0

#: name -> (scenario, format, seed, vehicle name); tether flights get a calibrated vehicle
GOOD = {
    "a/ident-1": ("ident", "ulog", 1, "hexa-a"),
    "a/ident-2": ("ident", "ulog", 2, "hexa-a"),
    "a/ident-3": ("ident", "ulog", 3, "hexa-a"),
    "a/ident-4-tlog": ("ident", "tlog", 4, "hexa-a"),
    "a/tether-16": ("tether", "ulog", 16, "hexa-a"),
    "b/ident-5": ("ident", "ulog", 5, "hexa-b"),
    "b/ident-7-mcap": ("ident", "mcap", 7, "hexa-b"),
    "b/ident-8": ("ident", "ulog", 8, "hexa-b"),
    "b/tether-28-tlog": ("tether", "tlog", 28, "hexa-b"),
    "b/tether-13-mcap": ("tether", "mcap", 13, "hexa-b"),
}

#: identified from the log alone, per unit mass (issue 15: no vehicle file needed)
NO_VEHICLE = "broken/no-vehicle"

#: name -> the stage whose error the row must carry
BROKEN = {
    "broken/truncated-ulog": "ident",     # header only: reads, then nothing to identify
    "broken/truncated-mcap": "read",
    "broken/truncated-tlog": "ident",     # 0.5 s of data left
    "broken/empty-tlog": "read",
    "broken/not-a-log-ulg": "read",
    "broken/not-a-log-mcap": "read",
    "broken/bad-csv-columns": "loadcell",
    "broken/bad-vehicle": "vehicle",      # not TOML
    "broken/negative-mass": "vehicle",
}

NUMERIC = [c for c in COLUMNS if c not in (
    "flight", "vehicle", "status", "error", "format", "start_time_utc", "tau_source",
    "failures", "log", "elapsed_s", "n_warnings", "report_pass", "tau_small_gain_ok",
    "verdict", "verdict_reasons", "thrust_reliable", "T_d_roll_reliable", "T_d_pitch_reliable",
    "T_d_thrust_reliable", "unreliable")]


def _simulate(job: tuple[str, str, str, int, str]) -> str:
    from hexaid.sim.core import simulate
    from hexaid.sim.folder import sample_vehicle, write_flight_folder
    from hexaid.sim.scenarios import SCENARIOS

    out, scen_name, fmt, seed, vname = job
    scen = SCENARIOS[scen_name](seed=seed, duration_s=DURATION_S)
    res = simulate(scen.config)
    v = res.config.vehicle
    veh = sample_vehicle(res, scen).replace(name=vname)
    if scen_name == "tether":   # calibrated, as an identification flight leaves it
        veh = veh.replace(T_th_s=v.T_th_s, zeta=v.zeta, thrust_scale_n=v.thrust_scale_n,
                          delays_s={"roll": v.T_d_attitude_s, "pitch": v.T_d_attitude_s,
                                    "thrust": v.T_d_thrust_s})
    write_flight_folder(scen, res, fmt, out, seed=seed, vehicle=veh)
    return out


def _log(folder: Path) -> Path:
    return next(p for p in sorted(folder.iterdir()) if p.suffix in (".ulg", ".tlog", ".mcap"))


def _make_broken(root: Path) -> None:
    b = root / "broken"
    src_ident, src_tlog, src_mcap = root / "a/ident-1", root / "a/ident-4-tlog", \
        root / "b/ident-7-mcap"

    def copy(src: Path, name: str, log_bytes: int | None = None) -> Path:
        dst = b / name
        shutil.copytree(src, dst)
        if log_bytes is not None:
            log = _log(dst)
            log.write_bytes(log.read_bytes()[:log_bytes])
        return dst

    copy(src_ident, "truncated-ulog", 3000)
    copy(src_mcap, "truncated-mcap", 200_000)
    copy(src_tlog, "truncated-tlog", 40_000)
    d = b / "not-a-log-ulg"
    d.mkdir(parents=True)
    (d / "flight.ulg").write_text("this is a text file, not a ULog\n")
    shutil.copy(src_ident / "vehicle.toml", d / "vehicle.toml")
    d = b / "not-a-log-mcap"
    d.mkdir()
    (d / "flight.mcap").write_text('{"json": "not mcap"}\n')
    d = copy(src_ident, "bad-csv-columns")
    (d / "loadcell.csv").write_text("foo,bar\n1,2\n3,4\n")
    d = copy(src_ident, "no-vehicle")
    (d / "vehicle.toml").unlink()
    d = copy(src_ident, "bad-vehicle")
    (d / "vehicle.toml").write_text("name = 'x'\nmass_kg = [not toml\n")
    d = copy(src_ident, "negative-mass")
    (d / "vehicle.toml").write_text("name = 'x'\nmass_kg = -2.0\n")
    d = b / "empty-tlog"
    d.mkdir()
    (d / "flight.tlog").write_bytes(b"")
    shutil.copy(src_ident / "vehicle.toml", d / "vehicle.toml")
    # not flights: hidden folders and files beside logs are skipped
    (root / ".hidden").mkdir()
    shutil.copy(_log(src_ident), root / ".hidden" / "flight.ulg")
    (root / "README.txt").write_text("a fleet\n")


@pytest.fixture(scope="session")
def fleet(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("fleet")
    _pool(_simulate, [(str(root / name), *spec) for name, spec in GOOD.items()])
    _make_broken(root)
    return root


def _single(folder: Path) -> dict:
    """The single library calls on one flight folder (what hexaid ident/replay/tau/report
    compute), or the error each raises."""
    from hexaid.analysis import delay_for_tau, tau_range
    from hexaid.dob import complete_vehicle, replay
    from hexaid.ident import identify
    from hexaid.report import build_report

    out: dict = {}
    log = _log(folder)
    try:
        flight = read_flight(log)
    except HexaidError as exc:
        return {"error": {"read": exc.one_line()}}
    vpath = folder / "vehicle.toml"
    try:
        vehicle = Vehicle.load(vpath) if vpath.exists() else Vehicle()   # what the log answers
    except HexaidError as exc:
        return {"error": {"vehicle": exc.one_line()}}
    try:
        ident = identify(flight, vehicle)
    except HexaidError as exc:
        return {"error": {"ident": exc.one_line()}}
    th = ident.thrust
    out.update(K_N=math.nan if th.K_n is None else th.K_n, K_mps2=th.K_mps2, T_th_s=th.T_th_s,
               zeta=th.zeta, thrust_fit_percent=th.fit_percent)
    for ch in ("roll", "pitch", "thrust"):
        c = ident.channels[ch]
        out[f"T_d_{ch}_s"] = c.T_d_s
        out[f"T_d_{ch}_lo_s"], out[f"T_d_{ch}_hi_s"] = c.ci95["T_d"]
    rv = complete_vehicle(flight, vehicle, "dob").vehicle          # what hexaid replay does
    d = replay(flight, rv, mode="dob").d_hat_mps2[0]
    out["d_hat_rms_mps2"] = float(np.sqrt(np.mean(np.sum(d * d, axis=1))))
    chosen = delay_for_tau(vehicle, ident)                       # what hexaid tau LOG uses
    tr = tau_range(chosen.T_d_s, a=vehicle.q_a, T_d_ci95=chosen.ci95, tau_s=vehicle.tau_s)
    out.update(tau_s=vehicle.tau_s, T_d_tau_s=tr.T_d_s,
               tau_min_small_gain_s=tr.tau_min_small_gain_s,
               tau_min_exact_s=tr.tau_min_exact_s, tau_max_s=tr.tau_max_s)
    lc = folder / "loadcell.csv"
    if lc.exists():
        try:
            cell = read_loadcell(lc)
        except HexaidError as exc:
            out["error"] = {"loadcell": exc.one_line()}
            return out
        rep = build_report(flight, vehicle, cell, vehicle_path=vpath)
        nan = math.nan
        dob, force = rep.dob, rep.force        # None when the clocks could not be aligned
        out.update(report_pass=rep.passed, verdict=rep.verdict,
                   verdict_reasons="; ".join(rep.reasons),
                   dob_rmse_mps2=nan if dob is None else dob.rmse_mps2,
                   dob_correlation=nan if dob is None else dob.correlation,
                   dob_lag_s=nan if dob is None else dob.lag_s,
                   force_rmse_mps2=nan if force is None else force.rmse_mps2,
                   clock_offset_s=(nan if rep.alignment.clock_offset_s is None
                                   else rep.alignment.clock_offset_s),
                   failures=" ".join(r.name for r in rep.failures))
    return out


def _pool(fn, items: list) -> list:
    """``map(fn, items)`` over two forked processes (one at a time where there is no fork)."""
    try:
        ctx = multiprocessing.get_context("fork")
    except ValueError:
        return [fn(x) for x in items]
    with ProcessPoolExecutor(max_workers=2, mp_context=ctx) as ex:
        return list(ex.map(fn, items))


@pytest.fixture(scope="session")
def singles(fleet) -> dict[str, dict]:
    names = [*GOOD, *BROKEN, NO_VEHICLE]
    return dict(zip(names, _pool(_single, [fleet / n for n in names])))


def _same(a, b) -> bool:
    """Equal; floats to the 15 significant digits the JSON keeps (hexaid.jsonable)."""
    if isinstance(a, float) and isinstance(b, float):
        if math.isnan(a) and math.isnan(b):
            return True
        return a == pytest.approx(b, rel=1e-14, abs=0.0)
    return a == b


#: the flights the process-pool and Dask batches run (the in-process batch runs all 20):
#: every format, both vehicles, a tether flight with its report, the flight without a vehicle
#: file and every broken flight between them
POOL_FLIGHTS = (*[n for n in GOOD if n.startswith("a/")], *BROKEN, NO_VEHICLE)
DASK_FLIGHTS = tuple(n for n in GOOD if n.startswith("b/"))


def _check_rows(rows: dict[str, dict], singles: dict[str, dict], names=None) -> None:
    """Each flight's row (of ``names``, default all 20) against the single calls, value for
    value."""
    names = set(names if names is not None else (*GOOD, *BROKEN, NO_VEHICLE))
    assert set(rows) == names
    if NO_VEHICLE in names:
        row, ref = rows[NO_VEHICLE], singles[NO_VEHICLE]
        assert row["status"] == "ok" and row["error"] == "" and row["vehicle"] == "", row
        assert "error" not in ref and math.isnan(ref["K_N"]) and ref["K_mps2"] > 0
        for key, val in ref.items():                 # per unit mass: K_mps2, delays, d̂, tau
            assert _same(row[key], val), (NO_VEHICLE, key, row[key], val)
    for name in (n for n in GOOD if n in names):
        row, ref = rows[name], singles[name]
        assert row["error"] == "", (name, row["error"])
        for key, val in ref.items():
            assert _same(row[key], val), (name, key, row[key], val)
        has_cell = GOOD[name][0] == "tether"
        assert row["status"] == (ref["verdict"] if has_cell else "ok"), name
        assert row["verdict"] == (ref["verdict"] if has_cell else ""), name
        assert isinstance(row["thrust_reliable"], bool), name
        assert row["vehicle"] == GOOD[name][3]
        assert row["format"] == GOOD[name][1]
    for name, stage in ((n, st) for n, st in BROKEN.items() if n in names):
        row, ref = rows[name], singles[name]
        assert row["status"] == "error", name
        assert "\n" not in row["error"] and "Traceback" not in row["error"]
        assert row["error"].startswith(f"{stage}: "), (name, row["error"])
        assert row["error"] == f"{stage}: {ref['error'][stage]}", name


def _json_rows(doc: dict) -> dict[str, dict]:
    """The rows of a batch JSON by flight, with JSON's null back to NaN for numbers."""
    return {r["flight"]: {k: (math.nan if k in NUMERIC and v is None else v)
                          for k, v in r.items()} for r in doc["results"]}


def _rows(result: BatchResult) -> dict[str, dict]:
    return {r.spec.id: r.row for r in result.results}


def test_discover_finds_every_flight_and_skips_hidden(fleet, tmp_path):
    specs = discover_flights(fleet, exclude=[fleet / "out"])
    assert sorted(s.id for s in specs) == sorted([*GOOD, *BROKEN, NO_VEHICLE])
    assert [s.index for s in specs] == list(range(20))
    by = {s.id: s for s in specs}
    assert by["a/tether-16"].loadcell == fleet / "a/tether-16/loadcell.csv"
    assert by["a/ident-1"].loadcell is None
    assert by["broken/no-vehicle"].vehicle is None
    assert by["b/ident-7-mcap"].log == fleet / "b/ident-7-mcap/flight.mcap"
    # a glob: only the matches; a matched file that is no log is still a flight
    g = discover_flights(str(fleet / "*" / "ident-[12]"))
    assert [s.id for s in g] == ["a/ident-1", "a/ident-2"]
    g = discover_flights(str(fleet / "**" / "README.txt"))
    assert [s.log.name for s in g] == ["README.txt"]
    with pytest.raises(InputError, match="no flight logs match"):
        discover_flights(str(fleet / "*" / "nothing-*"))
    with pytest.raises(InputError, match="no flight logs"):
        discover_flights(tmp_path)
    with pytest.raises(InputError, match="no such file or folder"):
        discover_flights(tmp_path / "absent")


@pytest.fixture(scope="module")
def cli_jobs1(fleet, tmp_path_factory):
    out = tmp_path_factory.mktemp("batch1")
    js = out / "batch.json"
    code = main(["batch", str(fleet), "--jobs", "1", "--out", str(out / "summary"),
                 "--json", str(js)])
    return code, json.loads(js.read_text()), out / "summary"


def test_cli_jobs1_equals_single_runs(cli_jobs1, singles):
    code, doc, out = cli_jobs1
    assert code == 2                                   # broken flights present
    assert doc["flights"] == 20 and doc["executor"] == "in-process"
    assert doc["counts"]["error"] == len(BROKEN)
    assert doc["counts"] == {"pass": 3, "fail": 0, "inconclusive": 0, "ok": 8,   # 1 no vehicle
                             "error": len(BROKEN)}
    rows = _json_rows(doc)
    _check_rows(rows, singles)
    for name, (scen, *_rest) in GOOD.items():     # the calibrated files' largest delay: 0.1 s
        if scen == "tether":
            assert rows[name]["T_d_tau_s"] == pytest.approx(0.1, abs=1e-3), name
            assert rows[name]["tau_source"].startswith("vehicle file [delays].")


def test_summary_files(cli_jobs1, fleet):
    code, doc, out = cli_jobs1
    csv = pd.read_csv(out / "summary.csv", keep_default_na=False, na_values=[""])
    assert list(csv.columns) == list(COLUMNS)
    assert len(csv) == 20
    rows = {r["flight"]: r for r in doc["results"]}
    for _, r in csv.iterrows():
        ref = rows[r["flight"]]
        assert r["status"] == ref["status"]
        for k in ("T_th_s", "zeta", "K_N", "T_d_roll_s", "T_d_thrust_s", "tau_min_exact_s",
                  "dob_rmse_mps2", "d_hat_rms_mps2"):
            if ref[k] is None:
                assert math.isnan(r[k]), (r["flight"], k)
            else:
                assert r[k] == pytest.approx(ref[k], rel=1e-9, abs=1e-15), (r["flight"], k)
    # sorted by vehicle (flights without one last), then start time, then name
    named = csv[csv["vehicle"].notna()]
    assert list(named["vehicle"]) == sorted(named["vehicle"])
    assert csv["vehicle"].isna().sum() == 7    # unreadable logs and vehicle files, no file
    page = (out / "summary.html").read_text()
    for name in [*GOOD, *BROKEN, NO_VEHICLE]:
        assert name in page
    assert page.count("<img") == 2             # one trend figure per vehicle
    # trends: identification flights only, in start-time-then-name order (tether flights out)
    tr = trends(csv.fillna({"vehicle": ""}))
    assert list(tr["hexa-a"]["flight"]) == ["a/ident-4-tlog", "a/ident-1", "a/ident-2",
                                            "a/ident-3", "broken/bad-csv-columns"]
    assert list(tr["hexa-b"]["flight"]) == ["b/ident-7-mcap", "b/ident-5", "b/ident-8"]
    assert "not a ULog file (bad magic bytes)" in page
    assert (out / "flights" / "a__tether-16" / "report.json").is_file()
    assert json.loads((out / "flights/a__tether-16/report.json").read_text())["pass"] == \
        rows["a/tether-16"]["report_pass"]
    assert (out / "flights" / "a__ident-1" / "ident.json").is_file()
    import xml.etree.ElementTree as ET

    suite = ET.parse(out / "junit.xml").getroot().find("testsuite")
    assert suite.get("tests") == "20" and suite.get("errors") == str(len(BROKEN))
    assert {c.get("name") for c in suite.iter("testcase")} == set(GOOD) | set(BROKEN) | {NO_VEHICLE}


def test_process_pool_equals_single_runs(fleet, singles, cli_jobs1):
    seen = []
    specs = [s for s in discover_flights(fleet) if s.id in POOL_FLIGHTS]
    res = run_batch(specs, jobs=2, on_result=lambda r: seen.append(r.spec.id))
    assert res.executor == "processes (2)"
    assert sorted(seen) == sorted(POOL_FLIGHTS)     # progress callback for each flight
    _check_rows(_rows(res), singles, POOL_FLIGHTS)
    assert res.exit_code == 2
    # and equal to the in-process batch, column for column
    ref = {r["flight"]: r for r in cli_jobs1[1]["results"]}
    for name, row in _rows(res).items():
        for k in COLUMNS:
            if k in ("elapsed_s",):
                continue
            a, b = row[k], ref[name][k]
            if b is None and isinstance(a, float) and math.isnan(a):
                continue
            assert _same(a, b), (name, k, a, b)


def test_dask_local_cluster_equals_single_runs(fleet, singles, tmp_path, capsys):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(processes=True, n_workers=2, threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        code = main(["batch", f"{fleet}/[b]/*", "--dask", cluster.scheduler_address,
                     "--out", str(tmp_path / "out"), "--json", "-"])
    captured = capsys.readouterr()
    doc = json.loads(captured.out)                     # quiet: stdout is the JSON only
    # every report passes (b/tether-28-tlog's single pull: its ringing side lobe is ruled out)
    assert code == 0 and doc["executor"].startswith("dask (tcp://")
    _check_rows(_json_rows(doc), singles, DASK_FLIGHTS)
    assert "\r" not in captured.err                     # no progress bar with --json -


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_on_a_terminal_only(fleet, tmp_path, monkeypatch, capsys):
    pattern = str(fleet / "broken" / "not-a-log-*")
    tty = _Tty()
    monkeypatch.setattr("sys.stderr", tty)
    code = main(["batch", pattern, "--jobs", "1", "--out", str(tmp_path / "o1")])
    assert code == 2
    assert "hexaid batch: flights [" in tty.getvalue()
    assert "0/2, ETA unknown" in tty.getvalue() and "2/2, ETA 0s" in tty.getvalue()
    out = capsys.readouterr().out
    assert "ERROR        not-a-log-mcap  read: " in out and "2 flights (in-process" in out
    tty2 = _Tty()
    monkeypatch.setattr("sys.stderr", tty2)
    code = main(["batch", pattern, "--jobs", "1", "--out", str(tmp_path / "o2"), "--json", "-"])
    assert code == 2 and tty2.getvalue() == ""
    assert json.loads(capsys.readouterr().out)["counts"]["error"] == 2


def test_exit_1_for_an_inconclusive_report_0_without_failures(fleet, tmp_path, capsys, singles):
    # 10 s with one pull: the vehicle's ringing on the tether repeats its shape 1.1 s later
    # (a second peak within 2 % of the best), a side lobe the fit rules out: aligned, pass
    assert singles["b/tether-28-tlog"]["verdict"] == "pass"
    # asked for an offset interval of 0.1 ms, which one pull cannot give: inconclusive
    crit = tmp_path / "c.toml"
    crit.write_text("[alignment]\nmax_offset_ci95_s = 0.0001\n")
    assert main(["batch", str(fleet / "b/tether-28-tlog"), "--jobs", "1", "--criteria", str(crit),
                 "--out", str(tmp_path / "o1")]) == 1
    assert ("INCONCLUSIVE tether-28-tlog  inconclusive: alignment.offset_ci95_s"
            in capsys.readouterr().out)
    assert main(["batch", str(fleet / "a/ident-2"), "--out", str(tmp_path / "o2")]) == 0
    assert "OK           ident-2" in capsys.readouterr().out


def test_bad_input_exits_2_with_one_line(tmp_path, capsys):
    assert main(["batch", str(tmp_path / "absent")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such file or folder" in err
    assert main(["batch", str(tmp_path), "--jobs", "0"]) == 2
    assert "--jobs 0 must be at least 1" in capsys.readouterr().err


def _result(i: int, status: str, vehicle: str = "v", start: str = "", **vals) -> FlightResult:
    spec = FlightSpec(id=f"f{i}", log=Path(f"f{i}.ulg"), loadcell=None, vehicle=None, index=i)
    row = {c: math.nan for c in COLUMNS}
    row.update(flight=spec.id, vehicle=vehicle, start_time_utc=start, log=str(spec.log),
               format="ulog", tau_source="", failures="", report_pass=None, **vals)
    r = FlightResult(spec=spec, status=status, errors={"read": "x"} if status == "error" else {},
                     row=row)
    return FlightResult(spec=spec, status=status, errors=r.errors, row=summary_row(r))


@pytest.mark.parametrize("statuses, code", [
    (["pass", "ok", "pass"], 0),
    (["pass", "fail", "ok"], 1),
    (["pass", "inconclusive", "ok"], 1),
    (["inconclusive", "error"], 2),
    (["fail", "error", "pass"], 2),
    (["ok"], 0),
])
def test_exit_code_rule(statuses, code):
    res = BatchResult(results=tuple(_result(i, s) for i, s in enumerate(statuses)),
                      executor="in-process", elapsed_s=0.0)
    assert res.exit_code == code
    assert sum(res.counts.values()) == len(statuses)


def test_trends_order_by_start_time_then_name_per_vehicle():
    fit = {"thrust_fit_percent": 93.0}
    rs = [
        _result(0, "ok", "hexa-b", "2026-03-01T10:00:00+00:00", T_th_s=0.050, zeta=0.70, **fit),
        _result(1, "ok", "hexa-a", "", T_th_s=0.061, zeta=0.60, **fit),
        _result(2, "ok", "hexa-b", "2026-01-01T10:00:00.020000+00:00", T_th_s=0.052, zeta=0.72,
                T_d_roll_s=0.1, T_d_roll_lo_s=0.09, T_d_roll_hi_s=0.11, **fit),
        _result(3, "error", "hexa-b", "2026-02-01T10:00:00+00:00"),   # nothing identified
        _result(4, "ok", "hexa-a", "", T_th_s=0.060, zeta=0.61, **fit),
        _result(5, "error", ""),
        # a hover without excitation: identified badly, left out of the trend
        _result(6, "pass", "hexa-a", "", T_th_s=0.3, zeta=0.6, thrust_fit_percent=22.0),
    ]
    table = summary_table(rs)
    assert list(table["flight"]) == ["f1", "f4", "f6", "f2", "f3", "f0", "f5"]
    tr = trends(table)
    assert list(tr) == ["hexa-a", "hexa-b"]
    assert list(tr["hexa-a"]["flight"]) == ["f1", "f4"]            # no start time: by name
    assert list(tr["hexa-b"]["flight"]) == ["f2", "f0"]            # by start time, f3 left out
    assert list(tr["hexa-b"]["T_th_s"]) == [0.052, 0.050]
    assert list(trends(table, min_fit_percent=0.0)["hexa-a"]["flight"]) == ["f1", "f4", "f6"]
    fig = plot_trends(tr["hexa-b"], "hexa-b")
    ax_th, ax_z, ax_td = fig.axes[:3]
    np.testing.assert_allclose(ax_th.lines[0].get_ydata(), [52.0, 50.0])
    np.testing.assert_allclose(ax_z.lines[0].get_ydata(), [0.72, 0.70])
    assert [t.get_text() for t in ax_td.get_xticklabels()] == ["f2", "f0"]


def _dies_on_ulg(spec, options):
    """A flight processor whose worker dies on ``*.ulg`` (a crash in a reader, say)."""
    import os

    if spec.log.suffix == ".ulg":
        os._exit(3)
    return process_flight(spec, options)


def test_a_dying_worker_is_a_row_and_the_batch_goes_on(fleet):
    specs = discover_flights(str(fleet / "broken" / "not-a-log-*"))
    specs += [FlightSpec("empty", fleet / "broken/empty-tlog/flight.tlog", None, None, index=2)]
    res = run_batch(specs, jobs=2, process=_dies_on_ulg)
    by = {r.spec.id: r for r in res.results}
    assert by["not-a-log-ulg"].errors == {"worker": "the worker process died while processing "
                                          "this flight (a crash or the memory limit)"}
    assert list(by["not-a-log-mcap"].errors) == ["read"]       # the others complete
    assert list(by["empty"].errors) == ["read"]
    assert res.exit_code == 2


def test_process_flight_never_raises_on_unreadable(tmp_path):
    p = tmp_path / "x.tlog"
    p.write_bytes(b"")
    r = process_flight(FlightSpec("x", p, None, None), BatchOptions())
    assert r.status == "error" and list(r.errors) == ["read"]
    with pytest.raises(HexaidError) as exc:
        read_flight(p)
    assert r.errors["read"] == exc.value.one_line()


def test_vehicle_and_mass_options_verdict_column_and_unreliable_marks(fleet, tmp_path, capsys):
    """--vehicle for every flight, --mass-kg over it; the verdict column; unreliable
    estimates marked in summary.csv and the HTML table (not only left out of the trends)."""
    ident, one = fleet / "a/ident-2", fleet / "a/tether-16"
    other = tmp_path / "other.toml"          # the same vehicle under another name
    other.write_text((ident / "vehicle.toml").read_text().replace('name = "hexa-a"',
                                                                  'name = "hexa-z"'))

    def row(folder, *opts, name="b"):
        code = main(["batch", str(folder), "--jobs", "1", "--out", str(tmp_path / name),
                     "--json", str(tmp_path / f"{name}.json"), *opts])
        capsys.readouterr()
        return code, json.loads((tmp_path / f"{name}.json").read_text())["results"][0]

    _, i0 = row(ident, name="i0")
    _, i1 = row(ident, "--vehicle", str(other), "--mass-kg", "3.0", name="i1")
    assert i0["vehicle"] == "hexa-a" and i1["vehicle"] == "hexa-z"
    # u4 = -m f_z: on an identification flight the thrust gain scales with the mass given
    m0 = Vehicle.load(ident / "vehicle.toml").mass_kg
    assert i1["K_N"] / i0["K_N"] == pytest.approx(3.0 / m0, rel=1e-3)
    assert i0["thrust_reliable"] is True and "thrust model" not in i0["unreliable"]
    base, t0 = row(one, name="t0")
    assert t0["verdict"] == t0["status"] and t0["verdict"] in ("pass", "fail", "inconclusive")
    assert base == (0 if t0["verdict"] == "pass" else 1)
    # a tether hover does not support a thrust model: marked, with why
    assert t0["thrust_reliable"] is False and "thrust model" in t0["unreliable"]
    csv = pd.read_csv(tmp_path / "t0" / "summary.csv", keep_default_na=False, na_values=[""])
    assert {"verdict", "verdict_reasons", "thrust_reliable", "unreliable"} <= set(csv.columns)
    assert not bool(csv["thrust_reliable"][0])
    page = (tmp_path / "t0" / "summary.html").read_text()
    assert page.count("class='unreliable'") >= 3        # K, T_th, zeta of the tether flight
    assert main(["batch", "--help"]) == 0
    help_text = capsys.readouterr().out
    assert "--vehicle FILE" in help_text and "--mass-kg KG" in help_text
    assert main(["batch", str(one), "--mass-kg", "-1"]) == 2
    err = capsys.readouterr().err
    assert "--mass-kg -1" in err and "> 0" in err


def test_a_flights_row_keeps_why_its_tau_delay_is_in_doubt():
    """The τ stage lists delay_for_tau's own warnings (what ``hexaid tau LOG`` prints), as
    "tau: ..." with their codes; they used to be dropped from the row."""
    from conftest import real_file

    from hexaid.analysis.delay import delay_for_tau
    from hexaid.batch import process_flight
    from hexaid.batch.discover import FlightSpec
    from hexaid.ident import identify

    log = real_file("pyulog/sample_px4_events.ulg")
    chosen = delay_for_tau(Vehicle(), identify(read_flight(log), Vehicle()))
    assert chosen.warnings                     # 21 Hz setpoints: no reliable delay
    result = process_flight(FlightSpec("events", log, None, None))
    tau_warns = [w for w in result.warnings if w.startswith("tau: ")]
    assert tau_warns == ["tau: " + w for w in chosen.warnings]
    assert [w.code for w in tau_warns] == [w.code for w in chosen.warnings]
