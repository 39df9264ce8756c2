"""Rotor lag from thrust-stand steps (hexaid.ident.bench): synthetic steps of known lag,
and the real peterkrull bench (one motor on a load cell, 50 Hz; the authors fitted a
first-order lag of 50 ms)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import real_file
from scipy import signal

from hexaid.errors import InputError
from hexaid.ident.bench import fit_step, identify_bench, read_bench_csv


def _synthetic(model, T, zeta=None, seed=0, noise=0.004):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.015, 0.025, 250))          # ~50 Hz with jitter, like the bench
    t0 = 2.03
    if model == "first":
        h = 1 - np.exp(-np.maximum(t - t0, 0) / T)
    else:
        grid = np.linspace(0.0, t[-1], 20001)
        _, hg = signal.step(signal.lti([1.0], [T * T, 2 * zeta * T, 1.0]), T=grid)
        h = np.interp(np.maximum(t - t0, 0.0), grid, hg)
    return t, 0.8 - 0.4 * h + rng.normal(0, noise, t.size), t0


def test_first_order_step_recovered_from_a_far_start():
    t, y, t0 = _synthetic("first", 0.05)
    f = fit_step(t, y, "first", T0_s=0.15)                  # start at 3x the truth
    lo, hi = f.ci95["T_th"]
    assert lo < 0.05 < hi and hi - lo < 0.02
    assert f.t0_s == pytest.approx(t0, abs=0.01)
    assert f.delta == pytest.approx(-0.4, rel=0.02)


def test_second_order_step_recovered_and_preferred_by_aic():
    t, y, _ = _synthetic("second", 0.03, 0.5, seed=1, noise=0.002)
    f2 = fit_step(t, y, "second", T0_s=0.09, zeta0=0.2)      # 3x T, 0.4x zeta
    f1 = fit_step(t, y, "first")
    assert f2.T_th_s == pytest.approx(0.03, rel=0.1)
    assert f2.zeta == pytest.approx(0.5, rel=0.15)
    assert f2.aic < f1.aic - 10
    assert f2.holdout_rmse < f1.holdout_rmse


@pytest.mark.parametrize("name", ["0500", "1200", "1500"])
def test_real_bench_steps(name):
    """The published 50 ms: our first-order fits give 35-50 ms; the interval of at least
    one step contains 50 ms (see docs/method.md for the per-step table)."""
    r = identify_bench(real_file(f"peterkrull-quad/{name}_thrust_response.csv"))
    f1 = r.fits["first"]
    assert 0.030 < f1.T_th_s < 0.060
    assert f1.ci95["T_th"][1] - f1.ci95["T_th"][0] < 0.03
    assert r.best in ("first", "second") and "dead time" in r.note
    # a second-order fit is never much better than the first-order one on this bench
    assert r.fits["second"].holdout_rmse > 0.9 * f1.holdout_rmse


def test_bad_bench_csv(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("time,force\n1,2\n")
    with pytest.raises(InputError, match="bench CSV"):
        read_bench_csv(p)
