"""The thrust model: gain K, rotor lag T_th, damping ζ (eq. 15), its delay and offset.

Output error: the model is simulated on the logged thrust setpoint (zero-order hold, exact
fractional delay, :mod:`hexaid.ident.lti`) and compared with the measured thrust
``u4 = -m f_z`` (eq. 9)::

    u4(t) = Λ_n,t(s) e^{-s T_d} [K s_sp(t)] + b

with ``Λ_n,t`` of eq. 15 and the vehicle's thrust PID, or the open-loop rotor lag
``1 / ((T_th s)² + 2 ζ T_th s + 1)`` (MATLAB ``procest`` P2DU) without one.  ``K`` is the
newtons per unit of normalised setpoint (1, not fitted, when the setpoint is in newtons);
``b`` [N] absorbs the IMU's z bias (``-m`` times it) and any thrust offset: left out, a
0.05 m/s² bias moves ζ by about 10 %.  Parameters are fitted by
:func:`hexaid.ident.fit.output_error_fit`; the 95 % intervals are ``±1.96 σ`` of its
Newey-West covariance.

The fit % (MATLAB ``compare``) is reported on all chosen data and on a held-out part:
the last ``holdout_fraction`` of the chosen samples, predicted by the model fitted
without them.  The reported parameters are then refitted on all chosen data.

The measured thrust ``u4 = -m f_z`` holds more than the rotors' thrust, outside the
band where the thrust model lives:

- above it, the rotors' vibration and the accelerometer's noise: on a vehicle with
  vibration at the rotor frequency they are most of ``u4``'s power and fill the residual;
- below it, the slow effects of the air and the position loop: the drag of the
  vehicle's vertical motion through the air (with a 3 m/s wind about 0.4 N per m/s,
  which makes ``u4`` lead the thrust by about 100 ms at 0.2 Hz), vertical gusts, and the
  position controller's answer to them, which correlates them with the command.  On the
  simulator's wind flights these biased K by -9..-13 %, the mean rotor lag by up to +150 % and
  the delay by -8..-30 ms (docs/method.md, "Realism").

The output error is therefore compared in the band :data:`HIGHPASS_HZ` -
:data:`LOWPASS_HZ` (1-20 Hz), started from a fit below 20 Hz (the band alone has local
minima far from the answer, such as a long delay with a small K): the residual of each
range goes through a zero-phase (forward-backward) Butterworth band-pass, which is the
same filter on the measured and on the model's thrust, so it adds neither a lag nor a
gain error.  The rotor lag (T_th 5-300 ms: corners 0.5-32 Hz), the delay and K (the
model's in-band gain) are determined there; the band has no mean, so the offset is the
mean residual of the fitted model afterwards.
The fit % is that of the band-passed thrust.  Logs too slow to hold anything above the
band (grid rate under 3x 20 Hz) are fitted unfiltered.

Eq. 9 holds only without an external force: one acting on the vehicle (a tether pull,
contact) enters ``f`` and so ``u4``.  The segments already leave out what the
body-horizontal specific force shows (:func:`hexaid.ident.segments.external_force_mask`);
after the fit, 5 s windows whose residual RMS exceeds 3× the median window's are left out
too and the model refitted (:func:`outlier_windows`, at most three rounds; they are
reported in :attr:`ThrustModel.excluded_s`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from hexaid.core.pid import PID

__all__ = ["ThrustModel", "thrust_tf", "lowpass_packed", "lowpass_packed_adjoint", "CI_METHOD", "LOWPASS_HZ",
           "HIGHPASS_HZ", "FIT_BUDGET"]

#: [Hz] the thrust fit compares the measured and the model's thrust below this (module
#: docstring): above the bandwidth of any rotor lag the fit accepts as plausible
#: (T_th >= 5 ms: 32 Hz corner, second order) the thrust model carries little, and below
#: the rotor frequencies of multirotors at hover (50-200 Hz)
LOWPASS_HZ = 20.0
#: order of the Butterworth filter run forward and backward (twice this in magnitude,
#: -6 dB at the cut-off, no phase)
LOWPASS_ORDER = 2
#: [Hz] lower edge of the band the thrust fit compares in (module docstring): above the
#: slow effects of the air and of the position loop
HIGHPASS_HZ = 1.0

CI_METHOD = ("Newey-West (Bartlett, residual-whiteness corrected) sandwich covariance of "
             "the output-error fit's estimating equations on the unfiltered residual (the "
             "band-passed fit's weights H'H J; its window at least the period of the band's "
             "lower edge, its white-noise floor, per parameter, at the residual's level in "
             "the band); 95 % = +-1.96 sigma")


def thrust_tf(T_th_s: float, zeta: float, pid: PID | None, accel_filter_hz: float = 0.0
              ) -> tuple[np.ndarray, np.ndarray]:
    """``(num, den)`` of Λ_n,t (eq. 15) with ``pid``, or the P2DU rotor lag without; with
    ``accel_filter_hz`` > 0 followed by the second-order low-pass the logged accelerometer
    went through (ArduCopter's ``INS_ACCEL_FILTER``): the model of the *measured* thrust."""
    T = float(T_th_s)
    if pid is None:
        num, den = np.array([1.0]), np.array([T * T, 2.0 * zeta * T, 1.0])
    else:
        from hexaid.ident.lti import _trimmed  # np.trim_zeros without its overhead

        num = _trimmed(np.array([pid.D, pid.P, pid.I], dtype=np.float64))
        num = num if num.size else np.array([0.0])
        den = np.array([T * T, 2.0 * zeta * T + pid.D, pid.P + 1.0, pid.I])
    if accel_filter_hz > 0:
        from hexaid.core.cascade import lowpass

        nf, df = lowpass(accel_filter_hz, 2)
        num, den = np.polymul(num, nf), np.polymul(den, df)
    return num, den


@functools.lru_cache(maxsize=16)
def _band_filter(fs_hz: float, cutoff_hz: float, highpass_hz: float | None) -> tuple:
    """``(sos, padlen, zi)`` of :func:`lowpass_packed`'s filter: the Butterworth sections
    (writeable, as scipy's kernel takes them; not to be changed), the odd-extension length
    and :func:`scipy.signal.sosfilt_zi` (read-only)."""
    from scipy.signal import butter, sosfilt_zi

    if highpass_hz:
        sos = butter(LOWPASS_ORDER, [highpass_hz, cutoff_hz], btype="band", fs=fs_hz, output="sos")
        pad = int(3 * fs_hz / highpass_hz)
    else:
        sos = butter(LOWPASS_ORDER, cutoff_hz, fs=fs_hz, output="sos")
        pad = 3 * (2 * sos.shape[0] + 1)
    zi = sosfilt_zi(sos)
    zi.flags.writeable = False
    return sos, pad, zi


def _sosfiltfilt_kernel():
    """scipy's second-order-sections kernel (what :func:`scipy.signal.sosfilt` runs on a
    C-ordered ``(signals, samples)`` copy), or None when this scipy has none by that name."""
    try:
        from scipy.signal._sosfilt import _sosfilt
    except ImportError:         # pragma: no cover - a scipy without the private kernel
        return None
    return _sosfilt


def _filtfilt(sos: np.ndarray, zi: np.ndarray, x: np.ndarray, padlen: int, kernel) -> np.ndarray:
    """:func:`scipy.signal.sosfiltfilt` (``padtype="odd"``, ``padlen``) of the 1-D ``x``
    with its own steps on scipy's kernel, without its per-call checks: the same values
    bit for bit (tests/test_ident_units.py), about 4x faster on the thrust fit's ranges."""
    p = padlen
    ext = np.concatenate((2 * x[:1] - x[p:0:-1], x, 2 * x[-1:] - x[-2:-(p + 2):-1]))
    y = ext.reshape(1, -1)                      # a new array: filtered in place
    kernel(sos, y, np.ascontiguousarray((zi * ext[:1]).reshape(1, -1, 2)))
    r = np.array(y[:, ::-1], order="C")
    kernel(sos, r, np.ascontiguousarray((zi * r[0, :1]).reshape(1, -1, 2)))
    return r[0, ::-1][p:p + x.size]


def _each_range(x: np.ndarray, lengths, fs_hz: float, cutoff_hz: float,
                highpass_hz: float | None, apply) -> np.ndarray:
    """``apply(sos, zi, seg, padlen, kernel)`` on each range of the packed ``x`` long enough
    to pad, with :func:`_band_filter`'s sections; the other ranges, and an ``x`` too slow
    to filter (``fs_hz < 3 cutoff_hz``), are passed through as they are."""
    if not fs_hz >= 3.0 * cutoff_hz:
        return x
    sos, pad, zi = _band_filter(float(fs_hz), float(cutoff_hz), highpass_hz or None)
    kernel = _sosfiltfilt_kernel()
    out = np.array(x, dtype=np.float64, copy=True)
    pos = 0
    for n in lengths:
        if n > 3 * (2 * sos.shape[0] + 1):
            out[pos:pos + n] = apply(sos, zi, out[pos:pos + n], min(pad, n - 1), kernel)
        pos += n
    return out


def _filtfilt_or_scipy(sos: np.ndarray, zi: np.ndarray, seg: np.ndarray, padlen: int, kernel):
    """:func:`_filtfilt`, or scipy's :func:`~scipy.signal.sosfiltfilt` without its kernel."""
    if kernel is None:      # pragma: no cover
        from scipy.signal import sosfiltfilt

        return sosfiltfilt(sos, seg, padlen=padlen)
    return _filtfilt(sos, zi, seg, padlen, kernel)


@functools.lru_cache(maxsize=16)
def band_power_share(fs_hz: float, cutoff_hz: float = LOWPASS_HZ,
                     highpass_hz: float | None = None) -> float:
    """The share of white noise's power that :func:`lowpass_packed` passes (the same
    arguments), ``E‖Hw‖² / E‖w‖²`` away from a range's ends: the mean of ``|H(f)|⁴`` over
    0 to the Nyquist frequency, ``H`` the Butterworth sections' response (run forward and
    backward, so ``|H|²`` in amplitude).  1 when the filter is not applied."""
    if not fs_hz >= 3.0 * cutoff_hz:
        return 1.0
    from scipy.signal import sosfreqz

    sos = _band_filter(float(fs_hz), float(cutoff_hz), highpass_hz or None)[0]
    _, h = sosfreqz(sos, worN=8192)
    return float(np.mean(np.abs(h) ** 4))


#: [ns] the cost of one more pair of kernel calls in :func:`_batch_plan` (its Python steps),
#: of one sample of a bucket through one section (each way), and through its gathers
_BUCKET_NS, _SECTION_NS, _GATHER_NS = 25_000.0, 8.5, 7.0
#: [samples] an extended range longer than this is filtered on its own (its Python steps
#: are a small share of its kernel's time, and a plan's index arrays would be large)
_BATCH_MAX = 20_000


@functools.lru_cache(maxsize=16)
def _batch_plan(lengths: tuple, pad: int, n_sections: int) -> tuple:
    """How :func:`lowpass_packed` filters the ranges of a packed vector of ``lengths`` in a
    few kernel calls (read-only index arrays; a fit asks for the same lengths hundreds of
    times): the ranges long enough to pad (as :func:`_each_range`), sorted by their
    extended length ``E = n + 2 p`` (``p = min(pad, n - 1)``) and cut into buckets, each
    filtered as one ``(rows, max E)`` array (a row's samples past its own ``E`` are filtered
    too and never read: the filter is causal).  The cut minimises the buckets' cost
    (:data:`_BUCKET_NS` each, :data:`_SECTION_NS` and :data:`_GATHER_NS` per sample, the
    padding of the shorter rows included).

    A bucket of one range is ``(a, n, p)`` (its start in the packed vector, its length and
    padding: filtered by :func:`_filtfilt` itself, as is any range extended beyond
    :data:`_BATCH_MAX`); a bucket of several is ``(rows, width, src, left, left_end,
    right, right_end, rev, dest, out)`` over the bucket's flat array: ``src`` the packed
    index each extended sample reads,
    ``left``/``right`` the positions of the odd extension's samples, which are
    ``2 x[end] - x[src]`` with ``end`` the range's first (``left_end``) or last sample
    (``right_end``), ``rev`` the flat index of each sample of the rows reversed (the
    backward pass; past ``E`` a row reads itself), ``dest`` the packed positions of the
    ranges' samples and ``out`` the flat index of each in the backward pass's output."""
    short = 3 * (2 * n_sections + 1)
    ranges, pos = [], 0
    for n in lengths:
        n = int(n)
        if n > short:
            p = min(pad, n - 1)
            ranges.append((n + 2 * p, pos, n, p))
        pos += n
    ranges.sort()
    alone = [(a, n, p) for E, a, n, p in ranges if E > _BATCH_MAX]
    ranges = [r for r in ranges if r[0] <= _BATCH_MAX]
    per_sample = 2.0 * n_sections * _SECTION_NS + _GATHER_NS
    m = len(ranges)
    best = [0.0] + [np.inf] * m          # best[j]: the least cost of the first j ranges
    cut = [0] * (m + 1)
    for j in range(1, m + 1):
        for i in range(j):
            c = best[i] + _BUCKET_NS + (j - i) * ranges[j - 1][0] * per_sample
            if c < best[j]:
                best[j], cut[j] = c, i
    bounds, j = [], m
    while j > 0:
        bounds.append((cut[j], j))
        j = cut[j]
    buckets: list[tuple] = []
    for i, j in reversed(bounds):
        rows = ranges[i:j]
        if len(rows) == 1:
            buckets.append(rows[0][1:])
            continue
        width = rows[-1][0]
        src, left, left_end, right, right_end, rev, dest, out = ([] for _ in range(8))
        for r, (E, a, n, p) in enumerate(rows):
            base = r * width
            # the odd extension: 2 x0 - x[p..1], x, 2 x[n-1] - x[n-2..n-1-p]; then the
            # row's last sample repeated to the width (read by nothing)
            src.append(np.concatenate((a + np.arange(p, 0, -1), a + np.arange(n),
                                       a + np.arange(n - 2, n - 2 - p, -1),
                                       np.full(width - E, a + n - 1))))
            left.append(base + np.arange(p))
            left_end.append(np.full(p, a))
            right.append(base + p + n + np.arange(p))
            right_end.append(np.full(p, a + n - 1))
            rev.append(np.concatenate((base + np.arange(E - 1, -1, -1), base + np.arange(E, width))))
            dest.append(a + np.arange(n))
            out.append(base + E - 1 - p - np.arange(n))
        parts = tuple(np.concatenate(v).astype(np.intp) for v in
                      (src, left, left_end, right, right_end, rev, dest, out))
        for v in parts:
            v.flags.writeable = False
        buckets.append((len(rows), width) + parts)
    return tuple(buckets) + tuple(alone)


def _filtfilt_packed(sos: np.ndarray, zi: np.ndarray, x: np.ndarray, lengths, padlen: int,
                     kernel) -> np.ndarray:
    """:func:`_each_range` of :func:`_filtfilt` (each range of the packed ``x`` long enough
    to pad filtered forward and backward, the others as they are) in the buckets of
    :func:`_batch_plan`: the kernel filters each row of an array on its own with the
    arithmetic of a single range, so the values are the same bit for bit
    (tests/test_ident_fast_paths.py), with two kernel calls per bucket instead of two per
    range (the thrust fit filters 4-16 ranges some 300 times)."""
    x = np.asarray(x, dtype=np.float64)
    out = np.array(x, dtype=np.float64, copy=True)
    for bucket in _batch_plan(tuple(int(n) for n in lengths), int(padlen), int(sos.shape[0])):
        if len(bucket) == 3:
            a, n, p = bucket
            out[a:a + n] = _filtfilt(sos, zi, x[a:a + n], p, kernel)
            continue
        rows, width, src, left, left_end, right, right_end, rev, dest, at = bucket
        ext = x[src]
        ext[left] = 2 * x[left_end] - ext[left]
        ext[right] = 2 * x[right_end] - ext[right]
        y = ext.reshape(rows, width)
        kernel(sos, y, np.ascontiguousarray(zi[None, :, :] * y[:, :1, None]))
        r = ext[rev].reshape(rows, width)
        kernel(sos, r, np.ascontiguousarray(zi[None, :, :] * r[:, :1, None]))
        out[dest] = r.reshape(-1)[at]
    return out


def lowpass_packed(x: np.ndarray, lengths, fs_hz: float, cutoff_hz: float = LOWPASS_HZ,
                   highpass_hz: float | None = None, batched: bool = True) -> np.ndarray:
    """Zero-phase Butterworth low-pass (order :data:`LOWPASS_ORDER`, run forward and
    backward: :func:`scipy.signal.sosfiltfilt`) of each range of the packed ``x`` on its
    own, or band-pass from ``highpass_hz``; ranges too short to pad are left as they are.
    ``x`` unchanged when ``fs_hz < 3 cutoff_hz``.  ``batched`` (the same values either
    way): the ranges in buckets (:func:`_batch_plan`), for lengths filtered many times (a
    fit's residual); False: a range at a time, for lengths filtered once or twice, where
    making the buckets' plan would cost more than it saves."""
    kernel = _sosfiltfilt_kernel()
    if kernel is None or not batched or not fs_hz >= 3.0 * cutoff_hz:
        return _each_range(x, lengths, fs_hz, cutoff_hz, highpass_hz, _filtfilt_or_scipy)
    sos, pad, zi = _band_filter(float(fs_hz), float(cutoff_hz), highpass_hz or None)
    return _filtfilt_packed(sos, zi, x, lengths, pad, kernel)


def _causal(sos: np.ndarray, x: np.ndarray, zi: np.ndarray | None, kernel) -> np.ndarray:
    """The sections ``sos`` run forward over the 1-D ``x`` from the state ``zi`` (zero when
    None): :func:`scipy.signal.sosfilt`, on scipy's kernel when there is one."""
    z0 = np.zeros((sos.shape[0], 2)) if zi is None else zi
    if kernel is None:          # pragma: no cover
        from scipy.signal import sosfilt

        return sosfilt(sos, x, zi=z0)[0]
    y = np.array(x, dtype=np.float64, order="C").reshape(1, -1)
    kernel(sos, y, np.array(z0, dtype=np.float64).reshape(1, -1, 2))
    return y[0]


def _filtfilt_adjoint(sos: np.ndarray, zi: np.ndarray, u: np.ndarray, padlen: int, kernel) -> np.ndarray:
    """``Hᵀ u`` for the linear map ``H`` of :func:`_filtfilt` on a range of ``u.size`` samples.

    ``H = S R (F + g e₀ᵀ) R (F + g e₀ᵀ) E``: ``E`` the odd extension by ``padlen`` samples at
    each end, ``F`` the causal filter from rest, ``g`` its response to the initial state
    ``zi`` (which each pass scales by its first input sample, the ``e₀ᵀ``), ``R`` the time
    reversal and ``S`` the cut back to the range.  The transpose of the causal ``F`` is the
    filter run backward in time, ``R F R``; so ``Hᵀ = Eᵀ (Fᵀ + e₀ gᵀ) R (Fᵀ + e₀ gᵀ) R Sᵀ``.
    The odd extension is not symmetric (each end sample enters the pad ``2 padlen`` times),
    so ``Hᵀ`` differs from ``H`` within about ``padlen`` samples of the ends."""
    p, n = padlen, u.size
    N = n + 2 * p
    g = _causal(sos, np.zeros(N), zi, kernel)

    def pass_t(v):             # (F + g e0^T)^T v = R F R v + e0 (g . v)
        w = _causal(sos, v[::-1], None, kernel)[::-1]
        w[0] += float(g @ v)
        return w

    v = np.zeros(N)
    v[p:p + n] = u[::-1]                        # R S^T u
    q = pass_t(pass_t(v)[::-1])                 # (F + g e0^T)^T R (F + g e0^T)^T R S^T u
    out = q[p:p + n].copy()                     # E^T: the range itself,
    out[0] += 2.0 * q[:p].sum()                 # the left pad 2 x0 - x[p - i],
    out[1:p + 1] -= q[:p][::-1]
    out[n - 1] += 2.0 * q[p + n:].sum()         # the right pad 2 x[n-1] - x[n-2-j]
    out[n - 1 - p:n - 1] -= q[p + n:][::-1]
    return out


def lowpass_packed_adjoint(u: np.ndarray, lengths, fs_hz: float, cutoff_hz: float = LOWPASS_HZ,
                           highpass_hz: float | None = None) -> np.ndarray:
    """The transpose of :func:`lowpass_packed` (the same arguments) applied to ``u``.

    ``lowpass_packed`` is linear, ``y = H x``, but ``H`` is not symmetric: the odd extension
    at each range's ends gives the end samples a large weight in the filtered signal near
    the ends.  A least-squares fit of ``H r`` solves ``Jᵀ Hᵀ H r = 0``, so the covariance of
    its estimates needs ``Hᵀ`` (:func:`hexaid.ident.fit.filtered_covariance`); using ``H`` in
    its place made the thrust model's intervals about 10-30 % too narrow
    (docs/method.md, "Interval coverage").  Ranges ``lowpass_packed`` leaves as they are
    (too short to pad) and a ``u`` too slow to filter are passed through alike."""
    return _each_range(u, lengths, fs_hz, cutoff_hz, highpass_hz, _filtfilt_adjoint)


#: model simulations the whole thrust fit may spend (every start, the holdout fit and the
#: outlier refits together; a clean flight needs 100-600)
FIT_BUDGET = 3000


@dataclass(frozen=True)
class ThrustModel:
    """The identified thrust path.

    Attributes
    ----------
    K : float [N per unit normalised setpoint; m/s² per unit when ``mass_kg`` is None]
        Thrust gain in the units of the measured thrust (1 when the setpoint is already
        in newtons): with an unknown mass the fit runs per unit mass.
    T_th_s : float [s]
        Rotor lag time constant of eq. 15.
    zeta : float
        Rotor lag damping of eq. 15.
    T_d_s : float [s]
        Transport delay fitted with the model (the thrust channel's ``T_d_direct``).
    offset_n : float [N]
        Offset of the measured thrust (``-m`` times the IMU's z bias, plus any thrust
        offset).
    fit_percent : float [%]
        MATLAB ``compare`` fit on all chosen data.
    fit_percent_holdout : float [%]
        Fit on the held-out part, by the model fitted without it (NaN when too short).
    ci95 : dict[str, tuple[float, float]]
        95 % intervals of ``K``, ``T_th``, ``zeta``, ``T_d``, ``offset``.
    ci_method : str
    structure : str
        ``"eq15"`` (closed thrust loop with the vehicle's PID) or ``"p2du"``.
    pid : PID or None
    K_fitted : bool
    K_hover_n : float or None [N]
        ``m g / hover_thrust`` from the log's hover thrust estimate (or parameter).
    hover_thrust : float or None [normalised]
    hover_source : str
    K_vehicle_n : float or None [N]
        The vehicle file's ``thrust.scale_N``, for comparison.
    residual_rms_n : float [N]
    n_samples : int
    lag_samples : int
        Newey-West window.
    param_names : tuple of str
    cov : ndarray
        Covariance of the fitted parameters (order of ``param_names``).
    excluded_s : list of (float, float) [s]
        Parts of the segments left out of the fit: 5 s windows whose residual RMS exceeded
        3× the median window's (an external force, e.g. a tether pull, enters
        ``u4 = -m f_z`` but not the model), found after a fit and refitted without.
    ranges : tuple of (int, int)
        Grid index ranges the model was fitted on (the segments less ``excluded_s``).
    mass_kg : float or None [kg]
        The mass ``u4 = -m f_z`` used; None when unknown (everything per unit mass).
    reliable : bool
        Whether the model can be trusted (:mod:`hexaid.ident.reliability`).
    why : str
        The evidence, one line.
    K_trend : dict or None
        K per time window and its linear trend (:mod:`hexaid.ident.drift`); None when
        the data are too short.
    converged : bool
        False when the fit stopped at its work budget (:data:`FIT_BUDGET` simulations)
        or at the optimiser's iteration cap: the values are the best point found, not an
        optimum.
    accel_filter_hz : float [Hz]
        The low-pass the log's accelerometer went through (ArduCopter ``INS_ACCEL_FILTER``;
        0: none), in the fitted model of the measured thrust and in :meth:`tf` (T_n), not
        in T_th, ζ or :meth:`transfer_function` (the vehicle's own thrust path).
    band_hz : (float, float) [Hz]
        The band the measured and the model's thrust were compared in (module
        docstring): ``(1, 20)``, the upper edge lowered to the thrust setpoint's Nyquist
        frequency when it is logged under 40 Hz; ``(0, top)`` (low-pass only) when the fit
        in the band was not run, ``(0, fs/2)`` on logs too slow to filter.
    residual_setpoint_r2 : float
        Share of the fit's residual (in its band) that a causal linear filter of the
        setpoint explains (:func:`hexaid.ident.residual_test.setpoint_explained`): near 0
        when the structure holds the thrust path; NaN when not measured.
    pid_fitted : bool
        True when ``pid`` was fitted from the data (eq. 15 with P and I free: without a
        thrust PID the open-loop model's residual was a response to the setpoint,
        ``open_loop_r2`` of it; docs/method.md, "No vehicle file").
    open_loop_r2 : float
        That open-loop model's ``residual_setpoint_r2`` (NaN when no PID was fitted).
    pi_tried : (float, float) or None
        ``(fit %, residual_setpoint_r2)`` of the fit with the PID free when it was tried
        and not taken (it did not explain the residual or fitted no better).
    lag_profile : dict or None
        The fit in the band with ζ held at its upper bound
        (:func:`hexaid.ident.thrust_fit._lag_profile`): ``K`` (unit of ``K``), ``T_th`` [s],
        ``zeta``, ``T_d`` [s] there, ``cost_over_threshold`` (its cost's rise over the 95 %
        profile threshold), ``used`` (True: at most 1, the intervals are the union of the
        estimate's and that fit's), ``sigma`` (``T_th``, ``T_d`` [s]: that fit's σ with ζ
        held), ``budget`` (``sqrt(1 - cost_over_threshold)``) and ``ci95`` (``T_th``, ``zeta``,
        ``T_d``: its own 95 % intervals, ``±1.96 σ budget``) when used,
        ``rule``; None when not computed.  ``estimate_at_bound`` True: the fit at the bound
        had the lower cost and is the estimate (ζ at its bound, :attr:`cov` with ζ held:
        :func:`hexaid.ident.thrust_fit._least_on_ridge`), and this record is the other lag
        shape, the free fit where it stopped on the ridge (its ζ inside the bounds; σ from
        its own covariance, ``cov_lag`` its (T_th, ζ) covariance; ``cost_over_threshold``
        its cost's rise over the estimate's).
    """

    K: float
    T_th_s: float
    zeta: float
    T_d_s: float
    offset_n: float
    fit_percent: float
    fit_percent_holdout: float
    ci95: dict[str, tuple[float, float]]
    ci_method: str
    structure: str
    pid: PID | None
    K_fitted: bool
    K_hover_n: float | None
    hover_thrust: float | None
    hover_source: str
    K_vehicle_n: float | None
    residual_rms_n: float
    n_samples: int
    lag_samples: int
    param_names: tuple[str, ...]
    cov: np.ndarray = field(repr=False)
    excluded_s: list[tuple[float, float]] = field(default_factory=list)
    ranges: tuple[tuple[int, int], ...] = field(default=(), repr=False)
    mass_kg: float | None = None
    reliable: bool = False
    why: str = ""
    converged: bool = True
    accel_filter_hz: float = 0.0
    band_hz: tuple[float, float] = (HIGHPASS_HZ, LOWPASS_HZ)
    residual_setpoint_r2: float = float("nan")
    pid_fitted: bool = False
    open_loop_r2: float = float("nan")
    pi_tried: tuple[float, float] | None = None
    lag_profile: dict | None = field(default=None, repr=False)

    @property
    def K_n(self) -> float | None:
        """Thrust gain [N per unit setpoint]; None when the mass is unknown."""
        return None if self.mass_kg is None else float(self.K)

    @property
    def K_mps2(self) -> float:
        """Thrust gain per unit mass [m/s² per unit setpoint] (``K / m``)."""
        return float(self.K) / (self.mass_kg or 1.0)

    @property
    def K_hover_mps2(self) -> float | None:
        """``g / hover thrust`` [m/s² per unit]; None without a hover estimate."""
        return None if self.K_hover_n is None else float(self.K_hover_n) / (self.mass_kg or 1.0)
    K_trend: dict | None = field(default=None, repr=False)

    @property
    def offset(self) -> float:
        """Alias of :attr:`offset_n` [N]."""
        return self.offset_n

    def tf(self) -> tuple[np.ndarray, np.ndarray]:
        """``(num, den)`` of the nominal Λ_n,t (without K and the delay) as the log measures
        it: through the accelerometer's low-pass where the log's is filtered."""
        return thrust_tf(self.T_th_s, self.zeta, self.pid, self.accel_filter_hz)

    def transfer_function(self):
        """Λ_n,t as a :class:`control.TransferFunction` (eq. 15 / P2DU, unit input gain)."""
        from hexaid.core.models import nominal_thrust

        return nominal_thrust(self.T_th_s, self.zeta, self.pid)

    def _ci95_dict(self) -> dict:
        """95 % intervals for the JSON: ``K`` [N] only with a mass, ``K_mps2`` always."""
        m = self.mass_kg or 1.0
        out = {k: list(v) for k, v in self.ci95.items() if k != "K" or self.mass_kg is not None}
        if "K" in self.ci95:
            out["K_mps2"] = [float(v) / m for v in self.ci95["K"]]
        if "offset" in self.ci95:
            out["offset_mps2"] = [float(v) / m for v in self.ci95["offset"]]
            if self.mass_kg is None:
                del out["offset"]
        return out

    def control_model(self, pade_order: int | None = None):
        """``K e^{-s T_d} Λ_n,t`` as a :class:`control.TransferFunction` [N per unit setpoint].

        Parameters
        ----------
        pade_order : int, optional
            Without it the TF is ``K Λ_n,t`` and the delay is its ``delay_s`` attribute
            [s] (python-control has no pure delay); with it the delay is a Padé
            approximation of that order multiplied in (``delay_s`` is then 0).

        Returns
        -------
        control.TransferFunction
            With ``delay_s`` [s]: the transport delay still to apply.
        """
        import control

        sys_ = self.transfer_function() * float(self.K)
        T_d = float(self.T_d_s) if np.isfinite(self.T_d_s) else 0.0
        if pade_order and T_d > 0:
            num, den = control.pade(T_d, int(pade_order))
            sys_ = sys_ * control.tf(num, den)
            sys_.delay_s = 0.0
        else:
            sys_.delay_s = T_d
        return sys_

    def to_dict(self) -> dict:
        per_kg = self.mass_kg is None
        return {
            "K": self.K_n, "K_mps2": self.K_mps2, "K_hover_mps2": self.K_hover_mps2,
            "T_th": self.T_th_s, "zeta": self.zeta,
            "fit_percent": self.fit_percent, "fit_percent_holdout": self.fit_percent_holdout,
            "ci95": self._ci95_dict(), "ci_method": self.ci_method,
            "offset_N": None if per_kg else self.offset_n,
            "offset_mps2": self.offset_n / (self.mass_kg or 1.0),
            "T_d": self.T_d_s, "structure": self.structure,
            "pid": None if self.pid is None else vars(self.pid), "K_fitted": self.K_fitted,
            "K_hover": None if per_kg else self.K_hover_n, "hover_thrust": self.hover_thrust,
            "hover_source": self.hover_source, "K_vehicle": self.K_vehicle_n,
            "residual_rms_N": None if per_kg else self.residual_rms_n,
            "residual_rms_mps2": self.residual_rms_n / (self.mass_kg or 1.0),
            "n_samples": self.n_samples, "mass_kg": self.mass_kg,
            "excluded_s": [list(x) for x in self.excluded_s],
            "reliable": bool(self.reliable), "why": self.why,
            "K_trend": self.K_trend, "accel_filter_hz": self.accel_filter_hz,
            "band_hz": list(self.band_hz), "residual_setpoint_r2": self.residual_setpoint_r2,
            "pid_fitted": bool(self.pid_fitted), "lag_profile": self._lag_profile_dict(),
        }

    def _lag_profile_dict(self) -> dict | None:
        """:attr:`lag_profile` for the JSON: ``K`` [N] only with a mass, ``K_mps2`` always."""
        if self.lag_profile is None:
            return None
        out = dict(self.lag_profile)
        out["K_mps2"] = float(out["K"]) / (self.mass_kg or 1.0)
        if self.mass_kg is None:
            out["K"] = None
        return out
