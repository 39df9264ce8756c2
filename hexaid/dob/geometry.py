"""Rotations and the acceleration map G of eq. 5-8, derived from eq. 2 in NED/FRD.

Eq. 2: ``m ẍ = R(q) [0, 0, -u4]^T + m g Z_e`` with R body FRD -> earth NED and ZYX
Euler angles (yaw ψ, pitch θ, roll φ).  The body z axis in earth axes is R's third column
``[cφ sθ cψ + sφ sψ, cφ sθ sψ - sφ cψ, cφ cθ]``, so

    ẍ = -(u4/m)(cφ sθ cψ + sφ sψ),  ÿ = -(u4/m)(cφ sθ sψ - sφ cψ),  z̈ = -(u4/m) cφ cθ + g.

**Departure from the paper:** its eq. 4, 6 and 7 print these lateral rows with a ``+``
sign; in NED/FRD a nose-up pitch (θ > 0) accelerates the vehicle towards -x, so the
sign-corrected small-angle G used here is

    G(q, u4) = [[-(u4/m) sψ, -(u4/m) cψ, 0],
                [ (u4/m) cψ, -(u4/m) sψ, 0],
                [ 0,          0,         -(1/m) cφ cθ]]

with ``ẍ = G r + g Z_e`` and ``r = [φ, θ, u4]``.  ``tests/test_geometry.py`` checks it
against the full rotation.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "G_MPS2",
    "quat_to_rotmat",
    "quat_to_body_z",
    "quat_to_euler",
    "euler_to_quat",
    "quat_multiply",
    "quat_conjugate",
    "rotate_body_to_earth",
    "g_matrix",
    "g_inverse",
    "accel_from_attitude_thrust",
    "attitude_thrust_from_accel",
    "rotmat_to_quat",
]

#: standard gravity [m/s²] (DESIGN.md)
G_MPS2 = 9.80665


def quat_to_rotmat(q: np.ndarray) -> np.ndarray:
    """Rotation matrices body -> earth from quaternions ``[w, x, y, z]``, shape (..., 3, 3)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def quat_to_body_z(q: np.ndarray) -> np.ndarray:
    """The body z axis in earth axes (third column of :func:`quat_to_rotmat`), shape
    (..., 3), without the other eight entries."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)],
                    axis=-1)


def quat_to_euler(q: np.ndarray) -> np.ndarray:
    """ZYX Euler angles ``[φ, θ, ψ]`` [rad] (roll, pitch, yaw) of quaternions ``[w,x,y,z]``."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    phi = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    theta = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    psi = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([phi, theta, psi], axis=-1)


def euler_to_quat(euler: np.ndarray) -> np.ndarray:
    """Quaternions ``[w, x, y, z]`` from ZYX Euler angles ``[φ, θ, ψ]`` [rad]."""
    e = np.asarray(euler, dtype=np.float64)
    cr, sr = np.cos(e[..., 0] / 2), np.sin(e[..., 0] / 2)
    cp, sp = np.cos(e[..., 1] / 2), np.sin(e[..., 1] / 2)
    cy, sy = np.cos(e[..., 2] / 2), np.sin(e[..., 2] / 2)
    return np.stack([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ], axis=-1)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` of quaternions ``[w, x, y, z]``."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], axis=-1)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate (inverse of a unit quaternion)."""
    q = np.asarray(q, dtype=np.float64)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def rotate_body_to_earth(q: np.ndarray, v_body: np.ndarray) -> np.ndarray:
    """``R(q) v`` for arrays of quaternions (N, 4) and body vectors (N, 3), without forming
    the rotation matrices."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v_body, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w = q[..., 0]
    u = [q[..., 1], q[..., 2], q[..., 3]]
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    # v' = v + 2 w (u × v) + 2 u × (u × v)  (the rotation by a unit quaternion)
    cx, cy, cz = u[1] * vz - u[2] * vy, u[2] * vx - u[0] * vz, u[0] * vy - u[1] * vx
    ddx, ddy, ddz = u[1] * cz - u[2] * cy, u[2] * cx - u[0] * cz, u[0] * cy - u[1] * cx
    return np.stack([vx + 2 * (w * cx + ddx), vy + 2 * (w * cy + ddy), vz + 2 * (w * cz + ddz)],
                    axis=-1)


def g_matrix(euler: np.ndarray, u4_n: np.ndarray, mass_kg: float) -> np.ndarray:
    """The sign-corrected small-angle G of eq. 7 (module docstring), shape (N, 3, 3).

    Parameters
    ----------
    euler : ndarray (N, 3) [rad]
        ``[φ, θ, ψ]`` at which G is evaluated (ψ for the lateral rows, φ, θ for the z row).
    u4_n : ndarray (N,) [N]
        Collective thrust used as the lateral gain.
    mass_kg : float [kg]
    """
    e = np.atleast_2d(np.asarray(euler, dtype=np.float64))
    u = np.broadcast_to(np.asarray(u4_n, dtype=np.float64), e.shape[:1])
    k = u / mass_kg
    sp, cp = np.sin(e[:, 2]), np.cos(e[:, 2])
    G = np.zeros((e.shape[0], 3, 3))
    G[:, 0, 0] = -k * sp
    G[:, 0, 1] = -k * cp
    G[:, 1, 0] = k * cp
    G[:, 1, 1] = -k * sp
    G[:, 2, 2] = -np.cos(e[:, 0]) * np.cos(e[:, 1]) / mass_kg
    return G


def g_inverse(euler: np.ndarray, u4_n: np.ndarray, mass_kg: float) -> np.ndarray:
    """Inverse of :func:`g_matrix`, shape (N, 3, 3) (closed form, no matrix solve)."""
    e = np.atleast_2d(np.asarray(euler, dtype=np.float64))
    u = np.broadcast_to(np.asarray(u4_n, dtype=np.float64), e.shape[:1])
    k = mass_kg / u
    sp, cp = np.sin(e[:, 2]), np.cos(e[:, 2])
    Gi = np.zeros((e.shape[0], 3, 3))
    Gi[:, 0, 0] = -k * sp
    Gi[:, 0, 1] = k * cp
    Gi[:, 1, 0] = -k * cp
    Gi[:, 1, 1] = -k * sp
    Gi[:, 2, 2] = -mass_kg / (np.cos(e[:, 0]) * np.cos(e[:, 1]))
    return Gi


def accel_from_attitude_thrust(q: np.ndarray, u4_n: np.ndarray, mass_kg: float) -> np.ndarray:
    """Exact eq. 2: earth acceleration ``R(q)[0,0,-u4]/m + g Z_e`` [m/s², NED], shape (N, 3)."""
    a = -quat_to_body_z(q) * (np.asarray(u4_n, dtype=np.float64)[..., None] / mass_kg)
    a[..., 2] += G_MPS2
    return a


def attitude_thrust_from_accel(
    accel_ned: np.ndarray, yaw_rad: np.ndarray, mass_kg: float
) -> tuple[np.ndarray, np.ndarray]:
    """Exact inversion of eq. 2: roll, pitch and thrust that produce an earth acceleration.

    Returns ``(q, u4_n)``: the attitude quaternions (N, 4) with the given yaw whose body
    -z axis points along ``accel - g Z_e``, and the thrust magnitude [N].
    """
    a = np.atleast_2d(np.asarray(accel_ned, dtype=np.float64))
    f = a.copy()
    f[:, 2] -= G_MPS2                      # thrust acceleration, NED
    u4 = mass_kg * np.linalg.norm(f, axis=1)
    zb = -f / np.linalg.norm(f, axis=1, keepdims=True)   # body z in earth axes
    psi = np.broadcast_to(np.asarray(yaw_rad, dtype=np.float64), a.shape[:1])
    # ZYX Euler: body x lies in the vertical plane of the heading, i.e. it is orthogonal
    # to the heading frame's y axis y_C = [-sin ψ, cos ψ, 0] (as PX4's bodyzToAttitude)
    yc = np.stack([-np.sin(psi), np.cos(psi), np.zeros_like(psi)], axis=1)
    xb = np.cross(yc, zb)
    xb /= np.linalg.norm(xb, axis=1, keepdims=True)
    yb = np.cross(zb, xb)
    R = np.stack([xb, yb, zb], axis=2)
    return rotmat_to_quat(R), u4


def rotmat_to_quat(R: np.ndarray) -> np.ndarray:
    """Quaternions ``[w, x, y, z]`` (w ≥ 0) from rotation matrices (N, 3, 3)."""
    R = np.asarray(R, dtype=np.float64)
    tr = np.trace(R, axis1=-2, axis2=-1)
    q = np.empty(R.shape[:-2] + (4,))
    # Shepperd's method, branch per sample
    cands = np.stack([tr, R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]], axis=-1)
    idx = np.argmax(cands, axis=-1)
    for i in range(4):
        m = idx == i
        if not np.any(m):
            continue
        r = R[m]
        if i == 0:
            s = np.sqrt(1 + tr[m]) * 2
            q[m] = np.stack([0.25 * s, (r[:, 2, 1] - r[:, 1, 2]) / s,
                             (r[:, 0, 2] - r[:, 2, 0]) / s, (r[:, 1, 0] - r[:, 0, 1]) / s], -1)
        elif i == 1:
            s = np.sqrt(1 + r[:, 0, 0] - r[:, 1, 1] - r[:, 2, 2]) * 2
            q[m] = np.stack([(r[:, 2, 1] - r[:, 1, 2]) / s, 0.25 * s,
                             (r[:, 0, 1] + r[:, 1, 0]) / s, (r[:, 0, 2] + r[:, 2, 0]) / s], -1)
        elif i == 2:
            s = np.sqrt(1 + r[:, 1, 1] - r[:, 0, 0] - r[:, 2, 2]) * 2
            q[m] = np.stack([(r[:, 0, 2] - r[:, 2, 0]) / s, (r[:, 0, 1] + r[:, 1, 0]) / s,
                             0.25 * s, (r[:, 1, 2] + r[:, 2, 1]) / s], -1)
        else:
            s = np.sqrt(1 + r[:, 2, 2] - r[:, 0, 0] - r[:, 1, 1]) * 2
            q[m] = np.stack([(r[:, 1, 0] - r[:, 0, 1]) / s, (r[:, 0, 2] + r[:, 2, 0]) / s,
                             (r[:, 1, 2] + r[:, 2, 1]) / s, 0.25 * s], -1)
    q *= np.where(q[..., :1] < 0, -1.0, 1.0)
    return q
