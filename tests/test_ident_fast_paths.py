"""The identification's fast paths (session 13, issue 18) against the computations they
stand for, value for value: the hold's indices on a channel sampled on the grid, the
Bartlett window from the first lags, the filtered Jacobian of the band fit's covariance,
and the excitation windows' standard deviations; session 14: the simulations a fit's
residual keeps, the IIR filter without lfilter's checks, the band filter's ranges in
buckets, the dilation by slices, tf2ss's state space without its checks, the thrust PID's
numerator without np.trim_zeros, the flight's span for the torque scale made once, the
setpoint's angles on the grid a column at a time, the coupling's response in the runs only."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from hexaid.ident import lti, thrust
from hexaid.ident.fit import _bartlett_lag, filtered_covariance, filtered_parts
from hexaid.ident.segments import CHANNELS, _dilate, _window_stds
from hexaid.ident.thrust import lowpass_packed, lowpass_packed_adjoint
from hexaid.io.rates import _on_grid_index, held_index


def _searched(sample_t_s, t_s, tolerance_s):
    """The hold's indices by binary search (what held_index computed before)."""
    idx = np.searchsorted(sample_t_s, np.asarray(t_s) + tolerance_s, side="right") - 1
    return np.clip(idx, 0, len(sample_t_s) - 1)


def test_held_index_on_the_grid_is_the_binary_searches():
    """Stamps of a 250 Hz log in whole microseconds, some 1e-13 s off the grid (as the
    benchmark flights' are), a grid inside the log: the fast path answers, with the
    searches' indices; off the grid (a sample missing, a stamp 2 ms late, a grid starting
    before the log) it does not, and the searches answer.  Then random sample times and
    grids, on and off their grids, all equal to the searches."""
    h = 0.004
    ts = np.round(np.arange(2000) * h * 1e6) * 1e-6
    ts[::3] += 1e-13
    t = 0.4 + np.arange(1500) * h
    tol = 1e-3 * h
    assert _on_grid_index(ts, t + tol) == 100
    np.testing.assert_array_equal(held_index(ts, t, tol), _searched(ts, t, tol))
    late = ts.copy()
    late[700] += 0.002
    for sample_t, grid in ((np.delete(ts, 700), t), (late, t), (ts, t - 1.0)):
        assert _on_grid_index(sample_t, grid + tol) is None
        np.testing.assert_array_equal(held_index(sample_t, grid, tol), _searched(sample_t, grid, tol))
    rng = np.random.default_rng(7)
    taken = 0
    for _ in range(2000):
        n = int(rng.integers(2, 40))
        base = np.arange(n + int(rng.integers(0, 4))) * h
        jitter = rng.choice([0.0, 1e-13, -1e-13, 2e-6, -5e-6, 1e-3], size=base.size)
        sample_t = np.unique(base + jitter * rng.integers(0, 2, base.size))
        grid = float(rng.choice([0.0, h, -h, 2e-6])) + np.arange(int(rng.integers(1, n + 3))) * h
        tol_i = 4e-6 * float(rng.choice([0.0, 1.0, 10.0, 300.0]))
        got = held_index(sample_t, grid, tol_i)
        assert got.dtype == np.intp
        np.testing.assert_array_equal(got, _searched(sample_t, grid, tol_i))
        taken += _on_grid_index(sample_t, grid + tol_i) is not None
    assert 200 < taken < 1800          # both paths were taken


def _direct_window(r, lengths):
    """The Bartlett window of fit._bartlett_lag from the autocorrelation summed lag by lag
    (no transform, no early exit)."""
    n = int(sum(lengths))
    nw = int(np.ceil(4.0 * (n / 100.0) ** (2.0 / 9.0)))
    r = r - r.mean()
    var = float(r @ r)
    maxlag = int(min(max(lengths) // 4, 2000))
    acf = np.array([float(r[:r.size - k] @ r[k:]) / var for k in range(1, maxlag + 1)])
    below = np.flatnonzero(np.abs(acf) < 2.0 / np.sqrt(n))
    corr_len = int(below[0]) + 1 if below.size else maxlag
    return int(min(max(nw, 2 * corr_len), maxlag))


@pytest.mark.parametrize("a", [0.0, 0.3, 0.9, 0.99, -0.5])
def test_bartlett_window_from_the_first_lags_is_the_whole_autocorrelations(a):
    """AR(1) residuals in segments (autocorrelation ``a^k``): those whose autocorrelation
    falls below the limit (2 / sqrt(76 229)) within 9 lags end in the first lags with
    Newey-West's rule (18 samples: twice the correlation length is below it), strongly
    correlated ones (a = 0.9: 47 lags) need the transform; the window is the direct
    autocorrelation's either way."""
    rng = np.random.default_rng(int(100 * (a + 1)))
    lengths = [1250, 6219, 6042, 5381, 1250, 6219, 6042, 5381, 6042, 5381, 6042, 1250, 6219, 1250,
               6219, 6042]
    e = rng.standard_normal(sum(lengths))
    x = np.empty_like(e)
    x[0] = e[0]
    for k in range(1, e.size):
        x[k] = a * x[k - 1] + e[k]
    L = _bartlett_lag(x, lengths)
    assert L == _direct_window(x, lengths)
    if a < 0.9:
        assert L == 18                 # ceil(4 (76229 / 100)^(2/9)): the rule
    else:
        assert L > 18


def test_filtered_parts_is_filtered_covariance_with_its_filtered_jacobian():
    """A linear model y = X b + noise fitted through the thrust fit's band filter: the
    covariance, window and Jacobian are filtered_covariance's, and the filtered Jacobian is
    the filter of each Jacobian column, bit for bit (the thrust fit's curvature read it
    from there instead of filtering again)."""
    rng = np.random.default_rng(3)
    lengths = [1250, 2000, 1250, 3001]
    n = sum(lengths)
    X = np.stack([np.sin(np.arange(n) / 17.0), rng.standard_normal(n).cumsum() / 30.0,
                  np.ones(n)], axis=1)
    y = X @ np.array([1.5, -0.7, 0.2]) + 0.05 * rng.standard_normal(n)

    def raw(b):
        return y - X @ b

    def filt(v):
        return lowpass_packed(v, lengths, 250.0, 20.0, 1.0)

    def adjoint(v):
        return lowpass_packed_adjoint(v, lengths, 250.0, 20.0, 1.0)

    args = (raw, np.array([1.5, -0.7, 0.2]), filt, lengths, [0.1, 0.1, 0.1],
            [-np.inf] * 3, [np.inf] * 3, [0, 1], adjoint, 1.0, 250.0, 0.4)
    cov, lag, J, HJ = filtered_parts(*args)
    cov0, lag0, J0 = filtered_covariance(*args)
    assert lag == lag0 >= 250
    np.testing.assert_array_equal(cov, cov0)
    np.testing.assert_array_equal(J, J0)
    np.testing.assert_allclose(J, -X[:, :2], rtol=0, atol=1e-9)  # differences of a linear residual
    for i in range(2):
        assert HJ[:, i].tobytes() == filt(J[:, i]).tobytes()


class _Commands:
    """The commands of :class:`~hexaid.ident.signals.IdentSignals` the window statistics
    read (``command(channel)``)."""

    def __init__(self, u: dict):
        self.u = u

    def command(self, channel):
        return self.u.get(channel)


def test_window_stds_are_numpys_per_window():
    """Windows of 5 s and shorter last ones (the segment selection's layout) on random
    commands, one channel missing: each value is np.std of its window, bit for bit."""
    rng = np.random.default_rng(11)
    N = 200_000
    sig = _Commands({"roll": 0.05 * rng.standard_normal(N).cumsum() / 100.0,
                     "thrust": 0.5 + 0.01 * rng.standard_normal(N)})
    windows = []
    a = 37
    while a + 2000 < N:
        b = a + int(rng.choice([1250, 1250, 1250, 700, 1874]))
        windows.append((len(windows) // 7, a, b))
        a = b + int(rng.integers(0, 300))
    stds = _window_stds(sig, windows)
    assert set(stds) == {"roll", "thrust"} and "pitch" in CHANNELS
    for ch, s in stds.items():
        ref = np.array([np.std(sig.command(ch)[a:b]) for _k, a, b in windows])
        assert s.tobytes() == ref.tobytes()


def _evaluations(monkeypatch, kept: int, filt, points) -> tuple[list, int]:
    """packed_residuals' residuals at ``points`` (in that order, one closure) with ``kept``
    simulations kept (0: none, each simulated when asked), and the simulations made."""
    monkeypatch.setattr(lti, "SIMULATIONS_KEPT", kept)
    calls = []
    simulate = lti.simulate_packed

    def counted(*a, **k):
        calls.append(1)
        return simulate(*a, **k)
    monkeypatch.setattr(lti, "simulate_packed", counted)
    rng = np.random.default_rng(21)
    fs = 250.0
    u = np.cumsum(rng.standard_normal(20000)) * 0.01
    y = rng.standard_normal(u.size)
    runs = [(100, 6000, [(1350, 3000), (3100, 5000)]), (8000, 9000, [(8500, 9000)]),
            (12000, 19990, [(13250, 19000)])]

    def model(x):       # a rotor lag T (x[0]) and a delay (x[1]), gain, offset
        return [1.0], [x[0] ** 2, 1.6 * x[0], 1.0], x[1], x[2], x[3]
    fun, _, _ = lti.packed_residuals(u, y, fs, runs, None, model, filt, shift=True)
    return [fun(np.array(x, dtype=np.float64)) for x in points], len(calls)


@pytest.mark.parametrize("band", [False, True])
def test_kept_simulations_give_the_residuals_of_simulating_each_time(monkeypatch, band):
    """An optimiser's pattern of evaluations (models and delays coming back two to nine
    evaluations later, a gain or offset step, a model fitted for its delay alone, where a
    DelayBasis answers from the third delay): the residuals, unfiltered and band-passed
    (the thrust fit's filter), are those of simulating at every evaluation, bit for bit,
    with fewer simulations."""
    filt = (lambda v, lens: lowpass_packed(v, lens, 250.0, 20.0, highpass_hz=1.0)) if band else None
    T = [0.02, 0.021, 0.03, 0.025, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09]
    points = [[T[0], 0.03, 1.0, 0.0], [T[1], 0.03, 1.0, 0.0], [T[0], 0.031, 1.0, 0.0],
              [T[0], 0.03, 1.1, 0.2], [T[2], 0.03, 1.0, 0.0], [T[1], 0.03, 1.0, 0.0],
              [T[3], 0.03, 0.9, 0.0], [T[0], 0.03, 1.0, 0.1], [T[4], 0.02, 1.0, 0.0],
              [T[5], 0.02, 1.0, 0.0], [T[6], 0.02, 1.0, 0.0], [T[7], 0.02, 1.0, 0.0],
              [T[8], 0.02, 1.0, 0.0], [T[9], 0.02, 1.0, 0.0], [T[0], 0.03, 1.0, 0.0],
              [T[4], 0.02, 1.0, 0.0], [T[2], 0.044, 1.0, 0.0], [T[2], 0.05, 1.0, 0.0],
              [T[2], 0.03, 1.0, 0.0], [T[2], 0.044, 1.0, 0.0], [T[2], 0.061, 1.0, 0.0]]
    ref, n_ref = _evaluations(monkeypatch, 0, filt, points)
    got, n_got = _evaluations(monkeypatch, 8, filt, points)
    assert len(got) == len(ref)
    for g, r in zip(got, ref):
        assert g.tobytes() == r.tobytes()
    assert n_got < n_ref - 3


def test_lfilter_iir_is_scipys_lfilter_bit_for_bit():
    """Random stable and unstable IIR filters of orders 1-9, numerators shorter, as long
    and longer than the denominators (a delay's leading zeros), random initial states and
    inputs of 1 to 3000 samples, contiguous or not: the same output and final state as
    scipy.signal.lfilter, bit for bit; a FIR filter (``a`` of one coefficient) goes to
    lfilter itself."""
    rng = np.random.default_rng(17)
    for _ in range(600):
        na = int(rng.integers(2, 11))
        nb = int(rng.integers(1, 14))
        a = np.concatenate([[1.0], rng.normal(0.0, 0.4, na - 1)])
        b = rng.normal(0.0, 1.0, nb)
        b[:int(rng.integers(0, nb))] = 0.0
        zi = rng.normal(0.0, 1.0, max(na, nb) - 1)
        x = rng.normal(0.0, 1.0, int(rng.integers(1, 3000)) * 2)
        x = x[::2] if rng.integers(0, 2) else x[: x.size // 2]
        got, zf = lti._lfilter_iir(b, a, x, zi)
        ref, zf_ref = signal.lfilter(b, a, x, zi=zi)
        assert got.tobytes() == ref.tobytes() and zf.tobytes() == zf_ref.tobytes()
    b = np.array([0.5, 0.25])
    got, zf = lti._lfilter_iir(b, np.array([1.0]), x, np.array([0.3]))
    ref, zf_ref = signal.lfilter(b, np.array([1.0]), x, zi=np.array([0.3]))
    assert got.tobytes() == ref.tobytes() and zf.tobytes() == zf_ref.tobytes()


@pytest.mark.parametrize("fs, top, edge", [(250.0, 20.0, 1.0), (250.0, 20.0, None), (62.5, 20.0, None),
                                           (100.0, 20.0, 1.0), (400.0, 20.0, 0.5)])
def test_lowpass_packed_in_buckets_is_each_range_filtered_on_its_own(fs, top, edge):
    """The thrust fit's shapes (4-16 ranges of 313-6219 samples, 5 s windows merged), ranges
    too short to pad, ranges shorter than the padding, ranges longer than a bucket takes,
    random lengths: lowpass_packed (the ranges in buckets, thrust._batch_plan) gives the
    values of filtering each range on its own (thrust._each_range of thrust._filtfilt,
    what it replaces), bit for bit."""
    rng = np.random.default_rng(23)
    shapes = [[1250] * 10 + [2500, 3750, 6219, 1555, 1300, 1400], [313, 1511, 1200, 1266],
              [17, 3000, 12, 200, 9000, 751, 752, 1500, 16, 15, 14, 10, 9], [30_000, 1250, 25_000],
              [1250, 1250, 1250], [5]]
    shapes += [list(rng.integers(1, 8000, int(rng.integers(1, 30)))) for _ in range(40)]
    planned = 0
    for lengths in shapes:
        x = rng.standard_normal(int(sum(lengths))) * 3 + 7
        want = thrust._each_range(x, lengths, fs, top, edge, thrust._filtfilt_or_scipy)
        got = lowpass_packed(x, lengths, fs, top, highpass_hz=edge)
        assert got.tobytes() == want.tobytes()
        assert lowpass_packed(x, lengths, fs, top, edge, batched=False).tobytes() == want.tobytes()
        sos, pad, _ = thrust._band_filter(fs, top, edge)
        planned += any(len(b) > 3 for b in thrust._batch_plan(tuple(int(n) for n in lengths), pad,
                                                               sos.shape[0]))
    assert planned > 10                 # buckets of several ranges were filtered


def test_dilate_by_slices_is_the_cumulative_sums_at_index_arrays():
    """segments._dilate's slices give the booleans of its cumulative sum read at
    ``min(i + n + 1, N)`` and ``max(i - n, 0)`` (what it computed before), on records from
    one window long to an hour at 250 Hz, masks sparse to dense."""
    rng = np.random.default_rng(29)
    cases = [(int(rng.integers(1, 400)), int(rng.integers(0, 60))) for _ in range(3000)]
    for m, n in cases + [(900_000, 125), (251, 125), (252, 125)]:
        bad = rng.random(m) < rng.choice([0.0005, 0.05, 0.3, 0.9])
        got = _dilate(bad, n)
        if n <= 0 or not bad.any() or m < 2 * n + 1:
            continue
        c = np.concatenate(([0], np.cumsum(bad, dtype=np.int64)))
        i = np.arange(m)
        assert np.array_equal(got, c[np.minimum(i + n + 1, m)] - c[np.maximum(i - n, 0)] > 0)


def test_state_space_is_tf2ss_bit_for_bit():
    """Strictly proper models of orders 1-9 with coefficients over 24 decades, zeros and
    negative zeros among them, leading numerator coefficients scipy trims (``|b0 / a0| <=
    1e-14``, its own path then): lti._state_space gives tf2ss's A, B, C, shapes, dtypes and
    bits."""
    import warnings

    rng = np.random.default_rng(31)
    for _ in range(5000):
        K = int(rng.integers(2, 11))
        M = int(rng.integers(1, K))
        den = rng.normal(0.0, 1.0, K) * 10.0 ** rng.integers(-6, 4, K)
        den[0] = den[0] or 1.0
        num = rng.normal(0.0, 1.0, M) * 10.0 ** rng.integers(-18, 3, M)
        num[rng.random(M) < 0.2] = rng.choice([0.0, -0.0])
        num[0] = num[0] or rng.choice([1e-15, 3.0, -2e-16])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ref = signal.tf2ss(num, den)[:3]
            got = lti._state_space(num, den)
        for g, r in zip(got, ref):
            assert g.shape == r.shape and g.dtype == r.dtype and g.tobytes() == r.tobytes()


def test_thrust_pid_numerator_is_numpys_trim_zeros():
    """thrust_tf's numerator (lti._trimmed, np.trim_zeros without its overhead) on PID gains
    with zeros, negative zeros and NaN in any place: np.trim_zeros's values (``[0.0]`` when
    all are zero), float64."""
    from itertools import product

    from hexaid.core.pid import PID

    for d, p, i in product([0.0, -0.0, 0.15, float("nan")], [0.0, -0.0, 1.0], [0.0, 20.0, -0.0]):
        ref = np.trim_zeros(np.array([d, p, i], dtype=np.float64), "f")
        ref = ref if ref.size else np.array([0.0])
        got = thrust.thrust_tf(0.05, 0.8, PID(P=p, I=i, D=d))[0]
        assert got.dtype == np.float64 and got.tobytes() == ref.tobytes()


def test_the_torque_scales_flight_span_is_made_once_and_is_each_axis_own(monkeypatch):
    """The ident sample (a hover estimate, eq. 14 gains for both axes), serial: the
    flight's span that torque_scale reads is made once for both axes and is the one each
    axis made before (identification._flight_span of the same signals); without a hover
    estimate torque_scale answers None whatever the response, so nothing is made for it."""
    from pathlib import Path

    from hexaid.ident import identification, identify
    from hexaid.ident.drift import torque_scale
    from hexaid.io import Vehicle, read_flight

    monkeypatch.setenv("HEXAID_JOBS", "1")
    folder = Path(__file__).resolve().parents[1] / "data" / "samples" / "ident"
    flight, vehicle = read_flight(folder / "flight.ulg"), Vehicle.load(folder / "vehicle.toml")
    spans, read = [], []
    made = identification._flight_span

    def span(*args):
        spans.append((made(*args), args))
        return spans[-1][0]

    def scale(hover, ranges, response, **kw):
        read.append(kw["reference_ranges"])
        return torque_scale(hover, ranges, response, **kw)
    monkeypatch.setattr(identification, "_flight_span", span)
    monkeypatch.setattr(identification, "torque_scale", scale)
    identify(flight, vehicle, traces=False)
    assert len(spans) == 1 and len(read) == 2
    sig, segs, opts = spans[0][1]
    assert read == [made(sig, segs, opts)] * 2 and read[0]
    assert torque_scale(None, segs.ranges, np.full(sig.t_s.size, 0.1)) is None


@pytest.mark.parametrize("rate_hz, jitter_s", [(250.0, 0.0), (250.0, 0.002), (20.0, 0.0), (100.0, 1e-13)])
def test_setpoint_columns_on_the_grid_are_the_held_or_interpolated_arrays(rate_hz, jitter_s):
    """A setpoint's roll and pitch, held (an even 250 Hz log, stamps 1e-13 s off) or
    interpolated (20 Hz, or stamps jittered by a faster publisher): signals._columns_on_grid
    gives the columns of signals._on_grid (the (N, 2) array it replaces), bit for bit, and
    notes the same sources."""
    from pathlib import Path

    from hexaid.ident.signals import _columns_on_grid, _on_grid
    from hexaid.io.flight import Channel, Flight

    rng = np.random.default_rng(37)
    n = int(60 * rate_hz)
    t = np.arange(n) / rate_hz + 0.3 + jitter_s * rng.integers(0, 2, n)
    values = rng.normal(0.0, 0.1, (n, 2))
    ch = Channel("attitude_sp", t, rng.normal(0.0, 1.0, (n, 4)), "test.q_d", "1")
    flight = Flight(path=Path("synthetic.ulg"), format="ulog", channels={"attitude_sp": ch},
                    duration_s=60.0)
    grid = 0.25 + np.arange(int(55 * 250)) / 250.0
    src_ref, src_got = {}, {}
    ref = _on_grid(flight, ch, values, grid, src_ref)
    got = _columns_on_grid(flight, ch, values, grid, src_got)
    assert len(got) == 2 and src_got == src_ref
    for k in range(2):
        assert got[k].flags.c_contiguous and got[k].tobytes() == ref[:, k].copy().tobytes()


def test_coupling_response_in_the_runs_is_the_whole_grids():
    """coupling.coupling_response (the two responses summed and cleaned in the runs only)
    against what it computed before: nan_to_num of the sum of the two simulate_runs over the
    whole grid (NaN outside the runs), bit for bit, with a rotor lag and without, runs
    overlapping, empty and at the record's ends."""
    from types import SimpleNamespace

    from hexaid.core.pid import PID
    from hexaid.ident.coupling import coupling_response
    from hexaid.ident.lti import simulate_runs

    rng = np.random.default_rng(43)
    n = 30_000
    k, g = rng.normal(0.0, 0.2, n), rng.normal(0.0, 0.01, n)
    sig = SimpleNamespace(fs_hz=250.0)
    pid = PID(0.6, 0.2, 0.15)
    runs = [(0, 4000, []), (3500, 9000, []), (9000, 9000, []), (12000, 20000, []), (26000, n, [])]
    for rotor in (None, (np.array([1.0]), np.array([0.02 ** 2, 2 * 0.8 * 0.02, 1.0]))):
        got = coupling_response(sig, "roll", pid, 0.03, [0.03, 0.03, 0.05], rotor, runs, 1.07, (k, g))
        nl, dl = (np.array([1.0]), np.array([1.0])) if rotor is None else rotor
        den = np.polyadd(np.polymul([0.03, 0.0, 0.0, 0.0], dl), np.polymul([pid.D, pid.P, pid.I], nl))
        ref = np.nan_to_num(simulate_runs(np.polymul([0.03, 0.0, 0.0], dl), den, k, 250.0, runs)
                            + simulate_runs(np.polymul([1.0 / 1.07, 0.0], dl), den, g, 250.0, runs), nan=0.0)
        assert got.tobytes() == ref.tobytes()
