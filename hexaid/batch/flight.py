"""One flight of a batch: read, identify, replay, report; every failure becomes a row.

:func:`process_flight` is a plain top-level function of picklable data (a
:class:`~hexaid.batch.discover.FlightSpec` and :class:`BatchOptions`), so the same code runs
in-process, in a :class:`concurrent.futures.ProcessPoolExecutor` worker and on a Dask
worker, and returns a :class:`FlightResult` whose numbers are those of the single commands:

- identification: :func:`hexaid.ident.identify` of the log with its vehicle file
  (``hexaid ident``);
- replay: :func:`hexaid.dob.replay` in ``dob`` mode at the vehicle's τ, with the values the
  vehicle file lacks filled in from that identification (what
  :func:`hexaid.dob.complete_vehicle` does; ``hexaid replay``);
- τ bounds: :func:`hexaid.analysis.tau_range` of the T_d that
  :func:`hexaid.analysis.delay_for_tau` chooses (``hexaid tau LOG``, ``hexaid report``);
- report, where a load cell exists: :func:`hexaid.report.build_report` (``hexaid report``).

A stage that raises leaves its columns empty and its one-line message in ``errors``; the
stages after it that need its result are skipped (their columns empty, the first error
is the one reported).  No stage's failure ends the flight's other stages, and no
flight's failure ends the batch.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hexaid.batch.discover import FlightSpec
from hexaid.batch.table import COLUMNS
from hexaid.errors import DataQualityWarning, notice, prefixed

__all__ = ["BatchOptions", "FlightResult", "STATUSES", "process_flight", "one_line_error",
           "summary_row", "ident_values", "tau_values", "d_hat_rms", "report_values",
           "write_documents", "empty_row"]

#: a flight's status: the report's verdict (pass, fail, inconclusive), processed without a
#: load cell, error
STATUSES = ("pass", "fail", "inconclusive", "ok", "error")

CHANNELS = ("roll", "pitch", "thrust")


@dataclass(frozen=True)
class BatchOptions:
    """Settings that apply to every flight of a batch.

    Attributes
    ----------
    criteria : str or None
        Acceptance criteria TOML overriding the defaults (``hexaid report --criteria``).
    html_reports : bool
        Also render each flight's ``report.html`` with its figures (slow: a few seconds
        per flight); ``report.json`` and ``junit.xml`` are always kept.
    vehicle : str or None
        A vehicle file for every flight instead of the ``vehicle.toml`` beside each log
        (e.g. one calibrated by an identification flight).
    mass_kg : float or None [kg]
        The vehicle's mass for every flight, overriding the vehicle file's.
    """

    criteria: str | None = None
    html_reports: bool = False
    vehicle: str | None = None
    mass_kg: float | None = None


@dataclass(frozen=True)
class FlightResult:
    """What a batch found for one flight.

    Attributes
    ----------
    spec : FlightSpec
    status : str
        ``"pass"``/``"fail"``/``"inconclusive"`` (the report's verdict), ``"ok"``
        (processed, no load cell) or ``"error"`` (some stage could not be computed: see
        ``errors``).
    errors : dict[str, str]
        Stage (``read``, ``vehicle``, ``ident``, ``replay``, ``tau``, ``loadcell``,
        ``report``) -> one-line message.
    row : dict[str, Any]
        The flight's line of the summary table (:data:`hexaid.batch.table.COLUMNS`).
    documents : dict[str, str]
        File name -> text of the per-flight outputs (``ident.json``, ``report.json``,
        ``junit.xml``, ``report.html`` with ``html_reports``).
    warnings : list of str
        Data-quality warnings of the import, the identification, the replay and the report.
    elapsed_s : float [s]
    """

    spec: FlightSpec
    status: str
    errors: dict[str, str]
    row: dict[str, Any]
    documents: dict[str, str] = field(default_factory=dict, repr=False)
    warnings: list[str] = field(default_factory=list)
    elapsed_s: float = 0.0

    @property
    def error(self) -> str:
        """All stage errors on one line (``"stage: message; ..."``), or ``""``."""
        return "; ".join(f"{k}: {v}" for k, v in self.errors.items())


def one_line_error(exc: BaseException) -> str:
    """The message of ``exc`` on one line, without a traceback.

    Parameters
    ----------
    exc : BaseException

    Returns
    -------
    str
        A :class:`~hexaid.errors.HexaidError`'s own text (it names the file), otherwise
        ``"TypeName: message"``.
    """
    from hexaid.errors import HexaidError

    if isinstance(exc, HexaidError):
        return exc.one_line()
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _f(x: Any) -> float:
    """A float (NaN for None / non-numbers)."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v


def empty_row(spec: FlightSpec) -> dict[str, Any]:
    """A summary row with nothing computed.

    Parameters
    ----------
    spec : FlightSpec

    Returns
    -------
    dict
        Every column of :data:`hexaid.batch.table.COLUMNS`: NaN numbers, empty text,
        status ``"error"``, the flight's name and log.
    """
    row: dict[str, Any] = {c: math.nan for c in COLUMNS}
    row.update(flight=spec.id, log=str(spec.log), vehicle="", format="", start_time_utc="",
               status="error", error="", report_pass=None, verdict="", verdict_reasons="",
               failures="", tau_source="", thrust_reliable=None, unreliable="",
               **{f"T_d_{ch}_reliable": None for ch in CHANNELS})
    return row


def ident_values(ident) -> dict[str, float]:
    """The summary columns of an identification.

    Parameters
    ----------
    ident : hexaid.ident.Identification

    Returns
    -------
    dict
        ``K_N`` [N] (NaN without a mass), ``K_mps2`` [m/s² per unit of normalised
        thrust], ``T_th_s`` [s], ``zeta``, ``thrust_fit_percent`` [%],
        ``thrust_reliable``, per channel ``T_d_<ch>_s`` with its 95 % interval
        ``T_d_<ch>_lo_s``, ``T_d_<ch>_hi_s`` [s] and ``T_d_<ch>_reliable``, and
        ``unreliable`` (what is not reliable and why, ``;``-separated).
    """
    from hexaid.report.verdict import channel_reliable, thrust_reliable

    th = ident.thrust
    d = ident.to_dict()
    warns = list(d.get("warnings") or [])
    ok, why = thrust_reliable(d.get("thrust") or {})
    out: dict[str, Any] = {"K_N": _f(th.K_n), "K_mps2": _f(th.K_mps2), "T_th_s": _f(th.T_th_s),
                           "zeta": _f(th.zeta),
                           "thrust_fit_percent": _f(th.fit_percent), "thrust_reliable": ok}
    bad = [] if ok else [f"thrust model: {why}"]
    for ch in CHANNELS:
        c = ident.channels.get(ch)
        out[f"T_d_{ch}_s"] = _f(getattr(c, "T_d_s", None))
        ci = (getattr(c, "ci95", None) or {}).get("T_d") if c is not None else None
        out[f"T_d_{ch}_lo_s"] = _f(ci[0]) if ci is not None else math.nan
        out[f"T_d_{ch}_hi_s"] = _f(ci[1]) if ci is not None else math.nan
        ok, why = channel_reliable(ch, (d.get("channels") or {}).get(ch) or {}, warns)
        out[f"T_d_{ch}_reliable"] = ok
        if not ok:
            bad.append(f"T_d {ch}: {why}")
    out["unreliable"] = "; ".join(bad)
    return out


def tau_values(res) -> dict[str, Any]:
    """The summary columns of a τ range.

    Parameters
    ----------
    res : hexaid.analysis.TauRange

    Returns
    -------
    dict
        ``T_d_tau_s``, ``tau_min_small_gain_s``, ``tau_min_exact_s``, ``tau_max_s`` [s]
        and ``tau_small_gain_ok`` (the vehicle's τ certified by eq. 24; None without τ).
    """
    out = {"T_d_tau_s": _f(res.T_d_s), "tau_min_small_gain_s": _f(res.tau_min_small_gain_s),
           "tau_min_exact_s": _f(res.tau_min_exact_s), "tau_max_s": _f(res.tau_max_s)}
    c = res.check
    out["tau_small_gain_ok"] = None if c is None else bool(c.small_gain_ok)
    return out


def d_hat_rms(rep) -> float:
    """RMS over the flight of ``|d̂|`` for the first τ.

    Parameters
    ----------
    rep : hexaid.dob.Replay

    Returns
    -------
    float [m/s²]
        ``sqrt(mean(|d̂|²))`` over the replay grid (on a flight without a disturbance, the
        RMSE of d̂ against the true zero).
    """
    d = np.asarray(rep.d_hat_mps2[0], dtype=float)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


def report_values(report) -> dict[str, Any]:
    """The summary columns of an acceptance report.

    Parameters
    ----------
    report : hexaid.report.Report

    Returns
    -------
    dict
        ``report_pass``, ``verdict``, ``verdict_reasons``, the dob d̂ against Q·d (``dob_rmse_mps2`` [m/s²],
        ``dob_correlation``, ``dob_lag_s`` [s]), ``force_rmse_mps2`` [m/s²],
        ``clock_offset_s`` [s] (NaN when not found) and ``failures`` (names, space-separated).
    """
    def m(x, key):
        return math.nan if x is None else _f(getattr(x, key))

    return {"report_pass": bool(report.passed), "verdict": report.verdict,
            "verdict_reasons": "; ".join(report.reasons),
            "dob_rmse_mps2": m(report.dob, "rmse_mps2"),
            "dob_correlation": m(report.dob, "correlation"),
            "dob_lag_s": m(report.dob, "lag_s"),
            "force_rmse_mps2": m(report.force, "rmse_mps2"),
            "clock_offset_s": _f(report.alignment.clock_offset_s),
            "failures": " ".join(r.name for r in report.failures)}


def summary_row(result: FlightResult) -> dict[str, Any]:
    """``result.row`` with its status, error text, warning count and time filled in.

    Parameters
    ----------
    result : FlightResult

    Returns
    -------
    dict
    """
    row = dict(result.row)
    row["status"] = result.status
    row["error"] = result.error
    row["n_warnings"] = len(result.warnings)
    row["elapsed_s"] = result.elapsed_s
    return row


def _json(obj: Any) -> str:
    from hexaid.jsonable import to_jsonable

    return json.dumps(to_jsonable(obj), indent=2, ensure_ascii=False) + "\n"


def process_flight(spec: FlightSpec, options: BatchOptions | None = None) -> FlightResult:
    """Identify, replay and report one flight; never raises for a bad flight.

    Parameters
    ----------
    spec : FlightSpec
    options : BatchOptions, optional

    Returns
    -------
    FlightResult
        Errors of each stage as one-line messages in ``errors``.
    """
    from hexaid.progress import disabled

    t0 = time.monotonic()
    opts = options or BatchOptions()
    with disabled(), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        status, errors, row, docs, warns = _process(spec, opts)
    warns = warns + [" ".join(str(w.message).split()) for w in caught
                     if not issubclass(w.category, DataQualityWarning)]   # in warns already
    # de-duplicate, keep order
    warns = list(dict.fromkeys(warns))
    res = FlightResult(spec=spec, status=status, errors=errors, row=row, documents=docs,
                       warnings=warns, elapsed_s=time.monotonic() - t0)
    return FlightResult(spec=spec, status=status, errors=errors, row=summary_row(res),
                        documents=docs, warnings=warns, elapsed_s=res.elapsed_s)


@dataclass
class _Run:
    """The state of one flight's processing: per-stage errors, output documents, warnings
    and the summary row."""

    row: dict[str, Any]
    errors: dict[str, str] = field(default_factory=dict)
    docs: dict[str, str] = field(default_factory=dict)
    warns: list[str] = field(default_factory=list)

    def stage(self, name: str, fn):
        """``fn()``, or None with its error recorded under ``name``."""
        try:
            return fn()
        except Exception as exc:  # noqa: BLE001 - a flight's failure is a row, not the end
            self.errors[name] = one_line_error(exc)
            return None

    def result(self, status: str | None = None):
        """``(status, errors, row, docs, warnings)``; the status from the row by default."""
        if status is None:
            if self.errors:
                status = "error"
            elif self.row.get("report_pass") is None:
                status = "ok"
            else:
                status = self.row["verdict"] or ("pass" if self.row["report_pass"] else "fail")
        return status, self.errors, self.row, self.docs, self.warns


def _process(spec: FlightSpec, opts: BatchOptions):
    """Read, identify, replay, bound τ and (with a load cell) report one flight; each stage's
    failure is recorded and the stages that need its result are skipped."""
    run = _Run(row=empty_row(spec))
    flight = _read_stage(spec, run)
    if flight is None:
        return run.result("error")
    vpath = Path(opts.vehicle) if opts.vehicle else spec.vehicle
    vehicle = _vehicle_stage(spec, opts, vpath, run)
    if vehicle is None:
        return run.result("error")
    from hexaid.ident import identify

    ident = run.stage("ident", lambda: identify(flight, vehicle))
    if ident is not None:
        run.row.update(ident_values(ident))
        run.warns += [prefixed("ident: ", w) for w in ident.warnings]
        d = ident.to_dict()
        d["vehicle"] = None if vpath is None else str(vpath)
        run.docs["ident.json"] = _json(d)
    _replay_stage(flight, vehicle, ident, run)
    _tau_stage(vehicle, ident, run)
    if spec.loadcell is not None:
        _report_stage(spec, opts, flight, vehicle, vpath, run)
    return run.result()


def _read_stage(spec: FlightSpec, run: _Run):
    """The flight's log, or None (a read error, or not a multirotor)."""
    from hexaid.io import read_flight
    from hexaid.io.airframe import require_multirotor

    flight = run.stage("read", lambda: read_flight(spec.log))
    if flight is None:
        return None
    run.row["format"] = flight.format
    run.row["duration_s"] = _f(flight.duration_s)
    run.row["start_time_utc"] = flight.start_time_utc.isoformat() if flight.start_time_utc else ""
    run.warns += [prefixed("import: ", w) for w in flight.warnings]
    if run.stage("read", lambda: require_multirotor(flight)) is None:     # fixed wing, rover...
        return None
    return flight


def _vehicle_stage(spec: FlightSpec, opts: BatchOptions, vpath: Path | None, run: _Run):
    """The vehicle: the file, else what the log itself answers (per unit mass, or
    ``--mass-kg``); None when the file cannot be read."""
    from hexaid.io.vehicle import Vehicle

    if vpath is None:
        vehicle = Vehicle()
        run.warns.append(notice("no-vehicle-file",
                                f"vehicle: no vehicle file beside {spec.log.name}: the model is "
                                "identified from the log"
                                + (f" with the mass {opts.mass_kg:g} kg of --mass-kg"
                                   if opts.mass_kg is not None else
                                   ", per unit mass (give --mass-kg for newtons and the report)")))
    else:
        vehicle = run.stage("vehicle", lambda: Vehicle.load(vpath))
    if vehicle is None:
        return None
    if opts.mass_kg is not None:
        vehicle = vehicle.replace(mass_kg=float(opts.mass_kg))
    run.row["vehicle"] = vehicle.name if vpath is not None else ""    # no file: no vehicle name
    run.row["tau_s"] = _f(vehicle.tau_s)
    return vehicle


def _replay_stage(flight, vehicle, ident, run: _Run) -> None:
    """The dob-mode replay at the vehicle's τ, missing values from the identification."""
    from hexaid.dob import complete_vehicle, missing_for_replay, replay

    substituted: list[str] = []

    def do_replay():
        rv = vehicle
        if missing_for_replay(flight, vehicle, "dob"):
            if ident is None:      # the ident error is the cause; no second message
                return None
            rv, _, _, subs = complete_vehicle(flight, vehicle, "dob", identification=ident)
            substituted.extend(subs)
        return replay(flight, rv, mode="dob")

    rep = run.stage("replay", do_replay)
    run.warns += [prefixed("replay: ", w) for w in substituted]
    if rep is not None:
        run.row["d_hat_rms_mps2"] = d_hat_rms(rep)
        run.warns += [prefixed("replay: ", w) for w in rep.warnings]


def _tau_stage(vehicle, ident, run: _Run) -> None:
    """The τ bounds from the vehicle's or the identified delays (and why that T_d is in
    doubt, as ``hexaid tau LOG`` says)."""
    def do_tau():
        from hexaid.analysis import tau_range
        from hexaid.analysis.delay import delay_for_tau

        if not vehicle.delays_s and ident is None:
            return None            # the ident error is the cause; no second message
        chosen = delay_for_tau(vehicle, ident)
        return tau_range(chosen.T_d_s, a=vehicle.q_a, T_d_ci95=chosen.ci95,
                         tau_s=vehicle.tau_s), chosen

    tr = run.stage("tau", do_tau)
    if tr is not None:
        run.row.update(tau_values(tr[0]))
        run.row["tau_source"] = tr[1].source
        run.warns += [prefixed("tau: ", w) for w in tr[1].warnings]


def _report_stage(spec: FlightSpec, opts: BatchOptions, flight, vehicle, vpath: Path | None,
                  run: _Run) -> None:
    """The acceptance report against the flight's load cell, and its documents."""
    from hexaid.io.loadcell import read_loadcell
    from hexaid.report import build_report, load_criteria

    loadcell = run.stage("loadcell", lambda: read_loadcell(spec.loadcell))
    if loadcell is None:
        return
    report = run.stage("report", lambda: build_report(
        flight, vehicle, loadcell, load_criteria(opts.criteria),
        vehicle_path=vpath, jobs=1))    # flights side by side, not stages
    if report is not None:
        run.row.update(report_values(report))
        run.warns += [prefixed("report: ", w) for w in report.warnings]
        run.stage("report", lambda: run.docs.update(_report_documents(report, opts)))


def _report_documents(report, opts: BatchOptions) -> dict[str, str]:
    from hexaid.report.junit import to_junit_xml
    from hexaid.report.write import report_json_text

    docs = {"report.json": report_json_text(report), "junit.xml": to_junit_xml(report)}
    if opts.html_reports:
        from hexaid.report.figures import report_figures
        from hexaid.report.html import render_html

        docs["report.html"] = render_html(report, report_figures(report))
    return docs


def write_documents(result: FlightResult, folder: str | Path) -> Path | None:
    """Write ``result.documents`` into ``folder``, replacing it atomically.

    Parameters
    ----------
    result : FlightResult
    folder : str or Path

    Returns
    -------
    Path or None
        ``folder``, or None (nothing written) when the result has no documents.
    """
    from hexaid.io.atomic import atomic_dir

    if not result.documents:
        return None
    folder = Path(folder)
    with atomic_dir(folder) as tmp:
        for name, text in result.documents.items():
            (tmp / name).write_text(text, encoding="utf-8")
    return folder
