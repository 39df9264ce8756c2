"""The batch's summary table: its columns (units in the names) and one row per flight.

Below :mod:`hexaid.batch.flight` (which fills the rows), :mod:`hexaid.batch.runner` and
:mod:`hexaid.batch.summary` (which render them), so that none of them imports another in
a circle.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Iterable

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

__all__ = ["COLUMNS", "summary_table"]

#: columns of the summary table, in order (units in the names; NaN/empty when not computed)
COLUMNS = (
    "flight", "vehicle", "status", "verdict", "verdict_reasons", "error", "format",
    "start_time_utc", "duration_s",
    "K_N", "K_mps2", "T_th_s", "zeta", "thrust_fit_percent", "thrust_reliable",
    "T_d_roll_s", "T_d_roll_lo_s", "T_d_roll_hi_s", "T_d_roll_reliable",
    "T_d_pitch_s", "T_d_pitch_lo_s", "T_d_pitch_hi_s", "T_d_pitch_reliable",
    "T_d_thrust_s", "T_d_thrust_lo_s", "T_d_thrust_hi_s", "T_d_thrust_reliable", "unreliable",
    "tau_s", "T_d_tau_s", "tau_source", "tau_min_small_gain_s", "tau_min_exact_s", "tau_max_s",
    "tau_small_gain_ok",
    "d_hat_rms_mps2",
    "report_pass", "dob_rmse_mps2", "dob_correlation", "dob_lag_s", "force_rmse_mps2",
    "clock_offset_s", "failures",
    "n_warnings", "elapsed_s", "log",
)


def summary_table(results: Iterable[Any]) -> "pd.DataFrame":
    """One row per flight (columns :data:`COLUMNS`), sorted by vehicle, start time, name.

    Parameters
    ----------
    results : iterable of :class:`~hexaid.batch.flight.FlightResult`
        Anything with the flight's summary row as ``row`` (a dict keyed by column).

    Returns
    -------
    pandas.DataFrame
        Flights without a vehicle name sort last; ``start_time_utc`` is ISO 8601 text
        (empty when the log has no absolute start).
    """
    import pandas as pd

    rows = [{c: r.row.get(c) for c in COLUMNS} for r in results]
    df = pd.DataFrame(rows, columns=list(COLUMNS))
    if df.empty:
        return df
    key = pd.DataFrame({
        "novehicle": df["vehicle"].fillna("").eq(""),
        "vehicle": df["vehicle"].fillna(""),
        "start": pd.to_datetime(df["start_time_utc"].fillna(""), utc=True, errors="coerce",
                                format="ISO8601"),
        "flight": df["flight"],
    })
    order = key.sort_values(["novehicle", "vehicle", "start", "flight"],
                            na_position="last", kind="stable").index
    return df.loc[order].reset_index(drop=True)
