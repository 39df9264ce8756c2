"""Rotations between the body frame FRD and the earth frame NED (DESIGN.md conventions).

Quaternions are ``[w, x, y, z]``, body to earth, as PX4 logs them; Euler angles are ZYX
``[φ, θ, ψ]`` (roll, pitch, yaw) [rad].  Two forms of the same formulas:

- array functions (``quat_to_rotmat``, ``quat_to_euler``, ...) for recorded data: any
  leading shape, time on the first axis;
- scalar functions (``rotmat_of_quat``, ``euler_of_quat``, ...) on plain floats, one sample
  at a time, for the per-step loops of the simulator and the online DOB (fast in CPython,
  no array overhead).

``tests/test_geometry.py`` checks both against each other and against the full rotation.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "norm_last",
    "quat_to_rotmat",
    "quat_to_body_z",
    "quat_to_euler",
    "quat_to_roll_pitch",
    "euler_to_quat",
    "quat_multiply",
    "quat_conjugate",
    "rotate_body_to_earth",
    "rotmat_to_quat",
    "rotmat_of_quat",
    "body_z_of_quat",
    "euler_of_quat",
    "quat_of_euler",
    "quat_mul",
    "quat_of_rotvec",
    "wrap_angle",
]


def norm_last(x: np.ndarray, keepdims: bool = False) -> np.ndarray:
    """``np.linalg.norm(x, axis=-1, keepdims=keepdims)`` of float64 ``x`` with a short last
    axis (vectors, quaternions), the same values bit for bit, 2-3× faster.

    numpy's norm reduces along the last axis in order from -0.0, ``((x0² + x1²) + x2²)``;
    this adds the same squares in the same order column by column, without the slow
    reduction over a length-3 or 4 axis (tests/test_geometry.py checks it against numpy).
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 0 or x.shape[-1] == 0:
        return np.linalg.norm(x, axis=-1, keepdims=keepdims)
    s = x[..., 0] * x[..., 0]
    for k in range(1, x.shape[-1]):
        s += x[..., k] * x[..., k]
    out = np.sqrt(s)
    return out[..., None] if keepdims else out


def quat_to_rotmat(q: np.ndarray) -> np.ndarray:
    """Rotation matrices body -> earth from quaternions ``[w, x, y, z]``, shape (..., 3, 3)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / norm_last(q, keepdims=True)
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
    (..., 3), without the other eight entries; a long record in blocks of
    :data:`_EULER_BLOCK` rows (the same values, 0.047 -> 0.027 CPU-s for 900 000 rows)."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim == 2 and q.shape[0] > _EULER_BLOCK:
        return _in_blocks(quat_to_body_z, q, 3)
    q = q / norm_last(q, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)],
                    axis=-1)


def quat_to_euler(q: np.ndarray) -> np.ndarray:
    """ZYX Euler angles ``[φ, θ, ψ]`` [rad] (roll, pitch, yaw) of quaternions ``[w,x,y,z]``."""
    return _euler(q, 3)


def quat_to_roll_pitch(q: np.ndarray) -> np.ndarray:
    """``[φ, θ]`` [rad] of :func:`quat_to_euler` (the same values), without the yaw."""
    return _euler(q, 2)


#: rows of quaternions converted at a time by :func:`_euler` and :func:`quat_to_body_z`
#: (their chains of elementwise operations stay in the cache; the same values as on the
#: whole array)
_EULER_BLOCK = 65_536


def _in_blocks(fn, q: np.ndarray, k: int) -> np.ndarray:
    """``fn(q)`` (rows of ``k`` from rows of ``q``, each from its own row alone) in blocks of
    :data:`_EULER_BLOCK` rows: its chain of elementwise operations stays in the cache."""
    out = np.empty((q.shape[0], k))
    for a in range(0, q.shape[0], _EULER_BLOCK):
        out[a:a + _EULER_BLOCK] = fn(q[a:a + _EULER_BLOCK])
    return out


def _euler(q: np.ndarray, k: int) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    if q.ndim == 2 and q.shape[0] > _EULER_BLOCK:
        return _in_blocks(lambda b: _euler(b, k), q, k)
    q = q / norm_last(q, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (k,))
    out[..., 0] = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    out[..., 1] = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    if k == 3:
        out[..., 2] = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return out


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
    q = q / norm_last(q, keepdims=True)
    w = q[..., 0]
    u = [q[..., 1], q[..., 2], q[..., 3]]
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    # v' = v + 2 w (u × v) + 2 u × (u × v)  (the rotation by a unit quaternion)
    cx, cy, cz = u[1] * vz - u[2] * vy, u[2] * vx - u[0] * vz, u[0] * vy - u[1] * vx
    ddx, ddy, ddz = u[1] * cz - u[2] * cy, u[2] * cx - u[0] * cz, u[0] * cy - u[1] * cx
    return np.stack([vx + 2 * (w * cx + ddx), vy + 2 * (w * cy + ddy), vz + 2 * (w * cz + ddz)],
                    axis=-1)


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


# --- scalar forms: one sample, plain floats ---------------------------------------------

def rotmat_of_quat(q) -> list[list[float]]:
    """Rotation matrix body -> earth of one unit quaternion ``(w, x, y, z)``, as nested lists
    (rows); :func:`quat_to_rotmat` for one sample, without the normalisation."""
    w, x, y, z = q
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]


def body_z_of_quat(qw: float, qx: float, qy: float, qz: float) -> tuple[float, float, float]:
    """The body z axis in earth axes (third column of :func:`rotmat_of_quat`) of one unit
    quaternion."""
    return 2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)


def euler_of_quat(qw: float, qx: float, qy: float, qz: float) -> tuple[float, float, float]:
    """ZYX Euler angles ``(φ, θ, ψ)`` [rad] of one unit quaternion (:func:`quat_to_euler`)."""
    phi = math.atan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    s = 2 * (qw * qy - qz * qx)
    theta = math.asin(1.0 if s > 1 else (-1.0 if s < -1 else s))
    psi = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    return phi, theta, psi


def quat_of_euler(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    """The quaternion ``(w, x, y, z)`` of ZYX Euler angles [rad] (:func:`euler_to_quat`)."""
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def quat_mul(a, b) -> tuple[float, float, float, float]:
    """Hamilton product ``a ⊗ b`` of two quaternions (:func:`quat_multiply`)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def quat_of_rotvec(rv) -> tuple[float, float, float, float]:
    """The unit quaternion of a rotation vector ``rv`` [rad] (axis times angle)."""
    a = math.sqrt(rv[0] ** 2 + rv[1] ** 2 + rv[2] ** 2)
    if a == 0:
        return (1.0, 0.0, 0.0, 0.0)
    s = math.sin(a / 2) / a
    return (math.cos(a / 2), rv[0] * s, rv[1] * s, rv[2] * s)


def wrap_angle(a):
    """An angle [rad] wrapped into ``[-π, π)``: a float, or an ndarray elementwise."""
    return (a + math.pi) % (2 * math.pi) - math.pi
