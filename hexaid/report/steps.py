"""The steps of :func:`hexaid.report.build.build_report` after the clock alignment: the load
cell on the replay grid through Q, its pulls on the log clock, the metrics and the criteria.

Times are on the replay grid (log clock) [s]; disturbances are accelerations [m/s², NED]
(along the tether where the series has a direction).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hexaid.errors import InputError, notice
from hexaid.report.align import Alignment
from hexaid.report.criteria import Criteria, Criterion, CriterionResult, evaluate
from hexaid.report.loadcell_disturbance import TetherGeometry, loadcell_disturbance
from hexaid.report.metrics import AXIS_NAMES, ConvergenceSettings, Metrics, compare
from hexaid.report.pulls import Pull
from hexaid.report.series import ReportSeries


def _unaligned_results(crit: Criteria, values: dict, skipped: dict[str, str],
                       al: Alignment) -> list[CriterionResult]:
    """The criteria when the clock alignment failed: the estimates' sections skipped and
    ``alignment.clock_offset`` first, failed with the alignment's reason."""
    skipped = {**skipped, **{sec: "no clock alignment" for sec in ("dob", "force", "tau")}}
    results = evaluate(crit, values, skipped)
    found = Criterion("alignment", "clock_offset", "flag", True)
    results.insert(0, CriterionResult(found, None, False, False,
                                      f"alignment.clock_offset: not found — {al.reason}"))
    return results


def _loadcell_q_d(loadcell, t: np.ndarray, fs: float, m: float, geom: TetherGeometry,
                  al: Alignment, flight, Q, u: np.ndarray | None = None
                  ) -> tuple[Any, np.ndarray, list[str]]:
    """Step 4: the load-cell disturbance on the replay grid ``t`` [s, log clock] and Q·d of
    it [m/s², NED] (NaN outside the span the cell covers), with a coverage warning; ``u``
    the tether's unit vectors on ``t`` when known.

    Raises InputError when the cell covers less than 5 s of the flight at ``al``'s offset.
    """
    from hexaid.dob.freqfilter import filter_exact

    ld = loadcell_disturbance(loadcell, t, m, geom, al.clock_offset_s, al.drift_ppm, flight,
                              direction_ned=u)
    cov = ld.covered
    if cov.sum() < max(int(5.0 * fs), 16):
        raise InputError(f"at clock offset {al.clock_offset_s:.3f} s the load cell covers "
                         f"{cov.sum() / fs:.1f} s of the flight; need at least 5 s",
                         path=loadcell.source)
    warns = []
    if cov.mean() < 0.9:
        warns.append(notice("loadcell-coverage", f"the load cell covers only "
                            f"{100 * cov.mean():.0f} % of the flight", channel="load cell"))
    idx = np.flatnonzero(cov)
    span = slice(idx[0], idx[-1] + 1)
    q_d = np.full((t.size, 3), np.nan)
    q_d[span] = filter_exact(ld.accel_ned_mps2[span], fs, Q)
    return ld, q_d, warns


def _pulls_on_log_clock(pulls_cell: list[Pull], al: Alignment, t: np.ndarray) -> list[Pull]:
    """The load cell's pulls (cell clock) on the log clock [s] through ``al``'s offset and
    drift, those that overlap the replay grid ``t``."""
    scale = 1.0 + al.drift_ppm * 1e-6
    pulls = [Pull(onset_s=(p.onset_s - al.clock_offset_s) / scale,
                  end_s=(p.end_s - al.clock_offset_s) / scale, peak_n=p.peak_n,
                  peak_s=(p.peak_s - al.clock_offset_s) / scale) for p in pulls_cell]
    return [p for p in pulls if p.end_s > t[0] and p.onset_s < t[-1]]


def _all_metrics(series: ReportSeries, q_v: np.ndarray, d_raw: np.ndarray, m: float,
                 windows: list[tuple[float, float]], st: dict
                 ) -> tuple[dict[str, Metrics], dict[str, dict[str, Metrics]], Metrics]:
    """Step 5: the ``dob`` and ``force`` estimates of ``series`` against Q·d ``q_v``
    [m/s², NED, NaN where not valid] along the tether and per NED axis, and the dob d̂
    against the raw load-cell d ``d_raw`` [m/s², NED].

    Both in this process: the report draws its figures in a second process meanwhile
    (:func:`hexaid.report.write.early_figures`), and a third process for one estimate's
    metrics shared the two cores with it, ending no sooner and costing more CPU (issue 18:
    on the 60-minute flight 3.05-4.20 against 2.91-3.21 CPU-s for the metrics and figures).

    Returns ``({"dob", "force"}: Metrics, {"dob", "force"}: {axis: Metrics}, dob_vs_raw)``.
    """
    t, valid = series.t_s, series.valid
    cs = ConvergenceSettings(band_fraction=float(st.get("band_fraction", 0.15)),
                             band_floor_mps2=float(st.get("band_floor_mps2", 0.15)),
                             hold_s=float(st.get("hold_s", 1.0)),
                             rise_fraction=float(st.get("rise_fraction", 0.9)))
    raw_along = None if series.direction_ned is None else np.where(valid, series.along(d_raw),
                                                                   np.nan)

    q_along = series.along(q_v)         # each record along the tether once
    steps: dict = {}                    # the median steps of t, shared by every comparison
    # the raw d along the tether where valid: raw_along (along is row by row, so the same
    # values as along the rows made NaN), or d itself for a 3-axis cell
    raw_ref = np.where(valid[:, None], d_raw, np.nan) if raw_along is None else raw_along
    dob, force = series.d_dob_mps2, series.d_force_mps2
    # the comparisons that share a record one after the other, each group's records' parts
    # of the lag search kept for the group (``sides``): the same values as one by one
    sides: dict = {}
    dob_along, force_along = series.along(dob), series.along(force)
    mets_d = compare(t, dob_along, q_along, m, windows, cs, raw=raw_along, steps=steps,
                     sides=sides)
    vs_raw = compare(t, dob_along, raw_ref, m, windows, cs, steps=steps, sides=sides)
    mets_f = compare(t, force_along, q_along, m, windows, cs, raw=raw_along, steps=steps,
                     sides=sides)
    axes_d, axes_f = {}, {}
    for k, ax in enumerate(AXIS_NAMES):
        # each axis as its own contiguous record (a column of an (N, 3) record is strided:
        # every pass of the comparison over it costs about 15 % more; the same values)
        sides = {}
        q_k = np.ascontiguousarray(q_v[:, k])
        axes_d[ax] = compare(t, np.ascontiguousarray(dob[:, k]), q_k, m, windows, cs,
                             steps=steps, sides=sides)
        axes_f[ax] = compare(t, np.ascontiguousarray(force[:, k]), q_k, m, windows, cs,
                             steps=steps, sides=sides)
    return {"dob": mets_d, "force": mets_f}, {"dob": axes_d, "force": axes_f}, vs_raw


def _load_band(t: np.ndarray, direction_ned: np.ndarray | None, d_raw: np.ndarray,
               cov: np.ndarray) -> tuple[float | None, list[str]]:
    """The band [Hz] of the load-cell disturbance ``d_raw`` [m/s², NED] on the grid ``t``
    [s] along the tether (``direction_ned``, None for a 3-axis cell) over the covered
    samples ``cov`` (:func:`hexaid.analysis.disturbance_band_hz`), or None with the warning
    why."""
    from hexaid.report.series import along

    try:
        from hexaid.analysis import disturbance_band_hz

        along_d = along(d_raw, direction_ned)
        return disturbance_band_hz(t[cov], along_d[cov]), []
    except InputError as exc:
        return None, [notice("disturbance-band-unknown", f"disturbance band: {exc.one_line()}")]


def _aligned_results(crit: Criteria, values: dict, skipped: dict[str, str], al: Alignment,
                     pulls: list[Pull]) -> list[CriterionResult]:
    """Step 7: the criteria, with ``alignment.clock_offset`` first and a failed
    ``dob.pulls`` when the load cell shows no pull during the flight."""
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
    return results
