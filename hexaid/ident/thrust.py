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

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from hexaid.core.frames import G_MPS2
from hexaid.core.pid import PID
from hexaid.errors import InputError
from hexaid.ident.fit import (
    COARSE_S,
    Z95,
    EvalBudget,
    FitResult,
    coarse_ranges,
    coarse_starts,
    filtered_covariance,
    fit_percent,
    output_error_fit,
)
from hexaid.ident.lag import xcorr_lag_ranges_s
from hexaid.ident.lti import packed_residuals, simulate_runs
from hexaid.ident.segments import Segments
from hexaid.ident.signals import IdentSignals

__all__ = ["ThrustModel", "fit_thrust", "thrust_tf", "split_holdout", "outlier_windows",
           "subtract_ranges", "merge_ranges", "lowpass_packed", "CI_METHOD", "LOWPASS_HZ"]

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
             "band-passed fit's weights H'H J); 95 % = +-1.96 sigma")


def thrust_tf(T_th_s: float, zeta: float, pid: PID | None, accel_filter_hz: float = 0.0
              ) -> tuple[np.ndarray, np.ndarray]:
    """``(num, den)`` of Λ_n,t (eq. 15) with ``pid``, or the P2DU rotor lag without; with
    ``accel_filter_hz`` > 0 followed by the second-order low-pass the logged accelerometer
    went through (ArduCopter's ``INS_ACCEL_FILTER``): the model of the *measured* thrust."""
    T = float(T_th_s)
    if pid is None:
        num, den = np.array([1.0]), np.array([T * T, 2.0 * zeta * T, 1.0])
    else:
        num = np.trim_zeros(np.array([pid.D, pid.P, pid.I], dtype=np.float64), "f")
        num = num if num.size else np.array([0.0])
        den = np.array([T * T, 2.0 * zeta * T + pid.D, pid.P + 1.0, pid.I])
    if accel_filter_hz > 0:
        from hexaid.core.cascade import lowpass

        nf, df = lowpass(accel_filter_hz, 2)
        num, den = np.polymul(num, nf), np.polymul(den, df)
    return num, den


def lowpass_packed(x: np.ndarray, lengths, fs_hz: float, cutoff_hz: float = LOWPASS_HZ,
                   highpass_hz: float | None = None) -> np.ndarray:
    """Zero-phase Butterworth low-pass (order :data:`LOWPASS_ORDER`, run forward and
    backward) of each range of the packed ``x`` on its own, or band-pass from
    ``highpass_hz``; ranges too short to pad are left as they are.  ``x`` unchanged when
    ``fs_hz < 3 cutoff_hz``."""
    if not fs_hz >= 3.0 * cutoff_hz:
        return x
    from scipy.signal import butter, sosfiltfilt

    if highpass_hz:
        sos = butter(LOWPASS_ORDER, [highpass_hz, cutoff_hz], btype="band", fs=fs_hz, output="sos")
        pad = int(3 * fs_hz / highpass_hz)
    else:
        sos = butter(LOWPASS_ORDER, cutoff_hz, fs=fs_hz, output="sos")
        pad = 3 * (2 * sos.shape[0] + 1)
    out = np.array(x, dtype=np.float64, copy=True)
    pos = 0
    for n in lengths:
        if n > 3 * (2 * sos.shape[0] + 1):
            out[pos:pos + n] = sosfiltfilt(sos, out[pos:pos + n], padlen=min(pad, n - 1))
        pos += n
    return out


def split_holdout(ranges: list[tuple[int, int]], fraction: float, min_samples: int
                  ) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """``(estimation, holdout)`` ranges: the last ``fraction`` of the samples held out
    (empty holdout when it would be shorter than ``min_samples``)."""
    total = sum(b - a for a, b in ranges)
    want = int(round(fraction * total))
    if want < min_samples or total - want < min_samples:
        return list(ranges), []
    est, hold = [], []
    left = want
    for a, b in reversed(ranges):
        n = b - a
        if left <= 0:
            est.insert(0, (a, b))
        elif n <= left:
            hold.insert(0, (a, b))
            left -= n
        else:
            est.insert(0, (a, b - left))
            hold.insert(0, (b - left, b))
            left = 0
    return est, hold


#: [s] windows of the outlier check, the factor over the median window RMS, rounds at most
OUTLIER_WINDOW_S = 5.0
OUTLIER_FACTOR = 3.0
OUTLIER_ROUNDS = 3
#: model simulations the whole thrust fit may spend (every start, the holdout fit and the
#: outlier refits together; a clean flight needs 100-600)
FIT_BUDGET = 3000


def outlier_windows(residuals: np.ndarray, ranges: list[tuple[int, int]], window: int,
                    factor: float = OUTLIER_FACTOR) -> list[tuple[int, int]]:
    """Windows of ``ranges`` whose residual RMS exceeds ``factor`` × the median window's.

    Parameters
    ----------
    residuals : ndarray
        The fit's residuals, the ranges' samples concatenated in order.
    ranges : list of (int, int)
        Grid index ranges ``[a, b)``.
    window : int [samples]
        Window length (a range's last window takes a remainder shorter than half of it).
    factor : float

    Returns
    -------
    list of (int, int)
        Grid index ranges of the outlying windows (none when there are under 4 windows).
    """
    wins, rms = [], []
    pos = 0
    for a, b in ranges:
        edges = list(range(a, b, window))
        if len(edges) > 1 and b - edges[-1] < window // 2:
            edges.pop()
        for w0, w1 in zip(edges, edges[1:] + [b]):
            r = residuals[pos + w0 - a:pos + w1 - a]
            wins.append((w0, w1))
            rms.append(float(np.sqrt(np.mean(r * r))))
        pos += b - a
    if len(wins) < 4:
        return []
    lim = factor * float(np.median(rms))
    return [w for w, v in zip(wins, rms) if v > lim]


def subtract_ranges(ranges: list[tuple[int, int]], cut: list[tuple[int, int]]
                    ) -> list[tuple[int, int]]:
    """``ranges`` less the sub-ranges ``cut`` (each inside one of them), in order."""
    out = []
    for a, b in ranges:
        pieces = [(a, b)]
        for c0, c1 in cut:
            nxt = []
            for p0, p1 in pieces:
                if c1 <= p0 or c0 >= p1:
                    nxt.append((p0, p1))
                    continue
                if c0 > p0:
                    nxt.append((p0, c0))
                if c1 < p1:
                    nxt.append((c1, p1))
            pieces = nxt
        out += pieces
    return out


def merge_ranges(ranges: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Sorted ranges with touching or overlapping ones joined."""
    out: list[tuple[int, int]] = []
    for a, b in sorted(ranges):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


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
            "band_hz": list(self.band_hz),
        }


def _initial_K_per_kg(sig: IdentSignals, segs: Segments) -> float:
    """The start of K per unit mass [m/s² per unit]: g / hover thrust, else the median
    ratio of the measured thrust to the setpoint."""
    rr = segs.ranges
    if segs.hover_thrust:
        return G_MPS2 / segs.hover_thrust
    u = np.concatenate([sig.thrust_sp[a:b] for a, b in rr])
    y = np.concatenate([sig.u4_per_kg_mps2[a:b] for a, b in rr])
    return float(np.median(y) / max(np.median(u), 1e-6))


def _filtered_result(fr: FitResult, raw, filt, lengths, x_scale, lower, upper,
                     banded: bool) -> FitResult:
    """``fr`` of a fit of the filtered residual ``filt(raw(x))`` with the covariance of
    :func:`hexaid.ident.fit.filtered_covariance`.  ``banded`` (a band without the mean):
    the offset (last parameter) is set to the mean unfiltered residual of the fitted
    model; its variance is that of a mean of samples correlated over the covariance's
    Bartlett window plus the band parameters' errors through it (the offset then carries
    K's error times the mean command: the band does not separate them)."""
    x = np.array(fr.x, dtype=np.float64)
    p = x.size
    free = list(range(p - 1)) if banded else list(range(p))
    if banded:
        x[-1] = 0.0
        x[-1] = float(np.mean(raw(x)))
    cov_f, lag, J = filtered_covariance(raw, x, filt, lengths, x_scale, lower, upper, free)
    cov = np.zeros((p, p))
    cov[np.ix_(free, free)] = cov_f
    if banded:
        # the offset is the mean residual of the fitted model: the mean of correlated noise,
        # and the errors of the band's parameters through it (a K error times the mean
        # command, mostly), d offset / d x = mean(J)
        r0 = raw(x)
        g = J.mean(axis=0)
        cov[-1, free] = cov[free, -1] = cov_f @ g
        cov[-1, -1] = float(np.var(r0)) * max(lag, 1) / r0.size + float(g @ cov_f @ g)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return dataclasses.replace(fr, x=x, cov=cov, std=std, lag=int(lag))


def _per_unit_mass_undone(fr: FitResult, m: float, fixed_K: bool) -> FitResult:
    """``fr`` of a fit on ``u4 / m`` in the units of ``u4``: the gain and the offset (first
    and last parameters of a fitted K), their covariance and the residuals times ``m``."""
    if m == 1.0 or fixed_K:
        return fr
    d = np.ones(fr.x.size)
    d[0] = d[-1] = m
    return dataclasses.replace(fr, x=fr.x * d, cov=fr.cov * np.outer(d, d), std=fr.std * d,
                               residuals=fr.residuals * m, cost=fr.cost * m * m)


def fit_thrust(sig: IdentSignals, segs: Segments, pid: PID | None,
               K_vehicle_n: float | None = None, holdout_fraction: float = 0.2,
               path: str | None = None, start: dict | None = None
               ) -> tuple[ThrustModel, FitResult]:
    """Fit the thrust model on the chosen segments.

    Parameters
    ----------
    sig : IdentSignals
    segs : Segments
    pid : PID or None
        The vehicle's thrust PID (eq. 15), or None for the open-loop P2DU model.
    K_vehicle_n : float, optional [N]
        The vehicle file's scale, reported beside the fitted K.
    holdout_fraction : float
        Share of the chosen samples held out for ``fit_percent_holdout``.
    path : str, optional
        Log named in errors.
    start : dict, optional
        The only starting values: ``T_th`` [s], ``zeta``, ``T_d`` [s] (any may be
        missing); default several starts (50 ms / 0.8, 20 ms / 0.6, 100 ms / 1.2) and the
        cross-correlation delay.

    Returns
    -------
    ThrustModel, FitResult
    """
    fs = sig.fs_hz
    fixed_K = sig.thrust_units == "N" and sig.mass_known
    # a fitted K runs per unit mass whatever the mass, then is scaled back: the optimiser's
    # steps are not scale-free, and the same flight gave T_th 11 ms without a mass and 4 ms
    # with one (sample_px4_events); now both give the same T_th, zeta and T_d
    m_fit = 1.0 if fixed_K else float(sig.mass_kg)
    y = sig.u4_n if fixed_K else sig.u4_per_kg_mps2
    ranges = segs.ranges
    if segs.n_samples < 3 * fs:
        raise InputError("cannot identify the thrust model: under 3 s of chosen data", path=path)
    u_sp = sig.thrust_sp
    f_acc = float(getattr(sig, "accel_filter_hz", 0.0) or 0.0)

    def unpack(x):
        if fixed_K:
            return 1.0, x[0], x[1], x[2], x[3]
        return x[0], x[1], x[2], x[3], x[4]

    def prediction(x):
        K, T, z, Td, b = unpack(x)
        num, den = thrust_tf(T, z, pid, f_acc)
        return num, den, Td, K, b

    # the compared band's lower edge [Hz]: the slow band holds what the rotor model does
    # not (module docstring); none on logs too slow to filter
    hp = None                   # first below 20 Hz, then in the band (below)
    # the upper edge: 20 Hz, or the setpoint's Nyquist frequency when it is logged slower
    # (above it the held setpoint carries only its own sampling images)
    top = min(LOWPASS_HZ, 0.5 * float(sig.rates_hz.get("thrust_sp", fs)))
    # a grid under 3x 20 Hz (slow IMU logs) is fitted unfiltered
    filtered = fs >= 3.0 * LOWPASS_HZ

    def band(x, lengths, edge):
        """``x`` (packed ``lengths``) filtered as the residual is compared."""
        return lowpass_packed(x, lengths, fs, top, highpass_hz=edge) if filtered else x

    def make_fun(rr):
        fun, _, lengths = packed_residuals(u_sp, y, fs, segs.runs, rr, prediction)
        edge = hp
        return (lambda x: band(fun(x), lengths, edge)), lengths

    def measured(rr):
        """The measured thrust on ``rr``, filtered as the residual is."""
        return band(np.concatenate([y[a:b] for a, b in rr]), [b - a for a, b in rr], hp)

    K0 = 1.0 if fixed_K else _initial_K_per_kg(sig, segs)
    # delay start: eq. 25 with a 50 ms, ζ = 0.8 model
    num0, den0 = thrust_tf(0.05, 0.8, pid, f_acc)
    nom0 = simulate_runs(num0, den0, sig.thrust_sp, fs, [(0, y.size, [])])
    Td0 = xcorr_lag_ranges_s(sig.thrust_sp, y, fs, ranges) - \
        xcorr_lag_ranges_s(sig.thrust_sp, nom0, fs, ranges)
    Td0 = float(np.clip(Td0 if np.isfinite(Td0) else 0.05, 0.0, 0.4))
    starts = []
    pairs = ((0.05, 0.8), (0.02, 0.6), (0.1, 1.2))
    if start:
        pairs = ((start.get("T_th", 0.05), start.get("zeta", 0.8)),)
        Td0 = float(start.get("T_d", Td0))
    for T0, z0 in pairs:
        x = [T0, z0, Td0, 0.0]
        starts.append(x if fixed_K else [K0] + x)
    lo = [1e-3, 0.05, 0.0, -np.inf]
    hi = [1.0, 5.0, 0.5, np.inf]
    offset_scale = max(0.01 * (sig.mass_kg if fixed_K else 1.0) * G_MPS2, 1e-3)
    scale = [0.05, 0.5, 0.05, offset_scale]
    if not fixed_K:
        lo, hi, scale = [1e-6] + lo, [np.inf] + hi, [max(K0, 1e-3) * 0.1] + scale
    def run(rr, starts, search: bool):
        """The holdout fit and the fit on all of ``rr``: (fit, holdout fit %)."""
        est, hold = split_holdout(rr, holdout_fraction, int(1.0 * fs))
        searched = search and coarse_ranges(est or rr, int(COARSE_S * fs)) is not None
        if searched:
            # a long log: the starts are searched on a spread subset, the fits below polish
            starts = coarse_starts(make_fun, starts, lo, hi, scale, est or rr,
                                   int(COARSE_S * fs), budget)
        pct_hold = float("nan")
        if hold:
            fun_e, len_e = make_fun(est)
            fe = output_error_fit(fun_e, starts, lo, hi, scale, len_e, budget=budget)
            fun_h, _ = make_fun(hold)
            y_h = measured(hold)
            pct_hold = fit_percent(y_h, y_h - fun_h(fe.x))
            starts = [list(fe.x)] + (starts[:1] if search and not searched else [])
        fun, lens = make_fun(rr)
        return output_error_fit(fun, starts, lo, hi, scale, lens, budget=budget), pct_hold

    budget = EvalBudget(FIT_BUDGET)
    fr, fit_pct_hold = run(ranges, starts, True)
    # windows the model cannot explain (an external force on the vehicle: u4 = -m f_z then
    # holds it too) are left out and the model refitted, a few rounds at most
    window = max(int(round(OUTLIER_WINDOW_S * fs)), 8)
    excluded: list[tuple[int, int]] = []
    for _round in range(OUTLIER_ROUNDS):
        if budget.spent:
            break
        bad = outlier_windows(fr.residuals, ranges, window)
        kept = subtract_ranges(ranges, bad)
        if not bad or sum(b - a for a, b in kept) < 3 * fs:
            break
        excluded += bad
        ranges = kept
        fr, fit_pct_hold = run(ranges, [list(fr.x)], False)
    if filtered and top >= 3.0 * HIGHPASS_HZ and not budget.spent:
        # the fit below 20 Hz anchors K and the lag (the band alone has local minima far
        # from the answer, e.g. a large delay with a small K); from it, the fit in the band
        hp = HIGHPASS_HZ
        fr, fit_pct_hold = run(ranges, [list(fr.x)], False)
    idx = np.concatenate([np.arange(a, b) for a, b in ranges])
    y_f = measured(ranges)
    fit_pct = fit_percent(y_f, y_f - fr.residuals)
    if filtered:
        # the intervals of the filtered fit (module docstring): its estimating equations
        # on the unfiltered residual, not Newey-West on the filtered one
        raw, _, lens = packed_residuals(u_sp, y, fs, segs.runs, ranges, prediction)
        edge = hp

        def filt(v):
            return band(v, lens, edge)
        fr = _filtered_result(fr, raw, filt, lens, scale, lo, hi, banded=hp is not None)
    fr = _per_unit_mass_undone(fr, m_fit, fixed_K)
    K, T, z, Td, b = unpack(fr.x)
    names = ("T_th", "zeta", "T_d", "offset") if fixed_K else ("K", "T_th", "zeta", "T_d", "offset")
    ci = {n: (float(v - Z95 * s), float(v + Z95 * s)) for n, v, s in zip(names, fr.x, fr.std)}
    if fixed_K:
        ci["K"] = (1.0, 1.0)
    K_hover = None
    hover = segs.hover_thrust if sig.thrust_units != "N" and segs.hover_source != "m g" else None
    if hover:
        K_hover = sig.mass_kg * G_MPS2 / hover
    model = ThrustModel(
        K=float(K), T_th_s=float(T), zeta=float(z), T_d_s=float(Td), offset_n=float(b),
        fit_percent=fit_pct,
        fit_percent_holdout=fit_pct_hold, ci95=ci, ci_method=CI_METHOD,
        structure="p2du" if pid is None else "eq15", pid=pid, K_fitted=not fixed_K,
        K_hover_n=K_hover, hover_thrust=hover, hover_source=segs.hover_source if hover else "",
        K_vehicle_n=K_vehicle_n, residual_rms_n=float(np.sqrt(np.mean(fr.residuals ** 2))),
        n_samples=int(idx.size), lag_samples=fr.lag, param_names=names, cov=fr.cov,
        excluded_s=[(float(sig.t_s[a]), float(sig.t_s[b - 1] + 1.0 / fs))
                    for a, b in merge_ranges(excluded)],
        ranges=tuple(ranges), mass_kg=sig.mass_kg if sig.mass_known else None,
        converged=bool(fr.success), accel_filter_hz=f_acc,
        band_hz=(hp, top) if hp is not None else ((0.0, top) if filtered else (0.0, fs / 2.0)),
    )
    return model, fr
