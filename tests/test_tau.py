"""τ analysis against independent computations: dense grids, closed forms, control's Q."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from hexaid.analysis import (
    TauRange,
    count_rhp_roots,
    disturbance_band_hz,
    hinf_q_delta,
    loop_crossings,
    plot_fig7,
    tau_max_rejection,
    tau_min_exact,
    tau_min_small_gain,
    tau_range,
)
from hexaid.core.models import qfilter
from hexaid.errors import HexaidError, InputError
from hexaid.jsonable import to_jsonable

# ----------------------------------------------------------------- independent references
X_GRID = np.linspace(0.0, 40.0, 400_001)          # ωτ, step 1e-4
X_COARSE = X_GRID[::20]


def q_mag_closed(x: np.ndarray, order: int) -> np.ndarray:
    """|Q(jx)| for a = [1, 2] (order 2) and a = [1, 3, 3] (order 3): 1/(1+x²)^(order/2)."""
    return (1.0 + x * x) ** (-order / 2.0)


def dense_hinf(tau: float, T: float, order: int, x: np.ndarray = X_GRID) -> float:
    """max over a fine ω grid of |Q(jω)| |e^{-jωT} - 1|, in closed form (no hexaid code)."""
    w = x / tau
    return float(np.max(q_mag_closed(x, order) * 2.0 * np.abs(np.sin(0.5 * w * T))))


def dense_small_gain(T: float, order: int) -> float:
    """Largest τ with dense_hinf = 1 (bracketed on a coarse τ scan, refined by brentq)."""
    taus = np.geomspace(10 * T, 0.01 * T, 60)
    k = next(i for i, t in enumerate(taus) if dense_hinf(t, T, order, X_COARSE) >= 1.0)
    return brentq(lambda t: dense_hinf(t, T, order) - 1.0, taus[k], taus[k - 1], xtol=1e-12)


def exact_closed_form(T: float) -> float:
    """Default Q: L(jω) = e^{-jωT}/(jωτ(jωτ+2)); x²(x²+4) = 1; τ = T x/(π/2 - atan(x/2))."""
    x = math.sqrt(-2.0 + math.sqrt(5.0))
    return T * x / (math.pi / 2 - math.atan(x / 2))


def exact_third_order(T: float) -> float:
    """a = [1, 3, 3]: L̃ = 1/((σ+1)³ - 1) = 1/(σ(σ² + 3σ + 3)); crossing x|3 - x² + 3jx| = 1."""
    x = brentq(lambda v: v * abs(3 - v * v + 3j * v) - 1.0, 1e-6, 10.0, xtol=1e-15)
    phase = -math.pi / 2 - math.atan2(3 * x, 3 - x * x)
    return T * x / ((phase + math.pi) % (2 * math.pi))


# ----------------------------------------------------------------- small-gain bound
@pytest.mark.parametrize("T", [0.05, 0.1, 0.3])
def test_small_gain_matches_dense_grid_and_scales_with_T_d(T):
    ref = dense_small_gain(T, 2)
    got = tau_min_small_gain(T)
    assert got == pytest.approx(ref, rel=1e-3)
    # linear in T_d: the ratio to T_d is one constant
    assert got / T == pytest.approx(tau_min_small_gain(0.1) / 0.1, rel=1e-9)
    # at the bound the norm is 1, just above it is below 1, just below it above 1
    assert hinf_q_delta(got, T).peak == pytest.approx(1.0, abs=1e-8)
    assert dense_hinf(got * 1.01, T, 2) < 1.0 < dense_hinf(got * 0.99, T, 2)


def test_small_gain_ratio_is_computed_once_per_q_filter(monkeypatch):
    """The small-gain ratio τ/T_d depends on the Q-filter alone: computed once per filter
    (the report makes it while the identification runs), the same number after."""
    from hexaid.analysis import tau as tm

    monkeypatch.setattr(tm, "_SMALL_GAIN_RATIOS", {})
    calls, of = [], tm._small_gain_ratio_of
    monkeypatch.setattr(tm, "_small_gain_ratio_of", lambda q: calls.append(q) or of(q))
    first, again = tau_min_small_gain(0.1), tau_min_small_gain(0.3)
    third = tau_min_small_gain(0.1, a=[1, 3, 3])
    assert len(calls) == 2 and again == pytest.approx(3.0 * first, rel=1e-15) and third != first
    assert first == of(calls[0]) * 0.1 and first == pytest.approx(dense_small_gain(0.1, 2), rel=1e-3)
    # the memo is bounded: with room for one filter, the first is dropped and computed again
    monkeypatch.setattr(tm, "_SMALL_GAIN_RATIOS_KEPT", 1)
    tau_min_small_gain(0.1, a=[1, 2.5])
    assert len(calls) == 3 and len(tm._SMALL_GAIN_RATIOS) == 1
    assert tau_min_small_gain(0.1) == first and len(calls) == 4 and len(tm._SMALL_GAIN_RATIOS) == 1


@pytest.mark.parametrize("a,order", [((1, 2), 2), ((1, 3, 3), 3)])
def test_below_for_certain_is_sound_and_spares_the_scan(monkeypatch, a, order):
    """hinf.below_for_certain (the small-gain scan's shortcut, issue 18) never claims a
    level that the closed-form dense grid of |Q Δ| reaches, does claim one well above it
    (for small T_d/τ), and the small-gain ratio with it is the ratio without it bit for bit,
    with a fifth of the exact ‖QΔ‖∞ evaluations."""
    from hexaid.analysis import hinf
    from hexaid.analysis import tau as tm

    q = hinf.norm_q(a, None)
    claimed = 0
    for r in np.geomspace(1e-3, 30.0, 40):
        peak = dense_hinf(1.0, r, order)            # τ = 1: x = ω, T_d = r
        for level in (0.5 * peak, 0.999 * peak, peak, 1.001 * peak, 2.0 * peak):
            if hinf.below_for_certain(q, r, level):
                assert level > peak
                claimed += level > 1.001 * peak
    assert claimed >= 30                             # certain at 2x the peak for most r
    calls, norm = [], tm.hinf_norm
    monkeypatch.setattr(tm, "hinf_norm", lambda *args: calls.append(args) or norm(*args))
    fast = tm._small_gain_ratio_of(q)
    n_fast, calls[:] = len(calls), []
    monkeypatch.setattr(tm, "below_for_certain", lambda *args: False)
    assert tm._small_gain_ratio_of(q) == fast and len(calls) >= 4 * n_fast
    assert fast * 0.1 == pytest.approx(dense_small_gain(0.1, order), rel=1e-3)


def test_small_gain_third_order_dense_grid():
    T = 0.1
    ref = dense_small_gain(T, 3)
    got = tau_min_small_gain(T, a=[1, 3, 3])
    assert got == pytest.approx(ref, rel=1e-3)
    assert tau_min_small_gain(0.25, a=[1, 3, 3]) / 0.25 == pytest.approx(got / T, rel=1e-9)


@pytest.mark.parametrize("tau,T,a,b", [
    (0.25, 0.1, (1, 2), None),
    (0.05, 0.1, (1, 2), None),
    (0.01, 0.1, (1, 2), None),          # r = 10: many lobes of Δ above |Q| ~ 1
    (0.04, 0.1, (1, 3, 3), None),
    (0.1, 0.1, (1,), None),             # first order: slow roll-off, long tail
    (0.08, 0.1, (1, 1.4), (1, 0.5)),    # resonant denominator and a numerator zero
])
def test_hinf_is_certified_against_dense_grid(tau, T, a, b):
    h = hinf_q_delta(tau, T, a=a, b=b)
    Q = qfilter(tau, a, b)               # python-control evaluates Q independently
    w = np.concatenate([np.linspace(0, 200.0 / tau, 400_001), np.geomspace(1e-3, 1e5 / tau, 50_000)])
    grid = np.abs(Q(1j * w)) * np.abs(np.exp(-1j * w * T) - 1.0)
    assert np.max(grid) <= h.peak + h.error_bound + 1e-12
    assert np.max(grid) >= h.peak - 1e-4
    assert 0.0 <= h.error_bound <= 1e-8
    # the reported peak is attained where it says
    w0 = h.omega_peak_rad_s
    assert abs(Q(1j * w0)) * abs(np.exp(-1j * w0 * T) - 1) == pytest.approx(h.peak, rel=1e-12)


def test_hinf_depends_on_tau_over_T_d_only():
    base = hinf_q_delta(0.07, 0.1, a=[1, 3, 3])
    for k in (0.3, 2.0, 17.0):
        h = hinf_q_delta(0.07 * k, 0.1 * k, a=[1, 3, 3])
        assert h.peak == pytest.approx(base.peak, rel=1e-10)
        assert h.omega_peak_rad_s == pytest.approx(base.omega_peak_rad_s / k, rel=1e-6)


def test_hinf_limits():
    # τ ≪ T_d: ‖QΔ‖ -> 2 ‖Q‖∞ = 2 for the default Q (|Q| <= 1, sin lobes near ω = π/T)
    assert hinf_q_delta(1e-4, 0.1).peak == pytest.approx(2.0, rel=1e-3)
    # τ ≫ T_d: |Δ| ≈ ωT, ‖QΔ‖ ≈ (T/τ) sup x/(1+x²) = T/(2τ)
    assert hinf_q_delta(100.0, 0.1).peak == pytest.approx(0.1 / 200.0, rel=1e-5)


# ----------------------------------------------------------------- exact boundary
@pytest.mark.parametrize("T", [0.02, 0.1, 0.4])
def test_exact_boundary_closed_form_and_scaling(T):
    got = tau_min_exact(T)
    assert got == pytest.approx(exact_closed_form(T), rel=1e-9)
    assert got / T == pytest.approx(tau_min_exact(0.1) / 0.1, rel=1e-12)


def test_exact_boundary_third_order_and_characteristic_root():
    T = 0.1
    r = tau_range(T, a=[1, 3, 3])
    assert r.tau_min_exact_s == pytest.approx(exact_third_order(T), rel=1e-9)
    # s = jω_c is a root of 1 + QΔ at the boundary (Q evaluated by python-control)
    Q = qfilter(r.tau_min_exact_s, [1, 3, 3])
    s = 1j * r.omega_crossing_rad_s
    assert abs(1 + Q(s) * (np.exp(-s * T) - 1)) < 1e-9


@pytest.mark.parametrize("a", [(1, 2), (1, 3, 3), (1, 1.4)])
def test_exact_boundary_by_root_count(a):
    """The argument-principle (Nyquist) count flips from unstable to stable at tau_min_exact."""
    T = 0.1
    tau = tau_min_exact(T, a=a)
    assert count_rhp_roots(tau * 1.02, T, a=a) == 0
    assert count_rhp_roots(tau * 3.0, T, a=a) == 0
    assert count_rhp_roots(tau * 0.98, T, a=a) == 2        # one complex pair crossed
    assert count_rhp_roots(tau * 0.3, T, a=a) >= 2


def test_phase_margin_zero_at_boundary():
    T = 0.1
    tau = tau_min_exact(T)
    (c,) = loop_crossings(tau, T)
    assert c["phase_margin_deg"] == pytest.approx(0.0, abs=1e-7)
    (c2,) = loop_crossings(2 * tau, T)
    assert c2["phase_margin_deg"] > 0
    assert c2["delay_margin_s"] > 0
    # the extra delay that the margin names puts the crossing exactly on -1
    Q = qfilter(2 * tau, [1, 2])
    s = 1j * c2["omega_rad_s"]
    assert abs(1 + Q(s) * (np.exp(-s * (T + c2["delay_margin_s"])) - 1)) < 1e-9


def test_small_gain_is_conservative():
    for a in ([1, 2], [1, 3, 3], [1, 1.4]):
        r = tau_range(0.1, a=a)
        assert r.tau_min_small_gain_s > r.tau_min_exact_s
        assert r.conservatism == pytest.approx(r.tau_min_small_gain_s / r.tau_min_exact_s)


# ----------------------------------------------------------------- rejection side
@pytest.mark.parametrize("eps,band", [(0.5, 1.0), (0.2, 0.5), (0.9, 3.0)])
def test_tau_max_closed_form(eps, band):
    # |1-Q|² = x²(x²+4)/(1+x²)² = ε²  ->  (1-ε²) y² + (4-2ε²) y - ε² = 0, y = x²
    A, B, C = 1 - eps**2, 4 - 2 * eps**2, -eps**2
    y = (-B + math.sqrt(B * B - 4 * A * C)) / (2 * A)
    ref = math.sqrt(y) / (2 * math.pi * band)
    got = tau_max_rejection(eps, band)
    assert got == pytest.approx(ref, rel=1e-10)
    w = np.linspace(0, 2 * math.pi * band, 20001)
    assert np.max(np.abs(1 - qfilter(got, [1, 2])(1j * w))) <= eps + 1e-9
    assert np.max(np.abs(1 - qfilter(got * 1.01, [1, 2])(1j * w))) > eps


def test_tau_max_unbounded_and_check():
    # max_x |1-Q(jx)| = 2/√3 at x = √2 for the default Q
    assert math.isinf(tau_max_rejection(1.2, 1.0))
    assert math.isfinite(tau_max_rejection(1.15, 1.0))
    r = tau_range(0.1, tau_s=0.25)
    assert r.check.rejection_max == pytest.approx(2 / math.sqrt(3), rel=1e-6)
    assert r.check.small_gain_ok and r.check.stable_exact and not r.check.rejection_ok
    assert r.to_dict()["tau_max"] is not None
    assert tau_range(0.1, epsilon=1.2).to_dict()["tau_max"] is None


def test_band_from_spectrum():
    t = np.arange(0, 40.0, 0.005)
    x = np.sin(2 * np.pi * 0.3 * t) + 0.2 * np.sin(2 * np.pi * 2.0 * t) + 3.0
    # powers 0.5 and 0.02: 96 % below 0.3 Hz, all of it by 2 Hz
    assert disturbance_band_hz(t, x, 0.9) == pytest.approx(0.3, abs=1e-9)
    assert disturbance_band_hz(t, x, 0.99) == pytest.approx(2.0, abs=1e-9)
    # 3 columns add their power; non-uniform time is resampled
    cols = np.column_stack([0.1 * x, np.sin(2 * np.pi * 1.5 * t), np.zeros_like(t)])
    assert disturbance_band_hz(t, cols, 0.9) == pytest.approx(1.5, abs=0.03)
    tj = t + 1e-4 * np.sin(t)
    assert disturbance_band_hz(tj, x, 0.9) == pytest.approx(0.3, abs=0.03)
    with pytest.raises(InputError, match="constant"):
        disturbance_band_hz(t, np.ones_like(t))
    with pytest.raises(InputError, match="fraction"):
        disturbance_band_hz(t, x, 1.5)


# ----------------------------------------------------------------- result, intervals
def test_tau_range_paper_case_and_dict():
    r = tau_range(0.1)
    assert isinstance(r, TauRange)
    d = r.to_dict()
    assert {"tau_min_small_gain", "tau_min_exact", "tau_max", "T_d"} <= set(d)
    assert d["T_d"] == 0.1
    json.dumps(to_jsonable(d))
    # the numbers docs/tau.md states
    assert r.tau_min_small_gain_s == pytest.approx(0.04182, abs=5e-6)
    assert r.tau_min_exact_s == pytest.approx(0.03646, abs=5e-6)
    assert r.tau_max_s == pytest.approx(0.04222, abs=5e-6)
    # the paper's tau = 0.1 does satisfy eq. 24 (Fig. 7 says it "intrudes")
    assert hinf_q_delta(0.1, 0.1).peak < 0.8
    # eq. 27 as printed: ‖Q‖∞ >= |Q(0)| = 1 while 1/‖Δ‖∞ = 1/2
    w = np.linspace(0, 200, 200001)
    assert np.max(np.abs(np.exp(-1j * w * 0.1) - 1)) == pytest.approx(2.0, rel=1e-8)
    assert abs(qfilter(0.25)(0)) == pytest.approx(1.0)


def test_T_d_interval_propagates_to_bounds():
    r = tau_range(0.1, T_d_ci95=(0.08, 0.13))
    assert r.tau_min_exact_ci95_s == pytest.approx((exact_closed_form(0.08),
                                                     exact_closed_form(0.13)), rel=1e-9)
    lo, hi = r.tau_min_small_gain_ci95_s
    assert lo == pytest.approx(tau_min_small_gain(0.08), rel=1e-9)
    assert hi == pytest.approx(dense_small_gain(0.13, 2), rel=1e-3)
    assert r.tau_max_ci95_s == (r.tau_max_s, r.tau_max_s)
    assert r.to_dict()["ci95"]["T_d"] == [0.08, 0.13]


def test_empty_range_flags():
    # longer delay pushes the lower bounds above tau_max = 0.0422 s
    r = tau_range(0.2)
    assert r.empty and r.empty_exact
    r = tau_range(0.1, band_hz=0.2)
    assert not r.empty and r.to_dict()["admissible"][0] == r.tau_min_small_gain_s


@pytest.mark.parametrize("kwargs,match", [
    (dict(T_d_s=-0.1), "T_d_s"),
    (dict(T_d_s=float("nan")), "T_d_s"),
    (dict(T_d_s=0.1, a=[1, -2]), "not stable"),
    (dict(T_d_s=0.1, a=[1, 2], b=[2]), "b_0"),
    (dict(T_d_s=0.1, epsilon=0), "epsilon"),
    (dict(T_d_s=0.1, band_hz=-1), "band_hz"),
    (dict(T_d_s=0.1, T_d_ci95=(0.2, 0.1)), "lo <= hi"),
])
def test_bad_input(kwargs, match):
    with pytest.raises(HexaidError, match=match) as exc:
        tau_range(**kwargs)
    assert isinstance(exc.value, ValueError)
    assert "\n" not in exc.value.one_line()


def test_fig7_figure():
    r = tau_range(0.1)
    fig = plot_fig7(0.1, result=r)
    top, bottom = fig.axes
    assert len(top.lines) == 1 + 4 + 2
    # |Δ⁻¹| at its minimum ω = π/T is 1/2 (-6.02 dB)
    w = np.asarray(top.lines[0].get_xdata())
    k = int(np.argmin(np.abs(w - math.pi / 0.1)))
    assert top.lines[0].get_ydata()[k] == pytest.approx(-6.0206, abs=0.01)
    # the small-gain curve touches 0 dB in the lower panel
    assert np.max(bottom.lines[4].get_ydata()) == pytest.approx(0.0, abs=0.01)
    with pytest.raises(InputError):
        plot_fig7(0.2, result=r)
