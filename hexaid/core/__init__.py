"""The foundations every other layer builds on (below ``io``): frames and rotations, gravity
and the acceleration map G / G⁻¹ of eq. 2 and 5-8, PID gains, the nominal models of eq. 14
and 15, the autopilot cascades, and the Q-filter of eq. 11.

Pure functions and frozen dataclasses on plain numbers and arrays; nothing here reads a
file or imports another hexaid layer (``tests/test_layers.py``).
"""

from hexaid.core.frames import (
    G_MPS2,
    accel_from_attitude_thrust,
    attitude_thrust_from_accel,
    g_inverse,
    g_matrix,
)
from hexaid.core.models import (
    check_q_lambda_proper,
    nominal_attitude,
    nominal_attitude_coeffs,
    nominal_thrust,
    nominal_thrust_coeffs,
    qfilter,
    qfilter_coeffs,
    relative_degree,
)
from hexaid.core.pid import PID
from hexaid.core.rotations import (
    euler_to_quat,
    quat_conjugate,
    quat_multiply,
    quat_to_body_z,
    quat_to_euler,
    quat_to_rotmat,
    rotate_body_to_earth,
    rotmat_to_quat,
)

__all__ = [
    "G_MPS2", "g_matrix", "g_inverse", "accel_from_attitude_thrust", "attitude_thrust_from_accel",
    "PID",
    "qfilter", "qfilter_coeffs", "nominal_attitude", "nominal_attitude_coeffs", "nominal_thrust",
    "nominal_thrust_coeffs", "relative_degree", "check_q_lambda_proper",
    "quat_to_rotmat", "quat_to_body_z", "quat_to_euler", "euler_to_quat", "quat_multiply",
    "quat_conjugate", "rotate_body_to_earth", "rotmat_to_quat",
]
