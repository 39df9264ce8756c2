"""hexaid report end to end on simulated tether flights with known truth (issue 8).

Each flight folder is written by the simulator with its truth (``truth.json``: the load
cell's clock offset and drift, the true thrust model and delays).  The vehicle file is
calibrated as an identification flight would leave it (the true T_th, zeta, scale and
delays: ``hexaid ident --save-vehicle``), except where a test says otherwise.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from hexaid.cli import main
from hexaid.io import Vehicle, read_flight
from hexaid.io.loadcell import read_loadcell
from hexaid.report import build_report, load_criteria, write_report
from hexaid.sim.core import simulate
from hexaid.sim.folder import sample_vehicle, write_flight_folder
from hexaid.sim.scenarios import tether

DURATION_S = 35.0
#: (seed, log format, load-cell clock offset [s], drift [ppm])
FLIGHTS = {
    "ulog": (11, "ulog", 5.2, 0.0),
    "tlog": (12, "tlog", 18.75, 50.0),
    "mcap": (13, "mcap", 29.6, 25.0),
}


def _calibrated(res, scen) -> Vehicle:
    v = res.config.vehicle
    return sample_vehicle(res, scen).replace(
        T_th_s=v.T_th_s, zeta=v.zeta, thrust_scale_n=v.thrust_scale_n,
        delays_s={"roll": v.T_d_attitude_s, "pitch": v.T_d_attitude_s, "thrust": v.T_d_thrust_s})


_SIMS: dict[Path, object] = {}


def _folder(root: Path, name: str, seed: int, fmt: str, offset: float, drift: float,
            duration: float = DURATION_S) -> Path:
    scen = tether(seed=seed, duration_s=duration, clock_offset_s=offset, drift_ppm=drift)
    res = simulate(scen.config)
    out = write_flight_folder(scen, res, fmt, root / name, seed=seed,
                              vehicle=_calibrated(res, scen))
    _SIMS[out] = res
    return out


def _log(folder: Path) -> Path:
    return next(p for p in folder.iterdir() if p.suffix in (".ulg", ".tlog", ".mcap"))


def _truth(folder: Path) -> dict:
    return json.loads((folder / "truth.json").read_text())


def _build(folder: Path, vehicle: Vehicle | None = None, **kw):
    veh = vehicle or Vehicle.load(folder / "vehicle.toml")
    return build_report(read_flight(_log(folder)), veh, read_loadcell(folder / "loadcell.csv"),
                        **kw)


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    root = tmp_path_factory.mktemp("tether")
    return {k: _folder(root, k, *v) for k, v in FLIGHTS.items()}


@pytest.fixture(scope="module")
def reports(flights):
    return {k: _build(f) for k, f in flights.items()}


# --------------------------------------------------------------------------- acceptance
@pytest.mark.parametrize("key", list(FLIGHTS))
def test_clock_offset_within_5ms_and_report_passes(flights, reports, key):
    truth = _truth(flights[key])["loadcell"]
    rep = reports[key]
    err = rep.alignment.clock_offset_s - truth["clock_offset_s"]
    assert abs(err) < 0.005, f"{key}: offset error {err * 1e3:.2f} ms"
    assert rep.alignment.method == "cross-correlation" and not rep.alignment.ambiguous
    assert rep.dob.correlation >= 0.95
    assert rep.force.correlation >= 0.99
    assert 0.9 < rep.dob.gain < 1.1 and 0.95 < rep.force.gain < 1.05
    assert len(rep.pulls) == 3
    assert rep.passed, [r.message for r in rep.failures]


@pytest.mark.parametrize("key", list(FLIGHTS))
def test_pull_onsets_match_truth(flights, reports, key):
    starts = _truth(flights[key])["tether"]["pull_starts_s"]
    onsets = [p.onset_s for p in reports[key].pulls]
    err = np.array(onsets) - np.array(starts)
    # from a slack tether the onset is where the tension leaves zero: right at the start
    assert abs(err[0]) < 0.1, (onsets, starts)
    # between pulls the tether is not always slack again: the rise out of the trough can
    # begin a little before the operator's next pull (the rebound of the elastic tether)
    assert np.all((err > -0.7) & (err < 0.2)), (onsets, starts)


def test_per_axis_metrics_and_tether_direction(reports):
    rep = reports["ulog"]
    assert set(rep.dob_axes) == {"north", "east", "down"}
    north, east = rep.dob_axes["north"], rep.dob_axes["east"]
    # the anchor is 6 m north, 2 m below: the pull is north and down, nothing east
    assert north.correlation > 0.95 and rep.dob_axes["down"].correlation > 0.9
    assert east.reference_std_mps2 < 0.02 * north.reference_std_mps2
    d = rep.to_dict()
    for k in ("rmse_mps2", "correlation", "lag_s", "convergence_s"):
        assert d["metrics"]["axes"]["north"][k] is not None
    assert d["metrics"]["rmse_n"] == pytest.approx(d["metrics"]["rmse_mps2"] * rep.mass_kg)


def test_dob_and_force_estimates_against_truth_of_q_d(flights, reports):
    """The reference Q·d built from the load cell agrees with Q·d of the true disturbance."""
    import oracle

    res = _SIMS[flights["ulog"]]
    rep = reports["ulog"]
    s = rep.series
    fs = res.config.control_rate_hz
    true_q = np.column_stack([oracle.lsim_fine(oracle.q_filter(0.25), res.disturbance_ned_mps2[:, k], fs)
                              for k in range(3)])
    true_on = np.column_stack([np.interp(s.t_s, res.t_s, true_q[:, k]) for k in range(3)])
    ok = s.valid
    err = s.along(s.q_d_mps2)[ok] - s.along(true_on)[ok]
    assert np.sqrt(np.mean(err ** 2)) < 0.05 * np.std(s.along(true_on)[ok])


# --------------------------------------------------------------------------- wrong mass
def test_mass_30_percent_high_fails_on_bias(flights, tmp_path):
    """With the thrust scale in newtons in the vehicle file, a mass 30 % high scales the
    lateral estimates and the load cell alike (all are force / m), but the thrust then
    lifts only 1/1.3 of the assumed weight: both estimates read a downward-negative
    disturbance of g (1 - 1/1.3), which shows as a bias along the tether (it slopes down
    to the anchor)."""
    folder = flights["ulog"]
    veh = Vehicle.load(folder / "vehicle.toml")
    assert veh.thrust_scale_n is not None
    bad_path = tmp_path / "heavy.toml"
    veh.replace(mass_kg=1.3 * veh.mass_kg).save(bad_path)
    out = tmp_path / "rep"
    code = main(["report", str(folder), "--vehicle", str(bad_path), "--out", str(out)])
    assert code == 1
    rj = json.loads((out / "report.json").read_text())
    assert rj["pass"] is False
    rep = _build(folder, Vehicle.load(bad_path))
    u_down = float(np.mean(rep.series.direction_ned[rep.series.valid, 2]))
    expected = -9.80665 * (1 - 1 / 1.3) * u_down
    assert rj["metrics"]["bias_mps2"] == pytest.approx(expected, rel=0.15)
    assert rj["force_metrics"]["bias_mps2"] == pytest.approx(expected, rel=0.15)
    assert rj["metrics"]["axes"]["down"]["bias_mps2"] == pytest.approx(
        -9.80665 * (1 - 1 / 1.3), rel=0.1)
    assert {"dob.bias_mps2", "force.bias_mps2"} <= set(rj["failures"])
    assert "dob.correlation" not in rj["failures"]            # the shape is still right
    suite = ET.parse(out / "junit.xml").getroot().find("testsuite")
    failed = {c.get("name"): c.find("failure").get("message") for c in suite.iter("testcase")
              if c.find("failure") is not None}
    assert "dob.bias_mps2" in failed and "bias" in failed["dob.bias_mps2"]
    assert "Q·d" in failed["dob.bias_mps2"]
    assert int(suite.get("failures")) == len(failed) == len(rj["failures"])


def test_mass_30_percent_low_fails_on_gain(flights, reports):
    """A mass 30 % low with the thrust scale derived from it (scale_N = m g / hover thrust,
    as PX4's hover-thrust estimate gives it): the estimates do not depend on the mass at
    all, only the load cell's T / m does, so their gain against it is the mass ratio."""
    folder = flights["tlog"]
    veh = Vehicle.load(folder / "vehicle.toml")
    good = reports["tlog"]
    rep = _build(folder, veh.replace(mass_kg=0.7 * veh.mass_kg,
                                     thrust_scale_n=0.7 * veh.thrust_scale_n))
    assert not rep.passed
    assert rep.dob.gain == pytest.approx(0.7 * good.dob.gain, rel=0.03)
    assert rep.force.gain == pytest.approx(0.7 * good.force.gain, rel=0.03)
    assert {"dob.gain", "force.gain"} <= {r.name for r in rep.failures}


# --------------------------------------------------------------------------- CLI contract
def test_cli_report_files_json_and_exit_code(flights, tmp_path):
    out = tmp_path / "rep"
    code = main(["report", str(flights["mcap"]), "--out", str(out), "--json",
                 str(tmp_path / "copy.json")])
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == ["junit.xml", "report.html", "report.json"]
    rj = json.loads((out / "report.json").read_text())
    assert rj == json.loads((tmp_path / "copy.json").read_text())
    for k in ("rmse_mps2", "correlation", "lag_s", "convergence_s", "axes"):
        assert k in rj["metrics"]
    assert rj["pass"] is True
    assert abs(rj["clock_offset_s"] - 29.6) < 0.005
    assert rj["tau_range"]["T_d"] == pytest.approx(0.1)
    assert rj["tau_range"]["tau_min_small_gain"] < 0.25
    assert rj["tau_range"]["band_hz"] > 0
    # no leftovers of the atomic write beside the output
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_cli_given_clock_offset_overrides(flights, tmp_path):
    folder = flights["ulog"]
    out = tmp_path / "rep"
    assert main(["report", str(folder), "--clock-offset", "5.2", "--drift-ppm", "0",
                 "--out", str(out)]) == 0
    rj = json.loads((out / "report.json").read_text())
    assert rj["clock_offset_s"] == 5.2 and rj["alignment"]["method"] == "given"
    skipped = {c["name"] for c in rj["criteria"] if c["skipped"]}
    assert {"alignment.peak_correlation", "alignment.peak_ratio"} <= skipped
    # a wrong offset given by hand is not silently corrected: the comparison fails
    out2 = tmp_path / "rep2"
    assert main(["report", str(folder), "--clock-offset", "6.2", "--out", str(out2)]) == 1
    rj2 = json.loads((out2 / "report.json").read_text())
    assert "dob.correlation" in rj2["failures"]


def test_cli_bad_input_exits_2_one_line(flights, tmp_path, capsys):
    folder = flights["ulog"]
    bad = tmp_path / "crit.toml"
    bad.write_text("[dob]\nmin_corelation = 0.9\n")
    assert main(["report", str(folder), "--criteria", str(bad), "--out",
                 str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "crit.toml" in err[0] and "min_corelation" in err[0]
    assert main(["report", str(folder), "--clock-offset", "1000", "--out",
                 str(tmp_path / "y")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "covers" in err[0] and "loadcell.csv" in err[0]
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_criteria_file_overrides(flights, tmp_path):
    strict = tmp_path / "strict.toml"
    strict.write_text("[dob]\nmax_abs_lag_s = 0.001\nmax_rmse_mps2 = 0.01\n"
                      "[tau]\nsmall_gain_ok = false\n")
    rep = _build(flights["ulog"], criteria=load_criteria(strict))
    failed = {r.name for r in rep.failures}
    assert failed == {"dob.lag_s", "dob.rmse_mps2"}
    assert "tau.small_gain_ok" not in {r.name for r in rep.results}
    assert not rep.passed


def test_ambiguous_alignment_flat_load_cell_fails(flights, tmp_path):
    folder = flights["ulog"]
    flat = tmp_path / "flat"
    shutil.copytree(folder, flat)
    lc = read_loadcell(folder / "loadcell.csv")
    rng = np.random.default_rng(0)
    rows = ["time_s,tension_N"] + [f"{t:.4f},{v:.4f}" for t, v in
                                   zip(lc.t_s, 0.05 * rng.standard_normal(len(lc)))]
    (flat / "loadcell.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "rep"
    assert main(["report", str(flat), "--out", str(out)]) == 1
    rj = json.loads((out / "report.json").read_text())
    assert rj["pass"] is False and rj["clock_offset_s"] is None
    assert rj["verdict"] == "inconclusive" and rj["verdict_reasons"]
    assert rj["alignment"]["ambiguous"] is True
    assert "alignment.clock_offset" in rj["failures"]
    assert "no-pull" in [r["code"] for r in rj["warning_records"]]


def test_three_axis_load_cell_and_fixed_direction(flights, tmp_path):
    """A 3-axis cell (force vector, NED) and a vehicle file with a fixed direction."""
    folder = flights["tlog"]
    lc = read_loadcell(folder / "loadcell.csv")
    u = np.array([6.0, 0.0, 2.0]) / np.linalg.norm([6.0, 0.0, 2.0])   # hover to anchor
    f = lc.tension_n[:, None] * u
    rows = ["time_s,Fx_N,Fy_N,Fz_N"] + [f"{t:.4f},{a:.4f},{b:.4f},{c:.4f}"
                                        for t, (a, b, c) in zip(lc.t_s, f)]
    csv3 = tmp_path / "cell3.csv"
    csv3.write_text("\n".join(rows) + "\n")
    veh = Vehicle.load(folder / "vehicle.toml")
    rep3 = build_report(read_flight(_log(folder)), veh, read_loadcell(csv3))
    assert rep3.geometry.kind == "3-axis" and rep3.series.direction_ned is None
    assert abs(rep3.alignment.clock_offset_s - 18.75) < 0.005
    assert rep3.dob.correlation > 0.95 and rep3.passed
    vdir = veh.replace(tether_anchor_ned_m=None, tether_direction_ned=tuple(u))
    repd = build_report(read_flight(_log(folder)), vdir, lc)
    assert repd.geometry.kind == "direction"
    assert abs(repd.alignment.clock_offset_s - 18.75) < 0.005 and repd.passed


def test_drift_fitted_on_a_long_flight(tmp_path):
    """A poor clock (400 ppm) over 80 s: held at 0 the drift would cost 16 ms."""
    folder = _folder(tmp_path, "long", 21, "ulog", 12.0, 400.0, duration=80.0)
    crit = tmp_path / "c.toml"
    crit.write_text("[settings]\ndrift_min_span_s = 40\n")
    rep = _build(folder, criteria=load_criteria(crit))
    al = rep.alignment
    assert al.drift_method == "fitted"
    assert al.drift_ppm == pytest.approx(400.0, abs=40.0)
    assert abs(al.clock_offset_s - 12.0) < 0.005
    assert rep.passed
    # the default span (60 s) is not reached: drift held at 0, the offset is the mean
    # over the flight and misses the one at log time 0 by about drift x mid-flight
    rep0 = _build(folder)
    assert rep0.alignment.drift_method.startswith("fixed at 0")
    assert rep0.alignment.clock_offset_s - 12.0 > 0.008


def test_vehicle_without_identified_values_is_identified_and_says_how_well(flights, tmp_path):
    folder = flights["ulog"]
    raw = Vehicle.load(folder / "vehicle.toml").replace(T_th_s=None, zeta=None,
                                                        thrust_scale_n=None, delays_s={})
    rep = _build(folder, raw)
    d = rep.to_dict()
    idd = d["identification"]
    assert set(idd["identified"]) == {"thrust.T_th", "thrust.zeta", "thrust.scale_N",
                                      "delays.thrust"}
    assert isinstance(idd["fit_percent"]["thrust"], float)
    assert set(idd["fit_percent"]) >= {"thrust", "roll", "pitch"}
    assert d["vehicle_used"]["identified"] == idd["identified"]
    # a hover with pulls barely excites the thrust channel: the report must say so
    assert idd["warnings"] and all(w.startswith("identification: ") for w in d["warnings"]
                                   if "identification" in w)
    assert d["pass"] == rep.passed
    out = write_report(rep, tmp_path / "rep")
    page = (out / "report.html").read_text()
    assert "identified from this flight" in page and "fit" in page


# --------------------------------------------------------------------------- outputs
JUNIT_XSD = """<?xml version="1.0" encoding="UTF-8"?>
<xs:schema xmlns:xs="http://www.w3.org/2001/XMLSchema" elementFormDefault="qualified">
  <xs:element name="failure"><xs:complexType mixed="true">
    <xs:attribute name="message" type="xs:string" use="required"/>
    <xs:attribute name="type" type="xs:string"/></xs:complexType></xs:element>
  <xs:element name="skipped"><xs:complexType mixed="true">
    <xs:attribute name="message" type="xs:string"/></xs:complexType></xs:element>
  <xs:element name="error"><xs:complexType mixed="true">
    <xs:attribute name="message" type="xs:string"/>
    <xs:attribute name="type" type="xs:string"/></xs:complexType></xs:element>
  <xs:element name="property"><xs:complexType>
    <xs:attribute name="name" type="xs:string" use="required"/>
    <xs:attribute name="value" type="xs:string" use="required"/></xs:complexType></xs:element>
  <xs:element name="properties"><xs:complexType><xs:sequence>
    <xs:element ref="property" maxOccurs="unbounded"/></xs:sequence></xs:complexType></xs:element>
  <xs:element name="system-out" type="xs:string"/>
  <xs:element name="system-err" type="xs:string"/>
  <xs:element name="testcase"><xs:complexType><xs:sequence>
    <xs:choice minOccurs="0" maxOccurs="unbounded">
      <xs:element ref="skipped"/><xs:element ref="error"/><xs:element ref="failure"/>
      <xs:element ref="system-out"/><xs:element ref="system-err"/></xs:choice></xs:sequence>
    <xs:attribute name="name" type="xs:string" use="required"/>
    <xs:attribute name="classname" type="xs:string" use="required"/>
    <xs:attribute name="time" type="xs:decimal"/></xs:complexType></xs:element>
  <xs:element name="testsuite"><xs:complexType><xs:sequence>
    <xs:element ref="properties" minOccurs="0"/>
    <xs:element ref="testcase" minOccurs="0" maxOccurs="unbounded"/>
    <xs:element ref="system-out" minOccurs="0"/><xs:element ref="system-err" minOccurs="0"/>
    </xs:sequence>
    <xs:attribute name="name" type="xs:string" use="required"/>
    <xs:attribute name="tests" type="xs:nonNegativeInteger" use="required"/>
    <xs:attribute name="failures" type="xs:nonNegativeInteger" use="required"/>
    <xs:attribute name="errors" type="xs:nonNegativeInteger" use="required"/>
    <xs:attribute name="skipped" type="xs:nonNegativeInteger"/>
    <xs:attribute name="time" type="xs:decimal"/>
    <xs:attribute name="timestamp" type="xs:dateTime"/>
    <xs:attribute name="hostname" type="xs:string"/></xs:complexType></xs:element>
  <xs:element name="testsuites"><xs:complexType><xs:sequence>
    <xs:element ref="testsuite" minOccurs="0" maxOccurs="unbounded"/></xs:sequence>
    <xs:attribute name="name" type="xs:string"/>
    <xs:attribute name="tests" type="xs:nonNegativeInteger"/>
    <xs:attribute name="failures" type="xs:nonNegativeInteger"/>
    <xs:attribute name="errors" type="xs:nonNegativeInteger"/>
    <xs:attribute name="skipped" type="xs:nonNegativeInteger"/>
    <xs:attribute name="time" type="xs:decimal"/></xs:complexType></xs:element>
</xs:schema>
"""


@pytest.fixture(scope="module")
def written(flights, tmp_path_factory):
    """Two report folders: one passing (ulog), one failing (mass 30 % high)."""
    root = tmp_path_factory.mktemp("written")
    folder = flights["ulog"]
    veh = Vehicle.load(folder / "vehicle.toml")
    ok = write_report(_build(folder, veh), root / "ok")
    bad = write_report(_build(folder, veh.replace(mass_kg=1.3 * veh.mass_kg)), root / "bad")
    return ok, bad


def _check_junit_structure(root: ET.Element) -> None:
    suites = [root] if root.tag == "testsuite" else list(root)
    assert root.tag in ("testsuites", "testsuite") and suites
    for s in suites:
        assert s.tag == "testsuite"
        for a in ("name", "tests", "failures", "errors"):
            assert a in s.attrib, a
        cases = s.findall("testcase")
        assert int(s.get("tests")) == len(cases)
        assert int(s.get("failures")) == sum(c.find("failure") is not None for c in cases)
        for c in cases:
            assert c.get("name") and c.get("classname")
            for f in c.findall("failure"):
                assert f.get("message")


@pytest.mark.parametrize("which", [0, 1], ids=["passing", "failing"])
def test_junit_validates(written, which):
    path = written[which] / "junit.xml"
    root = ET.parse(path).getroot()
    _check_junit_structure(root)
    etree = pytest.importorskip("lxml.etree", reason="lxml not installed (test extra)")
    schema = etree.XMLSchema(etree.fromstring(JUNIT_XSD.encode()))
    doc = etree.parse(str(path))
    assert schema.validate(doc), schema.error_log
    rj = json.loads((written[which] / "report.json").read_text())
    names = {c.get("name") for c in root.iter("testcase")}
    assert names == {c["name"] for c in rj["criteria"]}
    failed = {c.get("name") for c in root.iter("testcase") if c.find("failure") is not None}
    assert failed == set(rj["failures"])
    assert bool(failed) is (which == 1)
    verdict = {p.get("name"): p.get("value") for p in root.iter("property")}["verdict"]
    assert verdict == rj["verdict"] == ("fail" if which else "pass")


def test_html_is_self_contained(written):
    page = (written[0] / "report.html").read_text()
    assert page.count('src="data:image/png;base64,') == 4
    for bad in ("http://", "https://", "src=\"file:", "<link "):
        assert bad not in page
    for text in ("Criteria", "Clock alignment", "Identification", "Admissible τ range",
                 "Data quality", "departs from the paper", "eq. 4, 6 and 7", "Fig. 7"):
        assert text in page
    assert "PASS" in page and "FAIL" in (written[1] / "report.html").read_text()


CHROMIUM = Path("/usr/bin/chromium")


def _chromium_dom(page: Path, fragment: str = "") -> str:
    with tempfile.TemporaryDirectory() as profile:
        p = subprocess.run(
            [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
             "--no-first-run", "--disable-background-networking", "--disable-component-update",
             "--disable-sync", f"--user-data-dir={profile}", "--virtual-time-budget=10000",
             "--window-size=1280,800", "--dump-dom", page.resolve().as_uri() + fragment],
            capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    return p.stdout


def _attr(dom: str, tag_start: str, name: str) -> str:
    import html as _html
    import re

    tag = re.search(re.escape(tag_start) + r"[^>]*>", dom)
    assert tag, tag_start
    m = re.search(rf'{name}="([^"]*)"', tag.group(0))
    assert m, (name, tag.group(0)[:300])
    return _html.unescape(m.group(1))


@pytest.mark.skipif(not CHROMIUM.exists(), reason="/usr/bin/chromium is absent (CI installs "
                    "Debian's chromium package: apt-get install -y chromium)")
def test_html_renders_in_headless_chromium(written):
    page = written[0] / "report.html"
    dom = _chromium_dom(page)
    assert 'data-image-count="4"' in dom, dom[:500]
    assert 'data-images="ok"' in dom            # every <img> decoded (naturalWidth > 0)
    assert _attr(dom, "<body", "data-resources") == "0"      # nothing fetched: no network
    # the interactive figure drew itself, over the whole flight
    fig = '<figure id="dist-fig"'
    assert int(_attr(dom, fig, "data-draws")) >= 1
    assert float(_attr(dom, fig, "data-xmin")) < 0.1 < 30 < float(_attr(dom, fig, "data-xmax"))


@pytest.mark.skipif(not CHROMIUM.exists(), reason="/usr/bin/chromium is absent (CI installs "
                    "Debian's chromium package: apt-get install -y chromium)")
def test_report_page_verdict_first_figure_zooms_no_network(flights, tmp_path):
    """An inconclusive report (the folder's vehicle file without its identified values):
    the verdict and its reasons fit the first screen; the d̂ figure zooms and pans through
    its own wheel and drag handlers; the page fetches nothing."""
    folder = flights["ulog"]
    raw = Vehicle.load(folder / "vehicle.toml").replace(T_th_s=None, zeta=None,
                                                        thrust_scale_n=None, delays_s={})
    rep = _build(folder, raw)
    assert rep.verdict == "inconclusive" and rep.reasons
    page = write_report(rep, tmp_path / "rep") / "report.html"
    dom = _chromium_dom(page, "#selftest-zoom")
    assert _attr(dom, "<body", "data-resources") == "0"
    assert 0 < int(_attr(dom, "<body", "data-verdict-bottom")) <= int(
        _attr(dom, "<body", "data-viewport-height"))
    head = dom[:dom.index("<h2>")]
    assert "INCONCLUSIVE" in head and rep.reasons[0][:60] in head.replace("&amp;", "&")
    st = json.loads(_attr(dom, '<figure id="dist-fig"', "data-selftest"))
    (b0, b1), (z0, z1), (p0, p1) = st["before"], st["zoomed"], st["panned"]
    assert b0 == pytest.approx(rep.series.t_s[0]) and b1 == pytest.approx(rep.series.t_s[-1])
    assert z1 - z0 == pytest.approx(0.64 * (b1 - b0), rel=1e-6)    # two wheel steps of 0.8
    assert b0 < z0 < z1 < b1                                        # about the pointer
    assert p1 - p0 == pytest.approx(z1 - z0, rel=1e-9) and p0 < z0  # dragged right: earlier
    assert int(_attr(dom, '<figure id="dist-fig"', "data-draws")) >= 4


# --------------------------------------------------------------------------- sample
def test_no_log_runs_on_the_bundled_sample(flights, tmp_path, monkeypatch):
    sample = tmp_path / "data" / "samples" / "tether"
    shutil.copytree(flights["tlog"], sample)
    monkeypatch.chdir(tmp_path)
    assert main(["report", "--out", "out"]) == 0
    rj = json.loads((tmp_path / "out" / "report.json").read_text())
    assert rj["log"].endswith("flight.tlog") and rj["pass"] is True


def test_report_reuses_a_dob_replay_and_refuses_a_mismatched_one(flights, reports):
    """A dob replay passed in gives the same report as the report's own; one made for
    another Q-filter or mass is refused."""
    from hexaid.dob import replay
    from hexaid.errors import InputError

    folder = flights["ulog"]
    fl = read_flight(_log(folder))
    veh = Vehicle.load(folder / "vehicle.toml")
    lc = read_loadcell(folder / "loadcell.csv")
    rep = replay(fl, veh, mode="dob")
    reused = build_report(fl, veh, lc, dob_replay=rep)
    assert json.dumps(reused.to_dict(), sort_keys=True, default=str) == \
        json.dumps(reports["ulog"].to_dict(), sort_keys=True, default=str)
    with pytest.raises(InputError, match="tau"):
        build_report(fl, veh, lc, dob_replay=replay(fl, veh, tau_s=0.1, mode="dob"))
    with pytest.raises(InputError, match="mass"):
        build_report(fl, veh, lc, dob_replay=replay(fl, veh.replace(mass_kg=2.5), mode="dob"))
