"""Unit tests of the report's parts on synthetic signals with known answers (issue 8)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from hexaid.errors import InputError, LogFormatError
from hexaid.io.flight import Channel, Flight
from hexaid.report import (
    TetherGeometry,
    align_clocks,
    compare,
    detect_pulls,
    evaluate,
    find_sample,
    lag_s,
    load_criteria,
    loadcell_disturbance,
    masked_ncc,
)
from hexaid.report.criteria import DEFAULT_CRITERIA_PATH


def _pulses(t: np.ndarray, starts, peaks, rise_s=1.0, hold_s=4.0) -> np.ndarray:
    out = np.zeros_like(t)
    for s0, p in zip(starts, peaks):
        up = np.clip((t - s0) / rise_s, 0, 1)
        down = np.clip((t - s0 - rise_s - hold_s) / rise_s, 0, 1)
        out += p * (0.5 - 0.5 * np.cos(np.pi * up)) * (0.5 + 0.5 * np.cos(np.pi * down))
    return out


# --------------------------------------------------------------------------- masked NCC
def test_masked_ncc_equals_brute_force():
    rng = np.random.default_rng(1)
    x = rng.standard_normal((40, 2))
    y = rng.standard_normal((55, 2))
    x[3] = np.nan
    y[[7, 30]] = np.nan
    lags, r, cover = masked_ncc(x, y, min_overlap=5)
    for idx in (0, 10, 39, 50, 80):
        k = lags[idx]
        pairs = [(i, i + k) for i in range(40) if 0 <= i + k < 55]
        a = np.array([x[i] for i, j in pairs if np.isfinite(x[i]).all() and np.isfinite(y[j]).all()])
        b = np.array([y[j] for i, j in pairs if np.isfinite(x[i]).all() and np.isfinite(y[j]).all()])
        if len(a) < 5:
            assert np.isnan(r[idx])
            continue
        a0, b0 = a - a.mean(axis=0), b - b.mean(axis=0)
        want = np.sum(a0 * b0) / np.sqrt(np.sum(a0 ** 2) * np.sum(b0 ** 2))
        assert r[idx] == pytest.approx(want, abs=1e-9)
        xv = x[np.isfinite(x).all(axis=1)]
        cov_want = np.sqrt(np.sum(a0 ** 2) / np.sum((xv - xv.mean(axis=0)) ** 2))
        assert cover[idx] == pytest.approx(min(cov_want, 1.0), abs=1e-9)


@pytest.mark.parametrize("n, m, c", [(40, 55, 2), (300, 200, 1), (50, 30, 3)])
def test_masked_ncc_of_records_missing_only_at_their_ends(n, m, c, monkeypatch):
    """Records whose valid samples are one unbroken run (resampled or whitened on a wider
    grid) take the prefix-sum path; it equals the masked sums lag for lag."""
    import hexaid.report.align_search as search

    rng = np.random.default_rng(n + m)
    x = np.cumsum(rng.standard_normal((n, c)), axis=0)
    y = np.cumsum(rng.standard_normal((m, c)), axis=0)
    x[:3], x[-5:], y[:7] = np.nan, np.nan, np.nan
    lags, r, cover = masked_ncc(x, y, min_overlap=5)
    monkeypatch.setattr(search, "_valid_span", lambda mask: None)     # the masked sums
    lags2, r2, cover2 = masked_ncc(x, y, min_overlap=5)
    assert np.array_equal(lags, lags2) and np.array_equal(np.isnan(r), np.isnan(r2))
    np.testing.assert_allclose(r, r2, rtol=0, atol=1e-11)
    np.testing.assert_allclose(cover, cover2, rtol=0, atol=1e-11)


@pytest.mark.parametrize("n, c, K", [(30_000, 1, 50), (9_999, 3, 7)])
def test_near_lag_products_by_blocks_equal_the_direct_sums(n, c, K, monkeypatch):
    """A long record's Σ x[i] y[i+k] taken block by block (short transforms) equals the
    direct sums at every lag |k| <= K."""
    import hexaid.report.align_search as search

    rng = np.random.default_rng(n)
    x, y = rng.standard_normal((c, n)), rng.standard_normal((c, n))
    want = [sum(float(x[r, max(0, -k):n - max(0, k)] @ y[r, max(0, k):n - max(0, -k)])
                for r in range(c)) for k in range(-K, K + 1)]
    monkeypatch.setattr(search, "_BLOCK", 16)     # blocks of max(16, 8 K): n >= 64 blocks
    np.testing.assert_allclose(search._near_products(x, y, K), want, rtol=0, atol=1e-9)
    monkeypatch.setattr(search, "_BLOCK", 10 ** 9)      # one transform
    np.testing.assert_allclose(search._near_products(x, y, K), want, rtol=0, atol=1e-9)


@pytest.mark.parametrize("n, c, K", [(400, 1, 60), (300, 3, 120), (30, 2, 29), (7, 1, 6)])
def test_ncc_near_lags_equals_masked_ncc_on_complete_records(n, c, K):
    """The prefix-sum / one-correlation path equals masked_ncc lag for lag (|k| <= K)."""
    from hexaid.report.align import ncc_near_lags

    rng = np.random.default_rng(n + c)
    base = np.convolve(rng.standard_normal(n + 60), np.ones(9) / 9, "same")
    x = (base[:n, None] + 0.2 * rng.standard_normal((n, c))) * np.arange(1, c + 1) + 3.0
    y = (base[5:n + 5, None] + 0.2 * rng.standard_normal((n, c))) * np.arange(1, c + 1) - 1.0
    lags, r, _ = masked_ncc(x, y, min_overlap=2)
    sel = np.abs(lags) <= K
    k2, r2 = ncc_near_lags(x, y, K)
    assert np.array_equal(lags[sel], k2)
    assert np.array_equal(np.isnan(r[sel]), np.isnan(r2))
    np.testing.assert_allclose(r2, r[sel], rtol=0, atol=1e-12)
    with pytest.raises(InputError):
        ncc_near_lags(np.where(np.arange(n)[:, None] == 3, np.nan, x), y, K)


def test_first_settled_equals_the_running_count():
    """The run search of the convergence time equals its definition (a running count)."""
    from hexaid.report.metrics import _first_settled

    def by_count(inside, need):
        run = 0
        for j, ok in enumerate(inside):
            run = run + 1 if ok else 0
            if run >= need or (ok and j == inside.size - 1):
                return j - run + 1
        return None

    rng = np.random.default_rng(2)
    for _ in range(3000):
        inside = rng.random(int(rng.integers(1, 40))) < rng.random()
        need = int(rng.integers(1, 10))
        assert _first_settled(inside, need) == by_count(inside, need)


# --------------------------------------------------------------------------- alignment
@pytest.mark.parametrize("offset_s, drift_ppm", [(7.1234, 0.0), (23.4567, 50.0), (5.0, 30.0)])
def test_align_recovers_offset_sub_sample(offset_s, drift_ppm):
    rng = np.random.default_rng(int(offset_s * 10))
    t_log = np.arange(0.0, 40.0, 1 / 250)
    starts, peaks = [4.3, 15.9, 27.2], [7.0, 9.0, 6.0]
    x = _pulses(t_log, starts, peaks) + 0.02 * rng.standard_normal(t_log.size)
    t_cell = np.arange(0.0, offset_s + 45.0, 1 / 100)
    t_on_log = (t_cell - offset_s) / (1 + drift_ppm * 1e-6)
    y = 3.0 * _pulses(t_on_log, starts, peaks) + 0.05 * rng.standard_normal(t_cell.size)
    al = align_clocks(t_log, x, t_cell, y)
    assert not al.ambiguous and al.method == "cross-correlation"
    assert al.drift_method.startswith("fixed at 0")           # 23 s of pulls: too short
    mid = 0.5 * (starts[0] + starts[-1]) + 3.0
    # with the drift held at 0 the offset is the one at mid-flight, mapped back to t = 0
    assert abs(al.clock_offset_s - offset_s) < 1e-3 + drift_ppm * 1e-6 * mid
    assert al.peak_correlation > 0.99
    assert al.peak_ratio < 0.9


def test_align_fits_drift_and_honours_given_values():
    t_log = np.arange(0.0, 200.0, 1 / 100)
    starts = [5.0, 60.0, 120.0, 170.0]
    x = _pulses(t_log, starts, [5, 8, 6, 7])
    t_cell = np.arange(0.0, 215.0, 1 / 100)
    y = _pulses((t_cell - 10.0) / (1 + 300e-6), starts, [5, 8, 6, 7])
    al = align_clocks(t_log, x, t_cell, y, pulls_cell_s=[(s + 8, s + 18) for s in starts])
    assert al.drift_method == "fitted"
    assert al.drift_ppm == pytest.approx(300.0, abs=3.0)
    assert al.clock_offset_s == pytest.approx(10.0, abs=5e-4)
    assert al.drift_stderr_ppm is not None and len(al.pull_offsets_s) == 4
    given = align_clocks(t_log, x, t_cell, y, clock_offset_s=10.0, drift_ppm=300.0)
    assert given.method == "given" and given.clock_offset_s == 10.0
    assert given.peak_correlation > 0.999
    fixed = align_clocks(t_log, x, t_cell, y, drift_ppm=300.0)
    assert fixed.drift_method == "given"
    assert fixed.clock_offset_s == pytest.approx(10.0, abs=5e-4)


@pytest.mark.parametrize("uniform", [True, False])
def test_spline_derivatives_are_scipys_cubic_spline_value_for_value(uniform):
    """align_newton.SplineDerivatives (b, b', b'' by Horner's rule) against
    scipy.interpolate.CubicSpline and its first and second derivatives, 2 columns, on
    uniform breaks (the interval by arithmetic) and uneven ones (by search)."""
    from scipy.interpolate import CubicSpline

    from hexaid.report.align_newton import SplineDerivatives

    rng = np.random.default_rng(3)
    x = np.arange(0.0, 20.0, 0.02) if uniform else np.cumsum(rng.uniform(0.01, 0.03, 800))
    cs = CubicSpline(x, np.column_stack([np.sin(3 * x), rng.standard_normal(x.size)]))
    t = np.concatenate([rng.uniform(x[0], x[-1], 5000), x[1:-1:97]])   # breaks included
    b, b1, b2 = SplineDerivatives(cs.x, cs.c)(t)
    for got, nu in ((b, 0), (b1, 1), (b2, 2)):
        want = cs(t, nu)
        assert np.allclose(got, want, rtol=1e-12, atol=1e-9 * np.max(np.abs(want))), nu


@pytest.mark.parametrize("uniform", [True, False])
def test_spline_values_are_scipys_cubic_spline_bit_for_bit(uniform):
    """align_newton.SplineDerivatives.values against scipy.interpolate.CubicSpline without
    extrapolation (what the alignment's correlations evaluated before, issue 18): the same
    float64 values bit for bit at random times of many offsets (the pattern of
    _Objective.r_many), at every break and the ends, on uniform breaks (the interval by
    arithmetic, corrected where a time lies within rounding of a break) and uneven ones;
    NaN outside the breaks and for NaN times, as scipy."""
    from scipy.interpolate import CubicSpline

    from hexaid.report.align_newton import SplineDerivatives

    rng = np.random.default_rng(5)
    x = (3.0 + np.arange(4000) * 0.01 if uniform
         else 3.0 + np.cumsum(rng.uniform(0.005, 0.015, 4000)))
    cs = CubicSpline(x, np.column_stack([np.cumsum(rng.standard_normal(x.size)),
                                         np.sin(7 * x)]), axis=0, extrapolate=False)
    ts = np.arange(0.0, 12.0, 0.016) + 10.0
    offsets = 7.3 + np.linspace(-0.05, 0.05, 41)
    t = np.concatenate([(offsets[:, None] + ts[None, :]).ravel(), x,
                        x[:-1] + np.diff(x) * 1e-16, np.nextafter(x, -np.inf),
                        rng.uniform(x[0], x[-1], 20000)])
    spline = SplineDerivatives(cs.x, cs.c)
    got, want = spline.values(t), cs(t)
    assert got.shape == want.shape == (t.size, 2)
    ok = ~np.isnan(want[:, 0])
    assert (~ok).sum() == 1              # the time just before the first break
    assert np.array_equal(got[ok], want[ok]) and np.isnan(got[~ok]).all()
    one = SplineDerivatives(cs.x, cs.c[:, :, :1])
    assert np.array_equal(one.values(t[ok]), want[ok][:, :1])
    outside = np.array([x[0] - 1e-3, np.nan, x[-1] + 1e-3, x[-1]])
    assert np.array_equal(spline.values(outside), cs(outside), equal_nan=True)


def test_correlation_derivatives_against_finite_differences():
    """align_newton.correlation_derivatives' gradient and Hessian of r(offset, drift)
    against central differences of r itself."""
    from scipy.interpolate import CubicSpline

    from hexaid.report.align_newton import SplineDerivatives, correlation_derivatives

    rng = np.random.default_rng(4)
    tc_grid = np.arange(-1.0, 31.0, 0.01)
    cell = np.convolve(rng.standard_normal(tc_grid.size), np.ones(25) / 25, "same")
    spl = SplineDerivatives(*(lambda c: (c.x, c.c))(CubicSpline(tc_grid, cell[:, None])))
    t = np.arange(0.0, 29.0, 0.004)
    x = np.interp(0.13 + t, tc_grid, cell)[:, None] + 0.1 * rng.standard_normal((t.size, 1))
    xc = x - x.mean(axis=0)
    saa = float(np.sum(xc * xc))
    T = t[:, None]

    def derivs(p):
        b, b1, b2 = spl(p[0] + (1 + p[1]) * t)
        return correlation_derivatives(xc, saa, b, [b1, T * b1],
                                       {(0, 0): b2, (0, 1): T * b2, (1, 1): T * T * b2})

    p = np.array([0.12, 2e-4])
    r, grad, hess = derivs(p)
    steps = np.array([1e-5, 1e-7])
    for j in range(2):
        e = np.zeros(2)
        e[j] = steps[j]
        (rp, gp, _), (rm, gm, _) = derivs(p + e), derivs(p - e)
        assert (rp - rm) / (2 * steps[j]) == pytest.approx(grad[j], rel=1e-5, abs=1e-6)
        assert np.allclose((gp - gm) / (2 * steps[j]), hess[:, j], rtol=1e-4,
                           atol=1e-4 * np.max(np.abs(hess)))
    assert 0 < r < 1


@pytest.mark.parametrize("columns", [1, 3])
def test_alignment_newton_steps_match_the_derivative_free_searches(columns):
    """The closed-form derivatives of the correlation equal its finite differences, and
    Newton's maxima equal the bounded scalar search (offset) and Nelder-Mead (offset and
    drift) they replace, to those searches' tolerances (1 µs; 10 µs and 0.01 ppm)."""
    from scipy.optimize import minimize, minimize_scalar

    from hexaid.report.align_refine import _fit_offset_drift, _Objective, _refine_offset

    rng = np.random.default_rng(columns)
    t_log = np.arange(0.0, 200.0, 1 / 250)
    starts, peaks = [5.0, 60.0, 120.0, 170.0], [5, 8, 6, 7]
    gains = np.arange(1.0, columns + 1.0)
    x = _pulses(t_log, starts, peaks)[:, None] * gains + 0.05 * rng.standard_normal((t_log.size, columns))
    t_cell = np.arange(0.0, 215.0, 1 / 100)
    y = _pulses((t_cell - 10.0) / (1 + 300e-6), starts, peaks)[:, None] * gains
    obj = _Objective(t_log, x, t_cell, y)
    o, d, ts = 10.003, 290e-6, obj.t_scale
    r, g, h = obj.derivatives(o, d, with_drift=True)
    assert r == pytest.approx(obj.r(o, d), abs=1e-12)
    e = 1e-6
    for j, (do, dd) in enumerate([(e, 0.0), (0.0, e / ts)]):
        rp, gp, _ = obj.derivatives(o + do, d + dd, with_drift=True)
        rm, gm, _ = obj.derivatives(o - do, d - dd, with_drift=True)
        assert g[j] == pytest.approx((rp - rm) / (2 * e), rel=1e-5)
        np.testing.assert_allclose(h[:, j], (gp - gm) / (2 * e), rtol=1e-4)
    win = (55.0, 75.0)
    o1, r1 = _refine_offset(obj, 10.02, 300e-6, 0.05, win)
    ref = minimize_scalar(lambda v: -obj.r(v, 300e-6, win), method="bounded",
                          bounds=(o1 - 0.0025, o1 + 0.0025), options={"xatol": 1e-6})
    assert abs(o1 - ref.x) < 1e-6 and r1 >= -ref.fun - 1e-12
    per = [(s + 10.0, 10.0 + 300e-6 * (s + 10.0)) for s in starts]
    o2, d2, r2 = _fit_offset_drift(obj, per)
    nm = minimize(lambda p: -obj.r(p[0] * 1e-3, p[1] * 1e-6), x0=[o2 * 1e3 + 0.5, d2 * 1e6 + 3],
                  method="Nelder-Mead", options={"xatol": 1e-3, "fatol": 1e-12})
    assert abs(o2 - nm.x[0] * 1e-3) < 1e-5 and abs(d2 * 1e6 - nm.x[1]) < 1e-2
    assert r2 >= -nm.fun - 1e-12
    assert o2 == pytest.approx(10.0, abs=1e-3) and d2 * 1e6 == pytest.approx(300.0, abs=5.0)


def test_align_periodic_pulls_is_ambiguous():
    t_log = np.arange(0.0, 50.0, 1 / 100)
    starts = np.arange(0.5, 50.0, 5.0)
    x = _pulses(t_log, starts, np.full(starts.size, 5.0), rise_s=0.5, hold_s=1.5)
    t_cell = np.arange(12.0, 62.0, 1 / 100)          # covers the same 50 s: offset 12 s
    y = _pulses(t_cell - 12.0, starts, np.full(starts.size, 5.0), rise_s=0.5, hold_s=1.5)
    al = align_clocks(t_log, x, t_cell, y)
    assert al.ambiguous and al.clock_offset_s is None
    assert al.peak_ratio > 0.9 and "periodic" in al.reason
    with pytest.raises(InputError):
        al.cell_to_log_s(t_cell)


def test_align_flat_load_cell_is_ambiguous():
    t = np.arange(0.0, 30.0, 0.01)
    x = _pulses(t, [5.0, 15.0], [5.0, 6.0])
    rng = np.random.default_rng(3)
    al = align_clocks(t, x, t + 3.0, 0.05 * rng.standard_normal(t.size))
    assert al.ambiguous and al.peak_correlation < 0.8
    al2 = align_clocks(t, x, t + 3.0, np.zeros(t.size))
    assert al2.ambiguous and "do not vary" in al2.reason


def test_align_rejects_unusable_records():
    t = np.arange(0.0, 1.0, 0.1)
    with pytest.raises(InputError, match="at least 16"):
        align_clocks(t, t, np.arange(100.0), np.arange(100.0))
    with pytest.raises(InputError, match="increasing"):
        align_clocks(np.arange(100.0)[::-1], np.arange(100.0), np.arange(100.0), np.arange(100.0))


# --------------------------------------------------------------------------- pulls
def test_detect_pulls_onsets_and_heights():
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 60.0, 0.01)
    starts, peaks = [3.0, 21.0, 40.5], [6.0, 9.0, 7.5]
    f = _pulses(t, starts, peaks) + 0.05 * rng.standard_normal(t.size)
    pulls = detect_pulls(t, f)
    assert len(pulls) == 3
    for p, s0, pk in zip(pulls, starts, peaks):
        assert abs(p.onset_s - s0) < 0.15
        assert p.peak_n == pytest.approx(pk, abs=0.3)
        assert s0 + 5.0 < p.end_s < s0 + 7.0
    assert detect_pulls(t, 0.05 * rng.standard_normal(t.size)) == []


def test_pull_runs_follow_the_hysteresis_sample_by_sample():
    """The runs inside a pull: from above ``level`` until the first sample below
    ``release`` (not included), an oscillation between the two keeping the pull; NaN keeps
    the state.  A hand-made record, then random walks against the sample-by-sample rule
    (release at, below and above the level)."""
    from hexaid.report.pulls import _hysteresis_runs, _runs_one_by_one

    f = np.array([0, 3, 5, 2, 4, 0.5, 0, 6, np.nan, 1, 0, 0, 7, 7])
    assert _hysteresis_runs(f, 4.5, 1.0) == _runs_one_by_one(f, 4.5, 1.0) == \
        [[2, 5], [7, 10], [12, 14]]
    rng = np.random.default_rng(3)
    for _ in range(200):
        fs = np.round(np.cumsum(rng.standard_normal(int(rng.integers(1, 200)))))
        fs[rng.integers(0, fs.size, 2)] = np.nan
        level = float(rng.integers(-3, 4))
        release = level + float(rng.integers(-3, 2))
        assert _hysteresis_runs(fs, level, release) == _runs_one_by_one(fs, level, release)


def test_pull_onset_search_by_bisection_is_the_masked_search():
    """On times that do not decrease (repeated stamps included) the onset search finds the
    same samples by bisection as by masking every sample: the same pulls."""
    from hexaid.report.pulls import _pull

    rng = np.random.default_rng(4)
    for _ in range(100):
        t = np.cumsum(rng.integers(0, 3, 400)) * 0.01
        fl = np.abs(np.cumsum(rng.standard_normal(400)))
        a = int(rng.integers(0, 390))
        b = int(rng.integers(a + 1, 400))
        prev = float(rng.choice([-np.inf, t[max(a - 50, 0)], t[a] + 1.0]))
        args = (t, fl, a, b, prev, 0.05, float(rng.uniform(0.0, 3.0)), 0.1)
        assert _pull(*args, ordered=True) == _pull(*args, ordered=False)


# --------------------------------------------------------------------------- metrics
def test_compare_recovers_gain_bias_lag():
    fs = 200.0
    t = np.arange(0.0, 40.0, 1 / fs)
    ref = _pulses(t, [5.0, 20.0], [2.0, 3.0])
    est = 1.2 * _pulses(t - 0.05, [5.0, 20.0], [2.0, 3.0]) + 0.1
    m = compare(t, est, ref, mass_kg=2.0, pulls_s=[(5.0, 11.0), (20.0, 26.0)])
    assert m.lag_s == pytest.approx(0.05, abs=2e-3)
    assert m.gain == pytest.approx(1.2, abs=0.02)
    e = est - ref
    assert m.rmse_mps2 == pytest.approx(np.sqrt(np.mean(e ** 2)))
    assert m.rmse_n == pytest.approx(2.0 * m.rmse_mps2)
    assert m.bias_mps2 == pytest.approx(np.mean(e))
    assert m.nrmse == pytest.approx(m.rmse_mps2 / np.std(ref))
    assert m.peak_error_mps2 == pytest.approx(np.max(np.abs(e)))
    assert m.correlation == pytest.approx(np.corrcoef(est, ref)[0, 1])
    assert len(m.convergence_per_pull_s) == 2
    # the estimate is 20 % high: off by more than the 15 % band through each hold, inside
    # it only as the pull is released at its end (5.7 s after the onset)
    assert all(5.0 < c < 6.0 for c in m.convergence_per_pull_s)
    never = compare(t, est, ref, 2.0, [(5.0, 9.0)])
    assert never.convergence_s == np.inf
    same = compare(t, ref, ref, 2.0, [(5.0, 11.0)])
    assert same.convergence_s == pytest.approx(0.0) and same.rmse_mps2 == 0.0


@pytest.mark.parametrize("block", [16, 10 ** 9])
def test_comparisons_sharing_records_keep_their_parts_with_the_same_results(block, monkeypatch):
    """compare with ``steps`` and ``sides`` shared (the report's metrics: two estimates
    against one reference, one estimate against two): each record's part of the lag
    search is made once and every metric is the one of a comparison on its own, bit for
    bit; the lags are the known shifts.  Blocked (long records) and one transform."""
    import hexaid.report.align_search as search

    monkeypatch.setattr(search, "_BLOCK", block)
    fs = 200.0
    t = np.arange(0.0, 40.0, 1 / fs)
    ref = _pulses(t, [5.0, 20.0], [2.0, 3.0])
    ref[:30] = np.nan                        # the covered span: views, one median step
    raw = _pulses(t, [5.0, 20.0], [2.1, 3.1])
    raw[:30] = np.nan
    ests = [1.1 * _pulses(t - d, [5.0, 20.0], [2.0, 3.0]) for d in (0.05, 0.02)]
    pulls = [(5.0, 11.0), (20.0, 26.0)]
    steps, sides = {}, {}
    made = []
    monkeypatch.setattr(search, "_near_side",
                        lambda *a, _f=search._near_side: made.append(1) or _f(*a))
    shared = [compare(t, e, r, 2.0, pulls, raw=raw, steps=steps, sides=sides)
              for e, r in ((ests[0], ref), (ests[1], ref), (ests[0], raw))]
    assert len(made) == 4                    # x: ests[0], ests[1]; y: ref, raw
    alone = [compare(t, e, r, 2.0, pulls, raw=raw) for e, r in ((ests[0], ref), (ests[1], ref),
                                                                 (ests[0], raw))]
    for a, b in zip(shared, alone):
        assert repr(a.to_dict()) == repr(b.to_dict())
    assert [m.lag_s for m in shared[:2]] == pytest.approx([0.05, 0.02], abs=2e-3)
    assert len(steps) == 2                   # of the grid and of the covered span


def test_rise_time_is_measured_on_the_estimate_as_given_and_inputs_are_left_alone():
    """rise_s: the time from a pull's onset until the estimate reaches 90 % of the raw
    pull's level above its base, with the estimate as given (the lag search once centred
    the compare's copy of it in place, and the rise was then read off the centred record:
    inf here, where the estimate's mean is 1.5 m/s²); compare changes none of its inputs,
    which may be views of the report's series."""
    fs = 100.0
    t = np.arange(0.0, 60.0, 1 / fs)
    onsets = [10.0, 35.0]
    # raw: a ramp of 2 s to 5 m/s², held 8 s, then down: 90 % at 1.8 s after the onset
    raw = sum(np.clip((t - s0) / 2.0, 0, 1) * 5.0 * (t < s0 + 10.0) for s0 in onsets)
    est = raw.copy()
    ref = raw.copy()
    ref[:50] = np.nan                     # NaN before the covered span: views inside
    before = (est.copy(), ref.copy(), raw.copy())
    m = compare(t, est, ref, 2.0, [(s0, s0 + 10.0) for s0 in onsets], raw=raw)
    assert m.rise_per_pull_s == pytest.approx([1.8, 1.8], abs=0.011)
    for a, b in zip((est, ref, raw), before):
        assert np.array_equal(a, b, equal_nan=True)


def test_lag_of_vectors_pools_components():
    fs = 100.0
    t = np.arange(0.0, 20.0, 1 / fs)
    y = np.column_stack([np.sin(0.7 * t), np.cos(1.3 * t), 0 * t])
    x = np.column_stack([np.sin(0.7 * (t - 0.12)), np.cos(1.3 * (t - 0.12)), 0 * t])
    assert lag_s(x, y, fs) == pytest.approx(0.12, abs=3e-3)


# --------------------------------------------------------------------------- load cell
def _flight_with_position(t, p) -> Flight:
    return Flight(path=Path("fake.ulg"), format="ulog",
                  channels={"position": Channel("position", t, p, "test", "m")})


def test_loadcell_disturbance_direction_mass_and_clock():
    from hexaid.io.loadcell import LoadCell

    t_log = np.arange(0.0, 10.0, 0.01)
    pos = np.column_stack([0.5 * np.sin(t_log), np.zeros_like(t_log), np.full_like(t_log, -2.0)])
    fl = _flight_with_position(t_log, pos)
    offset, drift = 7.5, 40.0
    t_cell = np.arange(0.0, 20.0, 0.01)
    tension = 1.0 + 0.1 * t_cell                      # a ramp: the mapping of time shows
    lc = LoadCell(t_s=t_cell, tension_n=tension, force_ned_n=None, source=Path("lc.csv"))
    geom = TetherGeometry("anchor", anchor_ned_m=(6.0, 0.0, 0.0))
    ld = loadcell_disturbance(lc, t_log, 2.0, geom, offset, drift, fl)
    tc = offset + (1 + drift * 1e-6) * t_log
    v = np.array([6.0, 0.0, 0.0]) - pos
    u = v / np.linalg.norm(v, axis=1, keepdims=True)
    assert np.allclose(ld.force_ned_n, (1.0 + 0.1 * tc)[:, None] * u, atol=1e-9)
    assert np.allclose(ld.accel_ned_mps2, ld.force_ned_n / 2.0)
    assert ld.covered.all()
    # a cell record that starts late leaves the early samples uncovered (NaN)
    late = LoadCell(t_s=t_cell[1000:], tension_n=tension[1000:], force_ned_n=None,
                    source=Path("lc.csv"))
    ld2 = loadcell_disturbance(late, t_log, 2.0, geom, offset, drift, fl)
    assert not ld2.covered[t_log < 2.4].any() and ld2.covered[t_log > 2.6].all()
    assert np.isnan(ld2.force_ned_n[~ld2.covered]).all()


# --------------------------------------------------------------------------- criteria
def test_default_criteria_file_and_overrides(tmp_path):
    crit = load_criteria()
    names = {c.name for c in crit.criteria}
    assert {"dob.correlation", "dob.gain", "dob.bias_mps2", "dob.convergence_s",
            "force.correlation", "alignment.peak_ratio", "tau.small_gain_ok"} <= names
    assert "tau.rejection_ok" not in names                 # false = not checked
    assert crit.sources == (DEFAULT_CRITERIA_PATH,)
    # report.json names the built-in file the same wherever hexaid is installed
    assert crit.to_dict()["sources"] == ["hexaid/report/default_criteria.toml (built in)"]
    user = tmp_path / "c.toml"
    user.write_text("[dob]\nmin_correlation = 0.99\nmax_rmse_n = 0.5\ngain = false\n"
                    "[settings]\nskip_start_s = 5\n")
    c2 = load_criteria(user)
    assert c2.to_dict()["sources"][1:] == [str(user)]
    assert c2.threshold("dob", "correlation") == 0.99
    assert c2.threshold("dob", "rmse_n") == 0.5
    assert c2.threshold("dob", "gain") is None
    assert c2.threshold("force", "gain") == (0.9, 1.1)
    assert c2.settings["skip_start_s"] == 5.0
    res = {r.name: r for r in evaluate(c2, {"dob": {"correlation": 0.98, "rmse_n": 0.2,
                                                    "nrmse": float("nan")}})}
    assert not res["dob.correlation"].passed and "0.98" in res["dob.correlation"].message
    assert res["dob.rmse_n"].passed
    assert not res["dob.nrmse"].passed and "not computed" in res["dob.nrmse"].message
    skipped = evaluate(c2, {}, skipped={"alignment": "offset given"})
    assert all(r.skipped for r in skipped if r.criterion.section == "alignment")


@pytest.mark.parametrize("text, match", [
    ("[dob]\nmin_corelation = 0.9\n", "min_corelation"),
    ("[bogus]\nx = 1\n", "unknown section"),
    ("[dob]\ngain = [1.2, 0.8]\n", "lo must not exceed hi"),
    ("[dob]\ncorrelation = 0.9\n", "min_, max_"),
    ("[dob]\nmin_correlation = 'high'\n", "must be a finite number"),
    ("[settings]\nspeed = 2\n", "unknown setting"),
])
def test_bad_criteria_files_name_file_and_key(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(InputError, match=match) as exc:
        load_criteria(p)
    assert "bad.toml" in str(exc.value)


def test_criteria_not_toml_or_missing(tmp_path):
    p = tmp_path / "x.toml"
    p.write_text("[dob\n")
    with pytest.raises(LogFormatError, match="x.toml"):
        load_criteria(p)
    with pytest.raises(InputError, match="not found"):
        load_criteria(tmp_path / "none.toml")


# --------------------------------------------------------------------------- sample
def test_find_sample_prefers_the_current_folder(tmp_path):
    (tmp_path / "data" / "samples" / "tether").mkdir(parents=True)
    assert find_sample(tmp_path) == tmp_path / "data" / "samples" / "tether"


def test_alignment_search_arithmetic_is_scipy_signals_bit_for_bit():
    """The alignment's cross-correlation and peak list equal scipy.signal.fftconvolve and
    find_peaks (which it no longer imports), and its Student-t quantile scipy.stats' t.ppf."""
    from scipy import signal, special, stats

    from hexaid.report.align_search import _xcorr_full, local_maxima

    rng = np.random.default_rng(3)
    for n, m in ((1, 5), (5, 1), (2, 2), (999, 1000), (4097, 33), (120_001, 30_011)):
        b, a = rng.standard_normal(n), rng.standard_normal(m)
        for bb in (b, (b > 0).astype(float)):
            want = signal.fftconvolve(bb, a[::-1], mode="full")
            got = _xcorr_full(bb, a)
            assert want.shape == got.shape and np.array_equal(want.view(np.int64), got.view(np.int64))
    for size in (0, 1, 2, 3, 10, 500, 5000):
        for decimals in (0, 1, 3):
            x = np.round(rng.standard_normal(size), decimals)     # plateaus and ties
            if size > 6:
                x[: size // 3] = x[0]
                x[-(size // 4):] = x[-1]
            assert np.array_equal(local_maxima(x), signal.find_peaks(x)[0])
    assert all(float(special.stdtrit(d, 0.975)) == float(stats.t.ppf(0.975, d)) for d in range(1, 60))


def test_report_without_identification_imports_no_scipy_signal(tmp_path):
    """The sample report (its vehicle file complete: nothing identified) runs without
    importing scipy.signal or scipy.stats (about 1 s of start-up that only the
    identification needs)."""
    import subprocess
    import sys

    code = ("import sys; from hexaid.cli import main; "
            f"rc = main(['report', '--out', {str(tmp_path / 'r')!r}]); "
            "bad = sorted(m for m in sys.modules if m.startswith(('scipy.signal', 'scipy.stats'))); "
            "print(rc, bad[:3])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "MPLBACKEND": "Agg"}, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "0 []", out.stdout


@pytest.mark.parametrize("seed", [0, 2, 4])
def test_align_is_not_moved_by_a_slow_disturbance_in_one_record(seed):
    """A slow random disturbance on the log side only (gusts of wind: their drag is in the
    implied tension, not in the cell; 2 s correlation, std 1/7 of the pulls' peaks) moves
    the plain correlation's peak (by 44, 3 and 8 ms on these seeds; 35 ms RMS over seeds
    0-7, against 18 ms on the derivatives); the alignment then works on the time
    derivatives, and its interval holds the truth."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    fs = 100.0
    t_log = np.arange(0.0, 90.0, 1 / fs)
    starts, peaks = [8.0, 31.0, 52.0, 74.0], [6.0, 8.0, 7.0, 6.5]
    a = np.exp(-1 / (2.0 * fs))                                   # 2 s correlation
    gust = lfilter([np.sqrt(1 - a * a)], [1, -a], rng.standard_normal(t_log.size + 2000))[2000:]
    a_q = np.exp(-1 / (0.1 * fs))                                 # both through a 0.1 s lag
    x = lfilter([1 - a_q], [1, -a_q], _pulses(t_log, starts, peaks) + 1.0 * gust)
    offset_s = 12.345
    t_cell = np.arange(0.0, offset_s + 95.0, 1 / fs)
    y = lfilter([1 - a_q], [1, -a_q], _pulses(t_cell - offset_s, starts, peaks))
    al = align_clocks(t_log, x, t_cell, y)
    assert not al.ambiguous and al.refined_on == "whitened records"
    assert abs(al.clock_offset_s - offset_s) < 0.025
    lo, hi = al.offset_ci95_s
    assert lo < offset_s < hi


def _irregular_pulls(seed: int, gust: float, duration_s: float = 300.0):
    """Pulls at irregular times (seed's), a slow 'gust' disturbance of std ``gust`` [N] (2 s
    correlation) on the log side only, both through a 0.1 s lag, 100 Hz; the cell 12.345 s
    ahead: ``(t_log, x, t_cell, y, pulls on the cell clock, offset)``."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    fs = 100.0
    t_log = np.arange(0.0, duration_s, 1 / fs)
    starts = np.sort(rng.uniform(5.0, duration_s - 15.0, 10))
    starts = starts[np.concatenate([[True], np.diff(starts) > 8.0])]
    peaks = 5.0 + 4.0 * rng.random(starts.size)
    a = np.exp(-1 / (2.0 * fs))
    gusts = lfilter([np.sqrt(1 - a * a)], [1, -a], rng.standard_normal(t_log.size + 2000))[2000:]
    a_q = np.exp(-1 / (0.1 * fs))
    x = lfilter([1 - a_q], [1, -a_q], _pulses(t_log, starts, peaks) + gust * gusts
                + 0.02 * rng.standard_normal(t_log.size))
    offset_s = 12.345
    t_cell = np.arange(0.0, offset_s + duration_s + 5.0, 1 / fs)
    y = (lfilter([1 - a_q], [1, -a_q], _pulses(t_cell - offset_s, starts, peaks))
         + 0.02 * rng.standard_normal(t_cell.size))
    return t_log, x, t_cell, y, [(offset_s + s - 2.0, offset_s + s + 8.0) for s in starts], offset_s


@pytest.mark.parametrize("seed, gust", [(0, 0.0), (1, 0.0), (0, 1.0), (1, 1.0), (4, 0.3)])
def test_align_keeps_the_records_alone_only_when_their_interval_is_narrow(seed, gust,
                                                                          monkeypatch):
    """align._records_suffice: the whitened searches are skipped only when the records'
    own interval is within a twentieth of max_ci95_half_s and holds the scatter of three
    pulls or more.  Calm flights of 6-10 pulls (records ±0.2-0.5 ms, the one-lag model ±0.06 ms):
    skipped, the offset within both intervals of the one the full comparison gives, and
    the truth within the records' interval.  The same flights with gusts (std 0.3-1 N
    against pulls of 5-9 N): the records' offsets are 8-120 ms off with intervals of
    13-51 ms, so the comparison runs and picks the whitened records, as before."""
    from hexaid.report import align

    t_log, x, t_cell, y, pulls, offset_s = _irregular_pulls(seed, gust)
    narrow_s = align.RECORDS_SUFFICE_FRACTION * 0.01      # of the default max_ci95_half_s
    new = align_clocks(t_log, x, t_cell, y, pulls)
    monkeypatch.setattr(align, "RECORDS_SUFFICE_FRACTION", 0.0)     # always compared
    full = align_clocks(t_log, x, t_cell, y, pulls)
    monkeypatch.setattr(align, "RECORDS_SUFFICE_FRACTION", 1e9)     # the records' own
    records = align_clocks(t_log, x, t_cell, y, pulls)
    assert not (new.ambiguous or full.ambiguous or records.ambiguous)
    assert records.refined_on == "records" and records.interval_pulls >= 3
    if gust == 0.0:
        assert full.refined_on == "whitened records"            # narrower, so chosen
        assert new.to_dict() == records.to_dict()               # but skipped
        assert new.offset_ci95_half_s <= narrow_s
        lo, hi = new.offset_ci95_s
        assert lo < offset_s < hi
        assert abs(new.clock_offset_s - full.clock_offset_s) <= (new.offset_ci95_half_s
                                                                 + full.offset_ci95_half_s)
    else:
        assert records.offset_ci95_half_s > narrow_s      # too wide
        assert new.to_dict() == full.to_dict() and new.refined_on == "whitened records"
        assert abs(records.clock_offset_s - offset_s) > 0.005


def _gusty_records(seed: int):
    """A log record of pulls with slow 'gust' noise (log clock, 250 Hz) and the cell's (100
    Hz, offset 10 s, 300 ppm): ``(plain, whitened, pull starts [s])``, the whitened records
    by :func:`~hexaid.report.align_whiten.whitened_search`'s 16-lag noise model (100 Hz grid:
    the ripply correlation the alignment's grid searches are for)."""
    from hexaid.report.align_whiten import whitened_search

    rng = np.random.default_rng(seed)
    t_log = np.arange(0.0, 200.0, 1 / 250)
    starts = [5.0, 40.0, 75.0, 110.0, 145.0, 170.0]
    peaks = [5, 8, 6, 7, 9, 4]
    gust = np.convolve(rng.standard_normal(t_log.size), np.ones(300) / 30, "same")
    x = _pulses(t_log, starts, peaks) + gust + 0.05 * rng.standard_normal(t_log.size)
    t_cell = np.arange(0.0, 215.0, 1 / 100)
    y = _pulses((t_cell - 10.0) / (1 + 300e-6), starts, peaks) + 0.02 * rng.standard_normal(t_cell.size)
    w = whitened_search(t_log, x, t_cell, y, 100.0, 10.0 + 300e-6 * 100.0, 0.5, order=16,
                        drift=300e-6)
    return (t_log, x, t_cell, y), (w.t_log_s, w.x, w.t_cell_s, w.y), starts


@pytest.mark.parametrize("whitened", [False, True])
def test_coarse_then_fine_grid_search_is_the_full_grid_search(whitened, monkeypatch):
    """align_refine._best_on_grid (the grid ranked on every 4th log sample, its 4 best and
    their neighbours correlated on all) picks the offset the full grid does, on 48 windows
    and starts, on plain records and on whitened ones (ripples every few ms); and the
    refined offsets of _refine_offset are the full grid's bit for bit."""
    from hexaid.report import align_refine as ar

    plain, white, starts = _gusty_records(7)
    obj = ar._Objective(*[np.asarray(v, float) for v in (white if whitened else plain)])
    rng = np.random.default_rng(8)
    thinned = 0
    picks = []
    for s in starts:
        for _ in range(8):
            w = (s - rng.uniform(0.0, 2.0), s + rng.uniform(8.0, 20.0))
            o0 = 10.0 + rng.uniform(-0.03, 0.03)         # the truth at drift 300 ppm: 10 s
            grid = np.linspace(o0 - 0.05, o0 + 0.05, 41)
            i0, i1 = obj._window(w)
            thinned += (i1 - i0) // ar._THIN >= ar._THIN_MIN
            k = ar._best_on_grid(obj, grid, 300e-6, w)
            assert k == int(np.argmax(obj.r_many(grid, 300e-6, w)))
            picks.append((o0, w, ar._refine_offset(obj, o0, 300e-6, 0.05, w)))
    # the thinned ranking was what was tested on the records; the whitened ones (near white)
    # are correlated on every sample
    assert obj.smooth is not whitened and (thinned >= 40 or whitened)
    monkeypatch.setattr(ar, "_THIN", 1)
    errs = []
    for o0, w, (o, r) in picks:
        assert ar._refine_offset(obj, o0, 300e-6, 0.05, w) == (o, r)
        errs.append(o - 10.0)           # the cell's clock: 10 s + (1 + 300 ppm) t_log
    # the gusts bias the records' correlation; the whitened records' much less
    # each window's own offset near the truth (the gusts bias the records' correlation by
    # about 12 ms; the whitened windows correlate at 0.3-0.6 here: no offset to check)
    assert whitened or np.median(np.abs(errs)) < 0.02


@pytest.mark.parametrize("whitened", [False, True])
def test_refined_offset_against_a_threshold_is_the_exact_ones(whitened):
    """_refine_offset with ``threshold`` (a pull's correlation only compared with min_peak:
    Newton's last value stands in for a correlation over the window) returns the offset of
    the call without it bit for bit and a correlation on the same side of every threshold
    tried, within 1e-12 of the exact one; at a threshold within the screen's margin of the
    correlation it is the exact correlation itself."""
    from hexaid.report import align_refine as ar

    plain, white, starts = _gusty_records(3)
    obj = ar._Objective(*[np.asarray(v, float) for v in (white if whitened else plain)])
    rng = np.random.default_rng(4)
    screened = 0
    for s in starts:
        for _ in range(4):
            w = (s - rng.uniform(0.0, 2.0), s + rng.uniform(8.0, 20.0))
            o0 = 10.0 + rng.uniform(-0.03, 0.03)
            o, r = ar._refine_offset(obj, o0, 300e-6, 0.05, w)
            assert r == obj.r(o, 300e-6, w)
            for thr in (0.0, 0.3, 0.8, r - 1e-3, r + 1e-3, r, r - 1e-10, r + 1e-10):
                o_t, r_t = ar._refine_offset(obj, o0, 300e-6, 0.05, w, threshold=thr)
                assert o_t == o and (r_t > thr) == (r > thr)
                assert abs(r_t - r) <= 1e-12
                screened += r_t != r
                if abs(r - thr) < 1e-9:
                    assert r_t == r         # too close to tell: correlated exactly
    assert screened > 0                     # the shortcut was taken


@pytest.mark.parametrize("columns", [1, 3])
def test_regression_residual_is_lstsq_with_an_intercept(columns):
    """align_refine._regression_residual (normal equations of the centred records) against
    numpy's lstsq of [1, x] for each column of y."""
    from hexaid.report.align_refine import _regression_residual

    rng = np.random.default_rng(columns)
    x = 15.0 + rng.standard_normal((5000, columns)) @ rng.standard_normal((columns, columns))
    y = 3.0 + x @ rng.standard_normal((columns, 2)) + 0.1 * rng.standard_normal((5000, 2))
    X = np.column_stack([np.ones(5000), x])
    want = y - X @ np.linalg.lstsq(X, y, rcond=None)[0]
    np.testing.assert_allclose(_regression_residual(y, x), want, rtol=0, atol=1e-11)
    assert np.std(want) == pytest.approx(0.1, rel=0.05)


def test_series_takes_its_own_records_along_the_tether_once():
    """ReportSeries.along: each of the series' own records along the tether once (the
    figures' data, the metrics and the interactive figure read them, issue 18), equal to
    the row-by-row dot product with the tether's unit vectors; another array is computed
    each time; the kept records go with the series."""
    import gc

    from hexaid.report import series as series_mod

    rng = np.random.default_rng(8)
    n = 500
    u = rng.standard_normal((n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    recs = [rng.standard_normal((n, 3)) for _ in range(4)]
    s = series_mod.ReportSeries(np.arange(n) * 0.004, *recs, u, None, None, np.ones(n, bool))
    for rec in recs:
        first = s.along(rec)
        want = np.array([rec[i] @ u[i] for i in range(n)])
        assert first is s.along(rec) and np.allclose(first, want, rtol=1e-14, atol=1e-14)
    other = recs[0].copy()
    assert s.along(other) is not s.along(other)
    assert np.array_equal(s.along(other), s.along(recs[0]))
    key = id(s)
    assert len(series_mod._ALONG[key]) == 4
    del s, first
    gc.collect()
    assert key not in series_mod._ALONG


def test_drift_fit_without_its_correlation_is_the_same_fit():
    """align_refine._fit_offset_drift and _final_offset with correlate=False (a whitened
    search, whose judge gives the correlation: one pass over the record less, issue 18)
    give the same offset and drift bit for bit and no correlation; with it, the
    correlation at that offset and drift, near 1 for records 12.345 s and 80 ppm apart."""
    from hexaid.report.align_refine import _final_offset, _fit_offset_drift, _Objective

    rng = np.random.default_rng(9)
    t_cell = np.arange(0.0, 330.0, 0.01)
    y = np.convolve(rng.standard_normal(t_cell.size), np.ones(40) / 40, "same")
    t_log = np.arange(0.0, 300.0, 0.004)
    x = np.interp(12.345 + (1 + 80e-6) * t_log, t_cell, y) + 0.01 * rng.standard_normal(t_log.size)
    obj = _Objective(t_log, x, t_cell, y)
    per = [(tm, 12.345 + 80e-6 * tm + 2e-4 * rng.standard_normal()) for tm in (20.0, 150.0, 280.0)]
    o, d, r = _fit_offset_drift(obj, per)
    assert o == pytest.approx(12.345, abs=2e-3) and d == pytest.approx(80e-6, abs=5e-6)
    assert r == obj.r(o, d) and r > 0.99
    o2, d2, r2 = _fit_offset_drift(obj, per, correlate=False)
    assert (o2, d2) == (o, d) and np.isnan(r2)
    fin = _final_offset(obj, per, per[0][1], 0.0, None, True, 100.0, 260.0, 60.0, correlate=False)
    assert fin[:2] == (o, d) and np.isnan(fin[2]) and fin[3] == "fitted"
