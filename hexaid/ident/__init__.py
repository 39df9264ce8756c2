"""Identification (section V.B): thrust model K, T_th, ζ (eq. 15) and the delays T_n, T_p,
T_d = T_p - T_n (eq. 25) and the direct fit of Λ_p = e^{-s T_d} Λ_n (eq. 17) per channel,
with 95 % intervals.

``identify(flight, vehicle) -> Identification``; the pieces are public too.
"""

from hexaid.ident.attitude import AttitudeModel, attitude_tf, fit_attitude_gains
from hexaid.ident.delays import ChannelDelays, channel_delays, xcorr_delays
from hexaid.ident.fit import FitResult, fit_percent, hac_covariance, output_error_fit
from hexaid.ident.identify import identify
from hexaid.ident.lag import xcorr_lag_ranges_s, xcorr_lag_s
from hexaid.ident.lti import simulate_runs, zoh_delay_filter, zoh_response
from hexaid.ident.result import Identification, Trace
from hexaid.ident.segments import SegmentOptions, Segments, select_segments
from hexaid.ident.signals import IdentSignals, prepare_signals
from hexaid.ident.thrust import ThrustModel, fit_thrust, thrust_tf

__all__ = [
    "identify",
    "Identification",
    "Trace",
    "ThrustModel",
    "ChannelDelays",
    "AttitudeModel",
    "Segments",
    "SegmentOptions",
    "IdentSignals",
    "FitResult",
    "prepare_signals",
    "select_segments",
    "fit_thrust",
    "thrust_tf",
    "attitude_tf",
    "fit_attitude_gains",
    "channel_delays",
    "xcorr_delays",
    "output_error_fit",
    "hac_covariance",
    "fit_percent",
    "xcorr_lag_s",
    "xcorr_lag_ranges_s",
    "zoh_delay_filter",
    "zoh_response",
    "simulate_runs",
]
