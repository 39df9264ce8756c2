"""hexaid's frames, G and replay against independent oracles (tests/oracle.py):
``scipy.spatial.transform.Rotation`` for every frame conversion, ``scipy.signal``'s
``cont2discrete`` / ``lfilter`` and ``lsim`` of the paper's continuous filters for the
replay.  No comparison here uses a hexaid function on both sides."""

from __future__ import annotations

import numpy as np
import pytest
from oracle import (
    G,
    euler_zyx,
    exact_dob,
    g_small_angle,
    lambda_attitude,
    lambda_thrust,
    online_dob,
    rotation,
)
from scipy.spatial.transform import Rotation

from hexaid.core.frames import accel_from_attitude_thrust, attitude_thrust_from_accel, g_inverse, g_matrix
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
from hexaid.dob import replay
from hexaid.io import read_flight
from hexaid.sim.core import simulate
from hexaid.sim.folder import sample_vehicle, write_flight_folder
from hexaid.sim.scenarios import circle

M = 2.1
RNG = np.random.default_rng(7)
QUATS = Rotation.random(200, random_state=3).as_quat()[:, [3, 0, 1, 2]]      # w, x, y, z
EULER = np.column_stack([RNG.uniform(-1.2, 1.2, 200), RNG.uniform(-1.2, 1.2, 200),
                         RNG.uniform(-3.1, 3.1, 200)])                           # φ, θ, ψ


def _same_rotation(qa, qb, atol=1e-12):
    """Quaternions equal up to their sign."""
    d = np.minimum(np.abs(qa - qb).max(axis=1), np.abs(qa + qb).max(axis=1))
    assert d.max() < atol


def test_rotation_matrix_and_body_z_against_scipy():
    R = rotation(QUATS).as_matrix()
    np.testing.assert_allclose(quat_to_rotmat(QUATS), R, atol=1e-12)
    np.testing.assert_allclose(quat_to_body_z(QUATS), R[:, :, 2], atol=1e-12)
    _same_rotation(rotmat_to_quat(R), QUATS)


def test_euler_conversions_against_scipy():
    q = Rotation.from_euler("ZYX", EULER[:, ::-1]).as_quat()[:, [3, 0, 1, 2]]
    _same_rotation(euler_to_quat(EULER), q)
    np.testing.assert_allclose(quat_to_euler(q), EULER, atol=1e-9)
    np.testing.assert_allclose(quat_to_euler(QUATS), euler_zyx(QUATS), atol=1e-9)


def test_quaternion_algebra_and_rotation_against_scipy():
    a, b = QUATS[:100], QUATS[100:]
    prod = (rotation(a) * rotation(b)).as_quat()[:, [3, 0, 1, 2]]
    _same_rotation(quat_multiply(a, b), prod)
    _same_rotation(quat_conjugate(a), rotation(a).inv().as_quat()[:, [3, 0, 1, 2]])
    v = RNG.normal(size=(200, 3))
    np.testing.assert_allclose(rotate_body_to_earth(QUATS, v), rotation(QUATS).apply(v), atol=1e-12)


def test_eq2_and_its_exact_inversion_against_scipy():
    u4 = RNG.uniform(5.0, 40.0, 200)
    a = accel_from_attitude_thrust(QUATS, u4, M)
    want = rotation(QUATS).apply(np.column_stack([np.zeros(200), np.zeros(200), -u4 / M]))
    want[:, 2] += G
    np.testing.assert_allclose(a, want, atol=1e-12)
    # the inversion picks the upright solution: check it on upright attitudes
    upright = Rotation.from_euler("ZYX", EULER[:, ::-1]).as_quat()[:, [3, 0, 1, 2]]
    a = accel_from_attitude_thrust(upright, u4, M)
    want = rotation(upright).apply(np.column_stack([np.zeros(200), np.zeros(200), -u4 / M]))
    want[:, 2] += G
    np.testing.assert_allclose(a, want, atol=1e-12)
    psi = EULER[:, 2]
    q, u = attitude_thrust_from_accel(a, psi, M)
    np.testing.assert_allclose(u, u4, rtol=1e-12)
    back = rotation(q).apply(np.column_stack([np.zeros(200), np.zeros(200), -u / M]))
    back[:, 2] += G
    np.testing.assert_allclose(back, a, atol=1e-10)
    np.testing.assert_allclose(np.angle(np.exp(1j * (euler_zyx(q)[:, 2] - psi))), 0.0, atol=1e-9)


@pytest.mark.parametrize("psi", [0.0, 0.7, -2.0, 3.0])
def test_g_is_the_linearisation_of_the_scipy_rotation(psi):
    """G [φ, θ, u4] equals R(φ, θ, ψ)[0, 0, -u4]/m to second order in the tilt, with R from
    scipy; G⁻¹ is G's matrix inverse."""
    u4 = 1.1 * M * G
    for tilt in (1e-2, 1e-3):
        e = np.array([[tilt, -0.7 * tilt, psi]])
        exact = Rotation.from_euler("ZYX", e[0, ::-1]).apply([0.0, 0.0, -u4 / M])
        lin = g_matrix(e, np.array([u4]), M)[0] @ np.array([tilt, -0.7 * tilt, u4])
        assert np.abs(lin - exact).max() <= 2.0 * tilt ** 2 * u4 / M
    np.testing.assert_allclose(g_matrix(EULER, np.full(200, u4), M),
                               g_small_angle(EULER, np.full(200, u4), M), atol=1e-12)
    np.testing.assert_allclose(g_inverse(EULER, np.full(200, u4), M),
                               np.linalg.inv(g_small_angle(EULER, np.full(200, u4), M)), atol=1e-12)


@pytest.fixture(scope="module")
def circle_replay(tmp_path_factory):
    scen = circle(seed=8, duration_s=14.0)
    res = simulate(scen.config)
    folder = write_flight_folder(scen, res, "ulog", tmp_path_factory.mktemp("o") / "c", seed=8)
    v = res.config.vehicle
    veh = sample_vehicle(res, scen).replace(T_th_s=v.T_th_s, zeta=v.zeta,
                                            thrust_scale_n=v.thrust_scale_n)
    lams = [lambda_attitude(v.roll.P, v.roll.I, v.roll.D, v.inertia_kg_m2[0]),
            lambda_attitude(v.pitch.P, v.pitch.I, v.pitch.D, v.inertia_kg_m2[1]),
            lambda_thrust(v.thrust_pid.P, v.thrust_pid.I, v.thrust_pid.D, v.T_th_s, v.zeta)]
    return read_flight(folder / "flight.ulg"), veh, lams, res.config.tau_s


def _oracle_inputs(inp):
    """The replay's resampled log, re-derived with scipy: r_d's angles from the setpoint
    quaternion, the thrust setpoint in newtons as logged."""
    r_d = np.column_stack([euler_zyx(inp.quat_sp)[:, :2], inp.r_d[:, 2]])
    return inp.quat, inp.specific_force, r_d


def test_online_replay_against_cont2discrete(circle_replay):
    fl, veh, lams, tau = circle_replay
    rep = replay(fl, veh, tau, mode="dob", discretisation="online")
    inp = rep.inputs
    ref = online_dob(*_oracle_inputs(inp), veh.mass_kg, tau, lams, inp.fs_hz)
    peak = np.abs(ref[:, :2]).max()
    np.testing.assert_allclose(rep.d_hat_mps2[0], ref, atol=1e-6 * peak)


def test_exact_replay_against_lsim(circle_replay):
    """The frequency-domain replay equals a direct time-domain simulation of Q Λ_n⁻¹ and Q
    (lsim on an 8x finer grid) to 1 % of the peak once the start-up has passed."""
    fl, veh, lams, tau = circle_replay
    rep = replay(fl, veh, tau, mode="dob", discretisation="exact")
    inp = rep.inputs
    ref = exact_dob(*_oracle_inputs(inp), veh.mass_kg, tau, lams, inp.fs_hz)
    sel = inp.t_s - inp.t_s[0] > 2.0
    peak = np.abs(ref[sel, :2]).max()
    for k in range(3):
        err = np.abs(rep.d_hat_mps2[0, sel, k] - ref[sel, k])
        assert np.sqrt(np.mean(err ** 2)) <= 0.005 * peak, k
        assert err.max() <= 0.02 * peak, k
