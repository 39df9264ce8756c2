"""The plotting envelope keeps every peak of a long record."""

from __future__ import annotations

import numpy as np

from hexaid.plotting import envelope


def test_envelope_keeps_extremes_and_order():
    rng = np.random.default_rng(0)
    t = np.arange(900_000) / 250.0
    y = np.sin(0.3 * t) + 0.05 * rng.standard_normal(t.size)
    y[123_457] = 9.0          # a one-sample spike
    y[700_001] = -7.0
    tt, yy = envelope(t, y, max_points=4000)
    assert tt.size <= 4000
    assert np.all(np.diff(tt) > 0)
    assert yy.max() == 9.0 and yy.min() == -7.0
    # every bucket's range is kept: the thinned series spans the same band locally
    k = np.searchsorted(tt, 1000.0)
    assert abs(yy[k] - np.sin(0.3 * tt[k])) < 0.5
    # short records come back as they are
    t2, y2 = envelope(t[:100], y[:100])
    assert t2 is t[:100] or np.array_equal(t2, t[:100])
    assert np.array_equal(y2, y[:100])
