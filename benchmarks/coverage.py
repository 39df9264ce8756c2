"""How often the identification's 95 % intervals cover the truth (issue 16; run by hand,
niced, in the background; not run for the figures yet).

    nice python benchmarks/coverage.py [--seeds 80] [--first-seed 100] [--duration 20]
                                       [--profile paper] [--factors motors,...] [--json out.json]
                                       [--keep DIR]

Each seed simulates a short ``ident`` flight (ULog), identifies it from its vehicle file
and counts whether each 95 % interval (K, T_th, ζ, and each channel's T_d and
T_d_direct) holds the truth of ``truth.json``.  It prints the coverage per parameter
(target 90-98 %) and the spread of the errors over the stated σ (1 for honest intervals),
then per channel the medians of the statistical T_d interval's terms (``ci95_components.T_d.parts``:
the block bootstrap with the few-blocks factor, the T_n term, the timing term) and their shares of
the squared half-width (:func:`parts_summary`).
With per-motor dynamics (``--factors motors``, and the ``realistic`` profile) the thrust
model is out of its class: T_th and ζ then have no truth and are left out, and the
second-order model's mean lag 2ζT_th (``mean_lag_2zT``, delta-method interval, its union
with the interval of the mean lag of the fit at ζ's upper bound, ζ held, when the data do not
reject that fit: ``thrust.lag_profile``) is compared with the motors' T_m; K is the static thrust per unit
command (with battery sag the flight's mean K, ``K_mean``).

Each attitude channel is compared with the truth of the loop it reports: the injected
delay on the attitude loop, ``truth.json``'s ``rate_loop_delays_s`` (0: the simulator's
rate setpoint comes after the injected delay) on the rate loop.  With the EKF factor on,
the attitude loop's T_d is also compared with the injected delay plus the attitude
estimate's lag (``<axis>.T_d+ekf``): the delay from the logged setpoint to the logged
attitude, which is what the log holds (the true attitude is not logged); where
:mod:`hexaid.ident.estimator_lag` measured and subtracted the estimate's lag, that row takes the
delay to the logged attitude from ``ci95_components.estimator_lag`` (``T_d_logged``), and the row
``estimator_lag`` compares the measured lag with the simulator's.  ``--keep DIR`` simulates
into ``DIR/<seed>`` and reuses a flight already there (the same seed, duration, profile
and factors give the same flight), so that a change of the identification is measured on
the same flights without simulating them again.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np


def one_seed(seed: int, duration_s: float, profile: str, factors: list[str], work: Path,
             reuse: bool = False) -> dict:
    from hexaid.ident import identify
    from hexaid.io import Vehicle, read_flight
    from hexaid.sim.core import simulate
    from hexaid.sim.folder import write_flight_folder
    from hexaid.sim.profiles import profile_vehicle, with_factors
    from hexaid.sim.scenarios import ident

    v = profile_vehicle(profile)
    if factors:
        v = with_factors(*factors, base=v)
    folder = work / str(seed)
    if not (reuse and all((folder / f).exists() for f in ("flight.ulg", "vehicle.toml", "truth.json"))):
        scen = ident(seed=seed, duration_s=duration_s, vehicle=v)
        folder = write_flight_folder(scen, simulate(scen.config), "ulog", folder, seed)
    truth = json.loads((folder / "truth.json").read_text())
    idn = identify(read_flight(folder / "flight.ulg"), Vehicle.load(folder / "vehicle.toml"))
    th, tv = idn.thrust, truth["vehicle"]
    # with battery sag the one K is compared with the flight's mean K (as in realism_table)
    want = {"K": (th.K, tv.get("K_mean", tv["K"]), th.ci95["K"])}
    if v.realism is None or not v.realism.motors:
        want["T_th"] = (th.T_th_s, tv["T_th_s"], th.ci95["T_th"])
        want["zeta"] = (th.zeta, tv["zeta"], th.ci95["zeta"])
    else:
        # first-order motors: T_th and ζ have no truth; the second-order model's mean lag
        # 2ζT_th has one, the motors' T_m (delta-method interval from the fit's covariance)
        names = list(th.param_names)
        i, j = names.index("T_th"), names.index("zeta")
        grad = np.array([2 * th.zeta, 2 * th.T_th_s])
        sd = float(np.sqrt(grad @ np.asarray(th.cov)[np.ix_([i, j], [i, j])] @ grad))
        lag = 2 * th.zeta * th.T_th_s
        lo, hi = lag - 1.959964 * sd, lag + 1.959964 * sd
        lp = th.lag_profile or {}
        if lp.get("used"):
            # the fit at ζ's bound, which the data do not reject (thrust.lag_profile): the
            # union with that fit's own interval of its mean lag (ζ held: 2ζ times T_th's), as
            # the reported T_th and ζ intervals are the unions of the two fits' intervals
            if "cov_lag" in lp:
                # the estimate is at the bound and the other fit is the free one on the ridge
                # (thrust_fit._least_on_ridge): its delta-method interval, times its budget
                g = np.array([2 * lp["zeta"], 2 * lp["T_th"]])
                s_o = float(np.sqrt(g @ np.asarray(lp["cov_lag"]) @ g)) * float(lp.get("budget", 1.0))
                lag_o = 2 * lp["zeta"] * lp["T_th"]
                lo, hi = min(lo, lag_o - 1.959964 * s_o), max(hi, lag_o + 1.959964 * s_o)
            else:
                t_lo, t_hi = lp.get("ci95", {}).get("T_th", (lp["T_th"], lp["T_th"]))
                lo, hi = min(lo, 2 * lp["zeta"] * t_lo), max(hi, 2 * lp["zeta"] * t_hi)
        want["mean_lag_2zT"] = (lag, v.realism.motor_T_s, (lo, hi))
    loops = {}
    for ch, c in idn.channels.items():
        # the truth of the loop the channel reports (the rate loop's setpoint is after the delay)
        true = truth["rate_loop_delays_s"][ch] if c.loop == "rate" else truth["delays_s"][ch]
        loops[ch] = c.loop
        for key in ("T_d", "T_d_direct"):
            want[f"{ch}.{key}"] = (getattr(c, key), true, c.ci95[key])
        ekf = float((truth.get("realism") or {}).get("ekf_lag_s", 0.0))
        el = c.components.get("estimator_lag", {})
        if ch != "thrust" and c.loop == "attitude" and ekf > 0:
            # the delay from the logged setpoint to the logged attitude: the injected delay
            # and the attitude estimate's lag (before hexaid.ident.estimator_lag subtracts it)
            logged = (el["T_d_logged"], tuple(el["ci95_logged"]["T_d"])) if el.get("subtracted") \
                else (c.T_d, c.ci95["T_d"])
            want[f"{ch}.T_d+ekf"] = (logged[0], true + ekf, logged[1])
        if el.get("subtracted") and "estimator_lag" not in want:
            # the estimate's lag measured from the gyro (hexaid.ident.estimator_lag) against
            # the simulator's (0 without the EKF factor; the paper profile's gyro is not the
            # integrator's mean, so its 0 is only nearly what the h/2 rule assumes)
            want["estimator_lag"] = (el["lag_s"], ekf, tuple(el["ci95"]))
    out = {k: {"est": e, "true": t, "lo": lo, "hi": hi} for k, (e, t, (lo, hi)) in want.items()}
    for ch, c in idn.channels.items():
        # the statistical T_d interval's terms (ci95_components.T_d.parts), for parts_summary
        parts = (c.components.get("T_d") or {}).get("parts")
        if parts and f"{ch}.T_d" in out:
            out[f"{ch}.T_d"]["parts"] = parts
    return {**out, "loops": loops}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=80)
    ap.add_argument("--first-seed", type=int, default=100)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--factors", default="")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--keep", type=Path, default=None,
                    help="simulate into DIR/<seed> and reuse the flights already there")
    args = ap.parse_args(argv)
    factors = [f for f in args.factors.split(",") if f]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep if args.keep is not None else Path(tmp)
        for s in range(args.first_seed, args.first_seed + args.seeds):
            try:
                rows.append(one_seed(s, args.duration, args.profile, factors, work,
                                     reuse=args.keep is not None))
            except Exception as exc:  # noqa: BLE001 - a failed seed is counted, not fatal
                print(f"seed {s}: {exc}", file=sys.stderr)
            if args.json:
                args.json.write_text(json.dumps(rows, indent=1) + "\n")
    print(f"{len(rows)} seeds, profile {args.profile} {'+'.join(factors)}")
    print(summary(rows))
    print(parts_summary(rows))
    return 0


def summary(rows: list[dict]) -> str:
    """Coverage and error spread per parameter; each attitude channel also per loop."""
    lines = []
    keys = [k for k in dict.fromkeys(k for x in rows for k in x) if k != "loops"]
    for key in keys:
        r = [x[key] for x in rows if key in x]
        cover = sum(x["lo"] <= x["true"] <= x["hi"] for x in r)
        z = [(x["est"] - x["true"]) / ((x["hi"] - x["lo"]) / 3.92) for x in r if x["hi"] > x["lo"]]
        err = np.median([x["est"] - x["true"] for x in r])
        half = np.median([0.5 * (x["hi"] - x["lo"]) for x in r])
        lines.append(f"{key:18s} coverage {cover}/{len(r)} = {100 * cover / len(r):.0f} %   "
                     f"spread of error / sigma {np.std(z):.2f}   median error {err:.4g}   "
                     f"median half-width {half:.4g}")
    for ch in ("roll", "pitch"):
        n = {}
        for x in rows:
            loop = x.get("loops", {}).get(ch, "?")
            n.setdefault(loop, [0, 0])
            n[loop][0] += 1
            n[loop][1] += x[f"{ch}.T_d"]["lo"] <= x[f"{ch}.T_d"]["true"] <= x[f"{ch}.T_d"]["hi"]
        lines.append(f"{ch} loops: " + ", ".join(f"{k} {v[0]} (covered {v[1]})" for k, v in n.items()))
    return "\n".join(lines)


def parts_summary(rows: list[dict]) -> str:
    """Per channel, the medians over the seeds of the statistical T_d interval's terms (95 %
    distances, ``ci95_components.T_d.parts``: the block bootstrap's below / above with the
    few-blocks factor, the T_n term, the timing term) and of their shares of the squared
    half-width, and the error's spread against the bootstrap part alone (docs/method.md,
    "Interval coverage", session 13)."""
    lines = []
    for key in [k for k in dict.fromkeys(k for x in rows for k in x) if k.endswith(".T_d")]:
        r = [x[key] for x in rows if "parts" in x.get(key, {})]
        if not r:
            continue
        b = np.array([np.mean(np.asarray(x["parts"]["bootstrap_s"], dtype=float)) for x in r])
        tn = np.array([x["parts"]["T_n_s"] for x in r], dtype=float)
        tm = np.array([x["parts"]["timing_s"] for x in r], dtype=float)
        tot = b ** 2 + tn ** 2 + tm ** 2
        ok = np.isfinite(tot) & (tot > 0)
        err = np.array([x["est"] - x["true"] for x in r], dtype=float)
        zb = err[ok & (b > 0)] / (b[ok & (b > 0)] / 1.959964)
        share = [np.median(v[ok] ** 2 / tot[ok]) for v in (b, tn, tm)]
        lines.append(f"{key:18s} median 95 % terms [ms]: bootstrap {1e3 * np.median(b[ok]):.2f}, "
                     f"T_n {1e3 * np.median(tn[ok]):.2f}, timing {1e3 * np.median(tm[ok]):.2f}; share of "
                     f"half-width^2 {share[0]:.2f} / {share[1]:.2f} / {share[2]:.2f}; "
                     f"spread of error / bootstrap sigma {np.std(zb):.2f}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
