"""Build the acceptance report: d̂ of the replay against the load cell, judged by criteria.

:func:`build_report` takes plain data (a :class:`~hexaid.io.flight.Flight`, a
:class:`~hexaid.io.vehicle.Vehicle`, a :class:`~hexaid.io.loadcell.LoadCell`, the
:class:`~hexaid.report.criteria.Criteria`) and returns a frozen :class:`Report`; the
writers (:mod:`~hexaid.report.html`, :mod:`~hexaid.report.junit`, :func:`write_report`) turn
it into files.  The steps:

1. Complete the vehicle: values the file lacks (``T_th``, ``zeta``, ``scale_N``, delays)
   are identified from this flight (:func:`hexaid.dob.complete_vehicle`), and the report says
   how well the flight supported it.
2. Replay the DOB over the log twice on one grid: ``dob`` (the paper's d̂) and ``force``.
3. Align the load cell's clock on the ``force`` estimate (:mod:`~hexaid.report.align`).
4. Map the load cell to an NED disturbance on the replay grid
   (:mod:`~hexaid.report.loadcell_disturbance`), pass it through the same Q exactly
   (:func:`hexaid.dob.freqfilter.filter_exact`).
5. Compare (:mod:`~hexaid.report.metrics`) the ``dob`` d̂ and the ``force`` estimate with Q·d
   along the tether (over the 3-D vector for a 3-axis cell) and per NED axis.
6. The τ range of the T_d that :func:`hexaid.analysis.delay_for_tau` chooses (the rule of
   ``hexaid tau LOG``), with the band of the load-cell disturbance.
7. Apply the criteria and decide the verdict (:mod:`~hexaid.report.verdict`): ``pass``
   when every checked criterion passes and the report can be trusted, ``inconclusive`` when
   the models behind d̂ were identified from this log and are unreliable or the clock
   alignment cannot be trusted, ``fail`` otherwise.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hexaid.errors import InputError
from hexaid.report.align import MIN_TETHER_ANGLE_SIN, Alignment, align_clocks, implied_tension_n
from hexaid.report.criteria import Criteria, Criterion, CriterionResult, evaluate, load_criteria
from hexaid.report.loadcell_disturbance import (
    TetherGeometry,
    cell_force,
    loadcell_disturbance,
    tether_geometry,
    unit_vectors,
)
from hexaid.report.metrics import AXIS_NAMES, ConvergenceSettings, Metrics, compare
from hexaid.report.pulls import Pull, detect_pulls
from hexaid.report.verdict import decide, model_doubts

__all__ = ["ReportSeries", "Report", "build_report", "DEPARTURES"]

#: where hexaid departs from the paper (shown in the HTML report)
DEPARTURES = (
    "Sign of the lateral rows of eq. 4, 6 and 7: the paper prints ẍ = +(u4/m)(θ cψ + φ sψ); "
    "with eq. 2 in NED/FRD a nose-up pitch accelerates the vehicle towards -x, so hexaid uses "
    "ẍ = -(u4/m)(θ cψ + φ sψ), ÿ = -(u4/m)(θ sψ - φ cψ) (G derived from eq. 2 and tested "
    "against the full rotation).",
    "The τ reading of Fig. 7: the paper reads the admissible range as 0.1 to 0.25 s for "
    "T_d = 0.1 s and picks τ = 0.25 s. Evaluated exactly, ‖QΔ‖∞ < 1 (eq. 24) holds for every τ "
    "above about 0.42 T_d (0.042 s for T_d = 0.1 s) and the exact stability boundary is lower "
    "still; a larger τ is the rejection side's limit, not stability's. hexaid reports the "
    "computed bounds (small gain, exact, rejection) rather than the paper's reading.",
    "d̂ is compared with Q·d of the load cell, not with d itself: both the paper's DOB and the "
    "force estimate target Q·d, so comparing with d would charge the estimate with Q's own "
    "lag. The raw load-cell disturbance is shown beside it.",
    "G's thrust gain is the Q-filtered thrust command Q u4_d, not eq. 9's -m f_z, which holds "
    "the body-z part of the tether force and would bias the lateral d̂ low under a pull.",
)


@dataclass(frozen=True)
class ReportSeries:
    """The aligned time series behind the figures (replay grid, log clock).

    Attributes
    ----------
    t_s : ndarray (N,) [s]
    d_dob_mps2, d_force_mps2 : ndarray (N, 3) [m/s², NED]
    q_d_mps2 : ndarray (N, 3) [m/s², NED]  Q·d of the load cell (NaN where not covered)
    d_mps2 : ndarray (N, 3) [m/s², NED]  the raw load-cell disturbance
    direction_ned : ndarray (N, 3) or None  tether unit vector (None for a 3-axis cell)
    accel_cmd_mps2 : ndarray (N, 3) or None  command before compensation
    accel_cmd_dob_mps2 : ndarray (N, 3) or None  ẍ_d - d̂
    valid : ndarray (N,) of bool  samples the metrics use
    align_offsets_s, align_corr : ndarray or None  the coarse correlation curve
    """

    t_s: np.ndarray
    d_dob_mps2: np.ndarray
    d_force_mps2: np.ndarray
    q_d_mps2: np.ndarray
    d_mps2: np.ndarray
    direction_ned: np.ndarray | None
    accel_cmd_mps2: np.ndarray | None
    accel_cmd_dob_mps2: np.ndarray | None
    valid: np.ndarray
    align_offsets_s: np.ndarray | None = None
    align_corr: np.ndarray | None = None

    def along(self, x: np.ndarray) -> np.ndarray:
        """``x`` (N, 3) along the tether (N,), or ``x`` itself for a 3-axis cell."""
        if self.direction_ned is None:
            return x
        return np.einsum("ni,ni->n", x, self.direction_ned)


@dataclass(frozen=True)
class Report:
    """The acceptance report of one flight (``to_dict`` is ``report.json``).

    Attributes
    ----------
    passed : bool
        The verdict is ``pass`` (every checked criterion passed and the report can be
        trusted).
    log, loadcell_path, vehicle_path : Path or None
    mass_kg : float [kg]
    tau_s : float [s]  the Q-filter τ of the replay
    alignment : Alignment
    geometry : TetherGeometry
    pulls : list of Pull  (log clock; empty when the alignment failed)
    dob, force : Metrics or None  along the tether (3-D vector for a 3-axis cell)
    dob_axes, force_axes : dict[str, Metrics]  per NED axis (``north``, ``east``, ``down``)
    dob_vs_raw : Metrics or None  the dob d̂ against the raw load-cell d (informative)
    tau_range : dict or None  :meth:`TauRange.to_dict` plus ``T_d_source``
    identification : dict or None  what was identified from this flight and how well
    vehicle_used : dict  the thrust model, scale and delays the replay used, with sources
    results : list of CriterionResult
    criteria : Criteria
    warnings, notes : list of str
    series : ReportSeries or None
    verdict : str
        ``"pass"``, ``"fail"`` or ``"inconclusive"`` (:func:`hexaid.report.verdict.decide`).
    reasons : list of str
        Why the verdict is inconclusive (empty for pass and fail).
    """

    passed: bool
    log: Path | None
    loadcell_path: Path | None
    vehicle_path: Path | None
    mass_kg: float
    tau_s: float
    alignment: Alignment
    geometry: TetherGeometry
    pulls: list[Pull]
    dob: Metrics | None
    force: Metrics | None
    dob_axes: dict[str, Metrics]
    force_axes: dict[str, Metrics]
    dob_vs_raw: Metrics | None
    tau_range: dict | None
    identification: dict | None
    vehicle_used: dict
    results: list[CriterionResult]
    criteria: Criteria
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    series: ReportSeries | None = field(default=None, repr=False)
    verdict: str = ""
    reasons: list[str] = field(default_factory=list)

    def __post_init__(self):
        if not self.verdict:
            object.__setattr__(self, "verdict", "pass" if self.passed else "fail")
        if self.passed != (self.verdict == "pass"):
            raise ValueError(f"Report: passed={self.passed} contradicts verdict={self.verdict!r}")

    @property
    def failures(self) -> list[CriterionResult]:
        """The failed criteria."""
        return [r for r in self.results if not r.passed and not r.skipped]

    def to_dict(self) -> dict:
        """``report.json`` (DESIGN.md): ``verdict``, ``pass``, ``metrics`` (the dob estimate
        against Q·d, with ``axes``), ``clock_offset_s`` and the rest."""
        def m(x: Metrics | None, axes: dict[str, Metrics]) -> dict:
            d: dict[str, Any] = x.to_dict() if x is not None else {
                k: None for k in ("rmse_mps2", "rmse_n", "nrmse", "correlation", "bias_mps2",
                                  "bias_n", "gain", "lag_s", "peak_error_mps2", "peak_error_n",
                                  "convergence_s")}
            d["axes"] = {k: v.to_dict() for k, v in axes.items()}
            return d

        return {
            "verdict": self.verdict,
            "pass": self.passed,
            "verdict_reasons": list(self.reasons),
            "metrics": {**m(self.dob, self.dob_axes), "estimate": "dob",
                        "reference": "Q·d of the load cell",
                        "along": "tether direction" if self.geometry.kind != "3-axis"
                        else "3-D vector"},
            "force_metrics": m(self.force, self.force_axes),
            "dob_vs_raw_metrics": None if self.dob_vs_raw is None else self.dob_vs_raw.to_dict(),
            "clock_offset_s": self.alignment.clock_offset_s,
            "clock_offset_ci95_s": (None if self.alignment.offset_ci95_s is None
                                    else list(self.alignment.offset_ci95_s)),
            "drift_ppm": self.alignment.drift_ppm,
            "alignment": self.alignment.to_dict(),
            "criteria": [r.to_dict() for r in self.results],
            "failures": [r.name for r in self.failures],
            "pulls": [p.to_dict() for p in self.pulls],
            "tau_range": self.tau_range,
            "identification": self.identification,
            "vehicle_used": self.vehicle_used,
            "geometry": {"kind": self.geometry.kind, "description": self.geometry.describe(),
                         "anchor_ned_m": self.geometry.anchor_ned_m,
                         "direction_ned": self.geometry.direction_ned},
            "mass_kg": self.mass_kg,
            "tau_s": self.tau_s,
            "log": None if self.log is None else str(self.log),
            "loadcell": None if self.loadcell_path is None else str(self.loadcell_path),
            "vehicle": None if self.vehicle_path is None else str(self.vehicle_path),
            "criteria_settings": self.criteria.to_dict(),
            "warnings": list(self.warnings),
            "notes": list(self.notes),
            "departures_from_paper": list(DEPARTURES),
        }


# --------------------------------------------------------------------------- helpers
def _uniform(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """``x`` on a uniform grid at its median step (linear), with the rate [Hz]."""
    dt = float(np.median(np.diff(t)))
    if np.max(np.abs(np.diff(t) - dt)) <= 1e-6 * dt:
        return t, x, 1.0 / dt
    g = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    g = g[g <= t[-1]]
    if x.ndim == 1:
        return g, np.interp(g, t, x), 1.0 / dt
    return g, np.column_stack([np.interp(g, t, x[:, k]) for k in range(x.shape[1])]), 1.0 / dt


def _identify(flight, vehicle) -> tuple[Any, list[str], Any, list[str]]:
    """The vehicle completed for the report's replays (:func:`hexaid.dob.complete_vehicle`):
    ``(vehicle, notes, identification or None, substitution warnings)``."""
    from hexaid.dob import complete_vehicle, missing_for_replay

    try:
        return tuple(complete_vehicle(flight, vehicle, "force"))
    except ImportError:
        missing = missing_for_replay(flight, vehicle, "force")
        raise InputError(f"the vehicle file lacks {', '.join(missing)} and identification "
                         "(hexaid.ident) is not available: add them to the vehicle file",
                         path=vehicle.source) from None


def _alignment_record(inp, d_force: np.ndarray, u: np.ndarray | None, mass_kg: float, Q
                      ) -> tuple[np.ndarray, str]:
    """The log-side record of the clock alignment [N] and what it is.

    For a tension cell, the tension the measured acceleration implies
    (:func:`~hexaid.report.align.implied_tension_n`, no model) through Q, when the tether
    is clear of the thrust axis (sine of the angle >= ``MIN_TETHER_ANGLE_SIN`` at 95 % of
    the samples); otherwise the ``force`` estimate along the tether (or its 3-D vector).
    """
    from hexaid.core.rotations import quat_to_body_z
    from hexaid.dob.freqfilter import filter_exact

    if u is not None:
        T, sin_a = implied_tension_n(inp.accel_minus_g, quat_to_body_z(inp.quat), u, mass_kg)
        if np.mean(sin_a >= MIN_TETHER_ANGLE_SIN) >= 0.95 and np.all(np.isfinite(T)):
            return filter_exact(T, inp.fs_hz, Q), ("the tension the measured acceleration "
                                                   "implies (no model), through Q")
        return mass_kg * np.einsum("ni,ni->n", d_force, u), (
            "the force estimate along the tether (the tether is too close to the thrust axis "
            "to separate the tension from the thrust)")
    return mass_kg * d_force, "the force estimate (3-D vector)"


def _check_reusable(rep, vehicle) -> None:
    """Refuse a replay that was not made for this report's vehicle."""
    problems = []
    if rep.mode != "dob":
        problems.append(f"mode {rep.mode!r} (want 'dob')")
    if rep.discretisation != "exact":
        problems.append(f"discretisation {rep.discretisation!r} (want 'exact')")
    if not rep.tau_s or rep.tau_s[0] != vehicle.tau_s:
        problems.append(f"tau {rep.tau_s[:1]} (the vehicle's is {vehicle.tau_s:g} s)")
    if rep.mass_kg != vehicle.mass_kg:
        problems.append(f"mass {rep.mass_kg:g} kg (the vehicle's is {vehicle.mass_kg:g} kg)")
    if rep.inputs is None:
        problems.append("no resampled inputs")
    if problems:
        raise InputError("the replay given to the report does not match its vehicle: "
                         + "; ".join(problems), path=vehicle.source)


def _ident_summary(ident, missing_before: list[str]) -> dict | None:
    if ident is None:
        return None
    d = ident.to_dict()
    th = d.get("thrust", {})
    fits = {"thrust": th.get("fit_percent")}
    for name, c in d.get("channels", {}).items():
        fits[name] = c.get("fit_percent")
    return {"identified": missing_before, "thrust": th, "channels": d.get("channels", {}),
            "fit_percent": fits, "warnings": list(d.get("warnings", [])),
            "segments": d.get("segments", [])}


def _tau(vehicle_file, ident, veh, band_hz: float | None, epsilon: float,
         vehicle_path=None, log_name: str = "") -> tuple[dict | None, str, Any]:
    """The τ range of the T_d :func:`hexaid.analysis.delay_for_tau` chooses (the rule of
    ``hexaid tau LOG`` and ``hexaid batch``), with ``tau_margin`` and ``T_d_channel``.

    Parameters
    ----------
    vehicle_file : Vehicle
        The vehicle as given (its ``[delays]`` win over the identification).
    ident : Identification or None
        This log's identification (None when nothing was identified).
    veh : Vehicle
        The completed vehicle (its τ and Q-filter).
    band_hz : float or None [Hz]
    epsilon : float

    Returns
    -------
    tau_range : dict or None
        :meth:`~hexaid.analysis.TauRange.to_dict` plus ``T_d_source``, ``T_d_channel``,
        ``T_d_identified``, ``T_d_reliable``, ``tau_min_small_gain_upper95`` [s] and
        ``tau_margin``: the vehicle's τ over ``tau_min_small_gain`` at the upper 95 % bound
        of T_d (at T_d itself when it has no interval, e.g. from the vehicle file).  None
        when no delay is known.
    why : str
        Why there is no τ range ("" when there is).
    chosen : TauDelay or None
        The delay used, with its notes and warnings.
    """
    from hexaid.analysis import DEFAULT_BAND_HZ, delay_for_tau, tau_range

    try:
        chosen = delay_for_tau(vehicle_file, ident, vehicle_path=vehicle_path, log_name=log_name)
    except InputError as exc:
        return None, f"no delay T_d known: {exc.one_line()}", None
    res = tau_range(chosen.T_d_s, a=veh.q_a, epsilon=epsilon,
                    band_hz=band_hz if band_hz and band_hz > 0 else DEFAULT_BAND_HZ,
                    T_d_ci95=chosen.ci95, tau_s=veh.tau_s)
    out = res.to_dict()
    out["T_d_source"] = chosen.source
    out["T_d_channel"] = chosen.channel
    out["T_d_identified"] = not vehicle_file.delays_s
    out["T_d_reliable"] = chosen.reliable
    out["band_source"] = ("disturbance_band_hz of the load-cell disturbance" if band_hz
                          else "default band (load-cell band unavailable)")
    sg_ci = (out.get("ci95") or {}).get("tau_min_small_gain")
    tau_min_hi = float(sg_ci[1]) if sg_ci else float(out["tau_min_small_gain"])
    out["tau_min_small_gain_upper95"] = tau_min_hi
    out["tau_margin"] = veh.tau_s / tau_min_hi if tau_min_hi > 0 else None
    return out, "", chosen


def _clock_alignment(t, inp, d_force, u, m, Q, loadcell, crit, clock_offset_s, drift_ppm):
    """Steps 3 of :func:`build_report`: ``(Alignment, pulls on the cell's clock)``, or None
    when ``d_force`` is None and the alignment would need it (no model-free record)."""
    from hexaid.dob.freqfilter import filter_exact

    st = crit.settings
    if d_force is None and not _model_free_record(inp, u, m):
        return None
    raw = cell_force(loadcell)
    tc, raw_u, fs_cell = _uniform(loadcell.t_s, raw)
    q_cell = filter_exact(raw_u, fs_cell, Q)
    mag = np.linalg.norm(raw_u, axis=1) if raw_u.ndim == 2 else raw_u
    pulls_cell = detect_pulls(tc, mag)
    s_log, signal = _alignment_record(inp, d_force, u, m, Q)
    al = align_clocks(t, s_log, tc, q_cell, [(p.onset_s - 2.0, p.end_s + 2.0) for p in pulls_cell],
                      clock_offset_s=clock_offset_s, drift_ppm=drift_ppm,
                      min_peak=float(crit.threshold("alignment", "peak_correlation", 0.8)),
                      max_peak_ratio=float(crit.threshold("alignment", "peak_ratio", 0.9)),
                      drift_min_span_s=float(st.get("drift_min_span_s", 60.0)))
    return dataclasses.replace(al, signal=signal), pulls_cell


def _model_free_record(inp, u, m) -> bool:
    """The alignment's log record is the implied tension (:func:`_alignment_record`'s first
    case), which needs neither the identified models nor a replay."""
    from hexaid.core.rotations import quat_to_body_z

    if u is None:
        return False
    T, sin_a = implied_tension_n(inp.accel_minus_g, quat_to_body_z(inp.quat), u, m)
    return bool(np.mean(sin_a >= MIN_TETHER_ANGLE_SIN) >= 0.95 and np.all(np.isfinite(T)))


def _alignment_key(t: np.ndarray, fs: float, m: float, veh) -> tuple:
    """What the model-free alignment depends on besides the log and the load cell: the
    replay grid, the mass and the Q-filter (equal keys, equal alignments)."""
    return (float(t[0]), float(t[-1]), int(t.size), float(fs), float(m), float(veh.tau_s),
            tuple(float(x) for x in veh.q_a))


def _early_alignment(flight, vehicle, loadcell, geom, crit, clock_offset_s, drift_ppm):
    """The clock alignment from the vehicle file alone, while the identification runs:
    ``(key, (Alignment, pulls))``, or None when it would need a model (then it is made
    after the replays, as without identification) or anything fails here."""
    from hexaid.core.models import qfilter_coeffs
    from hexaid.dob import prepare_inputs

    try:
        inp = prepare_inputs(flight, vehicle)
        t = inp.t_s
        u = None if geom.kind == "3-axis" else unit_vectors(geom, t, flight)
        Q = qfilter_coeffs(vehicle.tau_s, vehicle.q_a)
        res = _clock_alignment(t, inp, None, u, vehicle.mass_kg, Q, loadcell, crit,
                               clock_offset_s, drift_ppm)
    except ImportError:         # a defect of hexaid, not of the data: never hidden
        raise
    except Exception:           # noqa: BLE001 - the report's own path then says what is wrong
        return None
    return None if res is None else (_alignment_key(t, inp.fs_hz, vehicle.mass_kg, vehicle), res)


# --------------------------------------------------------------------------- the report
def build_report(flight, vehicle, loadcell, criteria: Criteria | None = None,
                 clock_offset_s: float | None = None, drift_ppm: float | None = None,
                 vehicle_path: Path | None = None, dob_replay=None,
                 jobs: int | None = None, on_stage=None) -> Report:
    """The acceptance report of one flight against its load cell.

    Parameters
    ----------
    flight : Flight
        The log (needs IMU, attitude, setpoints; the position for an anchor geometry).
    vehicle : Vehicle
        Mass, gains, Q-filter and ``[tether]``; missing identified values are identified.
    loadcell : LoadCell
        Tension [N] or 3-axis force [N, NED] on the cell's own clock.
    criteria : Criteria, optional
        Default :func:`~hexaid.report.criteria.load_criteria`.
    clock_offset_s : float, optional [s]
        Load-cell time at log time 0 (skips the search).
    drift_ppm : float, optional [ppm]
        Clock drift (skips its estimation).
    vehicle_path : Path, optional
        Recorded in the report (default ``vehicle.source``).
    dob_replay : Replay, optional
        The ``mode="dob"`` replay of this flight with this vehicle (exact discretisation,
        the vehicle's τ first), when the caller has one already: it and its resampled
        inputs are reused instead of recomputed.  Ignored when the vehicle lacks
        identified values (the report identifies them and replays with the result).
    jobs : int, optional
        Processes for the independent replays (:func:`hexaid.parallel.run_tasks`; default
        the available cores; the report is the same with any number).
    on_stage : callable, optional
        Called with the name of each stage as it starts (a progress indicator).

    Returns
    -------
    Report

    Raises
    ------
    InputError, MissingSignalError
        No usable data: the log lacks the replay's signals, the load cell has too few
        samples or does not overlap the flight at the given offset, no tether geometry.
    """
    if vehicle.mass_kg is None:       # the load cell's newtons -> m/s² need it
        raise InputError("the report compares the load cell's force [N] with d̂ [m/s²]: it needs "
                         "the vehicle's mass (--mass-kg KG or mass_kg in the vehicle file)",
                         path=vehicle.source)
    from hexaid.core.models import qfilter_coeffs
    from hexaid.dob import missing_for_replay, prepare_inputs, replay
    from hexaid.dob.freqfilter import filter_exact
    from hexaid.io.rates import rate_warnings

    crit = criteria or load_criteria()
    st = crit.settings
    stage = on_stage or (lambda _name: None)
    warnings: list[str] = list(flight.warnings) + list(rate_warnings(flight)) + [
        f"load cell: {w}" for w in loadcell.warnings]
    if len(loadcell) < 16:
        raise InputError(f"the load cell has {len(loadcell)} samples; need at least 16",
                         path=loadcell.source)
    geom = tether_geometry(vehicle, loadcell.is_3axis)

    # 1-2. vehicle and replays
    missing = missing_for_replay(flight, vehicle, "force")
    if missing:
        stage("identifying " + ", ".join(missing))
    early_args = (flight, vehicle, loadcell, geom, crit, clock_offset_s, drift_ppm)
    if missing:     # the model-free clock alignment beside the identification (2 processes)
        from hexaid.parallel import run_tasks

        (veh, notes, ident, substituted), early = run_tasks(
            [lambda: _identify(flight, vehicle), lambda: _early_alignment(*early_args)], jobs)
    else:
        veh, notes, ident, substituted = _identify(flight, vehicle)
        early = None
    ident_d = _ident_summary(ident, missing)
    if ident_d is not None:
        warnings += [f"identification: {w}" for w in ident_d["warnings"]]
    stage("replaying the DOB")
    if dob_replay is not None and not missing:
        _check_reusable(dob_replay, veh)
        inp, rd = dob_replay.inputs, dob_replay
        rf = replay(flight, veh, mode="force", inputs=inp)
    else:       # the two replays are independent: on two processes (the same values)
        from hexaid.parallel import run_tasks

        inp = prepare_inputs(flight, veh)

        def one(mode):      # without the shared inputs, which need not come back
            return lambda: dataclasses.replace(replay(flight, veh, mode=mode, inputs=inp),
                                               inputs=None)

        rd, rf = (dataclasses.replace(r, inputs=inp)
                  for r in run_tasks([one("dob"), one("force")], jobs))
    warnings += rd.warnings
    notes += [n for n in rd.notes if n not in notes]
    t = rd.t_s
    fs = inp.fs_hz
    m = veh.mass_kg
    Q = qfilter_coeffs(veh.tau_s, veh.q_a)    # (num, den): no python-control import
    u = None if geom.kind == "3-axis" else unit_vectors(geom, t, flight)
    d_dob, d_force = rd.d_hat_mps2[0], rf.d_hat_mps2[0]

    # 3. clock alignment (done beside the identification when it needs no model)
    stage("aligning the clocks")
    if early is not None and early[0] == _alignment_key(t, fs, m, veh):
        al, pulls_cell = early[1]
    else:
        al, pulls_cell = _clock_alignment(t, inp, d_force, u, m, Q, loadcell, crit,
                                          clock_offset_s, drift_ppm)
    if not pulls_cell:
        warnings.append("the load cell shows no pull (its force never rises clearly above the "
                        "slack level): nothing to compare the estimates with")
    cmd = rd.accel_cmd_mps2
    cmd_dob = None if rd.accel_cmd_dob_mps2 is None else rd.accel_cmd_dob_mps2[0]
    nan3 = np.full((t.size, 3), np.nan)
    vehicle_used = {
        "T_th_s": veh.T_th_s, "zeta": veh.zeta, "thrust_scale_n": inp.thrust_scale_n,
        "thrust_scale_source": inp.thrust_scale_source, "delays_s": dict(veh.delays_s),
        "identified": missing, "tau_s": veh.tau_s, "q_a": list(veh.q_a), "mass_kg": m,
    }
    doubts = model_doubts(ident_d, missing)
    warnings += substituted
    values: dict[str, dict[str, Any]] = {"alignment": {
        "peak_correlation": al.peak_correlation, "peak_ratio": al.peak_ratio}}
    skipped: dict[str, str] = {}
    if al.method == "given":
        skipped["alignment"] = "clock offset given"
    if al.ambiguous:
        for sec in ("dob", "force", "tau"):
            skipped[sec] = "no clock alignment"
        results = evaluate(crit, values, skipped)
        found = Criterion("alignment", "clock_offset", "flag", True)
        results.insert(0, CriterionResult(found, None, False, False,
                                          f"alignment.clock_offset: not found — {al.reason}"))
        series = ReportSeries(t, d_dob, d_force, nan3, nan3.copy(), u, cmd, cmd_dob,
                              np.zeros(t.size, bool), al.curve_offsets_s, al.curve_r)
        verdict, reasons = decide(results, doubts)
        return Report(passed=False, verdict=verdict, reasons=reasons, log=flight.path,
                      loadcell_path=loadcell.source,
                      vehicle_path=vehicle_path or vehicle.source, mass_kg=m, tau_s=veh.tau_s,
                      alignment=al, geometry=geom, pulls=[], dob=None, force=None, dob_axes={},
                      force_axes={}, dob_vs_raw=None, tau_range=None, identification=ident_d,
                      vehicle_used=vehicle_used, results=results, criteria=crit,
                      warnings=warnings + [f"clock alignment: {al.reason}"], notes=notes,
                      series=series)

    # 4. the load cell on the replay grid, through Q
    ld = loadcell_disturbance(loadcell, t, m, geom, al.clock_offset_s, al.drift_ppm, flight)
    cov = ld.covered
    if cov.sum() < max(int(5.0 * fs), 16):
        raise InputError(f"at clock offset {al.clock_offset_s:.3f} s the load cell covers "
                         f"{cov.sum() / fs:.1f} s of the flight; need at least 5 s",
                         path=loadcell.source)
    if cov.mean() < 0.9:
        warnings.append(f"the load cell covers only {100 * cov.mean():.0f} % of the flight")
    idx = np.flatnonzero(cov)
    span = slice(idx[0], idx[-1] + 1)
    q_d = nan3.copy()
    q_d[span] = filter_exact(ld.accel_ned_mps2[span], fs, Q)
    valid = cov & (t >= t[0] + float(st.get("skip_start_s", 2.0)))
    q_v = np.where(valid[:, None], q_d, np.nan)
    scale = 1.0 + al.drift_ppm * 1e-6
    pulls = [Pull(onset_s=(p.onset_s - al.clock_offset_s) / scale,
                  end_s=(p.end_s - al.clock_offset_s) / scale, peak_n=p.peak_n,
                  peak_s=(p.peak_s - al.clock_offset_s) / scale) for p in pulls_cell]
    pulls = [p for p in pulls if p.end_s > t[0] and p.onset_s < t[-1]]
    windows = [(p.onset_s, p.end_s) for p in pulls]

    # 5. metrics
    stage("comparing d̂ with the load cell")
    cs = ConvergenceSettings(band_fraction=float(st.get("band_fraction", 0.15)),
                             band_floor_mps2=float(st.get("band_floor_mps2", 0.15)),
                             hold_s=float(st.get("hold_s", 1.0)),
                             rise_fraction=float(st.get("rise_fraction", 0.9)))
    series = ReportSeries(t, d_dob, d_force, q_d, ld.accel_ned_mps2, u, cmd, cmd_dob, valid,
                          al.curve_offsets_s, al.curve_r)
    raw_along = None if u is None else np.where(valid, series.along(ld.accel_ned_mps2), np.nan)
    def metrics_of(est, with_raw: bool):
        """Along the tether, per axis (and the dob d̂ against the raw d): one process each."""
        along = compare(t, series.along(est), series.along(q_v), m, windows, cs, raw=raw_along)
        per_axis = {ax: compare(t, est[:, k], q_v[:, k], m, windows, cs)
                    for k, ax in enumerate(AXIS_NAMES)}
        raw_m = compare(t, series.along(est), series.along(
            np.where(valid[:, None], ld.accel_ned_mps2, np.nan)), m, windows, cs) \
            if with_raw else None
        return along, per_axis, raw_m

    from hexaid.parallel import run_tasks

    (mets_d, axes_d, vs_raw), (mets_f, axes_f, _) = run_tasks(
        [lambda: metrics_of(d_dob, True), lambda: metrics_of(d_force, False)], jobs)
    mets = {"dob": mets_d, "force": mets_f}
    axes: dict[str, dict[str, Metrics]] = {"dob": axes_d, "force": axes_f}
    for name in ("dob", "force"):
        values[name] = mets[name].to_dict()

    # 6. tau range
    band = None
    try:
        from hexaid.analysis import disturbance_band_hz

        along_d = series.along(ld.accel_ned_mps2)
        band = disturbance_band_hz(t[cov], along_d[cov])
    except InputError as exc:
        warnings.append(f"disturbance band: {exc.one_line()}")
    tau_d, why, chosen = _tau(vehicle, ident, veh, band, float(st.get("tau_epsilon", 0.5)),
                              vehicle_path=vehicle_path or vehicle.source,
                              log_name="" if flight.path is None else Path(flight.path).name)
    if tau_d is None:
        skipped["tau"] = why
    else:
        notes += [f"τ range: {n}" for n in chosen.notes]
        warnings += [f"τ range: {w}" for w in chosen.warnings]
        c = tau_d.get("check") or {}
        values["tau"] = {k: c.get(k) for k in ("small_gain_ok", "stable_exact", "rejection_ok")}
        values["tau"]["tau_margin"] = tau_d.get("tau_margin")
        if tau_d.get("T_d_identified"):
            doubts += [d for d in model_doubts(ident_d, [f"delays.{tau_d['T_d_channel']}"])
                       if d not in doubts]
        elif not chosen.reliable:
            doubts.append(f"the τ check's T_d is not usable: {'; '.join(chosen.warnings)}")

    # 7. criteria and verdict
    values["alignment"]["offset_ci95_s"] = al.offset_ci95_half_s
    why_missing = {"alignment.offset_ci95_s": (
        f"{len(al.pull_offsets_s)} pull(s) aligned on their own"
        + (f", {al.pulls_not_aligned} not" if al.pulls_not_aligned else "")
        + f"; the interval needs {3 if al.drift_method == 'fitted' else 2}")}
    results = evaluate(crit, values, skipped, why_missing)
    found = Criterion("alignment", "clock_offset", "flag", True)
    how = ("given" if al.method == "given" else
           f"found by cross-correlation, r = {al.peak_correlation:.4f}")
    results.insert(0, CriterionResult(found, al.clock_offset_s, True, False,
                                      f"alignment.clock_offset = {al.clock_offset_s:.4f} s ({how})"))
    if not pulls:
        none = Criterion("dob", "pulls", "flag", True)
        results.append(CriterionResult(none, 0, False, False,
                                       "dob.pulls: the load cell shows no pull during the flight: "
                                       "the estimate cannot be judged"))
    verdict, reasons = decide(results, doubts)
    return Report(passed=verdict == "pass", verdict=verdict, reasons=reasons, log=flight.path,
                  loadcell_path=loadcell.source,
                  vehicle_path=vehicle_path or vehicle.source, mass_kg=m, tau_s=veh.tau_s,
                  alignment=al, geometry=geom, pulls=pulls, dob=mets["dob"], force=mets["force"],
                  dob_axes=axes["dob"], force_axes=axes["force"], dob_vs_raw=vs_raw,
                  tau_range=tau_d, identification=ident_d, vehicle_used=vehicle_used,
                  results=results, criteria=crit, warnings=warnings, notes=notes, series=series)
