"""The simulator's scenarios: ``ident``, ``tether`` and ``circle`` (issue 3).

Each scenario is a function returning a :class:`Scenario` (the :class:`SimConfig` plus
what the flight folder needs: the load cell, the tether geometry).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from hexaid.sim.core import SimConfig, SimVehicle, hover_reference

__all__ = ["Scenario", "LoadCellSpec", "ident", "tether", "circle", "tether_ident", "with_pitch_swing",
           "SCENARIOS"]


@dataclass(frozen=True)
class LoadCellSpec:
    """A tension load cell on its own clock: ``t_cell = offset_s + (1 + drift) t_log``.

    Attributes
    ----------
    offset_s : float [s]   load-cell time at log time 0
    drift_ppm : float [ppm]
    rate_hz : float [Hz]
    noise_n : float [N] (1-sigma)
    """

    offset_s: float = 12.345
    drift_ppm: float = 20.0
    rate_hz: float = 100.0
    noise_n: float = 0.05


@dataclass(frozen=True)
class Scenario:
    """A simulated flight: configuration, and its tether/load cell when it has one."""

    name: str
    config: SimConfig
    tension_n: Callable | None = None        # (t_s, p, v) -> tension [N]
    anchor_ned_m: tuple[float, float, float] | None = None
    loadcell: LoadCellSpec | None = None
    description: str = ""
    extra: dict = field(default_factory=dict)


def _raised_cosine_pulse(t: float, start: float, rise: float, hold: float) -> float:
    """0 -> 1 over ``rise`` s from ``start``, held ``hold`` s, back to 0 over ``rise`` s."""
    x = t - start
    if x <= 0 or x >= 2 * rise + hold:
        return 0.0
    if x < rise:
        return 0.5 - 0.5 * math.cos(math.pi * x / rise)
    if x < rise + hold:
        return 1.0
    return 0.5 + 0.5 * math.cos(math.pi * (x - rise - hold) / rise)


def _multisine(t: float, freqs_hz, amp: float, phases) -> float:
    total = sum(math.sin(2 * math.pi * f * t + p) for f, p in zip(freqs_hz, phases))
    return amp * total / math.sqrt(len(freqs_hz))


def takeoff_reference(hover_ned_m, height0_m: float = 0.2, climb_s: float = 2.5):
    """Climb from ``height0_m`` above the ground (z = 0) to the hover point on a raised
    cosine over ``climb_s``, then hold it."""
    z0, z1 = -height0_m, hover_ned_m[2]

    def ref(t: float):
        if t >= climb_s:
            return tuple(hover_ned_m), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0
        c = 0.5 - 0.5 * math.cos(math.pi * t / climb_s)
        dc = 0.5 * math.pi / climb_s * math.sin(math.pi * t / climb_s)
        ddc = 0.5 * (math.pi / climb_s) ** 2 * math.cos(math.pi * t / climb_s)
        dz = z1 - z0
        return ((hover_ned_m[0], hover_ned_m[1], z0 + dz * c), (0.0, 0.0, dz * dc),
                (0.0, 0.0, dz * ddc), 0.0)

    return ref


def _hover_start(v: SimVehicle, hover):
    """Reference and start position of a hover flight: a take-off from 0.2 m when the
    vehicle has ground effect switched on, else trimmed at the hover point."""
    if v.realism is not None and v.realism.ground_effect:
        return takeoff_reference(hover), (hover[0], hover[1], -0.2)
    return hover_reference(hover), tuple(hover)


def ident(seed: int = 0, duration_s: float = 45.0, vehicle: SimVehicle | None = None,
          **overrides) -> Scenario:
    """Hover at 2 m with doublets and multisines on roll, pitch and thrust.

    Roll, pitch and thrust are excited in turn (each a doublet followed by a multisine
    0.2-3 Hz), then all three together; the DOB is off (PID only), as for a system-id flight.
    """
    v = vehicle or SimVehicle()
    rng = np.random.default_rng(10_000 + seed)
    freqs = [0.2, 0.35, 0.6, 0.9, 1.3, 1.9, 2.6, 3.3]
    phases = rng.uniform(0, 2 * np.pi, (3, len(freqs)))
    seg = max((duration_s - 3.0) / 4.0, 1.0)
    amp = (0.06, 0.06, 2.0)   # rad, rad, N
    doublet_amp = (0.08, 0.08, 3.0)

    def excitation(t: float):
        out = [0.0, 0.0, 0.0]
        if t < 3.0:
            return (0.0, 0.0, 0.0)
        k = int((t - 3.0) // seg)
        tl = (t - 3.0) - k * seg
        chans = [k] if k < 3 else [0, 1, 2]
        for c in chans:
            if tl < 2.0:        # doublet: +A for 0.5 s, -A for 0.5 s, rest
                if 0.5 <= tl < 1.0:
                    out[c] += doublet_amp[c]
                elif 1.0 <= tl < 1.5:
                    out[c] -= doublet_amp[c]
            else:
                out[c] += _multisine(t, freqs, amp[c], phases[c])
        return tuple(out)

    ref, start = _hover_start(v, (0.0, 0.0, -2.0))
    cfg = SimConfig(duration_s=duration_s, vehicle=v, reference=ref,
                    excitation=excitation, dob_enabled=False, seed=seed,
                    start_position_ned_m=start, **overrides)
    return Scenario("ident", cfg, description="hover at 2 m, doublets + multisine on roll, "
                    "pitch and thrust in turn then together; DOB off")


def tether(seed: int = 0, duration_s: float = 45.0, vehicle: SimVehicle | None = None,
           clock_offset_s: float = 12.345, drift_ppm: float = 20.0, dob_enabled: bool = True,
           **overrides) -> Scenario:
    """The paper's experiment (Fig. 10-12): hover while an elastic tether is pulled.

    The tether runs from the vehicle to an anchor on the ground 6 m north; an operator
    shortens its rest length in three pulls (raised-cosine ramps of 1 s, held 4-6 s),
    so the tension is ``k (|p - anchor| - L0(t))`` with ``k = 30 N/m`` while taut.  A load
    cell at the anchor samples the tension on its own clock (offset, drift, noise).
    """
    v = vehicle or SimVehicle()
    anchor = (6.0, 0.0, 0.0)
    hover = (0.0, 0.0, -2.0)
    k_n_per_m = 30.0
    d0 = math.dist(hover, anchor)
    rng = np.random.default_rng(20_000 + seed)
    n_pulls = 3
    span = duration_s - 6.0
    starts = [4.0 + i * span / n_pulls + rng.uniform(0.0, 1.5) for i in range(n_pulls)]
    peaks = rng.uniform(6.0, 10.0, n_pulls)            # N
    holds = rng.uniform(4.0, 6.0, n_pulls)
    slack = 0.2                                         # m of slack when not pulled

    def rest_length(t: float) -> float:
        pull = sum(p * _raised_cosine_pulse(t, s, 1.0, h) for s, p, h in zip(starts, peaks, holds))
        return d0 - pull / k_n_per_m if pull > 0 else d0 + slack

    def tension(t: float, p, vel) -> float:
        stretch = math.dist(p, anchor) - rest_length(t)
        return k_n_per_m * stretch if stretch > 0 else 0.0

    def disturbance(t: float, p, vel):
        T = tension(t, p, vel)
        if T == 0.0:
            return (0.0, 0.0, 0.0)
        d = [anchor[i] - p[i] for i in range(3)]
        n = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
        return (T * d[0] / n, T * d[1] / n, T * d[2] / n)

    ref, start = _hover_start(v, hover)
    cfg = SimConfig(duration_s=duration_s, vehicle=v, reference=ref,
                    disturbance=disturbance, dob_enabled=dob_enabled, seed=seed,
                    start_position_ned_m=start, **overrides)
    lc = LoadCellSpec(offset_s=clock_offset_s, drift_ppm=drift_ppm)
    return Scenario("tether", cfg, tension_n=tension, anchor_ned_m=anchor, loadcell=lc,
                    description="hover at 2 m; elastic tether to an anchor 6 m north pulled "
                    f"{n_pulls} times (6-10 N); DOB {'on' if dob_enabled else 'off'}, tau 0.25 s",
                    extra={"pull_starts_s": starts, "pull_peaks_n": list(map(float, peaks)),
                           "pull_holds_s": list(map(float, holds)), "tether_k_n_per_m": k_n_per_m})


def circle(seed: int = 0, duration_s: float = 30.0, vehicle: SimVehicle | None = None,
           dob_enabled: bool = True, **overrides) -> Scenario:
    """The paper's simulation (Fig. 8-9): a 3 m circle at 5 m altitude under a periodic
    lateral disturbance of up to 5.5 m/s² (north 5.5 sin(2π 0.05 t), east 1.5 sin(2π 0.08 t + 1))."""
    v = vehicle or SimVehicle()
    w = 0.5
    radius = 3.0
    m = v.mass_kg

    def ref(t: float):
        c, s = math.cos(w * t), math.sin(w * t)
        return ((radius * c, radius * s, -5.0), (-radius * w * s, radius * w * c, 0.0),
                (-radius * w * w * c, -radius * w * w * s, 0.0), 0.0)

    def disturbance(t: float, p, vel):
        return (m * 5.5 * math.sin(2 * math.pi * 0.05 * t),
                m * 1.5 * math.sin(2 * math.pi * 0.08 * t + 1.0), 0.0)

    cfg = SimConfig(duration_s=duration_s, vehicle=v, reference=ref, disturbance=disturbance,
                    dob_enabled=dob_enabled, seed=seed, start_position_ned_m=(radius, 0.0, -5.0),
                    **overrides)
    return Scenario("circle", cfg, description="3 m circle at 5 m altitude, 0.5 rad/s, periodic "
                    "disturbance up to 5.5 m/s^2; DOB " + ("on" if dob_enabled else "off (PID only)"))


def tether_ident(seed: int = 0, duration_s: float = 120.0, vehicle: SimVehicle | None = None,
                 **overrides) -> Scenario:
    """The ``tether`` flight with an identification part: the ``ident`` scenario's
    excitation (doublets and multisines on roll, pitch and thrust in turn, then together)
    between the first and the second pull, DOB on.  One log then has both what
    identification needs and the pulls the report compares with the load cell (and the
    pulls are what identification must leave out: an external force enters the measured
    thrust ``u4 = -m f_z``).  Needs 20 s between the first two pulls, whose times are
    random per seed: 120 s (the default) is enough for seeds 0-99, 100 s for about one in four.
    """
    plain = tether(seed=seed, duration_s=duration_s, vehicle=vehicle, **overrides)
    starts, holds = plain.extra["pull_starts_s"], plain.extra["pull_holds_s"]
    t_on = starts[0] + holds[0] + 2.0 + 3.0          # pull 1 released (1 s ramps) + 3 s
    t_off = starts[1] - 2.0
    if t_off - t_on < 20.0:
        from hexaid.errors import InputError

        raise InputError(f"tether_ident needs 20 s between its first two pulls for the "
                         f"identification part; with seed {seed} and {duration_s:g} s there are "
                         f"{max(t_off - t_on, 0.0):.1f} s (the pull times are random per seed "
                         f"and scale with the duration): give a longer duration")
    # the ident excitation is quiet for its first 3 s: start it 3 s early
    shaped = ident(seed=seed, duration_s=t_off - t_on + 3.0, vehicle=vehicle).config.excitation

    def excitation(t: float):
        if t_on <= t < t_off:
            return shaped(t - t_on + 3.0)
        return (0.0, 0.0, 0.0)

    scen = tether(seed=seed, duration_s=duration_s, vehicle=vehicle, excitation=excitation,
                  **overrides)
    return dataclasses.replace(
        scen, name="tether_ident",
        description=f"{scen.description}; identification excitation (doublets + multisines "
                    f"on roll, pitch, thrust) from {t_on:.1f} to {t_off:.1f} s",
        extra={**scen.extra, "excitation_s": [t_on, t_off]})


def with_pitch_swing(scen: Scenario, amplitude_rad: float = 0.25, freq_hz: float = 0.8,
                     start_s: float = 3.0, fade_s: float = 2.0) -> Scenario:
    """``scen`` with a pilot's pitch swing added to its excitation's pitch setpoint: a sine of
    ``amplitude_rad`` [rad] at ``freq_hz`` [Hz] from ``start_s`` [s], faded in over
    ``fade_s`` [s] (the multi-axis motion under which the delays of the other axis are
    checked; docs/method.md, sessions 12 and 13).  The description and truth are ``scen``'s."""
    shaped = scen.config.excitation

    def excitation(t):
        roll, pitch, thrust = shaped(t)
        if t >= start_s:
            pitch += amplitude_rad * math.sin(2 * math.pi * freq_hz * t) * min(1.0, (t - start_s) / fade_s)
        return roll, pitch, thrust
    return dataclasses.replace(scen, config=dataclasses.replace(scen.config, excitation=excitation))


#: scenario name -> function(seed=..., duration_s=..., ...)
SCENARIOS: dict[str, Callable[..., Scenario]] = {"ident": ident, "tether": tether, "circle": circle,
                                                 "tether_ident": tether_ident}
