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
from types import SimpleNamespace
from typing import Any

import numpy as np

from hexaid.errors import InputError, notice_records, prefixed
from hexaid.report.align import Alignment
from hexaid.report.criteria import Criteria, CriterionResult, load_criteria
from hexaid.report.inputs import (
    _alignment_step,
    _early_alignment,
    early_alignment_fits,
    early_band,
    early_loadcell,
    tether_units,
)
from hexaid.report.loadcell_disturbance import TetherGeometry, tether_geometry
from hexaid.report.metrics import Metrics
from hexaid.report.pulls import Pull
from hexaid.report.series import ReportSeries
from hexaid.report.steps import (
    _aligned_results,
    _all_metrics,
    _load_band,
    _loadcell_q_d,
    _pulls_on_log_clock,
    _unaligned_results,
)
from hexaid.report.tau_check import _tau_step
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
            "warning_records": notice_records(self.warnings),
            "notes": list(self.notes),
            "departures_from_paper": list(DEPARTURES),
        }


# --------------------------------------------------------------------------- helpers
def _identify(flight, vehicle) -> tuple[Any, list[str], Any, list[str]]:
    """The vehicle completed for the report's replays (:func:`hexaid.dob.complete_vehicle`):
    ``(vehicle, notes, identification or None, substitution warnings)``; the identification
    as an :class:`_IdentView` (without its ``traces``)."""
    from hexaid.dob import complete_vehicle, missing_for_replay

    try:
        veh, notes, ident, substituted = complete_vehicle(flight, vehicle, "force", traces=False)
    except ImportError:
        missing = missing_for_replay(flight, vehicle, "force")
        raise InputError(f"the vehicle file lacks {', '.join(missing)} and identification "
                         "(hexaid.ident) is not available: add them to the vehicle file",
                         path=vehicle.source) from None
    if ident is not None:
        # the report never reads the fits' time series (ident --plot does): they are not
        # made (about 100 MB on an hour's flight, piped back from the identification's own
        # second process, issue 18), and the view holds plain data
        ident = _IdentView.of(ident)
    return veh, notes, ident, substituted


@dataclass(frozen=True)
class _IdentView:
    """What the report reads of an :class:`~hexaid.ident.Identification`: its ``to_dict()``
    and its ``channels`` (each a namespace of the :class:`~hexaid.ident.ChannelDelays`
    fields, for :func:`hexaid.analysis.delay_for_tau`), in plain types: reading it back
    from the process that identified imports none of :mod:`hexaid.ident` (scipy.signal and
    scipy.stats, 0.55 CPU-s that this process would spend before forking it, issue 18)."""

    summary: dict
    channels: dict

    @classmethod
    def of(cls, ident) -> "_IdentView":
        return cls(ident.to_dict(), {
            k: SimpleNamespace(**{f.name: getattr(c, f.name) for f in dataclasses.fields(c)})
            for k, c in ident.channels.items()})

    def to_dict(self) -> dict:
        return self.summary


class _NoChannels:
    """A flight without channels, for :func:`needs_identification`."""

    @staticmethod
    def has(_name: str) -> bool:
        return False


def needs_identification(vehicle) -> bool:
    """Whether the report will identify values that ``vehicle`` lacks whatever the log holds
    (:func:`hexaid.dob.missing_for_replay`: the models and the thrust delay; the thrust
    scale also depends on the log's setpoint units), known before the log is read."""
    from hexaid.dob import missing_for_replay

    return bool(missing_for_replay(_NoChannels(), vehicle, "force"))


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


def _vehicle(flight, vehicle, missing: list[str], jobs: int | None, early_args: tuple,
             while_identifying=None, worker=None
             ) -> tuple[Any, list[str], Any, list[str], tuple | None, Any, tuple | None]:
    """Steps 1-2 when something is ``missing``: the vehicle completed by :func:`_identify`
    and the replays with it, in ``worker`` (a :class:`hexaid.parallel.Worker`; default one
    forked here with ``jobs``), beside the log on the replay grid (:func:`_resampled`) and
    the model-free clock alignment (:func:`_early_alignment` of ``early_args`` and the
    resampled log) here: ``(vehicle, notes, identification or None, substitution warnings,
    early alignment or None, resampled log or None, (inputs, dob replay, None) or None)``;
    without anything missing, the first four only (the rest None).

    The worker identifies (it imports the identification's modules itself; the result comes
    back as an :class:`_IdentView`, which needs none of them here), then replays ``dob``
    with the vehicle it identified and the log resampled here (:func:`_replayed`).  This
    process calls ``while_identifying`` (no arguments, its result unused), then resamples
    and aligns.  The ``force`` replay is made here while the worker still makes its ``dob``
    replay, which this process would otherwise wait for (the clock alignment done before
    the identification: issue 18, session 13); when the ``dob`` replay has come already, the
    ``force`` replay (None in the result) is left to :func:`build_report`, which makes it
    here after sending the first figures to the worker: the worker then draws them right
    after its ``dob`` replay, while this process replays ``force``."""
    if not missing:
        veh, notes, ident, substituted = _identify(flight, vehicle)
        return veh, notes, ident, substituted, None, None, None
    import contextlib

    from hexaid.parallel import Worker, beside

    with contextlib.ExitStack() as stack:
        if worker is None:
            worker = stack.enter_context(Worker([], jobs))
        there = worker.keep(flight)     # sent once, for both tasks
        identified = worker.submit(_identify, there, vehicle, keep=True)

        def here():
            if while_identifying is not None:
                while_identifying()
            # the log on the replay grid, made once: for the clock alignment here (it needs
            # no vehicle) and for the replays after the identification
            resampled = _resampled(flight)
            replayed = None if resampled is None else worker.submit(
                _replayed, there, identified.earlier, _for_dob_replay(resampled))
            early = _early_alignment(*early_args, resampled)
            _tau_bounds_beside(vehicle)
            return early, resampled, replayed

        (veh, notes, ident, substituted), (early, resampled, replayed) = beside(here, identified)
        replays = None
        if replayed is not None:
            # the inputs made here while the worker replays (the same as its own), and the
            # force replay when the worker's dob replay has not come yet (this process would
            # wait for it); else the force replay is left to the caller (None), which makes it
            # after sending the first figures (:func:`build_report`)
            inp = _prepared(flight, veh, resampled)
            rf = None if replayed.ready() else _force_replay(flight, veh, inp, jobs=1)
            replays = (*_with_inputs(inp, (replayed(),)), rf)
    return veh, notes, ident, substituted, early, resampled, replays


def _for_dob_replay(resampled):
    """``resampled`` without the measured attitude ``quat``, which the ``dob`` replay never
    reads (the ``force`` replay and the clock alignment, here, do): what the worker is sent
    for :func:`_replayed`, 28.8 MB less on an hour's flight to write into shared memory
    (issue 18).  The replay is the same (:func:`hexaid.dob.replay.replay`)."""
    return dataclasses.replace(resampled, quat=None)


def _replayed(flight, identified: tuple, resampled) -> Any:
    """The ``dob`` replay of ``flight`` with the vehicle of ``identified`` (:func:`_identify`'s
    result) and the ``resampled`` log, in the worker, without what this process has already
    (:func:`_without_inputs`) and without the setpoints' check, which :func:`_with_inputs`
    adds in the report's process: that process checks them once for both replays (its
    ``force`` replay finds the check made, or makes the one it finds), instead of each
    process once (some 0.1 CPU-s on an hour's flight, issue 18).  In one thread: the
    report's process replays ``force`` or aligns the clocks meanwhile, and threads on the
    cores it uses too would cost CPU (their fresh memory) for little time."""
    from hexaid.dob import replay

    veh = identified[0]
    return _without_inputs(replay(flight, veh, mode="dob", inputs=_prepared(flight, veh, resampled),
                                  setpoint_check=False, jobs=1))


def _without_inputs(rep):
    """The replay ``rep`` without its inputs, and without its grid and acceleration command
    when they are its inputs' (None): what :func:`_with_inputs` gives back."""
    inp = rep.inputs
    return dataclasses.replace(
        rep, inputs=None, t_s=None if rep.t_s is inp.t_s else rep.t_s,
        accel_cmd_mps2=None if rep.accel_cmd_mps2 is inp.accel_sp else rep.accel_cmd_mps2)


def _with_inputs(inp, replays: tuple) -> tuple:
    """``(inp, dob replay, force replay)`` from the replays :func:`_replayed` gives, with their
    inputs ``inp`` (:func:`_prepared` of the same data: those the worker made) and the
    setpoints' check (:func:`hexaid.dob.replay.with_setpoint_check`): each the replay
    :func:`hexaid.dob.replay.replay` gives on ``inp``."""
    from hexaid.dob.replay import with_setpoint_check

    def whole(rep):
        return with_setpoint_check(dataclasses.replace(
            rep, inputs=inp, t_s=inp.t_s if rep.t_s is None else rep.t_s,
            accel_cmd_mps2=inp.accel_sp if rep.accel_cmd_mps2 is None else rep.accel_cmd_mps2))

    return (inp, *(whole(r) for r in replays))


def _prepared(flight, veh, resampled):
    """:func:`hexaid.dob.prepare_inputs` of ``flight`` for ``veh`` from its ``resampled`` log."""
    from hexaid.dob import prepare_inputs

    return prepare_inputs(flight, veh, resampled=resampled)


def _tau_bounds_beside(vehicle) -> None:
    """The part of the τ range that depends on the Q-filter alone (its small-gain ratio,
    :func:`hexaid.analysis.tau.tau_min_small_gain`, kept for the process), made while the
    identification runs; the report's τ step then finds it.  An error here is left to that
    step, which says what is wrong."""
    from hexaid.analysis.tau import tau_min_small_gain

    try:
        tau_min_small_gain(1.0, a=vehicle.q_a)
    except InputError:
        pass


def _replays(flight, veh, dob_replay, resampled=None) -> tuple[Any, Any, Any]:
    """Step 2: ``(resampled inputs, dob replay, force replay)`` on one grid (log clock).

    ``dob_replay`` (checked by :func:`_check_reusable`) and its inputs are reused when given.
    ``resampled`` (:func:`hexaid.dob.replay.resample_inputs` of the flight) saves resampling
    the log again.  The replays run one after the other in this process (each on two
    threads, :func:`hexaid.parallel.by_rows`): the ``force`` replay in a forked child took
    twice its CPU there (page faults on the memory it shared with this process, the result
    through a pipe) and ended later than here (issue 18).  The ``force`` replay is made
    without its compensated command (the report draws the ``dob`` replay's).
    """
    from hexaid.dob import prepare_inputs, replay

    if dob_replay is not None:
        _check_reusable(dob_replay, veh)
        inp = dob_replay.inputs
        return inp, dob_replay, _force_replay(flight, veh, inp)
    inp = prepare_inputs(flight, veh, resampled=resampled)
    return inp, replay(flight, veh, mode="dob", inputs=inp), _force_replay(flight, veh, inp)


def _force_replay(flight, veh, inp, jobs: int | None = None):
    """The ``force`` replay of ``flight`` with ``veh`` on the resampled inputs ``inp``,
    without its compensated command (the report draws the ``dob`` replay's).  ``jobs`` 1
    (where the worker is busy meanwhile: with its ``dob`` replay or the figures) makes it
    in this thread alone: the same replay, some 0.05-0.1 CPU-s less on an hour's flight
    than in two threads on cores the worker uses too (issue 18)."""
    from hexaid.dob import replay

    return replay(flight, veh, mode="force", inputs=inp, compensated_command=False, jobs=jobs)


def _resampled(flight):
    """:func:`hexaid.dob.replay.resample_inputs` of ``flight``, or None when it fails (the
    replays then resample the log themselves and say what is wrong, in their order)."""
    from hexaid.dob.replay import resample_inputs
    from hexaid.errors import HexaidError

    try:
        # without the specific force, which neither the replays nor the alignment read
        return resample_inputs(flight, specific_force=False)
    except HexaidError:
        return None


#: the log's channels the report reads after its replays (the tether's direction for an
#: anchor geometry, :func:`~hexaid.report.loadcell_disturbance.unit_vectors`)
KEPT_AFTER_REPLAYS = ("position",)


def _release_channels(flight) -> None:
    """Remove from ``flight.channels`` every channel but :data:`KEPT_AFTER_REPLAYS`
    (``build_report(release_log=True)``): their arrays are freed here once nothing else
    holds them (the worker has its own copy)."""
    for name in [n for n in flight.channels if n not in KEPT_AFTER_REPLAYS]:
        del flight.channels[name]


def _vehicle_used(veh, inp, missing: list[str]) -> dict:
    """The thrust model, scale [N], delays [s], Q-filter and mass [kg] the replays used."""
    return {
        "T_th_s": veh.T_th_s, "zeta": veh.zeta, "thrust_scale_n": inp.thrust_scale_n,
        "thrust_scale_source": inp.thrust_scale_source, "delays_s": dict(veh.delays_s),
        "identified": missing, "tau_s": veh.tau_s, "q_a": list(veh.q_a), "mass_kg": veh.mass_kg,
    }


def _input_warnings(flight, loadcell) -> list[str]:
    """The log's warnings, its rate warnings and the load cell's (prefixed ``load cell:``)."""
    from hexaid.io.rates import rate_warnings

    return list(flight.warnings) + list(rate_warnings(flight)) + [
        prefixed("load cell: ", w) for w in loadcell.warnings]


def _checked_inputs(flight, vehicle, loadcell) -> list[str]:
    """The input warnings (:func:`_input_warnings`); a vehicle without a mass or a load cell
    of fewer than 16 samples is an :class:`InputError`."""
    if vehicle.mass_kg is None:       # the load cell's newtons -> m/s² need it
        raise InputError("the report compares the load cell's force [N] with d̂ [m/s²]: it needs "
                         "the vehicle's mass (--mass-kg KG or mass_kg in the vehicle file)",
                         path=vehicle.source)
    warnings = _input_warnings(flight, loadcell)
    if len(loadcell) < 16:
        raise InputError(f"the load cell has {len(loadcell)} samples; need at least 16",
                         path=loadcell.source)
    return warnings


def _tau_section(step: tuple, values: dict, skipped: dict[str, str], notes: list[str],
                 warnings: list[str], doubts: list[str]):
    """Enter the result of :func:`_tau_step` into the report's lists: its values, notes,
    warnings and doubts, or why τ was skipped; returns the τ range (or None)."""
    tau_d, why, tau_values, tau_notes, tau_warnings, tau_doubts = step
    if tau_d is None:
        skipped["tau"] = why
    else:
        notes += tau_notes
        warnings += tau_warnings
        values["tau"] = tau_values
        doubts += tau_doubts
    return tau_d


def _unaligned_report(common: dict, t: np.ndarray, est: tuple, crit: Criteria, values: dict,
                      skipped: dict[str, str], doubts: list[str], warnings: list[str],
                      notes: list[str]) -> Report:
    """The report when the clock alignment failed (``common``'s alignment is ambiguous): no
    metrics, no pulls, NaN for the load cell in the series, the verdict from
    :func:`_unaligned_results`.  ``est`` is ``(d_dob, d_force, u, cmd, cmd_dob)`` on the
    replay grid ``t`` [s] (:class:`ReportSeries`)."""
    al = common["alignment"]
    d_dob, d_force, u, cmd, cmd_dob = est
    nan3 = np.full((t.size, 3), np.nan)
    series = ReportSeries(t, d_dob, d_force, nan3, nan3.copy(), u, cmd, cmd_dob,
                          np.zeros(t.size, bool), al.curve_offsets_s, al.curve_r)
    results = _unaligned_results(crit, values, skipped, al)
    verdict, reasons = decide(results, doubts)
    return Report(passed=False, verdict=verdict, reasons=reasons, pulls=[], dob=None,
                  force=None, dob_axes={}, force_axes={}, dob_vs_raw=None, tau_range=None,
                  results=results, warnings=warnings + [f"clock alignment: {al.reason}"],
                  notes=notes, series=series, **common)


def _compare_step(loadcell, flight, geom: TetherGeometry, al: Alignment, pulls: list[Pull],
                  t: np.ndarray, est: tuple, m: float, Q, fs: float, st: dict,
                  stage, loadcell_q_d=None) -> tuple:
    """Step 4 of :func:`build_report`: the load cell on the replay grid ``t`` [s] through Q
    (:func:`_loadcell_q_d`, or ``loadcell_q_d``, its result made beside the
    identification: :func:`~hexaid.report.inputs.early_loadcell`) and the series of the
    estimates ``est`` = ``(d_dob, d_force, u, cmd, cmd_dob)``; ``pulls`` on the log clock.

    Returns ``(series, load-cell disturbance, Q·d where valid [m/s², NaN elsewhere], pull
    windows [s], warnings)``.
    """
    d_dob, d_force, u, cmd, cmd_dob = est
    ld, q_d, warns = loadcell_q_d or _loadcell_q_d(loadcell, t, fs, m, geom, al, flight, Q, u)
    warns = list(warns)
    valid = ld.covered & (t >= t[0] + float(st.get("skip_start_s", 2.0)))
    q_v = np.where(valid[:, None], q_d, np.nan)
    windows = [(p.onset_s, p.end_s) for p in pulls]

    stage("comparing d̂ with the load cell")
    series = ReportSeries(t, d_dob, d_force, q_d, ld.accel_ned_mps2, u, cmd, cmd_dob, valid,
                          al.curve_offsets_s, al.curve_r)
    return series, ld, q_v, windows, warns


# --------------------------------------------------------------------------- the report
def build_report(flight, vehicle, loadcell, criteria: Criteria | None = None,
                 clock_offset_s: float | None = None, drift_ppm: float | None = None,
                 vehicle_path: Path | None = None, dob_replay=None,
                 jobs: int | None = None, on_stage=None, while_identifying=None,
                 on_figures=None, worker=None, release_log: bool = False) -> Report:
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
        Processes for the identification beside the clock alignment
        (:func:`hexaid.parallel.run_tasks`; default the available cores; the report is the
        same with any number).
    on_stage : callable, optional
        Called with the name of each stage as it starts (a progress indicator).
    while_identifying : callable, optional
        Called without arguments in this process when the identification has started in
        another (after it with ``jobs=1``; not at all when the vehicle has every identified
        value), before the clock alignment: work that is not part of the report, such as
        importing the modules that draw its figures (or sending that to ``worker``).
    on_figures : callable, optional
        Called as the data of the report's figures becomes known, with a draft of the report
        and the figures' keys (:data:`hexaid.report.figdata.FIGURE_KEYS`) it can draw: an
        object with the :class:`Report`'s ``series``, ``pulls``, ``alignment``, ``tau_s``
        and ``tau_range``, of which those figures read (``series`` has the commands'
        ``t_s``, ``accel_cmd_mps2`` and ``accel_cmd_dob_mps2`` in the first call).  First
        ``("alignment", "commands")`` after the clock alignment, then ``("disturbance",
        "tau")`` (``tau`` with a τ range) before the metrics: for starting to draw them
        (:func:`hexaid.report.write.early_figures`).  Not called when the clock alignment
        failed.
    worker : hexaid.parallel.Worker, optional
        The process that identifies (default one forked for it, with ``jobs``): the
        command line forks it before the log is read, so that it imports the
        identification's modules (scipy.signal, scipy.stats) while the log is read.
    release_log : bool
        Remove from ``flight.channels`` the channels the report no longer reads once its
        replays are made (all but :data:`KEPT_AFTER_REPLAYS`: the IMU, the attitude and the
        setpoints, about 170 MB on an hour's flight), so that this process makes its metrics
        and figures' data in their memory instead of growing (issue 18: on this machine a
        fresh page costs about 1 ms/MB of system time).  For a caller that reads the log for
        this report alone (the command line); default False (``flight`` left whole).

    Returns
    -------
    Report

    Raises
    ------
    InputError, MissingSignalError
        No usable data: the log lacks the replay's signals, the load cell has too few
        samples or does not overlap the flight at the given offset, no tether geometry.
    """
    from hexaid.core.models import qfilter_coeffs
    from hexaid.dob import missing_for_replay

    warnings = _checked_inputs(flight, vehicle, loadcell)
    crit = criteria or load_criteria()
    st = crit.settings
    stage = on_stage or (lambda _name: None)
    geom = tether_geometry(vehicle, loadcell.is_3axis)

    # 1-2. vehicle and replays
    missing = missing_for_replay(flight, vehicle, "force")
    if missing:     # the worker replays right after it identifies (:func:`_vehicle`)
        stage("identifying " + ", ".join(missing) + ", then replaying the DOB")
    veh, notes, ident, substituted, early, resampled, replays = _vehicle(
        flight, vehicle, missing, jobs,
        (flight, vehicle, loadcell, geom, crit, clock_offset_s, drift_ppm), while_identifying,
        worker)
    ident_d = _ident_summary(ident, missing)
    if ident_d is not None:
        warnings += [prefixed("identification: ", w) for w in ident_d["warnings"]]
    if replays is None:
        stage("replaying the DOB")
    inp, rd, rf = replays or _replays(flight, veh, None if missing else dob_replay, resampled)
    if release_log:     # the replays are made (the force replay needs only ``inp``)
        _release_channels(flight)
    warnings += rd.warnings
    notes += [n for n in rd.notes if n not in notes]
    t, fs, m = rd.t_s, inp.fs_hz, veh.mass_kg
    Q = qfilter_coeffs(veh.tau_s, veh.q_a)    # (num, den): no python-control import
    u = tether_units(early, geom, t, flight)
    # the worker replayed ``dob`` only (:func:`_vehicle`): the force replay, unless
    # :func:`_vehicle` made it while waiting for that, is made here, before the alignment
    # when that needs it, else after the first figures are sent
    if rf is None and not early_alignment_fits(early, t, inp, m, veh):
        rf = _force_replay(flight, veh, inp)

    # 3. clock alignment (done beside the identification when it needs no model)
    stage("aligning the clocks")
    al, pulls_cell, align_warnings = _alignment_step(
        early, t, inp, None if rf is None else rf.d_hat_mps2[0], u, m, Q, veh, loadcell, crit,
        clock_offset_s, drift_ppm)
    warnings += align_warnings
    cmd_dob = None if rd.accel_cmd_dob_mps2 is None else rd.accel_cmd_dob_mps2[0]
    doubts = model_doubts(ident_d, missing)
    warnings += substituted
    values: dict[str, dict[str, Any]] = {"alignment": {
        "peak_correlation": al.peak_correlation, "peak_ratio": al.peak_ratio}}
    skipped: dict[str, str] = {"alignment": "clock offset given"} if al.method == "given" else {}
    common = dict(log=flight.path, loadcell_path=loadcell.source,
                  vehicle_path=vehicle_path or vehicle.source, mass_kg=m, tau_s=veh.tau_s,
                  alignment=al, geometry=geom, identification=ident_d,
                  vehicle_used=_vehicle_used(veh, inp, missing), criteria=crit)
    pulls = [] if al.ambiguous else _pulls_on_log_clock(pulls_cell, al, t)
    # the figures that need no metrics: sent now when this process has the force replay to
    # make (the worker draws them meanwhile), else with the others after the τ step (steps 4
    # and 6 are short then, and the worker draws all four on two processes at once)
    first_keys = () if on_figures is None or al.ambiguous else ("alignment", "commands")
    drawing = bool(first_keys) and rf is None
    if drawing:
        commands = SimpleNamespace(t_s=t, accel_cmd_mps2=rd.accel_cmd_mps2,
                                   accel_cmd_dob_mps2=cmd_dob)
        on_figures(SimpleNamespace(series=commands, pulls=pulls, alignment=al, tau_s=veh.tau_s,
                                   tau_range=None), first_keys)
        first_keys = ()
    if rf is None:     # here while the worker draws those figures (issue 18)
        rf = _force_replay(flight, veh, inp, jobs=1 if drawing else None)
    est = (rd.d_hat_mps2[0], rf.d_hat_mps2[0], u, rd.accel_cmd_mps2, cmd_dob)
    if al.ambiguous:
        return _unaligned_report(common, t, est, crit, values, skipped, doubts, warnings, notes)

    # 4. the load cell on the replay grid, through Q
    series, ld, q_v, windows, cover_warnings = _compare_step(
        loadcell, flight, geom, al, pulls, t, est, m, Q, fs, st, stage,
        early_loadcell(early, t, inp, m, veh))
    warnings += cover_warnings

    # 6. the τ range, before the metrics (it needs none): the figures start before them
    band, band_warnings = early_band(early, t, inp, m, veh) or _load_band(
        t, series.direction_ned, ld.accel_ned_mps2, ld.covered)
    tau = _tau_step(vehicle, ident, veh, band, float(st.get("tau_epsilon", 0.5)), ident_d, doubts,
                    vehicle_path=vehicle_path or vehicle.source,
                    log_name="" if flight.path is None else Path(flight.path).name)
    if on_figures is not None:
        on_figures(SimpleNamespace(series=series, pulls=pulls, alignment=al, tau_s=veh.tau_s,
                                   tau_range=tau[0]), (*first_keys, "disturbance", "tau"))

    # 5. the metrics; the lists and values in the order of steps 5 and 6
    mets, axes, vs_raw = _all_metrics(series, q_v, ld.accel_ned_mps2, m, windows, st)
    for name in ("dob", "force"):
        values[name] = mets[name].to_dict()
    warnings += band_warnings
    tau_d = _tau_section(tau, values, skipped, notes, warnings, doubts)

    # 7. criteria and verdict
    values["alignment"]["offset_ci95_s"] = al.offset_ci95_half_s
    results = _aligned_results(crit, values, skipped, al, pulls)
    verdict, reasons = decide(results, doubts)
    return Report(passed=verdict == "pass", verdict=verdict, reasons=reasons, pulls=pulls,
                  dob=mets["dob"], force=mets["force"], dob_axes=axes["dob"],
                  force_axes=axes["force"], dob_vs_raw=vs_raw, tau_range=tau_d, results=results,
                  warnings=warnings, notes=notes, series=series, **common)
