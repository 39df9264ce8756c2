"""Closed-form checks of the identification building blocks (no simulator)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from hexaid.core.frames import G_MPS2
from hexaid.errors import InputError, MissingSignalError
from hexaid.ident import identify
from hexaid.ident.fit import _weighted_lag_sum, coarse_ranges, fit_percent, hac_covariance
from hexaid.ident.lag import command_spectra, correlation_blocks, peak_lag_s, xcorr_lag_ranges_s
from hexaid.ident.lti import (
    DelayBasis,
    PackedRuns,
    packed_residuals,
    simulate_packed,
    simulate_runs,
    steady_state,
    zoh_delay_filter,
    zoh_response,
)
from hexaid.ident.ranges import split_holdout
from hexaid.io.flight import Channel, Flight
from hexaid.io.vehicle import Vehicle

ROLL = ([0.15, 0.6, 0.2], [0.03, 0.15, 0.6, 0.2])          # eq. 14, sample gains


def _reference(num, den, u, fs, delay_s, over=200):
    """Oversampled exact ZOH simulation with an integer delay on the fine grid."""
    uf = np.repeat(u, over)
    d = int(round(delay_s * fs * over))
    if d:
        uf = np.concatenate([np.full(d, u[0]), uf[:-d]])
    A, B, C, _ = signal.tf2ss(num, den)
    Ad, Bd, Cd, _, _ = signal.cont2discrete((A, B, C, np.zeros((1, 1))), 1 / (fs * over), "zoh")
    x = np.linalg.solve(np.eye(A.shape[0]) - Ad, Bd[:, 0] * u[0])
    y = np.empty(uf.size)
    for k, v in enumerate(uf):
        y[k] = Cd[0] @ x
        x = Ad @ x + Bd[:, 0] * v
    return y[::over]


@pytest.mark.parametrize("delay_s", [0.0, 0.02, 0.0337, 0.1])
def test_fractional_delay_zoh_is_exact(delay_s):
    u = np.random.default_rng(0).normal(size=150)
    y = zoh_response(*ROLL, u, 50.0, delay_s)
    ref = _reference(*ROLL, u, 50.0, delay_s)
    assert np.max(np.abs(y - ref)) < 1e-9 * np.max(np.abs(ref))


@pytest.mark.parametrize("delay_s", [0.0, 0.02, 0.0337, 0.1])
def test_the_fast_zoh_filter_is_exact_and_the_exact_one_to_rounding(delay_s):
    """zoh_delay_filter(fast=True) (one matrix exponential, the numerator by the adjugate):
    the oversampled exact ZOH simulation as the exact filter is, and that filter's
    coefficients to rounding, eq. 14 through a rotor lag (fifth order) too: the polynomial
    form rounds to about 1e-8 of the DC gain at 250 Hz either way."""
    u = np.random.default_rng(0).normal(size=150)
    b, a = zoh_delay_filter(*ROLL, 50.0, delay_s, fast=True)
    y, _ = signal.lfilter(b, a, u, zi=steady_state(b, a) * u[0])
    ref = _reference(*ROLL, u, 50.0, delay_s)
    assert np.max(np.abs(y - ref)) < 1e-9 * np.max(np.abs(ref))
    lagged = (np.polymul(ROLL[0], [1.0]), np.polymul(ROLL[1], [0.02 ** 2, 2 * 0.8 * 0.02, 1.0]))
    for num, den in (ROLL, lagged):
        for fs in (50.0, 250.0):
            be, ae = zoh_delay_filter(num, den, fs, delay_s)
            bf, af = zoh_delay_filter(num, den, fs, delay_s, fast=True)
            assert np.array_equal(ae, af)
            np.testing.assert_allclose(bf, be, rtol=0, atol=1e-10 * np.max(np.abs(be)))
            dc = np.polyval(num, 0.0) / np.polyval(den, 0.0)
            assert np.sum(bf) / np.sum(af) == pytest.approx(dc, rel=1e-7)


def test_steady_state_is_lfilter_zi_bit_for_bit():
    """lti.steady_state equals scipy's lfilter_zi bit for bit (a[0] = 1, b longer or
    shorter than a, a delay's leading zeros), and falls back to it otherwise."""
    rng = np.random.default_rng(5)
    for delay in (0.0, 0.013, 0.06, 0.3):
        for num, den in (ROLL, ([1.0], [0.0025, 0.07, 1.0]), ([2.0, 1.0], [0.01, 0.3, 1.2, 1.0])):
            b, a = zoh_delay_filter(num, den, 250.0, delay)
            for bb, aa in ((b, a), (b, np.trim_zeros(a, "b")), (b[:2], a)):
                assert np.array_equal(steady_state(bb, aa), signal.lfilter_zi(bb, aa))
    b, a = rng.normal(size=4), np.array([2.0, 0.5, 0.1])
    assert np.array_equal(steady_state(b, a), signal.lfilter_zi(b, a))


def test_correlation_blocks_with_the_commands_spectra_are_the_same():
    """command_spectra once for two responses: correlation_blocks' values bit for bit."""
    rng = np.random.default_rng(2)
    u, y1, y2 = rng.normal(size=(3, 3000))
    blocks = [(200, 900), (1000, 1013), (1500, 2700)]
    spectra = command_spectra(u, blocks, 150)
    for y in (y1, y2):
        assert np.array_equal(correlation_blocks(u, y, blocks, 150, spectra),
                              correlation_blocks(u, y, blocks, 150))


def test_dilate_is_the_convolution_with_ones():
    """segments._dilate (a cumulative sum) gives the booleans of the convolution of the
    mask with 2n + 1 ones, at the record's ends too and on records shorter than the window."""
    from hexaid.ident.segments import _dilate

    rng = np.random.default_rng(4)
    for _ in range(300):
        m, n = int(rng.integers(1, 300)), int(rng.integers(0, 40))
        bad = rng.random(m) < rng.choice([0.005, 0.05, 0.3])
        ref = bad if n <= 0 or not bad.any() else \
            np.convolve(bad.astype(float), np.ones(2 * n + 1), mode="same") > 0
        got = _dilate(bad, n)
        assert got.shape == ref.shape and np.array_equal(got, ref)


def test_zoh_delay_filter_dc_gain_and_pure_delay():
    b, a = zoh_delay_filter([2.0], [0.1, 1.0], 100.0, delay_s=0.035)
    assert np.sum(b) / np.sum(a) == pytest.approx(2.0, rel=1e-12)
    # a first-order lag, a step at t = 0.05 s delayed 3.5 samples: it acts from 0.085 s
    u = np.r_[np.zeros(5), np.ones(20)]
    y = zoh_response([2.0], [0.1, 1.0], u, 100.0, 0.035)
    assert np.all(y[:9] == 0.0)
    assert y[9] == pytest.approx(2.0 * (1 - np.exp(-0.005 / 0.1)), rel=1e-12)
    assert y[10] == pytest.approx(2.0 * (1 - np.exp(-0.015 / 0.1)), rel=1e-12)


def test_zoh_delay_filter_rejects_bad_input():
    with pytest.raises(ValueError, match="fs_hz"):
        zoh_delay_filter([1.0], [1.0, 1.0], 0.0)
    with pytest.raises(ValueError, match="delay_s"):
        zoh_delay_filter([1.0], [1.0, 1.0], 10.0, -0.1)
    with pytest.raises(ValueError, match="strictly proper"):
        zoh_delay_filter([1.0, 1.0], [1.0, 1.0], 10.0)


def test_windowed_lag_is_shift_exact_for_integer_delays():
    """T_p - T_n equals the delay exactly for an exact model (the fixed-window definition),
    where the plain whole-record correlation is off by a few ms."""
    fs = 250.0
    rng = np.random.default_rng(3)
    u = signal.lfilter([0.02], [1, -0.98], rng.normal(size=12000))      # slow, broad peak
    yn = zoh_response(*ROLL, u, fs)
    yp = zoh_response(*ROLL, u, fs, 0.1)
    ranges = [(500, 6000), (6500, 11500)]
    Tn = xcorr_lag_ranges_s(u, yn, fs, ranges)
    Tp = xcorr_lag_ranges_s(u, yp, fs, ranges)
    assert Tp - Tn == pytest.approx(0.1, abs=1e-9)
    assert 0.02 < Tn < 0.6


def test_peak_lag_parabola_and_edges():
    k = np.arange(-5, 6)
    c = -(k - 0.3) ** 2          # a parabola peaking at +0.3 samples
    assert peak_lag_s(c, 5, 10.0)[0] == pytest.approx(0.03, abs=1e-12)
    assert np.isnan(peak_lag_s(np.arange(11.0), 5, 10.0)[0])      # peak at the edge


def test_correlation_blocks_rejects_leaving_the_record():
    with pytest.raises(ValueError, match="leaves the record"):
        correlation_blocks(np.ones(100), np.ones(100), [(0, 50)], 10)


def test_fit_percent_closed_form():
    y = np.array([0.0, 1.0, 2.0, 3.0])
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.full(4, 1.5)) == pytest.approx(0.0)
    assert fit_percent(y, y + 0.5) == pytest.approx(100 * (1 - 1.0 / np.sqrt(5.0)))


def test_hac_covariance_white_and_coloured():
    """White residuals: the OLS covariance σ²(XᵀX)⁻¹; AR(1) residuals (ρ = 0.9): about
    (1 + ρ)/(1 - ρ) = 19 times larger for a constant regressor."""
    rng = np.random.default_rng(7)
    n = 20000
    X = np.ones((n, 1))
    e = rng.normal(size=n)
    cov, _ = hac_covariance(X, e, [n])
    assert cov[0, 0] == pytest.approx(1.0 / n, rel=0.1)
    ar = signal.lfilter([1.0], [1.0, -0.9], e) * np.sqrt(1 - 0.81)       # unit variance
    cov2, L = hac_covariance(X, ar, [n])
    assert L > 10
    assert 10 < cov2[0, 0] * n < 25


def test_split_holdout():
    est, hold = split_holdout([(0, 100), (200, 300)], 0.25, 10)
    assert hold == [(250, 300)] and est == [(0, 100), (200, 250)]
    assert split_holdout([(0, 30)], 0.2, 10) == ([(0, 30)], [])


# ------------------------------------------------------------------ a synthetic flight
def _thrust_flight(K=40.0, T=0.04, zeta=0.8, delay=0.03, bias_mps2=0.05, units="normalized",
                   fs=250.0, seconds=25.0, seed=0, mass=1.8, with_attitude=False,
                   ground_s=0.0) -> Flight:
    """Thrust path only: u4 = e^{-s delay} K / ((T s)² + 2 ζ T s + 1) s_sp (P2DU) + noise."""
    rng = np.random.default_rng(seed)
    n = int(seconds * fs)
    t = np.arange(n) / fs
    hover = mass * G_MPS2 / K
    steps = np.repeat(rng.normal(0, 0.06 * hover, n // 25 + 1), 25)[:n]
    sp = hover + signal.lfilter([0.3], [1, -0.7], steps)
    ng = int(ground_s * fs)
    sp[:ng] = 0.0
    gain = K
    if units == "N":                   # the setpoint in newtons, unit gain
        sp, gain = sp * K, 1.0
    u4 = zoh_response([gain], [T * T, 2 * zeta * T, 1.0], sp, fs, delay)
    fz = -u4 / mass + bias_mps2 + rng.normal(0, 0.05, n)
    fz[:ng] = -G_MPS2 + rng.normal(0, 0.05, ng)     # standing on the ground
    acc = np.zeros((n, 3))
    acc[:, 2] = fz
    ch = {"thrust_sp": Channel("thrust_sp", t, sp, "synthetic", units),
          "accel": Channel("accel", t, acc, "synthetic", "m/s^2")}
    if with_attitude:
        q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        ch["attitude"] = Channel("attitude", t, q, "synthetic", "1")
    return Flight(path=Path("synthetic.ulg"), format="ulog", channels=ch, duration_s=seconds)


def test_p2du_thrust_model_on_a_synthetic_flight():
    """No thrust PID in the vehicle file: the open-loop model K e^{-sT}/((T_th s)² + 2ζT_th s + 1)."""
    fl = _thrust_flight()
    ident = identify(fl, Vehicle(mass_kg=1.8))
    th = ident.thrust
    assert th.structure == "p2du"
    assert th.K == pytest.approx(40.0, rel=0.01)
    assert th.T_th_s == pytest.approx(0.04, rel=0.03)
    assert th.zeta == pytest.approx(0.8, rel=0.03)
    # the band fit (1-20 Hz) takes K from the thrust's variations and the offset as the mean
    # residual after: the offset carries K's error times the mean setpoint (the hover), and
    # its interval says so
    hover = 1.8 * 9.80665 / 40.0
    assert th.offset_n == pytest.approx(-1.8 * 0.05 - (th.K - 40.0) * hover, abs=0.01)
    for key, true in (("K", 40.0), ("T_th", 0.04), ("zeta", 0.8), ("offset", -1.8 * 0.05)):
        lo, hi = th.ci95[key]
        assert lo < true < hi
    c = ident.channels["thrust"]
    assert c.T_d_direct_s == pytest.approx(0.03, abs=0.002)
    assert c.T_d_s == pytest.approx(0.03, abs=0.002)
    assert th.fit_percent > 80 and th.fit_percent_holdout > 80
    # no attitude in the log: roll and pitch are NaN, with a warning
    assert np.isnan(ident.channels["roll"].T_d_s)
    assert any(getattr(w, "code", None) == "no-attitude" for w in ident.warnings)
    d = ident.to_dict()
    assert set(d["thrust"]) >= {"K", "T_th", "zeta", "fit_percent", "ci95"}
    assert set(d["channels"]) == {"roll", "pitch", "thrust"}


def test_a_long_log_searches_on_the_coarse_grid_and_reports_the_grids_optimum(monkeypatch):
    """Over 60 s of chosen data the thrust fit's fits below 20 Hz run on every 4th sample
    (62.5 Hz from 250 Hz) and are polished on the grid, where the fits in the band run: the
    same optimum as all on the grid (to the optimiser's tolerance), the truth within its
    intervals."""
    from hexaid.ident import thrust_fit

    fl = _thrust_flight(seconds=75.0, seed=4)
    coarse = identify(fl, Vehicle(mass_kg=1.8)).thrust
    assert thrust_fit._coarse_factor(250.0, 20.0, coarse.n_samples) == 4
    monkeypatch.setattr(thrust_fit, "_coarse_factor", lambda *a: 1)
    grid = identify(fl, Vehicle(mass_kg=1.8)).thrust
    for key, true in (("K", 40.0), ("T_th_s", 0.04), ("zeta", 0.8), ("T_d_s", 0.03)):
        a, b = getattr(coarse, key), getattr(grid, key)
        assert a == pytest.approx(b, rel=1e-6, abs=1e-9)
        lo, hi = coarse.ci95[key.removesuffix("_s")]
        assert lo < true < hi
    assert coarse.ci95["T_d"] == pytest.approx(grid.ci95["T_d"], rel=1e-5)
    assert coarse.fit_percent == pytest.approx(grid.fit_percent, abs=1e-6)
    assert coarse.fit_percent_holdout == pytest.approx(grid.fit_percent_holdout, abs=1e-4)


def test_the_coarse_grid_holds_the_commands_integral_and_folds_no_vibration():
    """Each coarse period holds the mean of its grid samples (the same integral) of the
    band-limited command; the response is sampled at the coarse instants; a 100 Hz
    vibration, which would fold to 37.5 Hz - and a 112.5 Hz one to 12.5 Hz - is gone; the
    ranges keep the samples they hold."""
    from hexaid.ident.decimate import coarse_grid

    fs, q = 250.0, 4
    t = np.arange(5000) / fs
    slow = np.sin(2 * np.pi * 2.0 * t) + 0.5 * np.cos(2 * np.pi * 7.0 * t)
    vib = np.sin(2 * np.pi * 100.0 * t) + np.sin(2 * np.pi * 112.5 * t)
    c = coarse_grid(slow, slow + vib, fs, q)
    assert c.fs_hz == 62.5 and c.u.size == c.y.size == 1250
    inner = slice(100, -100)                    # away from the record's ends
    np.testing.assert_allclose(c.u[inner], slow.reshape(-1, q).mean(axis=1)[inner], atol=2e-3)
    np.testing.assert_allclose(c.y[inner], slow[::q][inner], atol=2e-3)
    assert c.ranges([(0, 4), (5, 9), (1, 2)]) == [(0, 1), (2, 3)]
    assert c.runs([(1, 10, [(5, 9)])]) == [(1, 3, [(2, 3)])]


def test_setpoint_in_newtons_has_unit_gain():
    fl = _thrust_flight(units="N", seconds=20.0, seed=1)
    th = identify(fl, Vehicle(mass_kg=1.8)).thrust
    assert th.K == 1.0 and not th.K_fitted and th.ci95["K"] == (1.0, 1.0)
    assert th.T_th_s == pytest.approx(0.04, rel=0.03)


def test_a_large_imu_bias_goes_into_the_offset():
    """A 0.3 m/s² z bias is recovered as the offset -m b (within its interval) and leaves
    K, T_th and ζ where they are.  The interval (0.24 N wide) holds K's error times the
    hover setpoint: the band fit takes K from the variations only."""
    fl = _thrust_flight(bias_mps2=0.3, seed=2)
    th = identify(fl, Vehicle(mass_kg=1.8)).thrust
    lo, hi = th.ci95["offset"]
    assert th.offset_n == pytest.approx(-1.8 * 0.3, abs=0.1) and lo < -1.8 * 0.3 < hi and hi - lo < 0.3
    assert th.zeta == pytest.approx(0.8, rel=0.03)
    assert th.T_th_s == pytest.approx(0.04, rel=0.03)
    assert th.K == pytest.approx(40.0, rel=0.01)


def test_ground_time_is_excluded():
    fl = _thrust_flight(ground_s=8.0, seconds=30.0, seed=3)
    ident = identify(fl, Vehicle(mass_kg=1.8))
    assert ident.segments[0][0] >= 8.0 + 2.0 - 1e-6      # trimmed after the take-off
    assert ident.thrust.K == pytest.approx(40.0, rel=0.01)


def test_refusals_name_the_file_and_problem():
    fl = _thrust_flight(seconds=10.0)
    per_kg = identify(fl, None).thrust              # no mass: per unit mass, K_mps2 = K / m
    assert per_kg.K_n is None and per_kg.K_mps2 == pytest.approx(40.0 / 1.8, rel=0.01)
    assert per_kg.to_dict()["K"] is None
    no_thrust = dataclasses.replace(fl, channels={"accel": fl.channels["accel"]})
    with pytest.raises(MissingSignalError, match="synthetic.ulg.*thrust_sp"):
        identify(no_thrust, Vehicle(mass_kg=1.8))
    ground = _thrust_flight(ground_s=10.0, seconds=10.0)
    with pytest.raises(InputError, match="no in-air interval"):
        identify(ground, Vehicle(mass_kg=1.8))
    with pytest.raises(InputError, match="outside the log"):
        identify(fl, Vehicle(mass_kg=1.8), intervals=[(5.0, 50.0)])
    with pytest.raises(InputError, match="empty"):
        identify(fl, Vehicle(mass_kg=1.8), intervals=[(5.0, 4.0)])


def test_user_intervals_are_used():
    fl = _thrust_flight(seconds=25.0, seed=4)
    ident = identify(fl, Vehicle(mass_kg=1.8), intervals=[(8.0, 23.0)])
    assert ident.selection.user
    (t0, t1), = ident.segments
    assert t0 == pytest.approx(8.0) and t1 == pytest.approx(23.0)
    assert ident.thrust.K == pytest.approx(40.0, rel=0.01)


# --------------------------------------------------------------------------- fast paths
def _hac_direct(g, lengths, L):
    """Newey-West lag sum by its definition (the loop the FFT replaces)."""
    p = g.shape[1]
    S = np.zeros((p, p))
    start = 0
    for n in lengths:
        gs = g[start:start + n]
        for k in range(1, min(L, n - 1) + 1):
            G = gs[k:].T @ gs[:-k]
            S += (1.0 - k / (L + 1.0)) * (G + G.T)
        start += n
    return S


@pytest.mark.parametrize("p, lengths, L", [(5, [1000, 37, 2500, 3], 60), (2, [500], 499),
                                           (3, [10, 10], 30), (1, [200, 300], 5)])
def test_hac_covariance_lag_sum_equals_its_definition(p, lengths, L):
    rng = np.random.default_rng(p + L)
    n = sum(lengths)
    J = rng.standard_normal((n, p)) * np.array([1.0, 10.0, 0.1, 3.0, 7.0])[:p]
    r = np.convolve(rng.standard_normal(n), np.ones(20) / 4.0, "same")   # coloured
    g = J * r[:, None]
    direct = _hac_direct(g, lengths, L)
    np.testing.assert_allclose(_weighted_lag_sum(g, lengths, L), direct, rtol=0,
                               atol=1e-12 * np.abs(direct).max())
    A_inv = np.linalg.pinv(J.T @ J)
    expect = A_inv @ (g.T @ g + direct) @ A_inv
    cov_white = A_inv * float(r @ r) / max(n - p, 1)
    if np.all(np.diag(expect) < np.diag(cov_white)):
        expect = cov_white                      # never narrower than the white covariance
    cov, lag = hac_covariance(J, r, lengths, lag=L)
    assert lag == L
    np.testing.assert_allclose(cov, expect, rtol=1e-9, atol=1e-14 * np.abs(expect).max())


def test_packed_runs_simulate_as_the_whole_grid():
    """simulate_packed on the packed runs equals simulate_runs on the grid at every
    segment sample (same filter, same starting states), for a subset of the ranges too."""
    rng = np.random.default_rng(5)
    fs = 250.0
    u = np.cumsum(rng.standard_normal(20000)) * 0.01
    runs = [(100, 6000, [(1350, 3000), (3100, 5000)]), (8000, 9000, [(8500, 9000)]),
            (12000, 19990, [(13250, 19000)])]
    ref = simulate_runs(*ROLL, u, fs, runs, delay_s=0.0371)
    pk = PackedRuns.from_runs(runs)
    assert pk.size == (5000 - 100) + (9000 - 8000) + (19000 - 12000)   # runs end at their last range
    y = simulate_packed(*ROLL, pk.pack(u), fs, pk, delay_s=0.0371)
    idx = np.concatenate([np.arange(a, b) for _, _, rr in runs for a, b in rr])
    assert np.array_equal(pk.index, idx)
    assert pk.lengths == (1650, 1900, 500, 5750)
    np.testing.assert_allclose(y[pk.pick], ref[idx], rtol=0, atol=1e-12)
    sub = PackedRuns.from_runs(runs, [(3100, 4000), (13250, 14000)])
    assert len(sub.bounds) == 2 and sub.size == (4000 - 100) + (14000 - 12000)
    ys = simulate_packed(*ROLL, sub.pack(u), fs, sub, delay_s=0.0371)
    np.testing.assert_allclose(ys[sub.pick], ref[sub.index], rtol=0, atol=1e-12)
    with pytest.raises(ValueError):
        PackedRuns.from_runs(runs, [(7000, 7100)])


@pytest.mark.parametrize("delay_s", [0.0, 0.02, 0.0337, 0.1])
def test_delay_basis_is_the_exact_zoh_response(delay_s):
    """One run from its steady state: the basis's sum equals the oversampled exact ZOH
    simulation (as zoh_response does)."""
    u = np.random.default_rng(0).normal(size=150)
    pk = PackedRuns.from_runs([(0, 150, [(0, 150)])])
    y = DelayBasis(*ROLL, pk.pack(u), 50.0, pk).response(delay_s)
    ref = _reference(*ROLL, u, 50.0, delay_s)
    assert np.max(np.abs(y - ref)) < 1e-9 * np.max(np.abs(ref))


def test_delay_basis_equals_simulate_packed_on_packed_runs():
    """Several runs, each from its own steady state, any delay up to its reach: the values
    of simulate_packed (to rounding), on all packed samples or the residual's; a
    fifth-order model too (eq. 14 through a rotor lag); the residual of a fit of the delay
    alone (packed_residuals answers from a basis after three delays) unchanged.  The
    polynomials at 250 Hz round to about 1e-9 (eq. 14) and 1e-7 (fifth order) of the
    response in either form (fifth order against a long-double state recursion:
    simulate_packed 1.6e-7, the basis 3e-8), hence the tolerances."""
    rng = np.random.default_rng(11)
    fs = 250.0
    u = np.cumsum(rng.standard_normal(20000)) * 0.01
    runs = [(100, 6000, [(1350, 3000), (3100, 5000)]), (8000, 9000, [(8500, 9000)]),
            (12000, 19990, [(13250, 19000)])]
    pk = PackedRuns.from_runs(runs)
    up = pk.pack(u)
    lagged = (np.polymul(ROLL[0], [1.0]), np.polymul(ROLL[1], [0.02 ** 2, 2 * 0.8 * 0.02, 1.0]))
    for num, den in (ROLL, lagged):
        basis = DelayBasis(num, den, up, fs, pk)
        for delay in (0.0, 0.004, 0.0371, 0.2, 0.5):
            ref = simulate_packed(num, den, up, fs, pk, delay_s=delay)
            tol = (2e-9 if den is ROLL[1] else 2e-7) * np.max(np.abs(ref))
            np.testing.assert_allclose(basis.response(delay), ref, rtol=0, atol=tol)
            np.testing.assert_allclose(basis.response(delay, at=pk.pick), ref[pk.pick], rtol=0, atol=tol)
    assert basis.holds(0.6) and not basis.holds(0.61) and not basis.holds(-0.001)
    y = rng.standard_normal(u.size)
    fun, yr, _ = packed_residuals(u, y, fs, runs, None, lambda x: (*ROLL, x[0], 1.0, x[1]))
    for delay in (0.03, 0.031, 0.05, 0.0371, 0.7):          # the last beyond the basis's reach
        ref = yr - (simulate_packed(*ROLL, up, fs, pk, delay_s=delay)[pk.pick] + 0.1)
        np.testing.assert_allclose(fun([delay, 0.1]), ref, rtol=0, atol=2e-9 * np.max(np.abs(ref)))


def test_packed_residuals_of_a_high_order_model_are_its_simulation_after_three_delays():
    """The PX4 cascade (default gains) through a second-order rotor lag is of order 9, where
    a DelayBasis's per-state responses differ from the simulation by about 0.5 % of the
    response: packed_residuals checks the basis's first answer and keeps simulating, so a
    fit of the delay alone (three delays or more, the model fixed) gets the simulation's
    residual (on main it got the basis's, and a fit % of the session-12 cascade flight's
    roll fell from 96 to -38 % at the same parameters)."""
    from hexaid.core.cascade import cascade_coeffs
    from hexaid.ident.autopilot import read_autopilot

    loop = read_autopilot({"MC_ROLL_P": 6.5, "MC_ROLLRATE_P": 0.15, "MC_ROLLRATE_I": 0.2,
                           "MC_ROLLRATE_D": 0.003, "MC_ROLLRATE_K": 1.0, "IMU_GYRO_CUTOFF": 40.0,
                           "IMU_DGYRO_CUTOFF": 30.0})["roll"]
    num, den = cascade_coeffs(loop, 106.0, (np.array([1.0]), np.array([1.37e-05, 3.7e-02, 1.0])))
    assert den.size - 1 == 9
    rng = np.random.default_rng(3)
    fs = 250.0
    u = np.repeat(rng.normal(0.0, 0.06, 400), 25)            # steps held 0.1 s
    runs = [(0, 4000, [(500, 4000)]), (5000, 10000, [(5500, 10000)])]
    pk = PackedRuns.from_runs(runs)
    up = pk.pack(u)
    ref = simulate_packed(num, den, up, fs, pk, delay_s=0.045)
    basis_err = np.abs(DelayBasis(num, den, up, fs, pk).response(0.045) - ref).max()
    assert basis_err > 1e-4 * np.abs(ref).max()              # the basis does not hold here
    y = rng.standard_normal(u.size)
    fun, yr, _ = packed_residuals(u, y, fs, runs, None, lambda x: (num, den, x[0], 1.0, 0.0))
    for delay in (0.04, 0.041, 0.045, 0.05):
        exact = yr - simulate_packed(num, den, up, fs, pk, delay_s=delay)[pk.pick]
        np.testing.assert_allclose(fun([delay]), exact, rtol=0, atol=1e-12)


def test_coarse_ranges_spread_whole_ranges():
    ranges = [(k * 2000, k * 2000 + 1250) for k in range(60)]       # 60 windows of 5 s
    assert coarse_ranges(ranges, 75000) is None                      # all fit: no coarse stage
    sub = coarse_ranges(ranges, 15000)
    assert set(sub) <= set(ranges)                                   # whole ranges
    assert abs(sum(b - a for a, b in sub) - 15000) <= 1250
    starts = [a for a, _ in sub]
    assert starts[0] < 10 * 2000 and starts[-1] > 50 * 2000          # spread over the log
    assert coarse_ranges([(0, 100000)], 15000) == [(0, 15000)]       # a long one cut


def test_split_runs_start_a_settle_time_before_their_segments():
    from hexaid.ident.segments import _split_runs

    rr = [(3000, 4000), (4500, 5000), (9000, 9500), (9600, 9800)]
    assert _split_runs(rr, 1000, 1250) == [(1750, 5000, [(3000, 4000), (4500, 5000)]),
                                           (7750, 9800, [(9000, 9500), (9600, 9800)])]
    assert _split_runs([(1100, 2000)], 1000, 1250) == [(1000, 2000, [(1100, 2000)])]


def test_grid_rate_snaps_rounded_logger_rates_only():
    from hexaid.io.rates import grid_rate_hz

    assert grid_rate_hz(250.00000000591172) == 250.0          # µs timestamps' median rate
    assert grid_rate_hz(49.99999999) == 50.0
    assert grid_rate_hz(248.3) == 248.3 and grid_rate_hz(333.3333) == 333.3333
    assert grid_rate_hz(0.0) == 0.0


def test_long_log_grid_holds_each_setpoint_at_its_own_instant():
    """An hour at 250 Hz with microsecond timestamps (as a ULog gives them): the grid stays
    on the sample instants, so the held setpoint at the end of the log is that instant's
    sample, not the one before (a false one-sample delay, 4 ms, in a long log's later part;
    it once read every delay of the 60-minute benchmark flight 4 ms short)."""
    from hexaid.dob.replay import _hold
    from hexaid.ident.signals import prepare_signals

    fs, n = 250.0, 250 * 3600
    t = (np.arange(n, dtype=np.int64) * 4000 - 0) * 1e-6        # µs -> s, as the importer
    assert Channel("x", t, np.zeros(n), "synthetic", "1").rate_hz != fs   # median rounding
    sp = np.arange(n, dtype=np.float64)                          # each sample unique
    acc = np.zeros((n, 3))
    acc[:, 2] = -G_MPS2
    ch = {"thrust_sp": Channel("thrust_sp", t, sp, "synthetic", "normalized"),
          "accel": Channel("accel", t, acc, "synthetic", "m/s^2")}
    fl = Flight(path=Path("long.ulg"), format="ulog", channels=ch, duration_s=3600.0)
    sig = prepare_signals(fl, 2.0)
    assert sig.fs_hz == fs
    np.testing.assert_array_equal(sig.thrust_sp[-1000:], sp[-1000:])
    grid = t[0] + np.arange(n) / fs                              # the replay's grid
    np.testing.assert_array_equal(_hold(ch["thrust_sp"], grid)[-1000:], sp[-1000:])


@pytest.mark.parametrize("log", ["pyulog/sample_px4_events.ulg", "impulse-response/log1.ulg"])
def test_the_thrust_model_does_not_depend_on_whether_the_mass_is_known(log):
    """The thrust fit runs per unit mass either way: the same flight gives the same T_th,
    zeta and T_d with no mass and with one, and K in N is the mass times K per unit mass
    (sample_px4_events gave T_th 11.1 ms without a mass and 4.2 ms with 1.5 kg)."""
    from conftest import real_file

    from hexaid.cli.common import vehicle_or_default
    from hexaid.io.read import read_flight

    flight = read_flight(real_file(log))
    ident_kg = identify(flight, vehicle_or_default(None, None))
    ident_n = identify(flight, vehicle_or_default(None, 1.5))
    per_kg, in_n = ident_kg.thrust, ident_n.thrust
    # the thrust channel's delay-fit offset is in the unit of its response, and says which
    assert (ident_kg.channels["thrust"].offset_unit, ident_n.channels["thrust"].offset_unit) == (
        "m/s^2", "N")
    for ch in ("roll", "pitch"):
        c = ident_n.channels[ch]
        assert c.offset_unit == {"attitude": "rad", "rate": "rad/s"}[c.loop]
        assert c.to_dict()["offset_unit"] == c.offset_unit
    assert per_kg.mass_kg is None and in_n.mass_kg == 1.5
    for key in ("T_th_s", "zeta", "T_d_s", "fit_percent"):
        assert getattr(in_n, key) == getattr(per_kg, key), key
    assert in_n.K_mps2 == pytest.approx(per_kg.K_mps2, rel=1e-14)
    assert in_n.K_n == pytest.approx(1.5 * per_kg.K_mps2, rel=1e-14)
    assert in_n.offset_n == pytest.approx(1.5 * per_kg.offset_n, rel=1e-12)
    assert in_n.ci95["T_th"] == per_kg.ci95["T_th"]
    lo, hi = in_n.ci95["K"]
    assert (lo, hi) == pytest.approx((1.5 * per_kg.ci95["K"][0], 1.5 * per_kg.ci95["K"][1]),
                                     rel=1e-12)


def test_channel_delays_carry_their_unit_and_keep_the_earlier_names():
    from hexaid.ident.delays import ChannelDelays

    c = ChannelDelays("roll", 0.14, 0.24, 0.1, 0.099, {}, 97.0, 0.0, 250.0, 0.002, 0.01, 5)
    assert (c.T_n_s, c.T_p_s, c.T_d_s, c.T_d_direct_s) == (0.14, 0.24, 0.1, 0.099)
    assert (c.T_n, c.T_p, c.T_d, c.T_d_direct) == (0.14, 0.24, 0.1, 0.099)   # aliases
    d = c.to_dict()                                   # DESIGN's JSON keys are unchanged
    assert (d["T_n"], d["T_p"], d["T_d"], d["T_d_direct"]) == (0.14, 0.24, 0.1, 0.099)
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.T_d_s = 0.2


@pytest.mark.parametrize("fs, highpass", [(250.0, None), (250.0, 1.0), (100.0, 1.0), (400.0, 0.5)])
def test_lowpass_packed_is_scipys_sosfiltfilt_bit_for_bit(fs, highpass):
    # the thrust fit's band filter runs scipy's kernel itself (issue 18): the values of
    # sosfiltfilt on each range, ranges too short to pad left as they are
    from hexaid.ident.thrust import LOWPASS_ORDER, lowpass_packed

    lengths = [17, 3000, 12, 200, 9000, 751, 752, 1500, 16, 15, 14, 10, 9]
    x = np.random.default_rng(3).standard_normal(sum(lengths)) * 3 + 7
    band = [highpass, 20.0] if highpass else 20.0
    sos = signal.butter(LOWPASS_ORDER, band, btype="band" if highpass else "low", fs=fs, output="sos")
    short = 3 * (2 * sos.shape[0] + 1)
    pad = int(3 * fs / highpass) if highpass else short
    want, pos = x.copy(), 0
    for n in lengths:
        if n > short:
            want[pos:pos + n] = signal.sosfiltfilt(sos, x[pos:pos + n], padlen=min(pad, n - 1))
        pos += n
    got = lowpass_packed(x, lengths, fs, 20.0, highpass_hz=highpass)
    assert got.tobytes() == want.tobytes()
    assert lowpass_packed(x, lengths, 50.0, 20.0) is x          # too slow to filter


def test_lowpass_packed_adjoint_is_the_transpose_of_the_band_filter():
    """``(H x)·u = x·(Hᵀ u)`` for random ``x`` and ``u``, ``H`` lowpass_packed and ``Hᵀ``
    lowpass_packed_adjoint: short ranges left as they are, ranges shorter than the pad, and
    a grid too slow to filter; and ``Hᵀ u`` is not ``H u`` (the odd extension at the ends
    of a range makes the filter's matrix unsymmetric)."""
    from hexaid.ident.thrust import lowpass_packed, lowpass_packed_adjoint

    rng = np.random.default_rng(5)
    for lengths, fs, hp in (([400, 9, 1300], 250.0, 1.0), ([700], 250.0, None), ([60, 300], 100.0, 1.0),
                            ([200], 50.0, 1.0)):
        n = sum(lengths)
        for _ in range(3):
            x, u = rng.standard_normal(n), rng.standard_normal(n)
            Hx = lowpass_packed(x, lengths, fs, 20.0, hp)
            Htu = lowpass_packed_adjoint(u, lengths, fs, 20.0, hp)
            assert float(Hx @ u) == pytest.approx(float(x @ Htu), rel=1e-12, abs=1e-12 * n)
        Hu = lowpass_packed(u, lengths, fs, 20.0, hp)
        if fs >= 60.0:
            assert np.linalg.norm(Htu - Hu) > 0.1 * np.linalg.norm(Hu), (lengths, fs, hp)
        else:
            assert Htu is u


def _band_linear_fit(lengths):
    """A linear fit of the band-passed residual (1-20 Hz at 250 Hz, as the thrust fit) on
    the ranges ``lengths``: the regressors ``X`` (a decaying 2 Hz sine, a 0.7 Hz square
    wave), the band filter, its transpose, and ``M = (XᵀHᵀHX)⁻¹ XᵀHᵀH`` (the estimate is
    ``M y``)."""
    from hexaid.ident.thrust import lowpass_packed, lowpass_packed_adjoint

    fs = 250.0
    t = np.arange(sum(lengths)) / fs
    X = np.stack([np.sin(2 * np.pi * 2.0 * t) * np.exp(-0.1 * t),
                  np.sign(np.sin(2 * np.pi * 0.7 * t + 0.3))], axis=1)

    def filt(v):
        return lowpass_packed(v, lengths, fs, 20.0, 1.0)

    def adj(v):
        return lowpass_packed_adjoint(v, lengths, fs, 20.0, 1.0)
    HX = np.stack([filt(X[:, i]) for i in range(2)], axis=1)
    M = np.linalg.solve(HX.T @ HX, np.stack([adj(HX[:, i]) for i in range(2)]))
    return X, filt, adj, M


def test_filtered_covariance_with_the_filters_transpose_is_the_closed_form():
    """A linear fit of the band-passed residual on three ranges (1-20 Hz at 250 Hz, as the
    thrust fit): the estimate is ``M y`` with ``M = (XᵀHᵀHX)⁻¹ XᵀHᵀH``, so its covariance is
    ``σ² M Mᵀ`` exactly.  filtered_covariance with the filter's transpose gives its σ
    within 10 % (root of the mean reported variance over 40 noise draws: 5 % above, the
    Newey-West terms' noise and their floor at the white-noise covariance); with the filter
    in place of its transpose (before session 8) the first parameter's σ was 40 % short."""
    from hexaid.ident.fit import filtered_covariance

    lengths, sd = [1000, 2500, 1200], 0.1
    X, filt, adj, M = _band_linear_fit(lengths)
    n = sum(lengths)
    exact = sd * sd * np.diag(M @ M.T)
    rng = np.random.default_rng(7)
    got, old = [], []
    for _ in range(40):
        y = X @ np.array([1.0, 0.5]) + rng.normal(0.0, sd, n)
        th = M @ y

        def raw(x, y=y):
            return y - X @ x
        args = (raw, th, filt, lengths, [1.0, 1.0], [-9.0, -9.0], [9.0, 9.0], [0, 1])
        got.append(np.diag(filtered_covariance(*args, adj)[0]))
        old.append(np.diag(filtered_covariance(*args)[0]))
    assert np.sqrt(np.mean(got, axis=0)) == pytest.approx(np.sqrt(exact), rel=0.10)
    assert np.sqrt(np.mean(old, axis=0)[0] / exact[0]) < 0.7


def test_few_blocks_factor_is_students_t_over_the_normal_quantile():
    """The bootstrap's widening for n blocks: t_{0.975, n-1} / z_{0.975} * sqrt(n / (n-1)),
    against scipy.stats' quantiles."""
    from scipy import stats

    from hexaid.ident.delays import few_blocks_factor

    z = stats.norm.ppf(0.975)
    for n in (2, 3, 6, 9, 10, 31, 32, 45, 100, 400):
        want = stats.t.ppf(0.975, n - 1) / z * np.sqrt(n / (n - 1))
        assert few_blocks_factor(n) == pytest.approx(want, rel=1e-6), n
    assert few_blocks_factor(1) == float("inf")


def test_loop_choice_prefers_the_attitude_loop_and_flags_an_impossible_rate_loop():
    """The axis reports the attitude loop when it is reliable, the rate loop (said to be a
    lower bound) only when the attitude loop is not; with both reliable, a rate-loop delay
    beyond the attitude loop's interval is impossible (the rate loop is inside it): the
    choice says so and the attitude channel is not reliable."""
    from hexaid.ident.cascade_fit import CascadeAxis
    from hexaid.ident.delays import ChannelDelays
    from hexaid.ident.identification import _choose_loop, _judged
    from hexaid.ident.segments import SegmentOptions

    def axis(loop, td, half, fit=90.0, rotor=False):
        ci = {"T_d": (td - half, td + half), "T_d_direct": (td - half, td + half),
              "T_n": (0.1, 0.2), "T_p": (0.1, 0.2)}
        c = ChannelDelays("roll", 0.15, 0.15 + td, td, td, ci, fit, 0.0, 250.0, 0.0019, 0.1, 9,
                          loop=loop)
        return CascadeAxis(c, 100.0, (90.0, 110.0), None, False, (), rotor)

    opts = SegmentOptions()
    att, rate = axis("attitude", 0.045, 0.005), axis("rate", 0.001, 0.003)
    best, choice = _choose_loop({"attitude": att, "rate": rate}, {"rate": [rate]}, opts)
    assert best is att and choice["consistent"] is True
    assert choice["upstream_delay"] == pytest.approx(0.044)
    assert choice["upstream_delay_ci95"] == pytest.approx([0.044 - np.hypot(0.005, 0.003),
                                                            0.044 + np.hypot(0.005, 0.003)])
    # the attitude loop unreliable (fit 20 %): the rate loop, whose why says what it holds
    poor = axis("attitude", 0.045, 0.005, fit=20.0)
    best, choice = _choose_loop({"attitude": poor, "rate": rate}, {"rate": [rate]}, opts)
    assert best is rate and choice["consistent"] is None
    judged = _judged(best.delays, opts, {"loop_choice": choice})
    assert judged.reliable and "lower bound" in judged.why
    # both reliable, the rate loop 30 ms longer than the attitude loop: impossible
    late = axis("rate", 0.075, 0.003)
    best, choice = _choose_loop({"attitude": att, "rate": late}, {"rate": [late]}, opts)
    assert best is att and choice["consistent"] is False and "exceeds" in choice["disagreement"]
    judged = _judged(best.delays, opts, {"loop_choice": choice})
    assert not judged.reliable and judged.why.startswith("the rate loop's T_d 75.0 ms")


def test_tn_sigma_at_the_principal_axes_ends_is_the_gradients_when_linear_and_clipped_at_a_bound():
    """The thrust channel's T_n uncertainty (identification._tn_sigma_factory with bounds):
    for a T_n linear in the parameters it is the gradient's ``√(gᵀ C g)`` (closed form); for
    ``T_n = a²`` at ``a = 0.01 ± 0.02`` with ``a ≥ 0`` it is half of T_n's change between the
    clipped ends, ``(0.03² - 0²) / 2 = 4.5e-4``, where the gradient gives ``2 a σ = 4e-4``."""
    from hexaid.ident.identification import _tn_sigma_factory

    C = np.array([[4e-4, -3e-5], [-3e-5, 9e-6]])
    g = np.array([2.0, -3.0])
    linear = _tn_sigma_factory(("a", "b"), [0.05, 0.8], C, lambda v: (v[0], v[1]),
                               bounds=((1e-3, 1.0), (0.05, 5.0)))
    assert linear(lambda a, b: g[0] * a + g[1] * b) == pytest.approx(np.sqrt(g @ C @ g), rel=1e-9)
    square = _tn_sigma_factory(("a",), [0.01], np.array([[0.02 ** 2]]), lambda v: (v[0], 0.0),
                               bounds=((0.0, 1.0),))
    assert square(lambda a, b: a * a) == pytest.approx(4.5e-4, rel=1e-9)
    plain = _tn_sigma_factory(("a",), [0.01], np.array([[0.02 ** 2]]), lambda v: (v[0], 0.0))
    assert plain(lambda a, b: a * a) == pytest.approx(4e-4, rel=1e-6)



def test_band_power_share_is_white_noises_power_through_the_band():
    """The share of white noise's power the thrust fit's band (1-20 Hz at 250 Hz) and its
    low-pass (below 20 Hz) pass: against 20 s of white noise through lowpass_packed (its
    interior, away from the ends' odd extension), within 3 %."""
    from hexaid.ident.thrust import band_power_share, lowpass_packed

    w = np.random.default_rng(3).normal(size=60000)
    for hp in (1.0, None):
        y = lowpass_packed(w, [w.size], 250.0, 20.0, hp)[5000:-5000]
        assert band_power_share(250.0, 20.0, hp) == pytest.approx(np.mean(y ** 2), rel=0.03)
    assert band_power_share(250.0, 20.0, 1.0) == pytest.approx(0.1267, abs=5e-4)
    assert band_power_share(50.0, 20.0, 1.0) == 1.0       # too slow to filter: not filtered


def test_filtered_covariance_sees_only_the_band_of_the_residual():
    """The linear band-passed fit of the test above on two ranges, its residual white noise
    in the band plus a vibration the band leaves out (noise in 90-120 Hz, ten times the
    white noise's σ).  The estimate ``M y`` hardly sees the vibration (only through the
    ranges' ends), so its covariance is ``σ² M Mᵀ`` plus the spread of ``M v`` over the
    draws.  With the band's edge (a Bartlett window of at least 250 samples) and the
    floor at the band's level (session 10), filtered_covariance gives that σ within 15 %
    for the first parameter and 1.3-1.5x for the square wave (a broadband regressor, whose
    weights near the ends see the vibration); before, with the floor at the whole
    residual's variance, 1.5-1.6x and 2.7-2.8x (four noise seeds).  Without the vibration
    both give the white-noise σ."""
    from scipy.signal import butter, sosfilt

    from hexaid.ident.fit import filtered_covariance
    from hexaid.ident.thrust import band_power_share

    fs, lengths, sd = 250.0, [4000, 3000], 0.1
    X, filt, adj, M = _band_linear_fit(lengths)
    n = sum(lengths)
    rng = np.random.default_rng(11)
    vib_sos = butter(2, [90.0, 120.0], btype="band", fs=fs, output="sos")

    def vibration(scale):
        v = sosfilt(vib_sos, rng.normal(size=n + 2000))[2000:]
        return scale * v / v.std()
    band = {"band_edge_hz": 1.0, "fs_hz": fs, "white_share": band_power_share(fs, 20.0, 1.0)}
    for scale, want_new, want_old in ((1.0, ((0.75, 1.15), (1.1, 1.7)), ((1.35, 1.9), (2.3, 3.1))),
                                      (0.0, ((0.85, 1.3), (0.85, 1.3)), ((0.85, 1.3), (0.85, 1.3)))):
        exact = sd * sd * np.diag(M @ M.T) + np.var([M @ vibration(scale) for _ in range(300)], axis=0)
        got, old = [], []
        for _ in range(30):
            y = X @ np.array([1.0, 0.5]) + rng.normal(0.0, sd, n) + vibration(scale)
            th = M @ y

            def raw(x, y=y):
                return y - X @ x
            args = (raw, th, filt, lengths, [1.0, 1.0], [-9.0, -9.0], [9.0, 9.0], [0, 1], adj)
            cov, lag, _ = filtered_covariance(*args, **band)
            assert lag >= 250
            got.append(np.diag(cov))
            old.append(np.diag(filtered_covariance(*args)[0]))
        for ratio, want in ((np.sqrt(np.mean(got, axis=0) / exact), want_new),
                            (np.sqrt(np.mean(old, axis=0) / exact), want_old)):
            for value, (lo, hi) in zip(ratio, want):
                assert lo < value < hi, (scale, ratio, want)


def test_lag_profile_threshold_is_the_covariances_interval_for_a_quadratic_cost():
    """The thrust fit's ζ profile (thrust_fit._lag_profile) on a linear least-squares
    problem, whose cost is quadratic: with ζ held at a bound ``d`` from the estimate, the
    cost rises by ``½ d² / (JᵀJ)⁻¹_ζζ`` and the threshold is ``½ 1.96² σ_ζ²/(JᵀJ)⁻¹_ζζ``, so
    ``cost_over_threshold = (d / (1.96 σ_ζ))²`` exactly: 0.81 at 0.9 of the covariance's
    half-width (used), 1.21 at 1.1 (not used); the other parameters are refitted there."""
    from types import SimpleNamespace

    from hexaid.ident.fit import Z95
    from hexaid.ident.thrust_fit import _lag_profile

    rng = np.random.default_rng(5)
    n = 400
    J = np.stack([np.ones(n), np.linspace(-1, 1, n), np.sin(np.linspace(0, 9, n))], axis=1)
    y = J @ np.array([2.0, 0.7, -0.3]) + rng.normal(0.0, 0.1, n)
    x_hat = np.linalg.lstsq(J, y, rcond=None)[0]
    r = y - J @ x_hat
    naive = np.linalg.inv(J.T @ J)
    cov = naive * float(r @ r) / (n - 3)
    sd = np.sqrt(np.diag(cov))
    # parameters (K, zeta, offset) as the banded thrust fit orders its last: ζ second
    names = ("K", "zeta", "offset")
    for share, want_used in ((0.9, True), (1.1, False)):
        z_hi = x_hat[1] + share * Z95 * sd[1]
        f = SimpleNamespace(names=names, lo=[-10.0, -10.0, -10.0], hi=[10.0, z_hi, 10.0],
                            scale=[1.0, 1.0, 1.0],
                            make_fun=lambda rr: ((lambda x: y - J @ np.asarray(x)), [n]))
        fr = SimpleNamespace(x=x_hat, std=sd, cov=cov)
        out = _lag_profile(f, fr, naive, [(0, n)])
        assert out["cost_over_threshold"] == pytest.approx(share ** 2, rel=1e-6)
        assert out["used"] is want_used
        assert out["x"][1] == z_hi
        # the others refitted with ζ held: the conditional least squares
        A = J[:, [0, 2]]
        want = np.linalg.lstsq(A, y - J[:, 1] * z_hi, rcond=None)[0]
        assert out["x"][[0, 2]] == pytest.approx(want, abs=1e-6)
    # a bound far beyond the covariance (in class), or an estimate at the bound, is not profiled
    for z_hi in (x_hat[1] + 101 * sd[1], x_hat[1] + 1e-5):
        f.hi = [10.0, z_hi, 10.0]
        assert _lag_profile(f, fr, naive, [(0, n)]) is None


def test_lag_profile_held_interval_is_the_conditional_least_squares_one():
    """The fit at ζ's bound reports its own interval, ζ held (thrust_fit._held_covariance),
    on a linear least-squares problem whose answer is closed form: with ζ fixed, K's
    variance is ``σ² / (x_Kᵀ x_K)``, which is also the Schur complement
    ``Σ_KK - Σ_Kζ² / Σ_ζζ`` of the free fit's covariance, smaller than ``Σ_KK`` by
    ``1 - ρ²`` when K and ζ trade along a ridge (here ρ = 0.92: the free fit's σ is 2.5
    times the held one's).  The data are simulated with ζ at the bound, and of the 240
    draws the profile is used on those whose ζ estimate lies below the bound within the
    threshold (about half; under Gaussian noise K's held estimate is independent of ζ's
    free one, so that choice does not bias it): the held interval ``K_b ± 1.96 σ_K|ζ``
    covers the true K in 0.91-0.99 of them (96 % of 109 measured), so the union with the
    free fit's interval covers at least that, while the free fit's interval moved to
    ``K_b`` (the rule before session 12) would be 2.5 times as wide.  The interval the fit
    at the bound adds is ``±1.96 σ_K|ζ sqrt(1 - r)`` (``r`` the threshold's share its cost
    used): for a linear fit it then never reaches beyond the free fit's interval, the exact
    one, which ``±1.96 σ_K|ζ`` alone does on some draws."""
    from functools import partial
    from types import SimpleNamespace

    from hexaid.ident.fit import Z95
    from hexaid.ident.thrust_fit import _held_covariance, _lag_profile

    n, sigma = 400, 0.1
    t = np.linspace(0.0, 1.0, n)
    rng0 = np.random.default_rng(11)
    a = np.sin(2 * np.pi * 3 * t) + 0.3 * rng0.normal(size=n)
    b = -(a + 0.33 * rng0.normal(size=n))          # K and ζ trade: correlated regressors
    X = np.stack([a - a.mean(), b - b.mean(), np.ones(n)], axis=1)   # (K, zeta, offset)
    names = ("K", "zeta", "offset")
    theta = np.array([1.5, 0.8, 0.2])               # the truth: ζ at the bound 0.8
    exact_sd = sigma / np.sqrt(X[:, 0] @ X[:, 0])
    P = np.linalg.inv(X[:, :2].T @ X[:, :2])
    ridge = 1.0 / np.sqrt(1.0 - P[0, 1] ** 2 / (P[0, 0] * P[1, 1]))
    covered, beyond, ratios = 0, 0, []
    for k in range(240):
        rng = np.random.default_rng(100 + k)
        y = X @ theta + rng.normal(0.0, sigma, n)

        def raw(x, y=y):
            return y - X @ np.asarray(x)
        x_hat = np.linalg.lstsq(X, y, rcond=None)[0]
        r = raw(x_hat)
        naive = np.linalg.inv(X[:, :2].T @ X[:, :2])
        cov = np.zeros((3, 3))
        cov[:2, :2] = naive * float(r @ r) / (n - 3)
        fr = SimpleNamespace(x=x_hat, std=np.sqrt(np.diag(cov)), cov=cov)
        # the bound at 0.8; the profile is computed when it is within its threshold
        f = SimpleNamespace(names=names, lo=[-10.0, -10.0, -10.0], hi=[10.0, 0.8, 10.0],
                            scale=[1.0, 1.0, 1.0], make_fun=lambda rr, raw=raw: (raw, [n]))
        out = _lag_profile(f, fr, naive, [(0, n)],
                           partial(_held_covariance, f, raw, np.asarray, np.asarray, [n], {}))
        if out is None or not out["used"]:
            continue                 # ζ's estimate past the bound or beyond its threshold
        sd_b = np.sqrt(out["cov"][0, 0])
        assert out["cov"][1, 1] == 0.0 and out["cov"][0, 1] == 0.0
        # the Schur complement of the free fit's covariance: the same conditional variance
        schur = cov[0, 0] - cov[0, 1] ** 2 / cov[1, 1]
        ratios.append((sd_b / exact_sd, sd_b ** 2 / schur))
        covered += abs(out["x"][0] - theta[0]) <= Z95 * sd_b
        # with the threshold's share left at the bound, sqrt(1 - r) (thrust_fit._with_lag_profile),
        # the bound's interval lies inside the free fit's, which is exact for a linear fit
        # (Cauchy-Schwarz: |ρ| sqrt(r) + sqrt(1 - ρ²) sqrt(1 - r) <= 1); without it, it need not
        r = out["cost_over_threshold"]
        reach = abs(out["x"][0] - x_hat[0]) + Z95 * np.sqrt(schur)
        assert reach - Z95 * np.sqrt(schur) * (1 - np.sqrt(1 - r)) <= Z95 * np.sqrt(cov[0, 0]) * (1 + 1e-9)
        beyond += reach > Z95 * np.sqrt(cov[0, 0])
        # the free fit's width holds the ridge: 1 / sqrt(1 - ρ²) times the conditional one
        assert np.sqrt(cov[0, 0]) / sd_b == pytest.approx(ridge, rel=0.2)
    assert len(ratios) >= 100
    # the held σ against the closed form, and against the Schur complement (each draw's own
    # Newey-West window makes single draws differ by up to 20 %)
    assert np.median(ratios, axis=0) == pytest.approx([1.0, 1.0], abs=0.04)
    assert 0.91 <= covered / len(ratios) <= 0.99
    assert beyond >= 5


def test_lag_shape_term_is_the_union_of_the_two_fits_intervals():
    """The thrust delays' lag-shape term (model_error.lag_shape_term): each interval is the
    union of the estimate's and the fit at ζ's bound's own, never the estimate's moved
    there, and the components say how far each end moved."""
    from hexaid.ident.delays import unavailable
    from hexaid.ident.model_error import lag_shape_term

    base = unavailable("thrust")

    def cd(td, tdd, ci_td, ci_tdd):
        return dataclasses.replace(base, T_d_s=td, T_d_direct_s=tdd, T_p_s=0.06,
                                   ci95={**base.ci95, "T_d": ci_td, "T_d_direct": ci_tdd})
    est = cd(0.018, 0.019, (0.001, 0.034), (0.005, 0.032))
    prof = {"used": True, "zeta": 5.0, "T_th": 0.004}
    # the bound's delay inside the estimate's interval, its own reaching past it on one side
    at = dataclasses.replace(cd(0.0296, 0.0297, (0.0255, 0.0338), (0.0252, 0.0341)),
                             T_n_sigma_s=0.0018)
    out = lag_shape_term(est, prof, at)
    assert out.ci95["T_d"] == (0.001, 0.034)
    assert out.ci95["T_d_direct"] == pytest.approx((0.005, 0.0341))
    assert out.components["T_d_direct"]["lag_shape_s"] == pytest.approx([0.0, 0.0021])
    assert out.components["T_d"]["lag_shape_s"] == [0.0, 0.0]
    assert out.components["T_d"]["statistical"] == [0.001, 0.034]
    assert out.components["lag_shape"]["T_d_at_bound"] == 0.0296
    # not used, or no fit at the bound: unchanged
    assert lag_shape_term(est, {**prof, "used": False}, at) is est
    assert lag_shape_term(est, prof, None) is est
