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
