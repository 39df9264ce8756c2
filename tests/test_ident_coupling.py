"""The rigid body's coupling of the attitude axes (hexaid.ident.coupling) against closed
forms: the ZYX kinematics of an integrated rotation, and eq. 14's loop integrated as an ODE."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hexaid.core.pid import PID
from hexaid.core.rotations import euler_of_quat
from hexaid.ident.coupling import (
    coupling_response,
    coupling_terms,
    euler_rate_excess,
    gyroscopic_torque,
)
from hexaid.ident.signals import IdentSignals

FS = 250.0


def _body_rates(t):
    """Body rates [rad/s] of a vehicle swinging in pitch while it rolls and yaws a little."""
    return np.column_stack([0.6 * np.cos(2 * np.pi * 1.1 * t), 1.4 * np.cos(2 * np.pi * 0.8 * t),
                            0.15 * np.sin(2 * np.pi * 0.5 * t)])


def test_euler_rate_excess_is_the_zyx_rates_of_an_integrated_rotation():
    """Integrate q̇ = ½ q ⊗ ω for 4 s of large rates (pitch swinging by ±0.28 rad, roll ±0.09
    rad) at 1 kHz: the ZYX angles' rates (central differences) minus p and q are the
    function's, to 2e-5 rad/s, while the excess itself reaches 0.05 rad/s."""
    fs = 1000.0
    t = np.arange(0.0, 4.0, 1.0 / fs)

    def dq(tt, q):
        p, qq, r = _body_rates(np.array([tt]))[0]
        w, x, y, z = q
        return 0.5 * np.array([-x * p - y * qq - z * r, w * p + y * r - z * qq,
                               w * qq - x * r + z * p, w * r + x * qq - y * p])

    sol = solve_ivp(dq, (0.0, t[-1]), [1.0, 0.0, 0.0, 0.0], t_eval=t, rtol=1e-11, atol=1e-12)
    e = np.array([euler_of_quat(*q) for q in sol.y.T])
    gyro = _body_rates(t)
    rates = np.gradient(e[:, :2], 1.0 / fs, axis=0, edge_order=2)[5:-5]
    excess = euler_rate_excess(e[:, 0], e[:, 1], gyro)[5:-5]
    assert np.abs(e[:, 1]).max() > 0.25 and np.abs(excess[:, 0]).max() > 0.04
    assert np.abs(rates - gyro[5:-5, :2] - excess).max() < 2e-5


def test_gyroscopic_torque_is_euler_s_equation():
    """``J ω̇ = τ - ω × J ω``: the x and y torques of ``-ω × J ω`` for a diagonal J."""
    J = np.array([0.03, 0.04, 0.05])
    w = np.array([[0.3, -1.2, 0.7], [1.0, 2.0, -0.5]])
    expected = -np.cross(w, w * J)[:, :2]
    assert gyroscopic_torque(w, J) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("T_m", [0.0, 0.04])
def test_coupling_response_is_the_loop_driven_by_the_coupling(T_m):
    """Eq. 14's loop as an ODE (angle PID, derivative on the Euler rate, the torque through a
    first-order lag T_m, the body ``J ṗ = σ L τ + g``, the angle ``φ̇ = p + k``) with the
    setpoint at 0, driven only by the coupling terms of a swinging vehicle's gyro and
    attitude: its angle is :func:`coupling_response`'s to 2 % of its peak (the zero-order hold
    of the 250 Hz terms), with a torque scale σ = 0.95 (the model's inertia J / σ)."""
    t = np.arange(0.0, 6.0, 1.0 / FS)
    n = t.size
    gyro = _body_rates(t)
    phi = 0.09 * np.sin(2 * np.pi * 1.1 * t)
    theta = 0.28 * np.sin(2 * np.pi * 0.8 * t)
    inertia = (0.03, 0.03, 0.05)
    pid, sigma = PID(0.6, 0.2, 0.15), 0.95
    k = euler_rate_excess(phi, theta, gyro)[:, 0]
    g = gyroscopic_torque(gyro, inertia)[:, 0]

    def rhs(tt, x):                 # x: angle, body rate, PID integral, lagged torque
        kk, gg = np.interp(tt, t, k), np.interp(tt, t, g)
        ang, p, integ, tau_l = x
        tau = -pid.P * ang + pid.I * integ - pid.D * (p + kk)
        dtau = (tau - tau_l) / T_m if T_m > 0 else 0.0
        torque = tau_l if T_m > 0 else tau
        return [p + kk, (sigma * torque + gg) / inertia[0], -ang, dtau]

    sol = solve_ivp(rhs, (0.0, t[-1]), [0.0, 0.0, 0.0, 0.0], t_eval=t, rtol=1e-9, atol=1e-12,
                    max_step=4e-3)
    zeros = np.zeros(n)
    sig = IdentSignals(t_s=t, fs_hz=FS, mass_kg=2.0, phi_d=zeros, theta_d=zeros, phi=phi,
                       theta=theta, thrust_sp=zeros, thrust_units="N", u4_n=zeros,
                       accel_norm_mps2=zeros, position_z_m=None, hover_thrust=None, gyro=gyro)
    rotor = (np.array([1.0]), np.array([T_m, 1.0])) if T_m > 0 else None
    y = coupling_response(sig, "roll", pid, inertia[0] / sigma, inertia, rotor, [(0, n, [(0, n)])],
                          sigma)
    ref = sol.y[0]
    assert np.abs(ref).max() > 2e-3
    assert np.abs(y - ref).max() < 0.02 * np.abs(ref).max()


@pytest.mark.parametrize("axis, col", [("roll", 0), ("pitch", 1)])
def test_coupling_terms_are_the_whole_records_inside_the_runs_and_zero_outside(axis, col):
    """:func:`coupling_terms` (made only on the runs' samples, issue 18) equals the functions
    of the whole records inside two separate runs, bit for bit, and is 0 outside them; and
    :func:`coupling_response` makes with them the response of the whole records' terms, bit
    for bit."""
    t = np.arange(0.0, 6.0, 1.0 / FS)
    n = t.size
    gyro = _body_rates(t)
    phi, theta = 0.09 * np.sin(2 * np.pi * 1.1 * t), 0.28 * np.sin(2 * np.pi * 0.8 * t)
    inertia = (0.03, 0.031, 0.05)
    zeros = np.zeros(n)
    sig = IdentSignals(t_s=t, fs_hz=FS, mass_kg=2.0, phi_d=zeros, theta_d=zeros, phi=phi,
                       theta=theta, thrust_sp=zeros, thrust_units="N", u4_n=zeros,
                       accel_norm_mps2=zeros, position_z_m=None, hover_thrust=None, gyro=gyro)
    runs = [(100, 400, [(150, 400)]), (700, 1300, [(750, 1300)])]
    k, g = coupling_terms(sig, axis, inertia, runs)
    inside = np.zeros(n, dtype=bool)
    inside[100:400] = inside[700:1300] = True
    assert np.array_equal(k[inside], euler_rate_excess(phi, theta, gyro)[inside, col])
    assert np.array_equal(g[inside], gyroscopic_torque(gyro, inertia)[inside, col])
    assert not k[~inside].any() and not g[~inside].any()
    assert np.abs(k[inside]).max() > 1e-2 and np.abs(g[inside]).max() > 1e-3
    pid, rotor = PID(0.6, 0.2, 0.15), (np.array([1.0]), np.array([0.04, 1.0]))
    whole = (euler_rate_excess(phi, theta, gyro)[:, col], gyroscopic_torque(gyro, inertia)[:, col])
    y = coupling_response(sig, axis, pid, 0.03, inertia, rotor, runs, 0.97)
    y_whole = coupling_response(sig, axis, pid, 0.03, inertia, rotor, runs, 0.97, whole)
    assert np.array_equal(y, y_whole) and np.abs(y).max() > 1e-4


def test_px4_cascade_roll_delay_under_a_pitch_swing_is_the_injected_one(tmp_path):
    """The coupling is not taken out on the autopilot's cascade, and need not be: PX4's
    attitude P acts on the body-frame rotation error ``2 q_e`` and its rate loop on the body
    rates, so the Euler-rate excess ``k`` never enters the loop's error (the body-frame
    error obeys ``ė = ω_d - ω``); the Euler angle departs from the body-frame tracking only
    by ``∫ (k - k_d)``, about ``-sin θ · δψ`` (yaw error times pitch), and the gyroscopic
    acceleration is about 1 % of the loop's stiffness (docs/method.md, "Session 12: the
    coupling on the autopilot's cascade").  That ``-sin θ · δψ`` is taken out since session 13
    (hexaid.ident.coupling.body_frame_response).  A 30 s PX4-profile ident flight with a
    pilot's pitch swing of 0.25 rad at 0.8 Hz on top of the excitation (θ 0.24 rad rms, q
    1.2 rad/s rms over the chosen segments, as large as the paper loops' after a tether
    pull): roll's T_d and T_d_direct within 2.5 ms of truth.json's injected delay, and its
    interval holds it.  (Taking ``k`` out through the cascade as eq. 14 needs moves them by
    +5 / +6 ms.  This seed gave -0.2 / +0.2 ms without the body-frame terms and +2.3 / +1.8
    with them, hence 2.5 ms, not session 12's 1.5: over 8 seeds the terms take roll's
    T_d_direct from +1.5 (rms 2.0) to +0.8 (rms 1.0) ms and T_d's rms from 1.46 to 1.23 ms,
    docs/method.md, "Session 13".)"""
    import json

    from hexaid.ident import identify
    from hexaid.io import Vehicle, read_flight
    from hexaid.sim.core import simulate
    from hexaid.sim.folder import write_flight_folder
    from hexaid.sim.profiles import px4
    from hexaid.sim.scenarios import ident, with_pitch_swing

    scen = with_pitch_swing(ident(seed=0, duration_s=30.0, vehicle=px4()), 0.25, 0.8)
    d = write_flight_folder(scen, simulate(scen.config), "ulog", tmp_path / "f", 0)
    truth = json.loads((d / "truth.json").read_text())
    flight = read_flight(d / "flight.ulg")
    res = identify(flight, Vehicle.load(d / "vehicle.toml"))
    idx = np.concatenate([np.arange(a, b) for a, b in res.selection.ranges])
    from hexaid.ident.signals import prepare_signals

    sig = prepare_signals(flight, 2.1)
    assert np.std(sig.theta[idx]) > 0.2 and np.std(sig.gyro[idx, 1]) > 1.0      # the swing
    roll = res.channels["roll"]
    assert roll.loop == "attitude" and "log parameters (PX4" in res.attitude_model.sources["roll"]
    want = truth["delays_s"]["roll"]
    assert abs(roll.T_d_s - want) < 0.0025 and abs(roll.T_d_direct_s - want) < 0.0025
    assert res.attitude_model.details["roll"]["body_frame"]["fraction_of_response"] > 0.02
    lo, hi = roll.ci95["T_d"]
    assert lo <= want <= hi


def _swinging_setpoint_and_attitude(t):
    """ZYX Euler setpoint and attitude [rad] of a vehicle swinging in pitch while roll is
    excited, tracking each with an error and its yaw off the (slowly moving) setpoint."""
    sp = np.column_stack([0.1 * np.sin(2 * np.pi * 1.1 * t), 0.3 * np.sin(2 * np.pi * 0.8 * t),
                          0.05 * np.sin(2 * np.pi * 0.3 * t)])
    att = sp + np.column_stack([0.02 * np.sin(2 * np.pi * 1.7 * t), 0.03 * np.cos(2 * np.pi * 0.8 * t),
                                -0.04 * np.sin(2 * np.pi * 0.9 * t + 0.4)])
    return sp, att


@pytest.mark.parametrize("axis,col", [("roll", 0), ("pitch", 1)])
@pytest.mark.parametrize("delay_s", [0.0, 0.03])
def test_body_frame_terms_against_scipy_rotations(axis, col, delay_s):
    """:func:`body_frame_terms` against ``scipy.spatial.transform.Rotation``: the body-frame
    error ``e = 2 sign(w) q_e,xyz`` of ``R(q)⁻¹ R(q_d)`` (the setpoint ``delay_s`` earlier) and
    the setpoint's angular velocity from differences of its rotations (``R_d(t-h)⁻¹ R_d(t+h)``
    as a rotation vector over 2h), rotated into the body frame by ``R_e``, less the setpoint
    angle's central difference over the same 2h (no Euler-rate matrix).
    For roll the small-signal form ``δ - e ≈ sin θ (ψ_d - ψ)`` (the yaw error times the pitch)
    holds to 20 % of the term's peak (second-order terms of the errors make the rest)."""
    from scipy.spatial.transform import Rotation

    from hexaid.ident.coupling import body_frame_terms

    t = np.arange(0.0, 4.0, 1.0 / FS)
    sp_true, att = _swinging_setpoint_and_attitude(t)
    sig = IdentSignals(t_s=t, fs_hz=FS, mass_kg=2.0, phi_d=sp_true[:, 0], theta_d=sp_true[:, 1],
                       phi=att[:, 0], theta=att[:, 1], thrust_sp=np.zeros_like(t),
                       thrust_units="normalized", u4_n=np.zeros_like(t),
                       accel_norm_mps2=np.zeros_like(t), position_z_m=None, hover_thrust=None,
                       psi_d=sp_true[:, 2], psi=att[:, 2])
    n = t.size
    runs = [(50, n - 50, [(50, n - 50)])]
    kin, w = body_frame_terms(sig, axis, delay_s, runs)
    assert np.all(kin[:50] == 0) and np.all(w[n - 50:] == 0)

    i = np.arange(60, n - 60)            # inside the run, away from its ends (differences)
    ts = t[i] - delay_s

    def rot(e):
        return Rotation.from_euler("ZYX", e[:, ::-1])

    h = 1.0 / FS

    def sp_at(tt):
        return np.column_stack([a * np.sin(2 * np.pi * f * tt) for a, f in ((0.1, 1.1), (0.3, 0.8),
                                                                            (0.05, 0.3))])
    sp, sp_rate = sp_at(ts), (sp_at(ts + h) - sp_at(ts - h)) / (2 * h)
    Re = rot(att[i]).inv() * rot(sp)
    q = Re.as_quat()                     # x, y, z, w
    e = np.where(q[:, 3:] >= 0, 2.0, -2.0) * q[:, :3]
    v = (rot(sp_at(ts - h)).inv() * rot(sp_at(ts + h))).as_rotvec() / (2 * h)
    want_kin = sp[:, col] - att[i, col] - e[:, col]
    want_w = Re.apply(v)[:, col] - sp_rate[:, col]
    assert np.abs(want_kin).max() > 1e-3 and np.abs(want_w).max() > 1e-2
    np.testing.assert_allclose(kin[i], want_kin, atol=2e-3 * np.abs(want_kin).max())
    np.testing.assert_allclose(w[i], want_w, atol=2e-3 * np.abs(want_w).max())
    if axis == "roll":
        small = np.sin(sp[:, 1]) * (sp[:, 2] - att[i, 2])
        assert np.abs(kin[i] - small).max() < 0.2 * np.abs(small).max()
