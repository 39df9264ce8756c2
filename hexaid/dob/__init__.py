"""The acceleration DOB: Q-filter (eq. 11), nominal models (eq. 14, 15), the online
discrete DOB, and the open-loop replay over recorded data (section IV)."""

from hexaid.core.models import (
    check_q_lambda_proper,
    nominal_attitude,
    nominal_thrust,
    qfilter,
    relative_degree,
)
from hexaid.dob.discrete import OnlineDob, discretise, nominal_models
from hexaid.dob.replay import DISCRETISATIONS, MODES, Replay, ReplayInputs, prepare_inputs, replay
from hexaid.dob.setup import (
    Completion,
    airborne_intervals,
    complete_vehicle,
    missing_for_replay,
    replay_airborne,
)

__all__ = [
    "qfilter",
    "nominal_attitude",
    "nominal_thrust",
    "relative_degree",
    "check_q_lambda_proper",
    "nominal_models",
    "discretise",
    "OnlineDob",
    "Replay",
    "ReplayInputs",
    "prepare_inputs",
    "replay",
    "MODES",
    "DISCRETISATIONS",
    "complete_vehicle",
    "Completion",
    "airborne_intervals",
    "replay_airborne",
    "missing_for_replay",
]
