"""Identification (section V.B): thrust model K, T_th, ζ (eq. 15) and the delays T_n, T_p,
T_d = T_p - T_n (eq. 25) and the direct fit of Λ_p = e^{-s T_d} Λ_n (eq. 17) per channel,
with 95 % intervals.

``identify(flight, vehicle) -> Identification``; the pieces are public too.
"""

import importlib

#: public name -> submodule; imported on first use (PEP 562), so that importing one
#: submodule (the replay uses ``segments``) does not import scipy's optimiser
_WHERE = {
    "AttitudeModel": "attitude", "attitude_tf": "attitude", "fit_attitude_gains": "attitude",
    "ChannelDelays": "delays", "channel_delays": "delays", "xcorr_delays": "delays",
    "FitResult": "fit", "fit_percent": "fit", "hac_covariance": "fit",
    "output_error_fit": "fit", "identify": "identification", "xcorr_lag_ranges_s": "lag",
    "xcorr_lag_s": "lag", "simulate_runs": "lti", "zoh_delay_filter": "lti",
    "zoh_response": "lti", "Identification": "result", "Trace": "result",
    "SegmentOptions": "segments", "Segments": "segments", "select_segments": "segments",
    "IdentSignals": "signals", "prepare_signals": "signals", "ThrustModel": "thrust",
    "fit_thrust": "thrust_fit", "thrust_tf": "thrust",
}


def __getattr__(name: str):
    if name in _WHERE:
        value = getattr(importlib.import_module(f"hexaid.ident.{_WHERE[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'hexaid.ident' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_WHERE))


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
