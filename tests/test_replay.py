"""DOB replay against the simulator's truth and the continuous filters (issue 6)."""

from __future__ import annotations

import csv
import dataclasses

import control
import numpy as np
import oracle
import pytest
from scipy import signal

from hexaid.core.pid import PID
from hexaid.dob import replay
from hexaid.dob.discrete import discretise
from hexaid.dob.freqfilter import filter_exact
from hexaid.errors import InputError
from hexaid.io import Vehicle, read_flight
from hexaid.sim.core import SimConfig, simulate
from hexaid.sim.folder import sample_vehicle, write_flight_folder
from hexaid.sim.scenarios import circle, tether

TAU = 0.25


def _true_vehicle(res, scen) -> Vehicle:
    v = res.config.vehicle
    return sample_vehicle(res, scen).replace(
        T_th_s=v.T_th_s, zeta=v.zeta, thrust_scale_n=v.thrust_scale_n,
        delays_s={"roll": v.T_d_attitude_s, "pitch": v.T_d_attitude_s, "thrust": v.T_d_thrust_s})


def _flight(scen, tmp_path, name):
    res = simulate(scen.config)
    folder = write_flight_folder(scen, res, "ulog", tmp_path / name, seed=scen.config.seed)
    return res, read_flight(folder / "flight.ulg"), _true_vehicle(res, scen)


def _on_grid(t_src, x, t):
    return np.stack([np.interp(t, t_src, x[:, k]) for k in range(x.shape[1])], axis=1)


def _q_of(x, fs, tau=TAU):
    """Q·x by a direct time-domain simulation of eq. 11 (tests/oracle.py), not hexaid's filters."""
    return np.column_stack([oracle.lsim_fine(oracle.q_filter(tau), x[:, k], fs)
                            for k in range(x.shape[1])])


@pytest.fixture(scope="module")
def circle_flight(tmp_path_factory):
    return _flight(circle(seed=4, duration_s=30.0), tmp_path_factory.mktemp("c"), "circle")


def _exact_prediction(res, with_small_angle: bool) -> np.ndarray:
    """G Q (Λ_n⁻¹ G⁻¹ (d + R b + ε) + (e^{-sT_d} - 1) r_d) from the truth, built from the
    independent oracles (tests/oracle.py: scipy Rotation, the paper's filters by lsim).

    ``b`` is the true accelerometer bias (body), which the DOB sees as a disturbance; ε is
    the small-angle residual ``G⁻¹ R(q)[0,0,-u4]/m - r`` (0 under eq. 7's small angles)."""
    v = res.config.vehicle
    m, fs = v.mass_kg, res.config.control_rate_hz
    lams = [oracle.lambda_attitude(v.roll.P, v.roll.I, v.roll.D, v.inertia_kg_m2[0]),
            oracle.lambda_attitude(v.pitch.P, v.pitch.I, v.pitch.D, v.inertia_kg_m2[1]),
            oracle.lambda_thrust(v.thrust_pid.P, v.thrust_pid.I, v.thrust_pid.D, v.T_th_s, v.zeta)]
    Q = oracle.q_filter(TAU)
    q_rd = np.column_stack([oracle.lsim_fine(Q, res.r_d[:, k], fs) for k in range(3)])
    u = q_rd[:, 2]
    eul = oracle.euler_zyx(res.quat)
    Gm = oracle.g_small_angle(eul, u, m)
    Gi = np.linalg.inv(Gm)
    rot = oracle.rotation(res.quat)
    bias_ned = rot.apply(np.asarray(res.config.noise.accel_bias_mps2))
    x = np.einsum("nij,nj->ni", Gi, res.disturbance_ned_mps2 + bias_ned)
    if with_small_angle:
        thrust_acc = rot.apply(np.column_stack([np.zeros_like(u), np.zeros_like(u), -res.thrust_n / m]))
        r_true = np.column_stack([eul[:, 0], eul[:, 1], res.thrust_n])
        x = x + np.einsum("nij,nj->ni", Gi, thrust_acc) - r_true
    T_d = (v.T_d_attitude_s, v.T_d_attitude_s, v.T_d_thrust_s)
    t = res.t_s
    inner = np.empty_like(x)
    for k in range(3):
        delayed = np.interp(t - T_d[k], t, res.r_d[:, k])
        inner[:, k] = (oracle.lsim_fine(oracle.q_over_lambda(Q, lams[k]), x[:, k], fs)
                       + oracle.lsim_fine(Q, delayed, fs) - q_rd[:, k])
    return np.einsum("nij,nj->ni", Gm, inner)


def test_force_estimate_matches_q_of_true_disturbance(circle_flight):
    res, fl, veh = circle_flight
    rep = replay(fl, veh, TAU, mode="force")
    qd = _on_grid(res.t_s, _q_of(res.disturbance_ned_mps2, 250.0), rep.t_s)
    sel = rep.t_s > 2.0
    peak = np.abs(qd[:, :2]).max()
    for k in range(2):
        rmse = np.sqrt(np.mean((rep.d_hat_mps2[0, sel, k] - qd[sel, k]) ** 2))
        assert rmse <= 0.02 * peak, f"axis {k}: force RMSE {rmse / peak:.2%} of the peak"


def test_dob_estimate_matches_its_exact_prediction(circle_flight):
    res, fl, veh = circle_flight
    rep = replay(fl, veh, TAU, mode="dob")
    pred = _on_grid(res.t_s, _exact_prediction(res, with_small_angle=True), rep.t_s)
    sel = rep.t_s > 2.0        # converged within 2 s, as the paper reports
    peak = np.abs(pred[:, :2]).max()
    for k in range(2):
        err = np.abs(rep.d_hat_mps2[0, sel, k] - pred[sel, k])
        assert np.sqrt(np.mean(err ** 2)) <= 0.02 * peak
        assert err.max() <= 0.03 * peak


def test_dob_linear_prediction_holds_at_small_tilt(tmp_path):
    """Without the small-angle residual, the issue's formula holds where eq. 7 does."""
    scen = circle(seed=5, duration_s=25.0)
    weak = SimConfig(**{**scen.config.__dict__,
                        "disturbance": lambda t, p, v: (2.1 * 1.5 * np.sin(2 * np.pi * 0.05 * t),
                                                        2.1 * 0.8 * np.sin(2 * np.pi * 0.08 * t),
                                                        0.0)})
    scen = type(scen)(scen.name, weak, description="weak circle")
    res, fl, veh = _flight(scen, tmp_path, "weak")
    rep = replay(fl, veh, TAU, mode="dob")
    pred = _on_grid(res.t_s, _exact_prediction(res, with_small_angle=False), rep.t_s)
    sel = rep.t_s > 2.0
    peak = np.abs(pred[:, :2]).max()
    for k in range(2):
        rmse = np.sqrt(np.mean((rep.d_hat_mps2[0, sel, k] - pred[sel, k]) ** 2))
        assert rmse <= 0.02 * peak, f"axis {k}: {rmse / peak:.2%}"


@pytest.mark.parametrize("disc", ["exact"])
def test_replay_reproduces_logged_online_dhat(circle_flight, disc):
    """The offline exact replay agrees with the d̂ the simulator's online DOB logged (a
    consistency check between two discretisations; the online replay's own oracle is
    scipy's cont2discrete, in test_oracles.py)."""
    res, fl, veh = circle_flight
    rep = replay(fl, veh, TAU, mode="dob", discretisation=disc)
    logged = fl.channel("dob_d_hat")
    on = logged.interp(rep.t_s)
    sel = rep.t_s > 1.0
    peak = np.abs(on[:, :2]).max()
    for k in range(2):
        rms = np.sqrt(np.mean((rep.d_hat_mps2[0, sel, k] - on[sel, k]) ** 2))
        assert rms <= 0.01 * peak, f"{disc} axis {k}: {rms / peak:.3%}"


def test_no_disturbance_stays_within_imu_noise(tmp_path):
    scen = tether(seed=6, duration_s=20.0)
    quiet = SimConfig(**{**scen.config.__dict__, "disturbance": None})
    scen = type(scen)(scen.name, quiet, tension_n=scen.tension_n, anchor_ned_m=scen.anchor_ned_m,
                      loadcell=scen.loadcell)
    res, fl, veh = _flight(scen, tmp_path, "quiet")
    noise = res.config.noise
    bias = np.abs(noise.accel_bias_mps2)
    for mode in ("force", "dob"):
        rep = replay(fl, veh, TAU, mode=mode)
        d = rep.d_hat_mps2[0, rep.t_s > 2.0]
        for k in range(3):
            assert np.abs(d[:, k]).max() <= bias[k] + 3 * noise.accel_mps2, (mode, k)


def test_exact_filter_matches_continuous_response():
    """The replay's filters equal Q Λ_n⁻¹ (jω) to 1 % up to half the Nyquist frequency."""
    fs = 250.0
    v = Vehicle(mass_kg=2.1, roll=PID(0.6, 0.2, 0.15), pitch=PID(0.6, 0.2, 0.15),
                thrust_pid=PID(1.0, 20.0, 0.0), T_th_s=0.05, zeta=0.7)
    Qp = oracle.q_filter(TAU)
    lams = (oracle.lambda_attitude(0.6, 0.2, 0.15, v.inertia_kg_m2[0]),
            oracle.lambda_thrust(1.0, 20.0, 0.0, 0.05, 0.7))
    t = np.arange(int(80 * fs)) / fs
    for lam_k in lams:
        num, den = oracle.q_over_lambda(Qp, lam_k)
        H = control.tf(num, den)
        for f in np.geomspace(0.05, fs / 4, 12):
            x = np.sin(2 * np.pi * f * t)
            y = filter_exact(x, fs, H)
            mid = slice(t.size // 4, 3 * t.size // 4)
            A = np.column_stack([np.sin(2 * np.pi * f * t[mid]), np.cos(2 * np.pi * f * t[mid])])
            c, s_ = np.linalg.lstsq(A, y[mid], rcond=None)[0]
            got = c + 1j * s_
            want = np.polyval(num, 2j * np.pi * f) / np.polyval(den, 2j * np.pi * f)
            assert abs(got - want) <= 0.01 * abs(want), f"f={f:.2f} Hz"


def test_online_tustin_response_and_its_limit():
    """The causal Tustin filter matches to 1 % at low frequency and departs near Nyquist
    (the reason the replay's default is the exact frequency-domain filter)."""
    fs = 250.0
    num, den = oracle.q_over_lambda(oracle.q_filter(TAU), oracle.lambda_attitude(0.6, 0.2, 0.15, 0.03))
    zf = discretise(control.tf(num, den), fs, "bilinear")
    b, a = signal.ss2tf(zf.A, zf.B[:, None], zf.C[None, :], np.array([[zf.D]]))
    f = np.array([0.1, 1.0, 5.0, fs / 4])
    _, hd = signal.freqz(b[0], a, worN=f, fs=fs)
    hc = np.polyval(num, 2j * np.pi * f) / np.polyval(den, 2j * np.pi * f)
    rel = np.abs(hd - hc) / np.abs(hc)
    assert rel[:3].max() < 0.01
    assert rel[3] > 0.1


def test_several_tau_in_one_pass_equal_separate_passes(circle_flight):
    _, fl, veh = circle_flight
    both = replay(fl, veh, [0.25, 0.1], mode="dob")
    one = replay(fl, veh, 0.1, mode="dob")
    np.testing.assert_allclose(both.d_hat_mps2[1], one.d_hat_mps2[0], atol=1e-9)
    assert both.d_hat_mps2.shape == (2, fl.channel("accel").t_s.size, 3)


def test_compensated_command_is_optional_and_leaves_d_hat_alone(circle_flight):
    _, fl, veh = circle_flight
    full = replay(fl, veh, TAU, mode="force")
    bare = replay(fl, veh, TAU, mode="force", compensated_command=False)
    # ẍ_d - d̂ of the setpoint (the flight's circle: up to several m/s²) ...
    assert np.abs(full.accel_cmd_mps2).max() > 1.0
    np.testing.assert_array_equal(full.accel_cmd_dob_mps2[0],
                                  full.accel_cmd_mps2 - full.d_hat_mps2[0])
    # ... not made when not asked for; d̂ and the setpoint the same bit for bit
    assert bare.accel_cmd_dob_mps2 is None
    np.testing.assert_array_equal(bare.d_hat_mps2, full.d_hat_mps2)
    np.testing.assert_array_equal(bare.accel_cmd_mps2, full.accel_cmd_mps2)
    assert "cmd_dob_n" in full.table() and "cmd_dob_n" not in bare.table()
    assert "cmd_n" in bare.table()


def test_improper_q_lambda_is_refused(circle_flight):
    _, fl, veh = circle_flight
    first_order_q = veh.replace(q_a=(1.0,), thrust_pid=None)    # l=1 against r=2
    with pytest.raises(InputError, match="relative degree"):
        replay(fl, first_order_q, TAU)


def test_cli_replay_csv(circle_flight, tmp_path):
    from hexaid.cli import main

    _, fl, veh = circle_flight
    vfile = veh.save(tmp_path / "veh.toml")
    out = tmp_path / "d.csv"
    assert main(["replay", str(fl.path), "--vehicle", str(vfile), "--tau", "0.25",
                 "--mode", "force", "--out", str(out), "--plot", str(tmp_path / "p")]) == 0
    with open(out) as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:4] == ["t", "d_n", "d_e", "d_d"]
    rep = replay(fl, veh, 0.25, mode="force")
    np.testing.assert_allclose([float(x) for x in rows[200][1:4]], rep.d_hat_mps2[0, 199],
                               rtol=1e-4, atol=1e-5)
    assert (tmp_path / "p" / "d_hat.png").stat().st_size > 10_000


def _inputs_equal(a, b) -> None:
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y), f.name
        else:
            assert x == y, f.name


def test_inputs_resampled_once_equal_each_vehicles_own_resampling(circle_flight):
    """The report resamples the log once (resample_inputs) for the clock alignment and the
    replays: scaled for a vehicle, the inputs equal prepare_inputs' bit for bit, over the
    whole log and over a stretch, for any thrust scale."""
    from hexaid.dob.replay import prepare_inputs, resample_inputs

    _, fl, veh = circle_flight
    for kw in ({}, {"t0_s": 5.0, "t1_s": 20.0}):
        base = resample_inputs(fl, **kw)
        assert np.isnan(base.thrust_scale_n)
        for v in (veh, veh.replace(thrust_scale_n=1.7 * veh.thrust_scale_n)):
            own = prepare_inputs(fl, v, **kw)
            _inputs_equal(prepare_inputs(fl, v, resampled=base, **kw), own)
            assert own.r_d[:, 2].max() > 0 and own.thrust_scale_n == v.thrust_scale_n
        with pytest.raises(ValueError):
            prepare_inputs(fl, veh, resampled=own)     # scaled already: never scaled twice


def test_inputs_without_the_arrays_the_replays_never_read_give_the_same_replays(circle_flight):
    """The report resamples without the specific force (resample_inputs(specific_force=
    False)) and sends its worker the inputs without the attitude (build._for_dob_replay):
    every other array is the full resampling's bit for bit, and the dob replay from the
    slimmed inputs (the force replay from those without the specific force) gives the same
    d̂, commands and consistency check bit for bit."""
    from hexaid.dob.replay import prepare_inputs, resample_inputs
    from hexaid.report.build import _for_dob_replay

    _, fl, veh = circle_flight
    full = resample_inputs(fl)
    lean = resample_inputs(fl, specific_force=False)
    assert lean.specific_force is None and full.specific_force.shape == full.quat.shape[:1] + (3,)
    _inputs_equal(prepare_inputs(fl, veh, resampled=dataclasses.replace(
        lean, specific_force=full.specific_force)), prepare_inputs(fl, veh, resampled=full))
    sent = _for_dob_replay(lean)
    assert sent.quat is None and lean.quat is not None      # the caller's inputs are kept
    for mode, base in (("dob", sent), ("force", lean)):
        a = replay(fl, veh, mode=mode, inputs=prepare_inputs(fl, veh, resampled=full))
        b = replay(fl, veh, mode=mode, inputs=prepare_inputs(fl, veh, resampled=base))
        for name in ("d_hat_mps2", "accel_cmd_mps2", "accel_cmd_dob_mps2", "t_s"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), (mode, name)
        assert a.consistency == b.consistency and a.warnings == b.warnings
        assert np.abs(a.d_hat_mps2).max() > 0.1


def _airborne_with_every_signal(flight, vehicle):
    """airborne_intervals' in-air test on the full identification signals (with the
    attitude), as it was made before it left the angles out."""
    from hexaid.dob.setup import MIN_AIRBORNE_S, REPLAY_MIN_HEIGHT_M
    from hexaid.ident.segments import SegmentOptions, _runs_of, in_air_mask
    from hexaid.ident.signals import hover_level, prepare_signals

    sig = prepare_signals(flight, vehicle.mass_kg)
    scale = vehicle.thrust_scale_n if sig.mass_known else vehicle.thrust_scale_mps2
    hover, _ = hover_level(sig, scale)
    mask, _ = in_air_mask(sig, hover, SegmentOptions(min_height_m=REPLAY_MIN_HEIGHT_M),
                          impacts=False)
    t, fs = sig.t_s, sig.fs_hz
    return ([(float(t[a]), float(t[b - 1] + 1.0 / fs)) for a, b in _runs_of(mask)
             if (b - a) / fs >= MIN_AIRBORNE_S], float(t[-1] - t[0] + 1.0 / fs))


@pytest.mark.parametrize("rel", [None, "toopazo/log_84_2019-5-30-14-41-30.ulg",
                                 "pyulog/sample_px4_events.ulg"])
def test_airborne_intervals_without_the_angles_are_the_same(circle_flight, rel):
    """The replay's in-air test skips the Euler angles of the identification signals; its
    stretches are those of the full signals, on a simulated flight and on real logs with
    take-off and landing."""
    from conftest import real_file

    from hexaid.dob import airborne_intervals
    from hexaid.ident.signals import prepare_signals

    if rel is None:
        _, fl, veh = circle_flight
    else:
        fl, veh = read_flight(real_file(rel)), Vehicle()
    got = airborne_intervals(fl, veh)
    assert got == _airborne_with_every_signal(fl, veh) and got[0]
    lite, full = prepare_signals(fl, veh.mass_kg, attitude=False), prepare_signals(fl, veh.mass_kg)
    assert lite.phi is None and full.phi is not None
    for name in ("t_s", "thrust_sp", "u4_n", "accel_norm_mps2", "position_z_m", "hover_thrust"):
        a, b = getattr(lite, name), getattr(full, name)
        assert (a is None and b is None) or np.array_equal(a, b), name


def test_threads_give_the_serial_replay_bit_for_bit(circle_flight, monkeypatch):
    """The resampling, the column-by-column filters and the consistency check run in
    threads beside each other: d̂ and every input equal the one-job run's, and the
    column-by-column filter equals the filter of the whole (N, 3) spectrum."""
    from hexaid.dob.freqfilter import FrequencyGrid, tf_response
    from hexaid.dob.replay import _by_columns

    _, fl, veh = circle_flight
    two = replay(fl, veh, tau_s=[TAU, 0.1])
    monkeypatch.setenv("HEXAID_JOBS", "1")
    one = replay(fl, veh, tau_s=[TAU, 0.1])
    assert np.array_equal(two.d_hat_mps2, one.d_hat_mps2)
    _inputs_equal(two.inputs, one.inputs)
    assert two.consistency == one.consistency
    x = two.inputs.accel_minus_g
    grid = FrequencyGrid(x.shape[0], two.inputs.fs_hz, 3.0)
    H = [tf_response(([1.0], [0.05 * (k + 1), 1.0]), grid.omega) for k in range(3)]
    whole = grid.inverse(grid.forward(x) * np.stack(H, axis=1))
    monkeypatch.delenv("HEXAID_JOBS")
    assert np.array_equal(_by_columns(grid, x, H), whole)


def test_filtering_in_the_spectrum_itself_gives_the_same_values():
    """``FrequencyGrid.apply(..., overwrite=True)`` (the replays' spectra not needed again):
    bit for bit the values of the product in a new array, which is left in the spectrum;
    a first-order low-pass of a 2 Hz sine keeps 1/sqrt(1 + (2π 2 τ)²) of it."""
    from hexaid.dob.freqfilter import FrequencyGrid, tf_response

    fs, tau = 250.0, 0.05
    t = np.arange(5000) / fs
    x = np.sin(2 * np.pi * 2.0 * t)
    grid = FrequencyGrid(t.size, fs, 3.0)
    H = tf_response(([1.0], [tau, 1.0]), grid.omega)
    spectrum = grid.forward(x)
    kept = grid.apply(spectrum, H)
    assert np.array_equal(spectrum, grid.forward(x))          # untouched without overwrite
    inplace = grid.apply(spectrum, H, overwrite=True)
    assert np.array_equal(inplace, kept)
    assert np.array_equal(spectrum, grid.forward(x) * H)
    gain = 1.0 / np.sqrt(1.0 + (2 * np.pi * 2.0 * tau) ** 2)
    mid = slice(1000, 4000)
    assert abs(np.std(inplace[mid]) / np.std(x[mid]) - gain) < 2e-3


def test_frequency_response_by_blocks_is_the_whole_one():
    """tf_response evaluates long frequency grids in cache-sized blocks: the same values as
    numpy's polyval over the whole grid."""
    from hexaid.core.models import coefficients
    from hexaid.dob.freqfilter import _BLOCK, tf_response

    w = np.linspace(0.0, 2 * np.pi * 125.0, 3 * _BLOCK + 17)
    sys = ([0.3, 2.0, 5.0], [0.01, 0.2, 1.5, 5.0])
    num, den = coefficients(sys)
    assert np.array_equal(tf_response(sys, w), np.polyval(num, 1j * w) / np.polyval(den, 1j * w))


def test_replays_of_one_inputs_share_their_filters_with_the_same_results(circle_flight,
                                                                         monkeypatch):
    """The dob and force replays of the same inputs (the report's) share the grid, the
    filters' responses, the thrust command's spectrum and the setpoints' consistency: each
    is made once, and both d̂ equal those of replays on inputs of their own, bit for bit
    (each replay keeps its own consistency dict)."""
    import importlib

    from hexaid.dob.replay import prepare_inputs

    rp = importlib.import_module("hexaid.dob.replay")
    _, fl, veh = circle_flight
    calls = {"forward": 0, "consistency": 0}
    forward = rp.FrequencyGrid.forward

    def counted(self, x, **kw):
        calls["forward"] += 1
        return forward(self, x, **kw)

    monkeypatch.setattr(rp.FrequencyGrid, "forward", counted)
    consistency = rp._consistency
    monkeypatch.setattr(rp, "_consistency",
                        lambda *a: calls.__setitem__("consistency", calls["consistency"] + 1)
                        or consistency(*a))
    inp = prepare_inputs(fl, veh)
    d, f = replay(fl, veh, mode="dob", inputs=inp), replay(fl, veh, mode="force", inputs=inp)
    key = id(inp)
    assert key in rp._SHARED
    # dob: the three commands and three r̂ columns; force: the residual's three columns
    # (the thrust's spectrum shared)
    assert calls == {"forward": 9, "consistency": 1}
    assert d.consistency == f.consistency and d.consistency is not f.consistency
    alone = [replay(fl, veh, mode=m, inputs=prepare_inputs(fl, veh)) for m in ("dob", "force")]
    assert np.array_equal(d.d_hat_mps2, alone[0].d_hat_mps2)
    assert np.array_equal(f.d_hat_mps2, alone[1].d_hat_mps2)
    assert calls == {"forward": 19, "consistency": 3}
    del inp, d, f, alone
    import gc

    gc.collect()
    assert key not in rp._SHARED        # dropped with the inputs (the replays hold them)


@pytest.mark.parametrize("n, c, fs, pad", [(997, 2, 250.0, 0.3), (12345, 4, 50.0, 1.0)])
def test_records_of_several_columns_are_filtered_column_by_column_bit_for_bit(n, c, fs, pad):
    """FrequencyGrid transforms a record of several columns one column at a time (about
    half the cost of one transform along the first axis for a long record): the same
    spectrum and the same filtered record as that transform, bit for bit, and the filter
    the continuous one (a first-order lag on a sine at its corner frequency: gain 1/√2,
    phase -45°, away from the ends)."""
    from hexaid.dob.freqfilter import FrequencyGrid, tf_response

    rng = np.random.default_rng(n)
    x = rng.standard_normal((n, c))
    grid = FrequencyGrid(n, fs, pad)
    spectrum = grid.forward(x)
    assert np.array_equal(spectrum, np.fft.rfft(grid.extend(x), axis=0))
    H = tf_response(([1.0], [0.1, 1.0]), grid.omega)
    whole = np.fft.irfft(np.fft.rfft(grid.extend(x), axis=0) * H[:, None], n=grid.length,
                         axis=0)[grid.pad:grid.pad + n]
    assert np.array_equal(grid.apply(spectrum, H), whole)
    t = np.arange(n) / fs
    sine = np.column_stack([np.sin(10.0 * t + k) for k in range(c)])
    y = grid.apply(grid.forward(sine), H)
    mid = slice(n // 4, 3 * n // 4)
    want = np.column_stack([2 ** -0.5 * np.sin(10.0 * t + k - np.pi / 4) for k in range(c)])
    np.testing.assert_allclose(y[mid], want[mid], rtol=0, atol=1e-3)


def test_setpoints_checked_later_give_the_replays_own_check(circle_flight, monkeypatch):
    """replay(setpoint_check=False) leaves the setpoints' check out (the report's worker);
    with_setpoint_check adds it: the consistency and warnings of the default replay, on
    consistent setpoints and on an acceleration setpoint 1 m/s² off (the warning), made
    once for the inputs (a force replay of them before finds it).  The report's replay
    from its worker (build._replayed, _with_inputs) is the default replay bit for bit."""
    import importlib

    from hexaid.dob.replay import prepare_inputs, resample_inputs, with_setpoint_check
    from hexaid.report.build import _for_dob_replay, _replayed, _with_inputs

    rp = importlib.import_module("hexaid.dob.replay")
    _, fl, veh = circle_flight
    base = prepare_inputs(fl, veh)
    off = dataclasses.replace(base, accel_sp=base.accel_sp + np.array([1.0, 0.0, 0.0]))
    wanted = {}
    for inp, warned in ((base, False), (off, True)):
        want = wanted[warned] = replay(fl, veh, inputs=inp)
        lean = replay(fl, veh, inputs=dataclasses.replace(inp), setpoint_check=False)
        assert lean.consistency == {} and lean.warnings == []
        got = with_setpoint_check(lean)
        assert got.consistency == want.consistency and got.consistency["rms_mps2"] > 0
        assert [str(w) for w in got.warnings] == [str(w) for w in want.warnings]
        assert [getattr(w, "code", None) for w in got.warnings] == (
            ["setpoints-inconsistent"] if warned else [])
        assert np.array_equal(got.d_hat_mps2, want.d_hat_mps2)
    calls = []
    consistency = rp._consistency
    monkeypatch.setattr(rp, "_consistency", lambda *a: calls.append(1) or consistency(*a))
    inp = prepare_inputs(fl, veh)
    replay(fl, veh, mode="force", inputs=inp)
    checked = with_setpoint_check(replay(fl, veh, inputs=inp, setpoint_check=False))
    assert len(calls) == 1 and checked.consistency == wanted[False].consistency
    with pytest.raises(ValueError):
        with_setpoint_check(dataclasses.replace(checked, inputs=None))
    resampled = resample_inputs(fl, specific_force=False)
    mine = prepare_inputs(fl, veh, resampled=resampled)
    _, whole = _with_inputs(mine, (_replayed(fl, (veh,), _for_dob_replay(resampled)),))
    alone = replay(fl, veh, mode="dob", inputs=prepare_inputs(fl, veh, resampled=resampled))
    for name in ("d_hat_mps2", "accel_cmd_mps2", "accel_cmd_dob_mps2", "t_s"):
        assert np.array_equal(getattr(whole, name), getattr(alone, name)), name
    assert whole.consistency == alone.consistency and whole.warnings == alone.warnings
    assert whole.notes == alone.notes and whole.inputs is mine


def test_force_residual_by_rows_and_columns_is_the_whole_arrays(circle_flight, monkeypatch):
    """The force replay makes its residual a - g Z_e - R(q) [0, 0, -û4]^T / m in row blocks
    and filters it by Q column by column: d̂ equals that of the whole arrays and the (N, 3)
    spectrum (the path it replaced), bit for bit, with blocks much shorter than the record."""
    import importlib

    from hexaid.core.models import qfilter_coeffs
    from hexaid.core.rotations import quat_to_body_z
    from hexaid.dob.freqfilter import FrequencyGrid, settling_time_s, tf_response
    from hexaid.dob.replay import _vehicle_models, prepare_inputs
    from hexaid.parallel import by_rows

    rp = importlib.import_module("hexaid.dob.replay")
    _, fl, veh = circle_flight
    inp = prepare_inputs(fl, veh)
    monkeypatch.setattr(rp, "by_rows", lambda fn, *rows, **kw: by_rows(fn, *rows, block=997))
    got = replay(fl, veh, mode="force", inputs=inp).d_hat_mps2[0]
    lam = _vehicle_models(veh)
    Q = qfilter_coeffs(veh.tau_s, veh.q_a)
    grid = FrequencyGrid(inp.t_s.size, inp.fs_hz,
                         settling_time_s([*lam, *((d, n) for n, d in lam), Q]))
    w = grid.omega
    u4_hat = grid.apply(grid.forward(inp.r_d[:, 2]),
                        np.exp(-1j * w * veh.delays_s["thrust"]) * tf_response(lam[2], w))
    m = veh.mass_kg
    thrust_acc = np.negative(z := quat_to_body_z(inp.quat), out=z)
    thrust_acc *= (u4_hat / m)[:, None]
    resid = np.subtract(inp.accel_minus_g, thrust_acc, out=thrust_acc)
    want = grid.apply(grid.forward(resid), tf_response(Q, w), overwrite=True)
    assert inp.t_s.size > 5 * 997
    assert np.array_equal(got.view(np.uint64), want.view(np.uint64))


def test_spectra_written_into_reused_arrays_are_new_ones_bit_for_bit():
    """FrequencyGrid.forward(x, out=) writes the spectrum of a 1-D record into ``out`` (the
    replays reuse a few such arrays across columns): the values of a new spectrum; a 2-D
    record with ``out`` is refused.  _by_columns with ``spare`` arrays gives the values it
    gives without, and takes its arrays from ``spare``, leaving them there for later calls."""
    from hexaid.dob.freqfilter import FrequencyGrid, tf_response
    from hexaid.dob.replay import _by_columns

    rng = np.random.default_rng(8)
    x = rng.standard_normal((4099, 3))
    grid = FrequencyGrid(x.shape[0], 250.0, 0.7)
    buf = np.full(grid.length // 2 + 1, np.nan, dtype=complex)
    for k in range(3):
        assert grid.forward(x[:, k], out=buf) is buf
        assert np.array_equal(buf, grid.forward(x[:, k]))
    with pytest.raises(ValueError):
        grid.forward(x, out=buf)
    H = [tf_response(([1.0], [0.02 * (k + 1), 1.0]), grid.omega) for k in range(3)]
    spare = [buf]
    a = _by_columns(grid, x, H, spare=spare)
    assert 1 <= len(spare) <= 2 and any(s is buf for s in spare)
    kept = list(spare)
    b = _by_columns(grid, 2.0 * x, H, spare=spare)
    assert len(spare) == len(kept) and all(any(s is k for k in kept) for s in spare)
    assert np.array_equal(a, _by_columns(grid, x, H))
    assert np.array_equal(b, _by_columns(grid, 2.0 * x, H))
    assert np.array_equal(a, grid.inverse(grid.forward(x) * np.stack(H, axis=1)))


def test_q_over_lambda_of_equal_axes_is_divided_once():
    """Q Λ_n⁻¹(jω) of each axis: Q's response divided by each Λ_n's, the array of an earlier
    axis with the same coefficients given again (roll and pitch alike), the values of the
    division either way."""
    from hexaid.dob.freqfilter import FrequencyGrid, tf_response
    from hexaid.dob.replay import _q_over_lambda

    grid = FrequencyGrid(5000, 250.0, 2.0)
    Hq = tf_response(([1.0], [0.01, 0.2, 1.0]), grid.omega)
    att = (np.array([0.15, 0.6, 0.2]), np.array([0.03, 0.15, 0.6, 0.2]))
    other = (np.array([0.1, 0.5, 0.2]), np.array([0.03, 0.1, 0.5, 0.2]))
    thrust = (np.array([1.0, 20.0]), np.array([0.0025, 0.07, 2.0, 20.0]))
    for lam, shared in (((att, att, thrust), True), ((att, other, thrust), False)):
        memo: dict = {}
        H = _q_over_lambda(memo, grid, Hq, lam)
        assert (H[0] is H[1]) is shared and H[2] is not H[0]
        for h, lam_k in zip(H, lam):
            assert np.array_equal(h, Hq / tf_response(lam_k, grid.omega))


def test_one_job_replays_are_the_threaded_ones_bit_for_bit(circle_flight):
    """replay(jobs=1) (the report's force replay while its worker is busy) makes everything
    in the calling thread: d̂, commands, consistency and warnings of the threaded replay,
    in both modes and with two τ."""
    _, fl, veh = circle_flight
    for mode in ("dob", "force"):
        two = replay(fl, veh, mode=mode, tau_s=[TAU, 0.1], jobs=2)
        one = replay(fl, veh, mode=mode, tau_s=[TAU, 0.1], jobs=1)
        for name in ("d_hat_mps2", "accel_cmd_dob_mps2"):
            assert np.array_equal(getattr(one, name), getattr(two, name)), (mode, name)
        assert one.consistency == two.consistency and one.warnings == two.warnings
