"""The sign-corrected G of eq. 7 against the full rotation of eq. 2 (NED/FRD)."""

from __future__ import annotations

import numpy as np
import pytest

from hexaid.core.frames import (
    G_MPS2,
    accel_from_attitude_thrust,
    attitude_thrust_from_accel,
    attitude_thrust_of_accel,
    g_inverse,
    g_matrix,
    g_terms,
    g_times,
)
from hexaid.core.rotations import (
    body_z_of_quat,
    euler_of_quat,
    euler_to_quat,
    quat_mul,
    quat_multiply,
    quat_of_euler,
    quat_of_rotvec,
    quat_to_body_z,
    quat_to_euler,
    quat_to_roll_pitch,
    quat_to_rotmat,
    rotate_body_to_earth,
    rotmat_of_quat,
    rotmat_to_quat,
    wrap_angle,
)

M = 2.1


def test_nose_up_pitch_accelerates_towards_minus_x():
    """The paper's eq. 4/6/7 print +; eq. 2 in NED/FRD gives -."""
    u4 = M * G_MPS2
    a = accel_from_attitude_thrust(euler_to_quat(np.array([[0.0, 0.1, 0.0]])), np.array([u4]), M)
    assert a[0, 0] < -0.9
    a = accel_from_attitude_thrust(euler_to_quat(np.array([[0.1, 0.0, 0.0]])), np.array([u4]), M)
    assert a[0, 1] > 0.9        # roll right -> east


@pytest.mark.parametrize("psi", [0.0, 0.7, -2.0, 3.0])
def test_g_is_the_linearisation_of_eq2(psi):
    u4 = M * G_MPS2 * 1.1
    h = 1e-6
    base = accel_from_attitude_thrust(euler_to_quat(np.array([[0.0, 0.0, psi]])), np.array([u4]), M)[0]
    jac = np.zeros((3, 3))
    for k, d in enumerate(([h, 0, 0], [0, h, 0])):
        e = np.array([[d[0], d[1], psi]])
        jac[:, k] = (accel_from_attitude_thrust(euler_to_quat(e), np.array([u4]), M)[0] - base) / h
    jac[:, 2] = (accel_from_attitude_thrust(euler_to_quat(np.array([[0.0, 0.0, psi]])),
                                            np.array([u4 + 1e-3]), M)[0] - base) / 1e-3
    G = g_matrix(np.array([[0.0, 0.0, psi]]), np.array([u4]), M)[0]
    np.testing.assert_allclose(G, jac, atol=1e-5)


def test_g_small_angle_error_and_inverse():
    rng = np.random.default_rng(0)
    eul = np.column_stack([rng.uniform(-0.05, 0.05, 50), rng.uniform(-0.05, 0.05, 50),
                           rng.uniform(-np.pi, np.pi, 50)])
    u4 = rng.uniform(15, 30, 50)
    G = g_matrix(eul, u4, M)
    Gi = g_inverse(eul, u4, M)
    np.testing.assert_allclose(np.einsum("nij,njk->nik", G, Gi), np.broadcast_to(np.eye(3), G.shape),
                               atol=1e-12)
    r = np.column_stack([eul[:, 0], eul[:, 1], u4])
    exact = accel_from_attitude_thrust(euler_to_quat(eul), u4, M)
    lin = np.einsum("nij,nj->ni", G, r) + np.array([0, 0, G_MPS2])
    # second-order small-angle error: |err| <= (u4/m) * (angle^2)
    assert np.abs(exact - lin).max() < (30 / M) * 0.05 ** 2 * 2


def test_exact_inversion_round_trip():
    rng = np.random.default_rng(1)
    a = np.column_stack([rng.uniform(-4, 4, 40), rng.uniform(-4, 4, 40), rng.uniform(-3, 3, 40)])
    yaw = rng.uniform(-3, 3, 40)
    q, u4 = attitude_thrust_from_accel(a, yaw, M)
    np.testing.assert_allclose(accel_from_attitude_thrust(q, u4, M), a, atol=1e-10)
    np.testing.assert_allclose(np.cos(quat_to_euler(q)[:, 2] - yaw), 1.0, atol=1e-10)


def test_quaternion_helpers():
    rng = np.random.default_rng(2)
    eul = np.column_stack([rng.uniform(-1, 1, 30), rng.uniform(-1.2, 1.2, 30), rng.uniform(-3, 3, 30)])
    q = euler_to_quat(eul)
    np.testing.assert_allclose(quat_to_euler(q), eul, atol=1e-12)
    R = quat_to_rotmat(q)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-12)
    # rotating vectors without the matrices: R v
    v = rng.standard_normal((30, 3))
    np.testing.assert_allclose(rotate_body_to_earth(2.5 * q, v), np.einsum("nij,nj->ni", R, v),
                               rtol=0, atol=1e-14)
    # the body z axis alone is R's third column (also for unnormalised quaternions)
    np.testing.assert_allclose(quat_to_body_z(3.0 * q), R[:, :, 2], rtol=0, atol=1e-15)
    q2 = rotmat_to_quat(R)
    np.testing.assert_allclose(np.abs(np.einsum("ni,ni->n", q, q2)), 1.0, atol=1e-12)
    # composition: R(a ⊗ b) = R(a) R(b)
    ab = quat_multiply(q[:15], q[15:])
    np.testing.assert_allclose(quat_to_rotmat(ab), np.einsum("nij,njk->nik", R[:15], R[15:]),
                               atol=1e-12)


def test_scalar_forms_agree_with_the_array_forms():
    """The per-step scalar helpers (simulator, online DOB) give the array helpers' values."""
    rng = np.random.default_rng(5)
    eul = np.column_stack([rng.uniform(-1, 1, 20), rng.uniform(-1.2, 1.2, 20), rng.uniform(-3, 3, 20)])
    q = euler_to_quat(eul)
    for k in range(20):
        qk = tuple(float(x) for x in q[k])
        np.testing.assert_allclose(quat_of_euler(*eul[k]), q[k], rtol=0, atol=1e-15)
        np.testing.assert_allclose(euler_of_quat(*qk), eul[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(rotmat_of_quat(qk), quat_to_rotmat(q[k]), rtol=0, atol=1e-14)
        np.testing.assert_allclose(body_z_of_quat(*qk), quat_to_body_z(q[k]), rtol=0, atol=1e-14)
        j = (k + 7) % 20
        np.testing.assert_allclose(quat_mul(qk, tuple(q[j])), quat_multiply(q[k], q[j]), rtol=0, atol=1e-14)
    # a rotation vector: angle 0.3 rad about z is the yaw quaternion of 0.3 rad
    np.testing.assert_allclose(quat_of_rotvec((0.0, 0.0, 0.3)), euler_to_quat([0.0, 0.0, 0.3]), atol=1e-15)
    assert quat_of_rotvec((0.0, 0.0, 0.0)) == (1.0, 0.0, 0.0, 0.0)
    assert wrap_angle(3 * np.pi / 2) == pytest.approx(-np.pi / 2)
    assert wrap_angle(-3 * np.pi / 2) == pytest.approx(np.pi / 2)


def test_scalar_inversion_of_eq8_and_its_limits():
    """The per-step inversion equals the array one inside its limits, and clamps outside."""
    rng = np.random.default_rng(8)
    a = np.column_stack([rng.uniform(-3, 3, 15), rng.uniform(-3, 3, 15), rng.uniform(-3, 3, 15)])
    psi = rng.uniform(-3, 3, 15)
    q, u4 = attitude_thrust_from_accel(a, psi, M)
    eul = quat_to_euler(q)
    for k in range(15):
        phi, theta, u = attitude_thrust_of_accel(tuple(a[k]), float(psi[k]), M, max_tilt=1.2)
        np.testing.assert_allclose((phi, theta, u), (eul[k, 0], eul[k, 1], u4[k]), rtol=0, atol=1e-12)
    # a commanded free fall still thrusts 0.5 m/s² upwards; a tilt beyond the limit is cut to it
    assert attitude_thrust_of_accel((0.0, 0.0, G_MPS2), 0.0, M, 0.5) == pytest.approx((0.0, 0.0, 0.5 * M))
    phi, theta, _ = attitude_thrust_of_accel((-30.0, 0.0, 0.0), 0.0, M, 0.4)
    assert theta == pytest.approx(0.4) and phi == pytest.approx(0.0)


def test_norm_last_is_numpys_norm_bit_for_bit():
    """The column-by-column norm of the hot paths (quaternions, vectors) equals
    np.linalg.norm(axis=-1) bit for bit: NaN, inf, -0, huge and tiny values, views, one
    vector, and 1 to 4 components."""
    from hexaid.core.rotations import norm_last

    rng = np.random.default_rng(7)
    with np.errstate(over="ignore"):
        for k in (1, 2, 3, 4):
            x = rng.standard_normal((50_001, k)) * 10.0 ** rng.uniform(-200, 200, (50_001, 1))
            x[rng.integers(0, x.shape[0], 40), rng.integers(0, k, 40)] = np.nan
            x[rng.integers(0, x.shape[0], 40), rng.integers(0, k, 40)] = -np.inf
            x[rng.integers(0, x.shape[0], 40)] = -0.0
            for arr in (x, np.asfortranarray(x), np.hstack([x, x])[:, :k], x[::3]):
                for keep in (False, True):
                    a = np.linalg.norm(arr, axis=-1, keepdims=keep)
                    b = norm_last(arr, keepdims=keep)
                    assert a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))
    q = np.array([0.3, -0.1, 0.2, 0.9])
    assert norm_last(q) == np.linalg.norm(q, axis=-1)
    assert np.array_equal(norm_last(q, keepdims=True), np.linalg.norm(q, axis=-1, keepdims=True))


def test_euler_angles_in_blocks_are_the_whole_arrays_bit_for_bit():
    """quat_to_euler / quat_to_roll_pitch / quat_to_body_z convert a long record in blocks
    (cache-sized): the values of the unblocked formula on each part, bit for bit, across
    the block edge."""
    from hexaid.core import rotations

    q = np.random.default_rng(3).normal(size=(rotations._EULER_BLOCK + 1001, 4))
    cut = rotations._EULER_BLOCK - 7
    for fn in (rotations.quat_to_euler, rotations.quat_to_roll_pitch, rotations.quat_to_body_z):
        whole = fn(q)
        parts = np.concatenate([fn(q[:cut]), fn(q[cut:])])      # each part below one block
        assert np.array_equal(whole.view(np.int64), parts.view(np.int64))
    assert np.array_equal(rotations.quat_to_euler(q[5]), rotations.quat_to_euler(q[5:6])[0])
    # the body z axis is the rotation matrix's third column (unblocked), bit for bit
    assert np.array_equal(rotations.quat_to_body_z(q).view(np.int64),
                          np.ascontiguousarray(rotations.quat_to_rotmat(q)[:, :, 2]).view(np.int64))


def test_g_times_is_the_matrix_product_bit_for_bit():
    """The replay's G v / G⁻¹ v without the (N, 3, 3) matrices: einsum's values, signed
    zeros, NaN and infinite components included."""
    rng = np.random.default_rng(5)
    n = 5000
    eul = rng.normal(0.0, 1.0, (n, 3))
    u4 = rng.uniform(5.0, 40.0, n)
    v = rng.normal(0.0, 3.0, (n, 3))
    v[:50] = 0.0
    v[50:100] = -0.0
    v[100:110, 2] = np.inf
    v[110:120, 0] = np.nan
    v[120:130, 1] = -np.inf
    eul[130:140] = -0.0
    terms = g_terms(eul)
    with np.errstate(all="ignore"):
        for inverse, mat in ((False, g_matrix), (True, g_inverse)):
            want = np.einsum("nij,nj->ni", mat(eul, u4, M), v)
            got = g_times(terms, u4, M, v, inverse=inverse)
            assert np.array_equal(got.view(np.uint64), want.view(np.uint64))


def test_roll_pitch_are_the_euler_angles():
    q = euler_to_quat(np.random.default_rng(6).normal(0.0, 1.0, (500, 3))) * 1.3
    e = quat_to_euler(q)
    assert np.array_equal(quat_to_roll_pitch(q), e[:, :2])


def test_g_terms_in_blocks_are_the_whole_arrays_bit_for_bit():
    """g_terms works through a long record in blocks (its temporaries cache-sized): the
    values of the unblocked formula, bit for bit, across the block edges, signed zeros,
    large angles and NaN included."""
    from hexaid.core import frames

    rng = np.random.default_rng(11)
    n = 2 * frames._TERMS_BLOCK + 1234
    eul = rng.normal(0.0, 2.0, (n, 3))
    eul[frames._TERMS_BLOCK - 3:frames._TERMS_BLOCK + 3] = -0.0
    eul[100:110] *= 1e6
    eul[200, 1] = np.nan
    got = g_terms(eul)
    want = (np.sin(eul[:, 2]), np.cos(eul[:, 2]), np.cos(eul[:, 0]) * np.cos(eul[:, 1]))
    for g, w in zip(got, want):
        assert g.shape == (n,) and np.array_equal(g.view(np.uint64), w.view(np.uint64))
    small = g_terms(eul[:5])       # below one block: the formula itself
    assert all(np.array_equal(s, w[:5]) for s, w in zip(small, want))
