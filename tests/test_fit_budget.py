"""The fits' work budget (hexaid.ident.fit.EvalBudget): bounded work on hopeless data,
and no change at all where the budget is not reached."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from hexaid.ident.fit import EvalBudget, output_error_fit


def _first_order_residuals(y: np.ndarray, u: np.ndarray, dt: float):
    """Residual of ``y`` against a first-order lag (gain x[0], time constant x[1] [s]) of ``u``."""

    def fun(x):
        a = np.exp(-dt / x[1])
        return y - lfilter([(1 - a) * x[0]], [1.0, -a], u)

    return fun


@pytest.fixture(scope="module")
def problem():
    rng = np.random.default_rng(3)
    dt = 0.01
    u = np.repeat(rng.choice([-1.0, 1.0], 40), 10)
    fun_true = _first_order_residuals(np.zeros(u.size), u, dt)
    y = -fun_true(np.array([2.0, 0.05]))                 # gain 2, lag 50 ms
    return u, y, dt


def test_a_budget_not_reached_changes_nothing(problem):
    u, y, dt = problem
    fun = _first_order_residuals(y, u, dt)
    args = ([[1.0, 0.2], [0.5, 0.01]], [1e-3, 1e-3], [10.0, 1.0], [1.0, 0.05], [u.size])
    plain = output_error_fit(fun, *args)
    budget = EvalBudget(10_000)
    budgeted = output_error_fit(fun, *args, budget=budget)
    np.testing.assert_array_equal(plain.x, budgeted.x)
    np.testing.assert_array_equal(plain.cov, budgeted.cov)
    assert plain.x == pytest.approx([2.0, 0.05], rel=1e-6)
    assert budgeted.success and 0 < budget.used < 10_000


def test_a_spent_budget_stops_the_search_at_the_best_point_seen(problem):
    u, y, dt = problem
    calls = []

    def fun(x):
        calls.append(np.array(x))
        return _first_order_residuals(y, u, dt)(x)

    budget = EvalBudget(12)
    fr = output_error_fit(fun, [[1.0, 0.2], [0.5, 0.01]], [1e-3, 1e-3], [10.0, 1.0],
                          [1.0, 0.05], [u.size], budget=budget)
    assert budget.used == 12 and budget.spent
    assert not fr.success
    # 12 charged evaluations, then 2p + 1 = 5 for the covariance at the returned point
    assert len(calls) == 12 + 5
    costs = [0.5 * float(r @ r) for r in (_first_order_residuals(y, u, dt)(c) for c in calls[:12])]
    np.testing.assert_array_equal(fr.x, calls[int(np.argmin(costs))])
    # a second fit on the spent budget only evaluates its starts
    n = len(calls)
    fr2 = output_error_fit(fun, [[1.0, 0.2], [3.0, 0.1]], [1e-3, 1e-3], [10.0, 1.0],
                           [1.0, 0.05], [u.size], budget=budget)
    assert len(calls) - n == 2 + 5 and not fr2.success
    np.testing.assert_array_equal(fr2.x, [3.0, 0.1])     # the better of the two starts


def test_a_start_without_finite_residuals_is_skipped_and_a_bug_propagates(problem):
    """A start whose residuals are not finite is skipped (the fit goes on from the next
    one, to the truth 2.0 / 0.05); a ValueError from inside the model is a bug and is not
    turned into 'the data cannot be fitted'."""
    u, y, dt = problem
    good = _first_order_residuals(y, u, dt)

    def nan_at_first_start(x):
        return np.full(u.size, np.nan) if x[0] == 1.0 else good(x)

    fr = output_error_fit(nan_at_first_start, [[1.0, 0.2], [0.5, 0.05]], [1e-3, 1e-3],
                          [10.0, 1.0], [1.0, 0.05], [u.size])
    np.testing.assert_allclose(fr.x, [2.0, 0.05], rtol=1e-6)

    def broken(x):
        raise ValueError("buffer source array is read-only")

    with pytest.raises(ValueError, match="read-only"):
        output_error_fit(broken, [[1.0, 0.2]], [1e-3, 1e-3], [10.0, 1.0], [1.0, 0.05], [u.size])
