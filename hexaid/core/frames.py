"""Gravity and the acceleration map G of eq. 5-8, derived from eq. 2 in NED/FRD.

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

import math

import numpy as np

from hexaid.core.rotations import quat_to_body_z, rotmat_to_quat

__all__ = [
    "G_MPS2",
    "g_matrix",
    "g_inverse",
    "g_terms",
    "g_times",
    "accel_from_attitude_thrust",
    "attitude_thrust_from_accel",
    "attitude_thrust_of_accel",
]

#: standard gravity [m/s²] (DESIGN.md)
G_MPS2 = 9.80665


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
    return _g_filled(_g_entries(g_terms(euler), u4_n, mass_kg, inverse=False))


def g_inverse(euler: np.ndarray, u4_n: np.ndarray, mass_kg: float) -> np.ndarray:
    """Inverse of :func:`g_matrix`, shape (N, 3, 3) (closed form, no matrix solve)."""
    return _g_filled(_g_entries(g_terms(euler), u4_n, mass_kg, inverse=True))


def _g_entries(terms: tuple[np.ndarray, np.ndarray, np.ndarray], u4_n: np.ndarray,
               mass_kg: float, inverse: bool) -> tuple[np.ndarray, ...]:
    """G's (or G⁻¹'s) non-zero entries ``(a00, a01, a10, a22)``, each (N,); ``a11 = a00``.

    G: ``k = u/m``, ``[[-k sψ, -k cψ], [k cψ, -k sψ]]``, ``-cφ cθ / m``;
    G⁻¹: ``k = m/u``, ``[[-k sψ, k cψ], [-k cψ, -k sψ]]``, ``-m / (cφ cθ)``.
    ``(-k) x = -(k x)`` exactly, so each entry's magnitude is computed once.
    """
    sp, cp, cc = terms
    u = np.broadcast_to(np.asarray(u4_n, dtype=np.float64), sp.shape)
    k = mass_kg / u if inverse else u / mass_kg
    a00 = -(k * sp)
    kc = k * cp
    if inverse:
        return a00, kc, -kc, -mass_kg / cc
    return a00, -kc, kc, -cc / mass_kg


def _g_filled(entries: tuple[np.ndarray, ...]) -> np.ndarray:
    """The (N, 3, 3) matrices of :func:`_g_entries`."""
    a00, a01, a10, a22 = entries
    G = np.zeros((a00.shape[0], 3, 3))
    G[:, 0, 0] = G[:, 1, 1] = a00
    G[:, 0, 1] = a01
    G[:, 1, 0] = a10
    G[:, 2, 2] = a22
    return G


#: rows of Euler angles at a time in :func:`g_terms` (its temporaries stay in the cache and
#: are not fresh memory for each long record; the same values as on the whole array)
_TERMS_BLOCK = 65_536


def g_terms(euler: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The attitude terms of :func:`g_matrix` and :func:`g_inverse`: ``(sin ψ, cos ψ,
    cos φ cos θ)``, each (N,), for :func:`g_times` (computed once for both)."""
    e = np.atleast_2d(np.asarray(euler, dtype=np.float64))
    n = e.shape[0]
    if n <= _TERMS_BLOCK:
        return np.sin(e[:, 2]), np.cos(e[:, 2]), np.cos(e[:, 0]) * np.cos(e[:, 1])
    sp, cp, cc = np.empty(n), np.empty(n), np.empty(n)
    for a in range(0, n, _TERMS_BLOCK):     # elementwise: each block's values are the whole's
        b = e[a:a + _TERMS_BLOCK]
        np.sin(b[:, 2], out=sp[a:a + _TERMS_BLOCK])
        np.cos(b[:, 2], out=cp[a:a + _TERMS_BLOCK])
        np.multiply(np.cos(b[:, 0]), np.cos(b[:, 1]), out=cc[a:a + _TERMS_BLOCK])
    return sp, cp, cc


def g_times(terms: tuple[np.ndarray, np.ndarray, np.ndarray], u4_n: np.ndarray,
            mass_kg: float, v: np.ndarray, inverse: bool = False) -> np.ndarray:
    """``G v`` (or ``G⁻¹ v``) per sample, shape (N, 3), without forming the matrices.

    The values of ``np.einsum("nij,nj->ni", g_matrix(euler, u4_n, mass_kg), v)`` (or of
    :func:`g_inverse`) bit for bit: the same products, summed in einsum's order from 0
    over a row's three columns, G's zeros included (``0 * v`` keeps a NaN or infinite
    component of ``v`` in the sum as the matrix product does; tests/test_geometry.py).

    Parameters
    ----------
    terms : tuple of (N,) arrays
        :func:`g_terms` of the Euler angles [φ, θ, ψ] [rad].
    u4_n : (N,) array [N]
        Collective thrust (the lateral gain).
    mass_kg : float [kg]
    v : (N, 3) array
        ``[φ, θ, u4]``-like input for ``G`` [rad, rad, N]; NED acceleration for ``G⁻¹``
        [m/s²].
    inverse : bool
        ``G⁻¹ v`` instead of ``G v``.
    """
    a00, a01, a10, a22 = _g_entries(terms, u4_n, mass_kg, inverse)
    v = np.asarray(v, dtype=np.float64)
    v0, v1, v2 = v[:, 0], v[:, 1], v[:, 2]
    out = np.empty((a00.shape[0], 3))
    z2 = 0.0 * v2
    out[:, 0] = 0.0 + a00 * v0 + a01 * v1 + z2
    out[:, 1] = 0.0 + a10 * v0 + a00 * v1 + z2
    out[:, 2] = 0.0 + 0.0 * v0 + 0.0 * v1 + a22 * v2
    return out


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


def attitude_thrust_of_accel(a_c, psi: float, m: float, max_tilt: float
                             ) -> tuple[float, float, float]:
    """Eq. 8 exactly, for one commanded earth acceleration: ``(φ_d, θ_d, u4_d)`` [rad, rad, N].

    The scalar form of :func:`attitude_thrust_from_accel` (plain floats, for a per-step
    controller), with two limits a controller needs: the vertical thrust acceleration is at
    least 0.5 m/s² upwards, and the horizontal part is scaled down to a tilt of at most
    ``max_tilt`` [rad].

    Parameters
    ----------
    a_c : sequence of 3 float [m/s², NED]
        Commanded earth acceleration.
    psi : float [rad]
        Yaw.
    m : float [kg]
    max_tilt : float [rad]
    """
    fx, fy, fz = a_c[0], a_c[1], a_c[2] - G_MPS2
    if fz > -0.5:               # never command thrust downwards / to zero
        fz = -0.5
    # tilt limit: scale the horizontal part
    h = math.hypot(fx, fy)
    tmax = math.tan(max_tilt) * (-fz)
    if h > tmax:
        fx *= tmax / h
        fy *= tmax / h
    norm = math.sqrt(fx * fx + fy * fy + fz * fz)
    u4 = m * norm
    zb = (-fx / norm, -fy / norm, -fz / norm)
    # rotate into the yaw frame: body z components in the heading frame
    c, s = math.cos(psi), math.sin(psi)
    zx = c * zb[0] + s * zb[1]
    zy = -s * zb[0] + c * zb[1]
    zz = zb[2]
    # R = Rz(psi) Ry(theta) Rx(phi): body z = [cφ sθ, -sφ, cφ cθ] in the heading frame
    phi = math.asin(max(-1.0, min(1.0, -zy)))
    theta = math.atan2(zx, zz)
    return phi, theta, u4
