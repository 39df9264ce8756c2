"""Identification on simulated flights with known truth (truth.json), and the CLI."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from json_keys import undocumented

from hexaid.cli import main
from hexaid.ident import identify
from hexaid.io import Vehicle, read_flight
from hexaid.sim.core import simulate
from hexaid.sim.folder import sample_vehicle, to_topic_log, write_flight_folder
from hexaid.sim.scenarios import ident as ident_scenario
from hexaid.sim.writers import write_log

CHANNELS = ("roll", "pitch", "thrust")
FORMATS = {"ulog": 1, "tlog": 2, "mcap": 3}          # format -> seed
DURATION_S = 30.0


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """One 30 s ident flight per format, written by the simulator's folder writer."""
    root = tmp_path_factory.mktemp("ident_flights")
    out = {}
    for fmt, seed in FORMATS.items():
        scen = ident_scenario(seed=seed, duration_s=DURATION_S)
        res = simulate(scen.config)
        out[fmt] = write_flight_folder(scen, res, fmt, root / fmt, seed)
    return out


def _log(folder):
    return next(p for p in folder.iterdir() if p.name.startswith("flight."))


@pytest.fixture(scope="module")
def results(folders):
    return {fmt: identify(read_flight(_log(d)), Vehicle.load(d / "vehicle.toml"))
            for fmt, d in folders.items()}


@pytest.fixture(scope="module")
def truths(folders):
    return {fmt: json.loads((d / "truth.json").read_text()) for fmt, d in folders.items()}


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_thrust_model_matches_truth(fmt, results, truths):
    th, tv = results[fmt].thrust, truths[fmt]["vehicle"]
    assert th.T_th_s == pytest.approx(tv["T_th_s"], rel=0.03)
    assert th.zeta == pytest.approx(tv["zeta"], rel=0.03)
    assert th.K == pytest.approx(tv["K"], rel=0.01)
    assert th.structure == "eq15" and th.K_fitted
    # the independent cross-check: K ≈ m g / hover_thrust_estimate
    assert th.K_hover_n == pytest.approx(tv["mass_kg"] * 9.80665 / tv["hover_thrust"], rel=0.005)
    # the offset absorbs the IMU's z bias: -m * 0.05 m/s²
    assert th.offset_n == pytest.approx(-tv["mass_kg"] * truths[fmt]["noise"]["accel_bias_mps2"][2],
                                        abs=0.05)
    assert th.fit_percent > 85 and th.fit_percent_holdout > 85
    assert "Newey-West" in th.ci_method


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_delays_match_truth(fmt, results, truths):
    res, tr = results[fmt], truths[fmt]
    for ch in CHANNELS:
        c = res.channels[ch]
        true_td = tr["delays_s"][ch]
        assert c.T_d_s == pytest.approx(true_td, abs=0.002), ch
        assert c.T_d_direct_s == pytest.approx(true_td, abs=0.002), ch
        assert c.T_p_s - c.T_n_s == pytest.approx(c.T_d_s, abs=1e-12)
        for key in ("T_d", "T_d_direct"):
            lo, hi = c.ci95[key]
            assert lo < true_td < hi, (ch, key)
            assert hi - lo < 0.01
        # T_n and T_p are excitation-dependent; over the chosen segments they stay close to
        # truth.json's whole-flight values
        assert c.T_n_s == pytest.approx(tr["channels"][ch]["T_n"], abs=0.01)
        assert c.T_n_s > 0 and c.fit_percent > 85
    # the thrust model's T_th and zeta uncertainty reaches T_n (it was 0: the perturbed
    # T_n was found on no blocks) and is in its interval
    c = res.channels["thrust"]
    lo, hi = c.ci95["T_n"]
    assert 0 < c.T_n_sigma_s < 0.002
    assert min(c.T_n_s - lo, hi - c.T_n_s) >= 1.959 * c.T_n_sigma_s
    assert res.warnings == []
    (t0, t1), = res.segments                       # all in the air: one segment
    assert t0 <= 1.0 and t1 >= DURATION_S - 1.0


def test_delay_interval_parts_rebuild_the_statistical_interval(results):
    """``ci95_components`` states what each statistical delay interval is made of: eq. 25's
    block-bootstrap distances (with the few-blocks factor), the T_n term (1.96 σ of the
    nominal model's parameters) and the timing term; the direct fit's 1.96 σ and the timing
    term.  In quadrature around the estimate they give back the statistical interval (the
    decomposition of docs/method.md, "Interval coverage", session 13)."""
    from hexaid.ident.delays import few_blocks_factor

    for fmt, res in results.items():
        for ch in CHANNELS:
            c = res.channels[ch]
            comp = res.to_dict()["channels"][ch]["ci95_components"]
            p, (lo, hi) = comp["T_d"]["parts"], comp["T_d"]["statistical"]
            assert p["timing_s"] == pytest.approx(c.timing_s, rel=1e-9) and p["timing_s"] > 0
            assert p["T_n_s"] == pytest.approx(1.959964 * c.T_n_sigma_s, rel=1e-6, abs=1e-12)
            assert p["few_blocks_factor"] == pytest.approx(few_blocks_factor(c.n_blocks), rel=1e-9)
            ex2 = p["T_n_s"] ** 2 + p["timing_s"] ** 2
            b_lo, b_hi = p["bootstrap_s"]
            assert b_lo > 0 and b_hi > 0, (fmt, ch)
            assert lo == pytest.approx(c.T_d_s - np.sqrt(b_lo ** 2 + ex2), abs=1e-9), (fmt, ch)
            assert hi == pytest.approx(c.T_d_s + np.sqrt(b_hi ** 2 + ex2), abs=1e-9), (fmt, ch)
            p, (lo, hi) = comp["T_d_direct"]["parts"], comp["T_d_direct"]["statistical"]
            half = np.hypot(p["fit_s"], p["timing_s"])
            assert p["fit_s"] > 0
            assert (lo, hi) == pytest.approx((c.T_d_direct_s - half, c.T_d_direct_s + half), abs=1e-9)


def test_identification_result_api(results, folders):
    res = results["ulog"]
    d = res.to_dict()
    assert set(d["thrust"]) >= {"K", "T_th", "zeta", "fit_percent", "ci95"}
    assert set(d["thrust"]["ci95"]) >= {"K", "T_th", "zeta", "offset"}
    for ch in CHANNELS:
        assert set(d["channels"][ch]) >= {"T_n", "T_p", "T_d", "T_d_direct", "ci95"}
        assert set(d["channels"][ch]["ci95"]) == {"T_d", "T_d_direct", "T_n", "T_p"}
    assert not d["attitude_model"]["axes"]["roll"]["fitted"]
    df = res.to_pandas()
    assert list(df.index) == list(CHANNELS)
    assert df.loc["roll", "T_d"] == res.channels["roll"].T_d_s
    veh = res.to_vehicle(Vehicle.load(folders["ulog"] / "vehicle.toml"))
    assert veh.T_th_s == res.thrust.T_th_s and veh.zeta == res.thrust.zeta
    assert veh.thrust_scale_n == res.thrust.K
    assert veh.delays_s == {ch: res.channels[ch].T_d_s for ch in CHANNELS}
    tr = res.traces["thrust"]
    tdf = tr.to_pandas()                            # a time series: indexed by t_s [s]
    assert list(tdf.columns) == ["command", "nominal", "predicted", "measured"]
    assert tdf.index.name == "t_s" and np.array_equal(tdf.index.to_numpy(), tr.t_s)
    assert np.array_equal(tdf["measured"].to_numpy(), tr.measured)
    # without the traces (the report, replay and tau): the same values, no time series
    d0 = folders["ulog"]
    bare = identify(read_flight(_log(d0)), Vehicle.load(d0 / "vehicle.toml"), traces=False)
    assert bare.traces == {} and set(res.traces) == {"roll", "pitch", "thrust"}
    assert json.dumps(bare.to_dict(), default=str) == json.dumps(d, default=str)


def test_attitude_gains_fitted_without_a_pid(folders, truths):
    """No [attitude] gains in the vehicle file: effective gains are fitted, and said so."""
    d = folders["ulog"]
    veh = Vehicle.load(d / "vehicle.toml").replace(roll=None, pitch=None)
    res = identify(read_flight(_log(d)), veh)
    am = res.attitude_model
    assert am.fitted == {"roll": True, "pitch": True}
    true_pid = truths["ulog"]["vehicle"]["roll"]
    for ax in ("roll", "pitch"):
        pid = am.pids[ax]
        assert pid.P == pytest.approx(true_pid["P"], rel=0.05)
        assert pid.D == pytest.approx(true_pid["D"], rel=0.05)
        assert res.channels[ax].T_d_s == pytest.approx(0.1, abs=0.002)
        assert res.channels[ax].T_d_direct_s == pytest.approx(0.1, abs=0.002)
    fitted = [w.channel for w in res.warnings if getattr(w, "code", None) == "gains-fitted"]
    assert sorted(fitted) == ["pitch", "roll"]


def test_a_misfiled_torque_gain_widens_the_delay_intervals_to_the_truth(folders, truths):
    """The vehicle file's roll and pitch inertia 5 % too large (so eq. 14's torque per unit
    demand 1/1.05 of the vehicle's): T_d comes out several ms short and its statistical
    interval misses the injected delay; the torque gain fitted with the delay finds the
    1.05 within its interval, and the model-error term (hexaid.ident.model_error) widens
    T_d's interval to hold the injected delay."""
    d = folders["ulog"]
    veh = Vehicle.load(d / "vehicle.toml")
    J = veh.inertia_kg_m2
    res = identify(read_flight(_log(d)), veh.replace(inertia_kg_m2=(1.05 * J[0], 1.05 * J[1], J[2])))
    for ax in ("roll", "pitch"):
        c = res.channels[ax]
        true = truths["ulog"]["delays_s"][ax]
        comp = c.components
        lo_s, hi_s = comp["T_d"]["statistical"]
        assert c.T_d_s < true - 0.004 and hi_s < true, ax             # biased, not covered
        g_lo, g_hi = comp["torque_gain"]["gain_ci95"]
        assert g_lo <= 1.05 <= g_hi, ax
        lo, hi = c.ci95["T_d"]
        assert lo <= true <= hi and comp["T_d"]["model_error_s"][1] > 0.004, ax
        assert c.ci95["T_d_direct"][0] <= true <= c.ci95["T_d_direct"][1], ax


def test_ci_coverage_over_20_seeds(tmp_path):
    """95 % intervals cover the truth in >= 16 of 20 seeds (20 s flights, physics at the
    250 Hz control rate to keep it quick; each goes through a ULog file).

    A guard, not the measurement: with exact 95 % intervals fewer than 16 hits of 20
    happens with probability 0.003 per quantity, while intervals that hold the truth half
    the time fail it almost surely.  Seeds 0-19 give K 19, T_th 20, ζ 19 of 20 and every
    T_d 20 of 20 (session 10, the covariance's white-noise floor per parameter; 18, 19, 18
    in session 8, with the band filter's transpose; K was 16 before), largest errors K
    0.69 %, T_th 0.48 %, ζ 1.2 %.  The coverage itself (90-98 %) is measured over
    many more seeds by ``benchmarks/coverage.py --profile paper`` (benchmarks/README.md).
    """
    names = ("K", "T_th", "zeta") + tuple(f"{c}.{k}" for c in CHANNELS for k in ("T_d", "T_d_direct"))
    hits = dict.fromkeys(names, 0)
    worst = dict.fromkeys(names, 0.0)
    seeds = range(0, 20)
    for seed in seeds:
        scen = ident_scenario(seed=seed, duration_s=20.0, physics_rate_hz=250.0)
        res = simulate(scen.config)
        path = write_log(to_topic_log(res, seed), tmp_path / f"s{seed}.ulg", "ulog")
        r = identify(read_flight(path), sample_vehicle(res, scen))
        v = scen.config.vehicle
        pairs = {"K": (r.thrust.K, r.thrust.ci95["K"], v.thrust_scale_n),
                 "T_th": (r.thrust.T_th_s, r.thrust.ci95["T_th"], v.T_th_s),
                 "zeta": (r.thrust.zeta, r.thrust.ci95["zeta"], v.zeta)}
        for ch in CHANNELS:
            true = v.T_d_thrust_s if ch == "thrust" else v.T_d_attitude_s
            c = r.channels[ch]
            pairs[f"{ch}.T_d"] = (c.T_d_s, c.ci95["T_d"], true)
            pairs[f"{ch}.T_d_direct"] = (c.T_d_direct_s, c.ci95["T_d_direct"], true)
        for name, (est, (lo, hi), true) in pairs.items():
            hits[name] += lo <= true <= hi
            worst[name] = max(worst[name], abs(est - true) / (true if name in ("K", "T_th", "zeta") else 1))
    n = len(seeds)
    assert all(hits[k] >= 0.8 * n for k in names), hits
    assert worst["K"] < 0.01 and worst["T_th"] < 0.03 and worst["zeta"] < 0.03, worst
    assert max(worst[k] for k in names if "." in k) < 0.002, worst


def test_low_rate_log_widens_the_intervals_and_warns(results):
    """The same flight (seed 1) flown and logged at 50 Hz: intervals at least 3x wider, the
    truth still inside, and a warning that names the rate."""
    scen = ident_scenario(seed=1, duration_s=DURATION_S, control_rate_hz=50.0)
    res = simulate(scen.config)
    slow = identify(_flight_of(res, scen), sample_vehicle(res, scen))
    fast = results["ulog"]
    for ch in CHANNELS:
        true = 0.06 if ch == "thrust" else 0.1
        for key in ("T_d", "T_d_direct"):
            lo, hi = slow.channels[ch].ci95[key]
            flo, fhi = fast.channels[ch].ci95[key]
            assert hi - lo > 3 * (fhi - flo), (ch, key)
            assert lo < true < hi
        assert slow.channels[ch].T_d_s == pytest.approx(true, abs=0.005)
        assert any(w.startswith(f"{ch}: command/response logged at 50 Hz") for w in slow.warnings)
    assert any(getattr(w, "code", None) == "rate-too-low" and w.channel is None for w in slow.warnings)


def _flight_of(res, scen):
    """The Flight of a simulated result, through a temporary ULog file."""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        path = write_log(to_topic_log(res, scen.config.seed), Path(tmp) / "f.ulg", "ulog")
        return read_flight(path)


# ----------------------------------------------------------------------------- CLI
def test_cli_json_plots_and_saved_vehicle(folders, tmp_path, capsys):
    d = folders["tlog"]
    out_json, saved, plots = tmp_path / "ident.json", tmp_path / "veh.toml", tmp_path / "plots"
    rc = main(["ident", str(d), "--json", str(out_json), "--save-vehicle", str(saved),
               "--plot", str(plots)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "T_d" in text and "thrust (eq15)" in text
    j = json.loads(out_json.read_text())
    for k in ("K", "T_th", "zeta", "fit_percent", "ci95"):
        assert k in j["thrust"]
    for ch in CHANNELS:
        for k in ("T_n", "T_p", "T_d", "T_d_direct", "ci95"):
            assert k in j["channels"][ch]
    assert undocumented(j) == []                  # docs/json.md lists every key written
    veh = Vehicle.load(saved)
    assert veh.T_th_s == pytest.approx(j["thrust"]["T_th"], rel=1e-12)
    assert veh.zeta == pytest.approx(j["thrust"]["zeta"], rel=1e-12)
    assert veh.thrust_scale_n == pytest.approx(j["thrust"]["K"], rel=1e-12)
    assert veh.delays_s == pytest.approx({ch: j["channels"][ch]["T_d"] for ch in CHANNELS})
    assert veh.roll == Vehicle.load(d / "vehicle.toml").roll        # the rest is kept
    pngs = sorted(p.name for p in plots.iterdir())
    assert pngs == ["ident_pitch.png", "ident_roll.png", "ident_thrust.png"]
    assert all((plots / p).read_bytes()[:4] == b"\x89PNG" for p in pngs)


def test_cli_intervals_and_stdout_json(folders, capsys):
    rc = main(["ident", str(folders["ulog"]), "--json", "-", "--interval", "5", "15",
               "--interval", "18", "28"])
    assert rc == 0
    j = json.loads(capsys.readouterr().out)
    assert np.allclose(j["segments"], [[5.0, 15.0], [18.0, 28.0]])
    assert j["selection"]["user"] is True
    assert j["channels"]["roll"]["T_d"] == pytest.approx(0.1, abs=0.003)


def test_cli_refusals_are_one_line(folders, tmp_path, capsys):
    bare = tmp_path / "bare"
    bare.mkdir()
    shutil.copy(_log(folders["ulog"]), bare / "flight.ulg")
    # no vehicle file and no mass: identified per unit mass (K null, K_mps2 = K / m)
    assert main(["ident", str(bare), "--json", str(tmp_path / "i.json")]) == 0
    capsys.readouterr()
    got = json.loads((tmp_path / "i.json").read_text())
    truth = json.loads((folders["ulog"] / "truth.json").read_text())["vehicle"]
    assert got["thrust"]["K"] is None and got["mass_kg"] is None
    assert got["thrust"]["K_hover_mps2"] == pytest.approx(9.80665 / truth["hover_thrust"], rel=0.005)
    assert isinstance(got["thrust"]["reliable"], bool) and got["thrust"]["why"]
    for ch in ("roll", "pitch", "thrust"):
        c = got["channels"][ch]
        assert c["loop"] == "attitude" and isinstance(c["reliable"], bool) and c["why"]
    assert main(["ident", str(folders["ulog"]), "--interval", "5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pairs" in err[0]
    assert main(["ident", str(folders["ulog"]), "--interval", "5", "500"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "outside the log" in err[0]


@pytest.fixture(scope="module")
def tether_ident_result(tmp_path_factory):
    """A 120 s tether_ident flight (DOB on): an identification part between tether pulls."""
    from hexaid.sim.scenarios import tether_ident

    scen = tether_ident(seed=4, duration_s=120.0)
    res = simulate(scen.config)
    d = write_flight_folder(scen, res, "ulog", tmp_path_factory.mktemp("tether_ident") / "f", 4)
    return (identify(read_flight(_log(d)), Vehicle.load(d / "vehicle.toml")),
            json.loads((d / "truth.json").read_text()))


def test_identification_leaves_out_the_tether_pulls(tether_ident_result):
    """The pulls (an external force: it enters u4 = -m f_z) are left out by the
    body-horizontal specific force; the thrust model and the delays then match the truth.
    With the pulls in, K came out 22-27 N against 45 N on such flights."""
    idn, truth = tether_ident_result
    tv = truth["vehicle"]
    assert idn.thrust.K == pytest.approx(tv["K"], rel=0.01)
    assert idn.thrust.T_th_s == pytest.approx(tv["T_th_s"], rel=0.03)
    assert idn.thrust.zeta == pytest.approx(tv["zeta"], rel=0.03)
    for ch in CHANNELS:
        assert idn.channels[ch].T_d_s == pytest.approx(truth["channels"][ch]["T_d"], abs=1.5e-3)
    assert any("external force" in w for w in idn.warnings)
    pulls = [(s, s + 1.0 + h + 1.0) for s, h in zip(truth["tether"]["pull_starts_s"],
                                                   truth["tether"]["pull_holds_s"])]
    for t0, t1 in idn.segments:               # no segment overlaps a pull
        assert all(t1 <= a or t0 >= b for a, b in pulls), (t0, t1, pulls)


def test_external_force_mask_marks_a_sustained_horizontal_force():
    from hexaid.ident.segments import SegmentOptions, external_force_mask
    from hexaid.ident.signals import IdentSignals

    fs, n = 250.0, 250 * 60
    t = np.arange(n) / fs
    rng = np.random.default_rng(0)
    xy = rng.normal(0.0, 0.05, (n, 2))          # noise only, ...
    xy[(t >= 20) & (t < 26), 0] += 2.0          # ... a 6 s pull, ...
    xy[int(40 * fs), 1] += 30.0                 # ... a single vibration spike
    z = np.zeros(n)
    sig = IdentSignals(t_s=t, fs_hz=fs, mass_kg=2.0, phi_d=None, theta_d=None, phi=None,
                       theta=None, thrust_sp=z, thrust_units="normalized", u4_n=z,
                       accel_norm_mps2=z + 9.8, position_z_m=None, hover_thrust=None,
                       accel_xy_mps2=xy)
    m = external_force_mask(sig, SegmentOptions())
    on = t[m]
    assert on.min() == pytest.approx(19.5, abs=0.2) and on.max() == pytest.approx(26.5, abs=0.2)
    assert not m[(t > 30)].any() and m[(t >= 20) & (t < 26)].all()
    assert not external_force_mask(sig, SegmentOptions(max_external_mps2=0.0)).any()


def test_external_force_mask_holds_a_pull_on_top_of_a_steady_wind():
    """A steady drag (wind) shifts the body-horizontal specific force; a pull is its
    departure from that, and the limit (4x the median departure) is not lifted by the drag:
    a 4x-the-median-magnitude rule would put the limit at 4 m/s², above this 3 m/s² pull."""
    from hexaid.ident.segments import SegmentOptions, external_force_mask
    from hexaid.ident.signals import IdentSignals

    fs, n = 250.0, 250 * 60
    t = np.arange(n) / fs
    rng = np.random.default_rng(1)
    xy = rng.normal(0.0, 0.05, (n, 2)) + [1.0, 0.3]   # steady drag of about 1 m/s²
    xy[:, 0] += 0.2 * np.sin(2 * np.pi * t / 7.0)       # slow gusts
    xy[(t >= 30) & (t < 36), 0] += 3.0
    z = np.zeros(n)
    sig = IdentSignals(t_s=t, fs_hz=fs, mass_kg=2.0, phi_d=None, theta_d=None, phi=None,
                       theta=None, thrust_sp=z, thrust_units="normalized", u4_n=z,
                       accel_norm_mps2=z + 9.8, position_z_m=None, hover_thrust=None,
                       accel_xy_mps2=xy)
    assert 4 * np.median(np.hypot(*xy.T)) > 4.0       # the magnitude rule's limit
    m = external_force_mask(sig, SegmentOptions())
    on = t[m]
    assert on.min() == pytest.approx(29.5, abs=0.2) and on.max() == pytest.approx(36.5, abs=0.2)
    assert m[(t >= 30) & (t < 36)].all() and not m[t < 29].any() and not m[t > 37].any()
    air = t > 10                                        # the median over the air only
    assert (external_force_mask(sig, SegmentOptions(), air) == m).all()


def test_thrust_outlier_windows_and_range_arithmetic():
    from hexaid.ident.ranges import merge_ranges, outlier_windows, range_indices, subtract_ranges

    ranges = [(0, 5000), (8000, 10000)]
    r = np.full(7000, 0.2)
    r[2500:3750] = 2.0                           # one 5 s window (1250 samples) far off
    bad = outlier_windows(r, ranges, 1250)
    assert bad == [(2500, 3750)]
    assert outlier_windows(r[:2500], [(0, 2500)], 1250) == []    # too few windows to judge
    assert subtract_ranges(ranges, bad) == [(0, 2500), (3750, 5000), (8000, 10000)]
    assert subtract_ranges(ranges, [(8000, 10000)]) == [(0, 5000)]
    assert merge_ranges([(5, 9), (0, 3), (3, 4), (8, 12)]) == [(0, 4), (5, 12)]
    idx = range_indices([(3, 6), (10, 12), (7, 7)])
    assert idx.dtype == np.int64 and idx.tolist() == [3, 4, 5, 10, 11]
    assert range_indices([]).dtype == np.int64 and range_indices([]).size == 0


def test_external_force_throughout_is_used_with_a_warning():
    """When no interval free of the external force is long enough, the in-air time is used
    anyway and the note says the result is unreliable (no silent number, no refusal)."""
    from hexaid.ident.segments import select_segments
    from hexaid.ident.signals import IdentSignals

    fs, n = 250.0, 250 * 30
    t = np.arange(n) / fs
    rng = np.random.default_rng(1)
    thr = 0.5 + 0.05 * np.sign(np.sin(2 * np.pi * 0.5 * t))      # excited, in the air
    xy = rng.normal(0.0, 0.05, (n, 2))
    xy[:, 0] += np.where(t % 7.0 < 2.0, 2.0, 0.0)      # a 2 s pull every 7 s: no 3 s left free
    z = np.zeros(n)
    sig = IdentSignals(t_s=t, fs_hz=fs, mass_kg=2.0, phi_d=None, theta_d=None, phi=None,
                       theta=None, thrust_sp=thr, thrust_units="normalized", u4_n=z,
                       accel_norm_mps2=z + 9.8, position_z_m=None, hover_thrust=None,
                       accel_xy_mps2=xy)
    segs = select_segments(sig)
    assert segs.duration_s > 20.0
    assert any("used anyway" in note and "unreliable" in note for note in segs.notes)
