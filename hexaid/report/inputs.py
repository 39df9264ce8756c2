"""The clock alignment of the report: the load cell on a uniform grid, the log-side record
and the alignment itself (step 3 of :func:`hexaid.report.build.build_report`).

Everything here is on the replay grid (log clock, [s]) or the load cell's own clock [s];
forces are in newtons along the tether (or a 3-D vector in NED for a 3-axis cell).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from hexaid.core.rotations import norm_last
from hexaid.errors import notice
from hexaid.report.align import MIN_TETHER_ANGLE_SIN, align_clocks, implied_tension_n
from hexaid.report.loadcell_disturbance import cell_force, unit_vectors
from hexaid.report.pulls import detect_pulls
from hexaid.report.steps import _load_band, _loadcell_q_d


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



def _implied(inp, u: np.ndarray | None, m: float) -> np.ndarray | None:
    """The tension [N] the measured acceleration implies
    (:func:`~hexaid.report.align.implied_tension_n`, no model) on the replay grid when the
    tether is clear of the thrust axis (sine of the angle >= ``MIN_TETHER_ANGLE_SIN`` at 95 %
    of the samples) and it is finite; None otherwise (and for a 3-axis cell, ``u`` None)."""
    from hexaid.core.rotations import quat_to_body_z

    if u is None:
        return None
    T, sin_a = implied_tension_n(inp.accel_minus_g, quat_to_body_z(inp.quat), u, m)
    return T if np.mean(sin_a >= MIN_TETHER_ANGLE_SIN) >= 0.95 and np.all(np.isfinite(T)) else None


def _alignment_record(inp, d_force: np.ndarray, u: np.ndarray | None, mass_kg: float, Q,
                      implied: np.ndarray | None) -> tuple[np.ndarray, str]:
    """The log-side record of the clock alignment [N] and what it is.

    For a tension cell, the ``implied`` tension (:func:`_implied`) through Q, when there is
    one; otherwise the ``force`` estimate along the tether (or its 3-D vector).
    """
    from hexaid.dob.freqfilter import filter_exact

    if u is not None:
        if implied is not None:
            return filter_exact(implied, inp.fs_hz, Q), ("the tension the measured acceleration "
                                                         "implies (no model), through Q")
        return mass_kg * np.einsum("ni,ni->n", d_force, u), (
            "the force estimate along the tether (the tether is too close to the thrust axis "
            "to separate the tension from the thrust)")
    return mass_kg * d_force, "the force estimate (3-D vector)"



def _clock_alignment(t, inp, d_force, u, m, Q, loadcell, crit, clock_offset_s, drift_ppm):
    """Steps 3 of :func:`build_report`: ``(Alignment, pulls on the cell's clock)``, or None
    when ``d_force`` is None and the alignment would need it (no model-free record)."""
    from hexaid.dob.freqfilter import filter_exact

    st = crit.settings
    implied = _implied(inp, u, m)
    if d_force is None and implied is None:     # no model-free record
        return None
    raw = cell_force(loadcell)
    tc, raw_u, fs_cell = _uniform(loadcell.t_s, raw)
    q_cell = filter_exact(raw_u, fs_cell, Q)
    mag = norm_last(raw_u) if raw_u.ndim == 2 else raw_u
    pulls_cell = detect_pulls(tc, mag)
    s_log, signal = _alignment_record(inp, d_force, u, m, Q, implied)
    al = align_clocks(t, s_log, tc, q_cell, [(p.onset_s - 2.0, p.end_s + 2.0) for p in pulls_cell],
                      clock_offset_s=clock_offset_s, drift_ppm=drift_ppm,
                      min_peak=float(crit.threshold("alignment", "peak_correlation", 0.8)),
                      max_peak_ratio=float(crit.threshold("alignment", "peak_ratio", 0.9)),
                      drift_min_span_s=float(st.get("drift_min_span_s", 60.0)),
                      max_ci95_half_s=float(crit.threshold("alignment", "offset_ci95_s", 0.01)))
    return dataclasses.replace(al, signal=signal), pulls_cell


def _alignment_key(t: np.ndarray, fs: float, m: float, veh) -> tuple:
    """What the model-free alignment depends on besides the log and the load cell: the
    replay grid, the mass and the Q-filter (equal keys, equal alignments)."""
    return (float(t[0]), float(t[-1]), int(t.size), float(fs), float(m), float(veh.tau_s),
            tuple(float(x) for x in veh.q_a))


def _early_alignment(flight, vehicle, loadcell, geom, crit, clock_offset_s, drift_ppm,
                     resampled=None):
    """The clock alignment from the vehicle file alone, while the identification runs:
    ``(key, (Alignment, pulls), (t, u), load cell, band)`` with the replay grid ``t`` [s],
    the tether's unit vectors ``u`` on it (:func:`tether_units` reuses them), the load cell
    on it through Q at that alignment (:func:`early_loadcell`; None when the alignment is
    ambiguous or the load cell does not cover the flight there) and the band of its
    disturbance (:func:`early_band`), or None when it would need a model (then it is made
    after the replays, as without identification) or anything fails here.

    ``resampled`` is :func:`hexaid.dob.replay.resample_inputs` of ``flight`` (made here
    when None): the alignment's record uses no thrust command, so it needs no thrust scale.
    """
    from hexaid.core.models import qfilter_coeffs
    from hexaid.dob.replay import resample_inputs

    try:
        inp = resampled if resampled is not None else resample_inputs(flight)
        t = inp.t_s
        u = None if geom.kind == "3-axis" else unit_vectors(geom, t, flight)
        Q = qfilter_coeffs(vehicle.tau_s, vehicle.q_a)
        res = _clock_alignment(t, inp, None, u, vehicle.mass_kg, Q, loadcell, crit,
                               clock_offset_s, drift_ppm)
    except ImportError:         # a defect of hexaid, not of the data: never hidden
        raise
    except Exception:           # noqa: BLE001 - the report's own path then says what is wrong
        return None
    if res is None:
        return None
    cell = _loadcell_beside(loadcell, t, inp.fs_hz, vehicle.mass_kg, geom, res[0], flight, Q, u)
    return (_alignment_key(t, inp.fs_hz, vehicle.mass_kg, vehicle), res, (t, u), cell,
            None if cell is None else _load_band(t, u, cell[0].accel_ned_mps2, cell[0].covered))


def _loadcell_beside(loadcell, t, fs, m, geom, al, flight, Q, u):
    """:func:`hexaid.report.steps._loadcell_q_d` at the early alignment ``al`` (it needs
    neither the identification nor the replays, so it is made while the identification
    runs), or None when the alignment is ambiguous or it fails (the report's own step then
    says why)."""
    from hexaid.errors import InputError

    if al.ambiguous:
        return None
    try:
        return _loadcell_q_d(loadcell, t, fs, m, geom, al, flight, Q, u)
    except InputError:
        return None


def early_band(early: tuple | None, t: np.ndarray, inp, m: float, veh):
    """The band of the load-cell disturbance and its warnings
    (:func:`hexaid.report.steps._load_band`) that the ``early`` alignment made with its load
    cell (:func:`early_loadcell`), when that is the one the report uses; else None."""
    if early_loadcell(early, t, inp, m, veh) is None:
        return None
    return early[4]


def early_loadcell(early: tuple | None, t: np.ndarray, inp, m: float, veh):
    """The load cell on the replay grid ``t`` [s] through Q that the ``early`` alignment
    (:func:`_early_alignment`) made, ``(disturbance, Q·d, warnings)``, when it was made for
    the same grid, mass ``m`` [kg] and Q-filter (so at the alignment
    :func:`_alignment_step` takes from it); else None."""
    if (early is None or early[3] is None or early[0] != _alignment_key(t, inp.fs_hz, m, veh)
            or not np.array_equal(early[2][0], t)):
        return None
    return early[3]


def tether_units(early: tuple | None, geom, t: np.ndarray, flight) -> np.ndarray | None:
    """The tether's unit vectors (N, 3) on the replay grid ``t`` [s]
    (:func:`~hexaid.report.loadcell_disturbance.unit_vectors`; None for a 3-axis cell),
    those the ``early`` alignment (:func:`_early_alignment`) made when it was on the same
    grid."""
    if geom.kind == "3-axis":
        return None
    if early is not None and np.array_equal(early[2][0], t):
        return early[2][1]
    return unit_vectors(geom, t, flight)


def early_alignment_fits(early: tuple | None, t: np.ndarray, inp, m: float, veh) -> bool:
    """Whether the ``early`` alignment (:func:`_early_alignment`) was made for the replay
    grid ``t`` [s] (of the inputs ``inp``), the mass ``m`` [kg] and ``veh``'s Q-filter: then
    it is the report's (:func:`_alignment_step`), which needs no ``force`` estimate."""
    return early is not None and early[0] == _alignment_key(t, inp.fs_hz, m, veh)


def _alignment_step(early: tuple | None, t: np.ndarray, inp, d_force: np.ndarray | None,
                    u: np.ndarray | None, m: float, Q, veh, loadcell, crit, clock_offset_s,
                    drift_ppm) -> tuple[Any, list, list[str]]:
    """Step 3 of :func:`hexaid.report.build.build_report`: ``(Alignment, pulls on the cell's
    clock, warnings)``; the ``early`` alignment (:func:`_early_alignment`) when it fits
    (:func:`early_alignment_fits`; ``d_force`` may then be None), else
    :func:`_clock_alignment` on the ``force`` estimate ``d_force`` [m/s², NED]."""
    if early_alignment_fits(early, t, inp, m, veh):
        al, pulls_cell = early[1]
    else:
        al, pulls_cell = _clock_alignment(t, inp, d_force, u, m, Q, loadcell, crit,
                                          clock_offset_s, drift_ppm)
    warns = [] if pulls_cell else [notice(
        "no-pull", "the load cell shows no pull (its force never rises clearly above the slack "
        "level): nothing to compare the estimates with", channel="load cell")]
    return al, pulls_cell, warns
