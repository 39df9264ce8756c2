"""The exact stability boundary against the simulator's closed DOB loop (issue 7)."""

from __future__ import annotations

import numpy as np
import pytest

from hexaid.analysis import tau_range
from hexaid.sim.core import SensorNoise, SimConfig, SimVehicle, simulate

T_D = 0.1


def _kicked_dob_loop(tau_s: float):
    """Hover, outer loop off, DOB on, delay T_d on every channel; a 0.5 s lateral kick."""
    kick = lambda t, p, v: (2.1 * 0.5 if 1.0 <= t < 1.5 else 0.0, 0.0, 0.0)  # noqa: E731
    cfg = SimConfig(duration_s=8.0, vehicle=SimVehicle(T_d_attitude_s=T_D, T_d_thrust_s=T_D),
                    tau_s=tau_s, disturbance=kick, noise=SensorNoise.none(), dob_enabled=True,
                    position_gains={"xy": (0.0, 0.0, 0.0), "z": (0.0, 0.0, 0.0)})
    res = simulate(cfg)
    err = res.d_hat[:, 0] - res.disturbance_ned_mps2[:, 0]
    early = np.sqrt(np.mean(err[(res.t_s > 2.0) & (res.t_s < 3.0)] ** 2))
    late = np.sqrt(np.mean(err[res.t_s > 7.0] ** 2))
    return early, late


@pytest.mark.parametrize("factor, grows", [(0.9, True), (1.1, False)])
def test_dob_loop_diverges_below_and_settles_above_tau_min_exact(factor, grows):
    tau = factor * tau_range(T_D).tau_min_exact_s
    early, late = _kicked_dob_loop(tau)
    if grows:
        assert late > 3.0 * early, f"tau={tau:.4f}: {early:.3g} -> {late:.3g} should grow"
    else:
        assert late < 0.2 * early, f"tau={tau:.4f}: {early:.3g} -> {late:.3g} should decay"
