"""The thrust fit's least-squares estimate when the free fit stops on the (T_th, ζ) ridge short
of ζ's bound (hexaid.ident.thrust_fit._least_on_ridge; docs/method.md, "Interval coverage",
session 14)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from hexaid.ident.fit import EvalBudget, FitResult, output_error_fit


def _ridge_problem(zeta_part):
    """A band fit's least-squares problem in (K, ζ, offset) with ζ's bound at 5: the residual
    ``raw`` is ``y - K a - offset`` and one element ``sqrt(2 zeta_part(ζ))``, compared through
    ``filt``, which takes the mean out of the first part (as the band takes out the offset):
    ``(f, raw, filt, fun, K's least squares)``, ``fun = filt(raw(x))``."""
    rng = np.random.default_rng(3)
    n = 300
    a = np.sin(np.linspace(0.0, 20.0, n))
    y = 2.0 * a + 0.3 + rng.normal(0.0, 0.1, n)

    def raw(x):
        x = np.asarray(x, dtype=np.float64)
        return np.concatenate([y - x[0] * a - x[2], [np.sqrt(2.0 * zeta_part(x[1]))]])

    def filt(v):
        v = np.array(v, dtype=np.float64)
        v[:n] -= v[:n].mean()
        return v

    def fun(x):
        return filt(raw(x))
    ac = a - a.mean()
    k_ls = float(ac @ (y - y.mean()) / (ac @ ac))
    f = SimpleNamespace(names=("K", "zeta", "offset"), lo=[-10.0, 0.05, -10.0], hi=[10.0, 5.0, 10.0],
                        scale=[1.0, 0.5, 1.0], budget=EvalBudget(3000), make_fun=lambda rr: (fun, [n + 1]))
    return f, raw, filt, fun, k_ls


def _free_and_profile(f, raw, filt, fr0):
    """The filtered fit ``fr0``'s covariance and its profile at ζ's bound, as thrust_fit._run_fit
    makes them: ``(fr, naive, profile, held_parts)``."""
    from functools import partial

    from hexaid.ident.thrust_fit import _filtered_result, _held_covariance, _lag_profile

    lens = [fr0.residuals.size]
    fr, naive = _filtered_result(fr0, raw, filt, lens, f.scale, f.lo, f.hi, banded=True,
                                 adjoint=filt, band={})
    parts = (f, raw, filt, filt, lens, {})
    return fr, naive, _lag_profile(f, fr, naive, [(0, lens[0])], partial(_held_covariance, *parts)), parts


def _cost(fun, x):
    r = fun(x)
    return 0.5 * float(r @ r)


def test_least_on_ridge_reports_the_bounds_fit_when_the_free_fit_stopped_at_a_local_minimum():
    """ζ's part of the cost ``p(ζ) = 1 + 0.3 u² - 0.08 u³`` (``u = ζ - 1.2``) has a shallow
    local minimum at ζ = 1.2 (p = 1), a maximum at 3.7 and its least value at the bound 5
    (0.9395).  The free fit from ζ = 0.8 stops at 1.2; the fit at the bound costs 0.0605
    less.  The reported fit is then the least of the fits made: ζ at its bound, K the
    least squares there (closed form; it does not trade with ζ here), the cost the bound's
    fit's, the covariance with ζ held; and the free fit where it stopped is the other lag
    shape, its share of the threshold the (positive) cost difference over it."""
    from hexaid.ident.thrust_fit import _least_on_ridge

    def p(z):
        u = z - 1.2
        return 1.0 + 0.3 * u * u - 0.08 * u ** 3
    f, raw, filt, fun, k_ls = _ridge_problem(p)
    fr0 = output_error_fit(fun, [[1.0, 0.8, 0.0]], f.lo, f.hi, f.scale, [301], covariance=False)
    assert fr0.x[1] == pytest.approx(1.2, abs=1e-3)          # stopped at the local minimum
    fr, naive, prof, parts = _free_and_profile(f, raw, filt, fr0)
    assert prof is not None and prof["cost_over_threshold"] < 0   # the bound's fit is lower
    est, _, other = _least_on_ridge(f, fr, naive, prof, [(0, 301)], parts)
    cost, cost_free = _cost(fun, est.x), _cost(fun, fr.x)
    assert est.x[1] == 5.0
    assert cost <= min(cost_free, prof["cost"]) + 1e-12
    assert cost_free - cost == pytest.approx(p(1.2) - p(5.0), rel=1e-4)
    assert est.x[0] == pytest.approx(k_ls, abs=1e-6)
    assert est.cov[1, 1] == 0.0 and est.cov[0, 0] > 0.0
    assert other["interior"] and other["x"][1] == pytest.approx(1.2, abs=1e-3)
    assert other["cost_over_threshold"] == pytest.approx((cost_free - cost) / prof["threshold"], rel=1e-6)
    assert other["cost_over_threshold"] > 0


def test_least_on_ridge_takes_an_interior_minimum_below_the_bound():
    """Where the free fit stopped partway along a slope (a point that is not a minimum, as the
    optimiser crawling along a curved valley leaves it) and the restart from the bound's fit
    finds an interior minimum below both, that minimum is the free fit, with its covariance
    and profile recomputed there: here ζ's part of the cost ``0.1 (ζ - 3)² + 0.5``, least at
    3, the point left at ζ = 0.5 (0.625 above it), the bound 5 (0.4 above it)."""
    from hexaid.ident.thrust_fit import _least_on_ridge

    f, raw, filt, fun, k_ls = _ridge_problem(lambda z: 0.1 * (z - 3.0) ** 2 + 0.5)
    x_left = np.array([k_ls, 0.5, 0.0])
    r = fun(x_left)
    stopped = FitResult(x=x_left, cov=None, std=None, residuals=r, lengths=(r.size,),
                        cost=0.5 * float(r @ r), lag=0, success=True, nfev=0)
    fr, naive, prof, parts = _free_and_profile(f, raw, filt, stopped)
    assert prof is not None and prof["cost_over_threshold"] < 0
    assert prof["cost_free"] - prof["cost"] == pytest.approx(0.625 - 0.4, rel=1e-4)
    est, _, prof2 = _least_on_ridge(f, fr, naive, prof, [(0, r.size)], parts)
    assert est.x[1] == pytest.approx(3.0, abs=1e-4)
    assert _cost(fun, est.x) == pytest.approx(prof["cost"] - 0.4, rel=1e-6)
    assert np.all(np.isfinite(est.std)) and est.std[1] > 0
    # the profile from the new free fit: the bound's cost 0.4 above it
    assert prof2 is not None and prof2["cost"] - prof2["cost_free"] == pytest.approx(0.4, rel=1e-4)
    assert prof2["cost_over_threshold"] > 0


@pytest.mark.slow
def test_realistic_flight_reports_the_least_squares_thrust_fit(tmp_path):
    """Seed 101 of the realistic profile (benchmarks/coverage.py's flights): the free fit in
    the band stops at a shallow local minimum of ζ's profile at ζ ≈ 1.2, and the fit at ζ's
    bound (the first-order limit, which the motors are) costs 0.42 of the profile threshold
    less.  The identification reports that fit (ζ at its bound), so the free fit where it
    stopped is the other lag shape and costs more (``cost_over_threshold`` >= 0; it was
    -0.42 before session 14), and the thrust T_d moves toward the injected delay (28.1 ms:
    31.6 against the stopped fit's 23.0 ms), which the reported interval holds."""
    from hexaid.ident import identify
    from hexaid.io import Vehicle, read_flight
    from hexaid.sim.core import simulate
    from hexaid.sim.folder import write_flight_folder
    from hexaid.sim.profiles import profile_vehicle
    from hexaid.sim.scenarios import ident

    scen = ident(seed=101, duration_s=20.0, vehicle=profile_vehicle("realistic"))
    folder = write_flight_folder(scen, simulate(scen.config), "ulog", tmp_path / "f", 101)
    truth = json.loads((folder / "truth.json").read_text())
    with pytest.warns(Warning):
        th = identify(read_flight(folder / "flight.ulg"), Vehicle.load(folder / "vehicle.toml")).thrust
    lp = th.lag_profile
    assert lp is not None and lp["used"]
    assert lp["cost_over_threshold"] >= 0.0
    assert lp.get("estimate_at_bound") and th.zeta == 5.0
    assert lp["zeta"] < 2.0
    true = truth["delays_s"]["thrust"]
    assert abs(th.T_d_s - true) < abs(lp["T_d"] - true)
    lo, hi = th.ci95["T_d"]
    assert lo <= true <= hi
