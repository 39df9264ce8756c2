"""The identification with no vehicle file (issue 16): is every estimate marked reliable
within its 95 % interval of the truth?  Run by hand, niced (about 3-5 CPU-minutes).

    nice python benchmarks/no_vehicle.py [--profiles paper,px4,...] [--seeds 0,1,2]
                                         [--scenarios ident,tether] [--duration 20]
                                         [--tether-duration 30]
                                         [--keep DIR] [--json out.json]

The commonest real case is a log and nothing else: no mass, no gains, no thrust PID.  Each
(profile, scenario, seed) simulates a short flight, identifies it from the log alone
(``identify(read_flight(log), None)``: the ``vehicle.toml`` the simulator writes beside it
is not read) and compares each estimate with ``truth.json``:

- ``K``: per unit mass (no mass is known), against the true K / mass (the flight's mean K
  with battery sag);
- ``T_th``, ``zeta``: only where the thrust path is in the model's class (the open-loop
  rotor lag of the ``px4`` and ``ardupilot`` profiles); elsewhere ``mean_lag``, the
  model's mean lag (first moment of its impulse response: ``2 ζ T_th`` for the open-loop
  model, delta-method interval) against the true path's: the motors' ``T_m`` with
  per-motor dynamics, ``1 / I`` for the ``paper`` profile's eq. 15 (the PI thrust loop
  closed around the rotor lag: ``(P s + I) / (T² s³ + 2 ζ T s² + (P + 1) s + I)``);
- ``thrust_model.T_d``: the thrust model's delay, and each channel's ``T_d`` (eq. 25) and
  ``T_d_direct`` (eq. 17), against the injected delay (the rate loop's truth where a
  channel reports the rate loop; attitude loop with the EKF factor: the delay to the
  logged attitude, as in benchmarks/coverage.py).

Each estimate is counted ``ok`` (marked reliable, the truth within its 95 % interval),
``MISSED`` (marked reliable, the truth outside: the outcome to remove) or ``flagged``
(marked not reliable).  The profiles: ``paper``, ``px4``, ``ardupilot`` (DataFlash at
ArduCopter's default logging rates: ATT/RATE/CTUN 10 Hz, IMU 25 Hz), ``ardupilot_fast``
(the loop rate), ``realistic`` (hexa, every realism factor) and ``quad`` (``px4`` with
four first-order motors through the mixer).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

PROFILES = ["paper", "px4", "ardupilot", "ardupilot_fast", "realistic", "quad"]
Z95 = 1.959964


def flight_folder(profile: str, scenario: str, seed: int, duration_s: float, work: Path) -> Path:
    """Simulate (or reuse) the flight folder of one row."""
    from hexaid.sim.core import simulate
    from hexaid.sim.folder import write_flight_folder
    from hexaid.sim.profiles import PROFILE_RATES_HZ, profile_vehicle, with_factors
    from hexaid.sim.scenarios import SCENARIOS

    folder = work / f"{profile}_{scenario}_{seed}"
    if (folder / "truth.json").exists():
        return folder
    base = profile.split("_")[0]
    if base == "quad":
        v = with_factors("motors_quad")
    else:
        v = profile_vehicle(base)
    kw = {}
    if base in PROFILE_RATES_HZ:
        kw = dict(control_rate_hz=PROFILE_RATES_HZ[base][0], physics_rate_hz=PROFILE_RATES_HZ[base][1])
    scen = SCENARIOS[scenario](seed=seed, duration_s=duration_s, vehicle=v, **kw)
    fmt = "bin" if base == "ardupilot" else "ulog"
    rates = "fast" if profile == "ardupilot_fast" else "default"
    return write_flight_folder(scen, simulate(scen.config), fmt, folder, seed, log_rates=rates)


def _mean_lag(th) -> tuple[float, tuple[float, float]]:
    """The open-loop model's mean lag 2ζT_th [s] and its delta-method 95 % interval."""
    names = list(th.param_names)
    i, j = names.index("T_th"), names.index("zeta")
    grad = np.array([2 * th.zeta, 2 * th.T_th_s])
    sd = float(np.sqrt(grad @ np.asarray(th.cov)[np.ix_([i, j], [i, j])] @ grad))
    lag = 2 * th.zeta * th.T_th_s
    return lag, (lag - Z95 * sd, lag + Z95 * sd)


def compare(folder: Path) -> dict:
    """Identify ``folder``'s log without its vehicle file; each estimate against the truth."""
    from hexaid.ident import identify
    from hexaid.io import read_flight

    truth = json.loads((folder / "truth.json").read_text())
    log = next(p for p in folder.iterdir() if p.name.startswith("flight."))
    t0 = time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        idn = identify(read_flight(log), None, traces=False)
    cpu = time.process_time() - t0
    tv, real = truth["vehicle"], truth.get("realism") or {}
    th = idn.thrust
    rows = {}

    def put(key, est, true, ci, reliable, why):
        lo, hi = ci
        inside = bool(lo <= true <= hi)
        rows[key] = {"est": float(est), "true": float(true), "lo": float(lo), "hi": float(hi),
                     "reliable": bool(reliable), "inside": inside, "why": why,
                     "verdict": ("ok" if inside else "MISSED") if reliable else "flagged"}

    K_true = tv.get("K_mean", tv["K"]) / tv["mass_kg"]
    put("K", th.K_mps2, K_true, tuple(np.asarray(th.ci95["K"]) * th.K_mps2 / th.K), th.reliable, th.why)
    motors = bool(real.get("motors"))
    # the paper profile's thrust path is eq. 15 (a PI loop around the rotor lag); a model
    # with that loop (th.pid) has the rotor's T_th and ζ for truth, the open-loop one not
    pi = tv.get("thrust_pid") if tv.get("profile") == "paper" else None
    if not motors and (pi is None or th.pid is not None):
        put("T_th", th.T_th_s, tv["T_th_s"], th.ci95["T_th"], th.reliable, th.why)
        put("zeta", th.zeta, tv["zeta"], th.ci95["zeta"], th.reliable, th.why)
    elif th.pid is None:
        lag, ci = _mean_lag(th)
        put("mean_lag", lag, real["motor_T_s"] if motors else 1.0 / pi["I"], ci, th.reliable, th.why)
    put("thrust_model.T_d", th.T_d_s, truth["delays_s"]["thrust"], th.ci95["T_d"], th.reliable, th.why)
    ekf = float(real.get("ekf_lag_s", 0.0))
    for ch, c in idn.channels.items():
        true = truth["rate_loop_delays_s"][ch] if c.loop == "rate" else truth["delays_s"][ch]
        el = c.components.get("estimator_lag", {})
        if ch != "thrust" and c.loop == "attitude" and ekf > 0 and not el.get("subtracted"):
            true += ekf      # the delay to the logged attitude (benchmarks/coverage.py)
        for key in ("T_d", "T_d_direct"):
            put(f"{ch}.{key}", getattr(c, key), true, c.ci95[key], c.reliable, c.why)
    return {"folder": str(folder), "cpu_s": cpu, "estimates": rows,
            "thrust_structure": th.structure}


def table(results: list[dict]) -> str:
    """profile x scenario: counts of ok / MISSED / flagged, and each MISSED estimate."""
    lines = ["| profile | scenario | seeds | ok | MISSED | flagged | missed estimates (error) |",
             "|---|---|---:|---:|---:|---:|---|"]
    groups: dict = {}
    for r in results:
        groups.setdefault((r["profile"], r["scenario"]), []).append(r)
    for (prof, scen), rs in groups.items():
        n = {"ok": 0, "MISSED": 0, "flagged": 0}
        missed = []
        for r in rs:
            for k, e in r["estimates"].items():
                n[e["verdict"]] += 1
                if e["verdict"] == "MISSED":
                    err = e["est"] - e["true"]
                    txt = f"{100 * err / e['true']:+.1f} %" if k == "K" else f"{1e3 * err:+.1f} ms"
                    missed.append(f"s{r['seed']} {k} {txt}")
        lines.append(f"| {prof} | {scen} | {len(rs)} | {n['ok']} | {n['MISSED']} | {n['flagged']} | "
                     f"{', '.join(missed) or '-'} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profiles", default=",".join(PROFILES))
    ap.add_argument("--scenarios", default="ident,tether")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--duration", type=float, default=20.0, help="ident flights [s]")
    ap.add_argument("--tether-duration", type=float, default=30.0, help="tether flights [s]")
    ap.add_argument("--keep", type=Path, default=Path("/tmp/hexaid-no-vehicle"),
                    help="simulate into DIR/<profile>_<scenario>_<seed>, reuse what is there")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    results = []
    for prof in args.profiles.split(","):
        for scen in args.scenarios.split(","):
            for seed in map(int, args.seeds.split(",")):
                dur = args.tether_duration if scen == "tether" else args.duration
                folder = flight_folder(prof, scen, seed, dur, args.keep)
                r = {"profile": prof, "scenario": scen, "seed": seed, **compare(folder)}
                results.append(r)
                bad = [k for k, e in r["estimates"].items() if e["verdict"] == "MISSED"]
                print(f"{prof:15s} {scen:7s} seed {seed}: {r['cpu_s']:5.1f} CPU-s, "
                      f"thrust {r['thrust_structure']}, MISSED: {', '.join(bad) or '-'}", flush=True)
                if args.json:
                    args.json.write_text(json.dumps(results, indent=1) + "\n")
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
