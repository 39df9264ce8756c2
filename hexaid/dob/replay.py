"""Open-loop replay of the paper's acceleration DOB over recorded data (section IV).

Both estimates of DESIGN.md, in m/s² in the earth frame (NED); force = ``m d̂``:

``dob`` (default)
    ``r̂ = G⁻¹(q, Q u4_d)(a - g Z_e)`` from the *measured* specific force and attitude
    (``a - g Z_e = R(q) f``), then ``d̂ = G(q, Q u4_d) (Q Λ_n⁻¹ r̂ - Q r_d)`` per channel
    ``[φ, θ, u4]``, with the sign-corrected small-angle G of :mod:`hexaid.core.frames`
    (the paper's eq. 4/6/7 print the opposite lateral sign) and the Q-filtered thrust
    command as G's thrust gain.  This is what the online DOB of Fig. 4 computes,
    including its error ``G Q (e^{-sT_d} - 1) r_d`` from the unmodelled delay.
``force`` (offline only)
    ``d̂_f = Q (a - g Z_e - R(q) [0, 0, -û4]^T / m)`` with ``û4 = e^{-s T_d} Λ_n,t u4_d``:
    the residual of the measured acceleration against the identified plant.

Discretisation (``discretisation=``):

``"exact"`` (default)
    Every filter is applied in the frequency domain with its continuous response
    (:mod:`hexaid.dob.freqfilter`): the discrete response equals ``Q Λ_n⁻¹(jω)`` up to
    the Nyquist frequency, the delay ``e^{-sT_d}`` is exact at any fraction of a sample,
    and each filter starts in the steady state of the first sample.
``"online"``
    The causal filters of :class:`hexaid.dob.discrete.OnlineDob` (Tustin for
    ``Q Λ_n⁻¹``, ZOH for ``Q`` on the command path), to reproduce a logged online d̂.
"""

from __future__ import annotations

import copy
import dataclasses
import weakref
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from hexaid.core.frames import G_MPS2, accel_from_attitude_thrust, g_terms, g_times
from hexaid.core.memo import kept
from hexaid.core.models import (
    check_q_lambda_proper,
    coefficients,
    nominal_thrust_coeffs,
    qfilter_coeffs,
    vehicle_attitude_coeffs,
)
from hexaid.core.rotations import (
    norm_last,
    quat_to_body_z,
    quat_to_euler,
    quat_to_roll_pitch,
    rotate_body_to_earth,
)
from hexaid.dob.discrete import discretise, q_over_lambda
from hexaid.dob.freqfilter import FrequencyGrid, settling_time_s, tf_response
from hexaid.errors import InputError, MissingSignalError, notice
from hexaid.io.flight import Channel, Flight
from hexaid.io.rates import HOLD_TOLERANCE, grid_rate_hz, held_index
from hexaid.io.vehicle import Vehicle
from hexaid.parallel import by_rows, in_thread

__all__ = ["ReplayInputs", "Replay", "prepare_inputs", "resample_inputs", "replay",
           "with_setpoint_check", "MODES", "DISCRETISATIONS", "TABLE_COLUMNS", "COLUMN_UNITS",
           "column_unit"]

MODES = ("dob", "force")
DISCRETISATIONS = ("exact", "online")
#: the column sets of :meth:`Replay.table`
TABLE_COLUMNS = ("contract", "all")
#: column-name prefix of :meth:`Replay.table` -> (unit, meaning); ``*`` is the axis n/e/d
COLUMN_UNITS: dict[str, tuple[str, str]] = {
    "t": ("s", "log time since the log's start"),
    "d_": ("m/s^2", "estimated disturbance d̂, NED axis *"),
    "f_": ("N", "estimated force m d̂, NED axis *"),
    "cmd_dob_": ("m/s^2", "compensated acceleration command ẍ_d - d̂, NED axis *"),
    "cmd_": ("m/s^2", "acceleration command of the position controller ẍ_d, NED axis *"),
}


def column_unit(name: str) -> tuple[str, str]:
    """``(unit, meaning)`` of a column of :meth:`Replay.table` (``d_n@tau=0.1`` included)."""
    base, _, tau = name.partition("@tau=")
    for prefix in sorted(COLUMN_UNITS, key=len, reverse=True):
        if base == prefix or (prefix.endswith("_") and base.startswith(prefix)):
            unit, meaning = COLUMN_UNITS[prefix]
            meaning = meaning.replace("*", base[len(prefix):])
            return unit, meaning + (f", Q-filter tau {tau} s" if tau else "")
    raise KeyError(name)


@dataclass(frozen=True)
class ReplayInputs:
    """The recorded signals on one uniform grid at the IMU rate (time first).

    Attributes
    ----------
    t_s : (N,) [s]
    fs_hz : float [Hz]
    specific_force : (N, 3) or None [m/s², body FRD]
        None when :func:`resample_inputs` was asked not to keep it (no replay reads it).
    quat : (N, 4) measured attitude [w, x, y, z]
    euler_rad : (N, 3) its ZYX Euler angles [φ, θ, ψ]
    accel_minus_g : (N, 3) ``a - g Z_e = R(q) f`` [m/s², NED]
    r_d : (N, 3) command ``[φ_d, θ_d, u4_d]`` [rad, rad, N] (held between setpoint samples)
    quat_sp : (N, 4) attitude setpoint
    accel_sp : (N, 3) or None  applied acceleration setpoint [m/s², NED]
    accel_sp_source : str
    thrust_scale_n : float [N per unit]  (1 when the setpoint is in newtons)
    thrust_scale_source : str
    """

    t_s: np.ndarray
    fs_hz: float
    specific_force: np.ndarray | None
    quat: np.ndarray
    euler_rad: np.ndarray
    accel_minus_g: np.ndarray
    r_d: np.ndarray
    quat_sp: np.ndarray
    accel_sp: np.ndarray | None
    accel_sp_source: str
    thrust_scale_n: float
    thrust_scale_source: str


@dataclass(frozen=True)
class Replay:
    """d̂(t) for one or more τ.

    Attributes
    ----------
    t_s : (N,) [s] since the log's start
    tau_s : tuple of float [s]
    mode : str  ``"dob"`` or ``"force"``
    discretisation : str
    d_hat_mps2 : (n_tau, N, 3) [m/s², NED]
    mass_kg : float or None [kg]
        None when unknown (d̂ is per unit mass anyway; forces need it).
    accel_cmd_mps2 : (N, 3) or None  command before compensation ẍ_d [m/s², NED]
    accel_cmd_dob_mps2 : (n_tau, N, 3) or None  compensated command ẍ_d - d̂ (None without
        a setpoint, or when not asked for: :func:`replay`'s ``compensated_command``)
    inputs : ReplayInputs
    consistency : dict  the acceleration setpoint against the attitude/thrust setpoints
    notes : list of str  what was assumed or identified on the way
    warnings : list of str
    """

    t_s: np.ndarray
    tau_s: tuple[float, ...]
    mode: str
    discretisation: str
    d_hat_mps2: np.ndarray
    mass_kg: float | None
    accel_cmd_mps2: np.ndarray | None
    accel_cmd_dob_mps2: np.ndarray | None
    inputs: ReplayInputs
    consistency: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def force_n(self) -> np.ndarray:
        """``m d̂`` [N, NED], shape (n_tau, N, 3) (NaN when the mass is unknown)."""
        return (np.nan if self.mass_kg is None else self.mass_kg) * self.d_hat_mps2

    def index_of(self, tau_s: float) -> int:
        """Index of ``tau_s`` in :attr:`tau_s`."""
        for i, t in enumerate(self.tau_s):
            if np.isclose(t, tau_s):
                return i
        raise InputError(f"tau_s={tau_s} was not replayed (have {list(self.tau_s)})")

    def table(self, columns: str = "all") -> dict[str, np.ndarray]:
        """The d̂ time series as named columns (:data:`COLUMN_UNITS` gives their units).

        Parameters
        ----------
        columns : {"contract", "all"}
            ``"contract"``: DESIGN.md's ``t, d_n, d_e, d_d`` (first τ), then ``d_n@tau=...``
            columns for further τ; ``"all"``: also ``f_n, f_e, f_d`` [N] and the commands
            ``cmd_*`` / ``cmd_dob_*`` [m/s²], in :meth:`to_pandas`'s order.

        Returns
        -------
        dict
            column name -> (N,) float64 array (views of this replay's arrays).
        """
        if columns not in TABLE_COLUMNS:
            raise InputError(f"columns={columns!r}: choose from {', '.join(TABLE_COLUMNS)}")
        cols: dict[str, np.ndarray] = {"t": self.t_s}
        for k, ax in enumerate("ned"):
            cols[f"d_{ax}"] = self.d_hat_mps2[0, :, k]
        if columns == "all":
            for k, ax in enumerate("ned"):
                cols[f"f_{ax}"] = self.force_n[0, :, k]
            if self.accel_cmd_mps2 is not None:
                for k, ax in enumerate("ned"):
                    cols[f"cmd_{ax}"] = self.accel_cmd_mps2[:, k]
            if self.accel_cmd_dob_mps2 is not None:
                for k, ax in enumerate("ned"):
                    cols[f"cmd_dob_{ax}"] = self.accel_cmd_dob_mps2[0, :, k]
        for i, tau in enumerate(self.tau_s[1:], start=1):
            for k, ax in enumerate("ned"):
                cols[f"d_{ax}@tau={tau:g}"] = self.d_hat_mps2[i, :, k]
        return cols

    def to_pandas(self):
        """The ``"all"`` table as a DataFrame indexed by ``t_s`` [s since the log's start],
        as every ``to_pandas`` of hexaid's time series: columns ``d_n, d_e, d_d`` [m/s²]
        (first τ), ``f_n, f_e, f_d`` [N], the commands ``cmd_*``, ``cmd_dob_*`` [m/s²] and
        ``d_n@tau=...`` for further τ.  (The CSV of ``hexaid replay --out`` keeps the
        contract's column ``t``: :meth:`table`.)"""
        import pandas as pd

        cols = self.table("all")
        t = cols.pop("t")
        return pd.DataFrame(cols, index=pd.Index(t, name="t_s"))


def _held(ch: Channel, t_s: np.ndarray) -> np.ndarray:
    """Zero-order hold of a setpoint channel onto ``t_s``: the index of the last sample at
    or before t, within :data:`~hexaid.io.rates.HOLD_TOLERANCE` of the grid period."""
    dt = float(t_s[1] - t_s[0]) if t_s.size > 1 else 0.0
    return held_index(ch.t_s, t_s, max(HOLD_TOLERANCE * dt, 1e-9))


def _hold(ch: Channel, t_s: np.ndarray) -> np.ndarray:
    """The channel's values held onto ``t_s`` (:func:`_held`)."""
    return ch.values[_held(ch, t_s)]


def thrust_scale(flight: Flight, vehicle: Vehicle) -> tuple[float, str]:
    """Newtons per unit of normalised thrust setpoint, in DESIGN.md's order of sources.

    With an unknown mass: m/s² per unit (the replay then runs per unit mass, ``m = 1``).
    The source says "vehicle file" unless :func:`hexaid.dob.complete_vehicle` identified
    the scale (``vehicle.model_sources["thrust_scale"]``).
    """
    ch = flight.channel("thrust_sp")
    m = vehicle.mass_kg
    if ch.units == "N":
        if m is None:
            raise InputError("the thrust setpoint is in newtons: the replay needs the mass "
                             "(--mass-kg KG)", path=flight.path)
        return 1.0, "setpoint already in newtons"
    identified = vehicle.model_sources.get("thrust_scale")     # set by complete_vehicle
    if m is not None and vehicle.thrust_scale_n is not None:
        return float(vehicle.thrust_scale_n), identified or "vehicle file thrust.scale_N"
    if vehicle.thrust_scale_mps2 is not None:
        return ((m or 1.0) * float(vehicle.thrust_scale_mps2),
                identified or "vehicle file thrust.scale_mps2")
    if flight.has("hover_thrust"):
        h = float(np.median(flight.channel("hover_thrust").values))
        if 0.05 < h < 1.0:
            return (m or 1.0) * G_MPS2 / h, f"log hover_thrust_estimate ({h:.3f})"
    raise MissingSignalError(
        "cannot convert the normalised thrust setpoint to newtons: no thrust.scale_N in the "
        "vehicle file and no hover_thrust_estimate in the log (run hexaid ident first)",
        path=flight.path)


def resample_inputs(flight: Flight, rate_hz: float | None = None, t0_s: float | None = None,
                    t1_s: float | None = None, specific_force: bool = True) -> ReplayInputs:
    """The part of :func:`prepare_inputs` that needs no vehicle: the recorded signals on the
    uniform grid at the IMU rate, with the thrust command ``r_d[:, 2]`` the unscaled
    setpoint (``thrust_scale_n`` NaN).

    With ``specific_force`` False the inputs' ``specific_force`` is None: neither the
    replays nor the report's clock alignment read it (they read ``accel_minus_g``, made
    from it), and an hour's flight then holds 21.6 MB less, which is neither kept nor
    sent to the report's worker (issue 18).  The other arrays are the same.

    :func:`prepare_inputs` with ``resampled=`` this scales it by the vehicle's thrust scale:
    the result equals ``prepare_inputs(flight, vehicle, rate_hz, t0_s, t1_s)`` bit for bit,
    so one resampling can serve several vehicles (the report resamples once for the clock
    alignment, which needs no vehicle, and the replays after the identification).
    """
    acc = flight.channel("accel")
    att = flight.channel("attitude")
    asp = flight.channel("attitude_sp")
    tsp = flight.channel("thrust_sp")
    fs = float(rate_hz or grid_rate_hz(acc.rate_hz))
    lo = max(acc.t_s[0], att.t_s[0], asp.t_s[0], tsp.t_s[0])
    hi = min(acc.t_s[-1], att.t_s[-1], asp.t_s[-1], tsp.t_s[-1])
    if t0_s is not None:
        lo = max(lo, t0_s)
    if t1_s is not None:
        hi = min(hi, t1_s)
    n = int(np.floor((hi - lo) * fs + 1e-6)) + 1
    if n < int(2 * fs):
        raise MissingSignalError(
            f"the IMU, attitude and setpoint channels overlap for only {max(hi - lo, 0):.2f} s",
            path=flight.path)
    t = lo + np.arange(n) / fs

    def setpoints():
        at = _held(asp, t)
        q_sp = by_rows(lambda q: q / norm_last(q, keepdims=True), asp.values[at], jobs=1)
        r_d = np.empty((n, 3))
        r_d[:, :2] = by_rows(quat_to_roll_pitch, q_sp, jobs=1)
        # the thrust setpoint usually comes with the attitude setpoint (the same stamps)
        same = tsp.t_s.shape == asp.t_s.shape and np.array_equal(tsp.t_s, asp.t_s)
        r_d[:, 2] = tsp.values[at if same else _held(tsp, t)]
        for name in ("accel_sp_dob", "accel_sp"):
            if flight.has(name):
                return q_sp, r_d, flight.channel(name).interp(t), flight.channel(name).source
        return q_sp, r_d, None, ""

    # the setpoints beside the measurements (numpy's loops release the GIL): the same arrays
    wait = in_thread(setpoints)
    f = acc.interp(t)
    q = att.interp(t)
    a_minus_g = by_rows(rotate_body_to_earth, q, f)
    euler = by_rows(quat_to_euler, q)
    q_sp, r_d, accel_sp, acc_src = wait()
    return ReplayInputs(t_s=t, fs_hz=fs, specific_force=f if specific_force else None,
                        quat=q, euler_rad=euler,
                        accel_minus_g=a_minus_g, r_d=r_d, quat_sp=q_sp, accel_sp=accel_sp,
                        accel_sp_source=acc_src, thrust_scale_n=float("nan"),
                        thrust_scale_source="unscaled (resample_inputs)")


def prepare_inputs(flight: Flight, vehicle: Vehicle, rate_hz: float | None = None,
                   t0_s: float | None = None, t1_s: float | None = None,
                   resampled: ReplayInputs | None = None) -> ReplayInputs:
    """Resample the recorded signals onto a uniform grid at the IMU rate, the thrust
    command in newtons (:func:`thrust_scale`).

    ``resampled`` (:func:`resample_inputs` of this flight with these ``rate_hz``, ``t0_s``,
    ``t1_s``) is reused instead of resampling again: only the thrust command is scaled.
    """
    base = resampled if resampled is not None else resample_inputs(flight, rate_hz, t0_s, t1_s)
    if base.thrust_scale_n == base.thrust_scale_n:     # not NaN: already scaled
        raise ValueError("prepare_inputs: resampled= must come from resample_inputs")
    scale, src = thrust_scale(flight, vehicle)
    r_d = base.r_d.copy()
    r_d[:, 2] = scale * base.r_d[:, 2]
    return dataclasses.replace(base, r_d=r_d, thrust_scale_n=scale, thrust_scale_source=src)


#: what the replays of one :class:`ReplayInputs` share (the report's ``dob`` and ``force``
#: replays: their frequency grid, the filters' responses on it, the thrust command's
#: spectrum and the setpoints' consistency), by the inputs' id, dropped with the inputs
_SHARED: dict[int, dict] = {}


def _shared(inp: ReplayInputs) -> dict:
    """The memo of the replays of ``inp`` (:data:`_SHARED`): each value is computed once
    for these inputs and the same key, with the same values as computed again (the
    inputs are frozen and their arrays never changed in place)."""
    key = id(inp)
    memo = _SHARED.get(key)
    if memo is None:
        memo = _SHARED[key] = {}
        weakref.finalize(inp, _SHARED.pop, key, None)
    return memo


def _vehicle_models(vehicle: Vehicle):
    att = {ax: vehicle_attitude_coeffs(vehicle, ax) for ax in ("roll", "pitch")}
    missing = [k for k, v in (("attitude.roll", att["roll"]), ("attitude.pitch", att["pitch"]),
                              ("thrust.T_th", vehicle.T_th_s), ("thrust.zeta", vehicle.zeta))
               if v is None]
    if missing:
        raise InputError(f"the vehicle file lacks {', '.join(missing)} (identify them first)",
                         path=vehicle.source)
    return (att["roll"], att["pitch"],
            nominal_thrust_coeffs(vehicle.T_th_s, vehicle.zeta, vehicle.thrust_pid))


def replay(flight: Flight, vehicle: Vehicle, tau_s: float | Sequence[float] | None = None,
           mode: str = "dob", discretisation: str = "exact",
           inputs: ReplayInputs | None = None, compensated_command: bool = True,
           setpoint_check: bool = True, jobs: int | None = None) -> Replay:
    """Run the DOB open-loop over a recorded flight.

    Parameters
    ----------
    flight : Flight
        Needs ``accel``, ``attitude``, ``attitude_sp``, ``thrust_sp``.
    vehicle : Vehicle
        Mass, inertia, attitude PIDs, thrust model (``T_th``, ``zeta``, thrust PID),
        ``scale_N`` (or a hover-thrust estimate in the log); ``delays.thrust`` for
        ``mode="force"``.  :func:`hexaid.dob.complete_vehicle` fills gaps by identification.
    tau_s : float or sequence of float [s]
        Q-filter τ values (default the vehicle's ``dob.tau``), all in one pass.
    mode : ``"dob"`` or ``"force"``
    discretisation : ``"exact"`` or ``"online"`` (module docstring)
    inputs : ReplayInputs, optional
        Pre-resampled inputs (to share them between modes).
    compensated_command : bool
        Whether to make ``accel_cmd_dob_mps2`` (ẍ_d - d̂, as large as d̂: 21.6 MB on an
        hour's flight); False leaves it None (the report draws only the ``dob`` replay's).
    setpoint_check : bool
        Whether to compare the acceleration setpoint with the attitude and thrust setpoints
        (``consistency`` and its warning; some 0.1 CPU-s on an hour's flight); False leaves
        ``consistency`` empty and the warning out, and :func:`with_setpoint_check` adds both
        later (the report's worker replays ``dob`` without it: its process checks the
        setpoints once for both replays, issue 18).
    jobs : int, optional
        Threads for the work made beside each other (the setpoints' check beside the
        filters, the columns' filters, the halves of the row-wise work; default
        :func:`hexaid.parallel.default_jobs`); 1 makes all of it in this thread, the same
        values (the report does so where its other process is busy meanwhile: a thread
        then saves no time and costs CPU, its fresh memory above all).
    """
    if mode not in MODES:
        raise InputError(f"mode={mode!r} must be one of {', '.join(MODES)}")
    if discretisation not in DISCRETISATIONS:
        raise InputError(f"discretisation={discretisation!r} must be one of "
                         f"{', '.join(DISCRETISATIONS)}")
    taus = (vehicle.tau_s,) if tau_s is None else tuple(np.atleast_1d(tau_s).astype(float))
    for tau in taus:
        if not tau > 0:
            raise InputError(f"tau={tau} must be positive")
    inp = inputs or prepare_inputs(flight, vehicle)
    lam = _vehicle_models(vehicle)
    m = vehicle.mass_kg if vehicle.mass_kg is not None else 1.0     # per unit mass
    notes: list[str] = []
    warnings: list[str] = []
    if mode == "force" and "thrust" not in vehicle.delays_s:
        raise InputError("mode 'force' needs the thrust delay ([delays] thrust) of the vehicle",
                         path=vehicle.source)
    per_tau: list[np.ndarray] = []     # d̂ (N, 3) of each τ
    grid = None
    memo = _shared(inp)
    if discretisation == "exact":
        pad = settling_time_s([*lam, *((den, num) for num, den in lam),
                               *(qfilter_coeffs(tau, vehicle.q_a) for tau in taus)])
        grid = kept(memo, ("grid", pad),
                     lambda: FrequencyGrid(inp.t_s.size, inp.fs_hz, pad))
    # beside the filters
    consistency = (in_thread(lambda: _kept_consistency(memo, inp, m), jobs) if setpoint_check
                   else dict)
    for tau in taus:
        Q = qfilter_coeffs(tau, vehicle.q_a)
        for name, lam_i in zip(("roll", "pitch", "thrust"), lam):
            check_q_lambda_proper(Q, lam_i, name)
        if mode == "dob":
            per_tau.append(_dob_exact(inp, Q, lam, m, grid, memo, jobs) if grid is not None
                           else _dob_online(inp, Q, lam, m))
        else:
            per_tau.append(_force(inp, Q, lam[2], vehicle.delays_s["thrust"], m, grid, memo,
                                  jobs))
    # one τ: its array itself (a view), not a copy of 21.6 MB on an hour's flight
    d_hat = per_tau[0][None] if len(per_tau) == 1 else np.stack(per_tau)
    if mode == "force" and discretisation == "online":
        notes.append("force mode is always filtered exactly in the frequency domain")
    consistency = copy.deepcopy(consistency())     # each replay its own
    warnings += _setpoint_warnings(inp, consistency)
    cmd = inp.accel_sp
    cmd_dob = None
    if cmd is not None and compensated_command:
        cmd_dob = cmd[None, :, :] - d_hat
    unit = "N/unit" if vehicle.mass_kg is not None else "m/s² per unit (mass unknown)"
    notes.append(f"thrust scale {inp.thrust_scale_n:.3f} {unit} ({inp.thrust_scale_source})")
    return Replay(t_s=inp.t_s, tau_s=taus, mode=mode, discretisation=discretisation,
                  d_hat_mps2=d_hat, mass_kg=vehicle.mass_kg, accel_cmd_mps2=cmd, accel_cmd_dob_mps2=cmd_dob,
                  inputs=inp, consistency=consistency, notes=notes, warnings=warnings)


def with_setpoint_check(rep: Replay) -> Replay:
    """``rep``, made with ``replay(..., setpoint_check=False)``, with the setpoints'
    ``consistency`` and its warning (first in ``warnings``) as :func:`replay` gives them by
    default: the same values, computed once for its inputs and mass (a replay of the same
    inputs, before or after, checks them no more)."""
    inp = rep.inputs
    if inp is None:
        raise ValueError("with_setpoint_check: the replay has no inputs")
    m = rep.mass_kg if rep.mass_kg is not None else 1.0
    consistency = copy.deepcopy(_kept_consistency(_shared(inp), inp, m))
    return dataclasses.replace(rep, consistency=consistency,
                               warnings=_setpoint_warnings(inp, consistency) + rep.warnings)


def _kept_consistency(memo: dict, inp: ReplayInputs, m: float) -> dict:
    """:func:`_consistency` of ``inp`` for the mass ``m`` [kg], once per inputs (``memo``)."""
    return kept(memo, ("consistency", m), lambda: _consistency(inp, m))


def _setpoint_warnings(inp: ReplayInputs, consistency: dict) -> list[str]:
    """The warning of an inconsistent acceleration setpoint (``consistency`` of
    :func:`_consistency`), or none."""
    if not consistency or consistency["rms_mps2"] <= 0.5:
        return []
    return [notice(
        "setpoints-inconsistent",
        f"the acceleration setpoint ({inp.accel_sp_source}) differs from the one implied by "
        f"the attitude and thrust setpoints by {consistency['rms_mps2']:.2f} m/s² RMS "
        "(excitation injected after the position controller, or another frame/convention)",
        stacklevel=4)]


def _response(memo: dict, grid: FrequencyGrid, sys) -> np.ndarray:
    """:func:`~hexaid.dob.freqfilter.tf_response` of ``sys`` on ``grid``, once per
    coefficients (the ``dob`` and ``force`` replays both filter by Q and Λ_n,t)."""
    num, den = coefficients(sys)
    key = ("response", id(grid), tuple(np.ravel(num).tolist()), tuple(np.ravel(den).tolist()))
    return kept(memo, key, lambda: tf_response(sys, grid.omega))


def _thrust_spectrum(memo: dict, grid: FrequencyGrid, inp: ReplayInputs) -> np.ndarray:
    """``grid.forward`` of the thrust command ``r_d[:, 2]``, once (both replays filter it)."""
    return kept(memo, ("thrust spectrum", id(grid)), lambda: grid.forward(inp.r_d[:, 2]))


def _dob_exact(inp: ReplayInputs, Q, lam, m: float, grid: FrequencyGrid,
               memo: dict | None = None, jobs: int | None = None) -> np.ndarray:
    memo = {} if memo is None else memo
    Hq = _response(memo, grid, Q)
    # G's attitude terms and the filters Q Λ_n⁻¹ beside the filtering of the commands
    later = in_thread(lambda: (g_terms(inp.euler_rad), _q_over_lambda(memo, grid, Hq, lam)),
                      jobs)
    spare: list[np.ndarray] = []                        # spectra reused by both filterings
    q_rd = _by_columns(grid, inp.r_d, [Hq] * 3,         # Q r_d, (N, 3)
                       {2: lambda: _thrust_spectrum(memo, grid, inp)}, spare, jobs)
    u_gain = q_rd[:, 2]                                 # Q u4_d [N]
    _check_gain(u_gain)
    terms, H = later()
    r_hat = by_rows(lambda sp, cp, cc, u, v: g_times((sp, cp, cc), u, m, v, inverse=True),
                    *terms, u_gain, inp.accel_minus_g, jobs=jobs)
    y1 = _by_columns(grid, r_hat, H, spare=spare, jobs=jobs)    # Q Λ_n⁻¹ r̂ per axis
    del r_hat, spare                                    # (not fresh memory for d̂)
    y1 -= q_rd                                          # (in place: y1 is not used again)
    return by_rows(lambda sp, cp, cc, u, v: g_times((sp, cp, cc), u, m, v),
                   *terms, u_gain, y1, jobs=jobs)


def _q_over_lambda(memo: dict, grid: FrequencyGrid, Hq: np.ndarray, lam) -> list[np.ndarray]:
    """``Q Λ_n⁻¹(jω)`` of each axis on ``grid`` (``Hq`` is Q's response), the array of an
    earlier axis with the same Λ_n (roll and pitch, usually) given again instead of
    divided again: the same values."""
    out: list[np.ndarray] = []
    for k, lam_k in enumerate(lam):
        H_lam = _response(memo, grid, lam_k)       # the same array for the same coefficients
        same = [j for j in range(k) if _response(memo, grid, lam[j]) is H_lam]
        out.append(out[same[0]] if same else Hq / H_lam)
    return out


def _by_columns(grid: FrequencyGrid, x: np.ndarray, H: list[np.ndarray],
                spectra: dict | None = None, spare: list[np.ndarray] | None = None,
                jobs: int | None = None) -> np.ndarray:
    """``grid.apply(grid.forward(x), np.stack(H, axis=1))`` of a (N, 3) record, column by
    column (the last one in a thread: numpy's FFT releases the GIL); the same values (each
    column is transformed on its own there too).  ``spectra`` gives the forward transform
    of some columns (column: function without arguments), made elsewhere.  ``spare``
    holds spectrum arrays free for reuse (taken and given back by each column: one per
    thread at a time), for the calls that share it: the same values as new arrays, without
    a fresh 7.5 MB array for each column of an hour's flight (issue 18).  ``jobs`` as for
    :func:`hexaid.parallel.in_thread` (1: every column in this thread)."""
    out = np.empty((grid.n, x.shape[1]))
    spectra = spectra or {}
    spare = [] if spare is None else spare

    def column(k: int) -> None:
        if k in spectra:                    # kept for others: not overwritten
            out[:, k] = grid.apply(spectra[k](), H[k])
            return
        try:
            buf = spare.pop()               # atomic: each thread its own array
        except IndexError:
            buf = np.empty(grid.length // 2 + 1, dtype=complex)
        out[:, k] = grid.apply(grid.forward(x[:, k], out=buf), H[k], overwrite=True)
        spare.append(buf)

    last = in_thread(lambda: column(x.shape[1] - 1), jobs)
    for k in range(x.shape[1] - 1):
        column(k)
    last()
    return out


def _dob_online(inp: ReplayInputs, Q, lam, m: float) -> np.ndarray:
    from scipy import signal

    fs = inp.fs_hz
    q_rd = np.empty_like(inp.r_d)
    zq = discretise(Q, fs, "zoh")
    bq, aq = signal.ss2tf(zq.A, zq.B[:, None], zq.C[None, :], np.array([[zq.D]]))
    bq = bq[0]
    for k in range(3):
        zi = signal.lfilter_zi(bq, aq) * inp.r_d[0, k]
        q_rd[:, k] = signal.lfilter(bq, aq, inp.r_d[:, k], zi=zi)[0]
    # the online filter outputs Q r_d before this step's command enters: shift by one
    q_rd = np.vstack([q_rd[:1], q_rd[:-1]])
    u_gain = q_rd[:, 2]
    _check_gain(u_gain)
    terms = g_terms(inp.euler_rad)
    r_hat = g_times(terms, u_gain, m, inp.accel_minus_g, inverse=True)
    y1 = np.empty_like(r_hat)
    for k in range(3):
        zf = discretise(q_over_lambda(Q, lam[k]), fs, "bilinear")
        b, a = signal.ss2tf(zf.A, zf.B[:, None], zf.C[None, :], np.array([[zf.D]]))
        zi = signal.lfilter_zi(b[0], a) * r_hat[0, k]
        y1[:, k] = signal.lfilter(b[0], a, r_hat[:, k], zi=zi)[0]
    return g_times(terms, u_gain, m, y1 - q_rd)


def _force(inp: ReplayInputs, Q, lam_t, T_d: float, m: float, grid: FrequencyGrid | None,
           memo: dict | None = None, jobs: int | None = None) -> np.ndarray:
    if grid is None:        # a grid of its own: nothing shared (the memo's keys are its grid's)
        grid = FrequencyGrid(inp.t_s.size, inp.fs_hz, settling_time_s([lam_t, Q]))
        memo = None
    memo = {} if memo is None else memo
    w = grid.omega
    u4_hat = grid.apply(_thrust_spectrum(memo, grid, inp),
                        np.exp(-1j * w * T_d) * _response(memo, grid, lam_t))

    def residual(q, u4, a_minus_g):         # a - g Z_e - R(q) [0, 0, -û4]^T / m, row by row
        thrust_acc = np.negative(z := quat_to_body_z(q), out=z)
        thrust_acc *= (u4 / m)[:, None]                 # R [0, 0, -û4]^T / m (in place)
        return np.subtract(a_minus_g, thrust_acc, out=thrust_acc)

    # in cache-sized blocks, and Q column by column: the values of the whole arrays
    resid = by_rows(residual, inp.quat, u4_hat, inp.accel_minus_g, jobs=jobs)
    return _by_columns(grid, resid, [_response(memo, grid, Q)] * 3, jobs=jobs)


def _check_gain(u_gain: np.ndarray) -> None:
    if np.any(u_gain <= 0.05 * np.median(u_gain)):
        raise MissingSignalError("the filtered thrust command falls to zero (on the ground or "
                                 "disarmed): replay needs an in-air segment")


def _consistency(inp: ReplayInputs, m: float) -> dict:
    """The acceleration setpoint against ``R(q_d)[0,0,-u4_d]/m + g Z_e``."""
    if inp.accel_sp is None:
        return {}

    def difference(q_sp, u4, accel_sp):         # row by row (by_rows: in cache-sized blocks)
        return accel_sp - accel_from_attitude_thrust(q_sp, u4, m)

    diff = by_rows(difference, inp.quat_sp, inp.r_d[:, 2], inp.accel_sp, jobs=1)
    if np.isfinite(np.sum(diff)):               # all finite (NaN and inf propagate)
        rms_axes = np.sqrt(np.mean(diff ** 2, axis=0))
    else:
        ok = np.all(np.isfinite(diff), axis=1)
        if not ok.any():
            return {}
        rms_axes = np.sqrt(np.mean(diff[ok] ** 2, axis=0))
    return {"source": inp.accel_sp_source, "rms_mps2": float(np.sqrt(np.sum(rms_axes ** 2))),
            "rms_axes_mps2": rms_axes.tolist()}
