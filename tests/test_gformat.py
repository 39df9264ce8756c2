"""The whole-array ``%.Pg`` formatter against Python's ``%``, character for character."""

from __future__ import annotations

import numpy as np
import pytest

from hexaid.io.csvout import columns_to_csv
from hexaid.io.gformat import MAX_PRECISION, g_chars


def _values(rng, n: int, p: int) -> np.ndarray:
    """Every kind of double: random magnitudes, ties at the p-th digit, decade edges,
    the rounding up to the next decade, random bit patterns and the special values."""
    k = rng.integers(-8, p + 3, n)
    return np.concatenate([
        rng.normal(size=n) * 10.0 ** rng.integers(-9, 14, n),
        rng.uniform(-1, 1, n) * 10.0 ** rng.uniform(-6, p + 2, n),
        (rng.integers(-10 ** 6, 10 ** 6, n) + 0.5) * 10.0 ** rng.integers(-10, 3, n),
        10.0 ** k * (1 + rng.integers(-3, 4, n) * 2.2e-16),
        np.nextafter(10.0 ** k, 0.0),
        (10.0 ** p - 0.5) * 10.0 ** rng.integers(-10, 3, n),
        rng.integers(0, 2 ** 63, n, dtype=np.uint64).view(np.float64),
        [0.0, -0.0, np.inf, -np.inf, np.nan, 1e-5, 9.99999e-5, 1e-4, 9.999995e-5, 5e-324,
         -2.5e-308, 1.7976931348623157e308, 0.5, 1.5, 2.5, 999999.5, 9999995.0],
        12.3 + np.arange(n) / 250.0,
    ])


@pytest.mark.parametrize("p", [1, 2, 6, 10, MAX_PRECISION])
def test_the_characters_of_python_percent(p):
    x = _values(np.random.default_rng(p), 4000, p)
    chars, lo, hi, fallback = g_chars(x, p)
    want = [("%." + str(p) + "g") % v if v == v else "" for v in x.tolist()]
    got = [None if fb else bytes(c[a:b]).decode() for c, a, b, fb in zip(chars, lo, hi, fallback)]
    assert all(g is None or g == w for g, w in zip(got, want))
    if p >= 6:      # a replay's time column and d̂ (m/s²) are formatted here, not by %
        assert not g_chars(x[-4000:], p)[3].any()
        assert g_chars(np.random.default_rng(0).normal(0.0, 0.5, 4000), p)[3].mean() < 0.01


def test_the_csv_is_the_percent_formatted_one():
    """columns_to_csv of %.Pg columns (whole arrays, two threads) against the block-of-rows
    % formatter, over several blocks, with NaN, ±0, inf and exponent notation."""
    from hexaid.io import csvout

    rng = np.random.default_rng(3)
    n = 2 * csvout._VECTOR_ROWS + 77
    cols = [12.3 + np.arange(n) / 250.0] + [rng.normal(0.0, 10.0 ** rng.integers(-6, 7), n)
                                            for _ in range(3)]
    cols[1][[5, 6, 7, 8]] = np.nan, -0.0, np.inf, 1e-300
    fmts = ["%.10g", "%.6g", "%.6g", "%.3g"]
    names = ["t", "d_n", "d_e", "d_d"]
    want = csvout._percent_csv(names, cols, fmts, 1)
    assert columns_to_csv(names, cols, fmts, jobs=1) == want
    old = csvout._PARALLEL_ROWS
    try:
        csvout._PARALLEL_ROWS = 1000
        assert columns_to_csv(names, cols, fmts, jobs=2) == want
    finally:
        csvout._PARALLEL_ROWS = old
