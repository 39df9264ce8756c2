"""Identification, force d̂ and clock-offset errors with each realism factor alone and all
together (docs/method.md, "Realism"): run by hand, niced, a few minutes per row.

    nice python benchmarks/realism_table.py [--rows all] [--seed 0] [--duration 100]
                                            [--json out.json]

Each row simulates the ``tether_ident`` flight (identification excitation between tether
pulls, load cell on its own clock) with the ``paper`` loops and the row's factors
(:data:`hexaid.sim.profiles.FACTORS`), and with the ``px4`` cascade for the thrust-only
rows (``px4+...``: the thrust model and its delay; the PX4 attitude model is not in
hexaid.ident yet).  It then identifies the flight from its vehicle file (mass, gains),
replays the ``force`` d̂ with the identified vehicle, builds the report and prints:

- K error [%] against truth.json's K (static thrust per unit command at the start; with
  battery sag, against K_mean, the flight's mean);
- T_th, ζ errors [%] (with per-motor dynamics the true thrust lag is first order: the
  row gives 2ζT_th, the second-order model's mean lag, against the motor's T_m);
- T_d errors per channel [ms] against the injected delays;
- the ``force`` d̂ RMSE against Q·d of the force the plant applied (lateral axes, after
  5 s) [% of the peak of Q·d];
- the report's clock-offset error [ms];
- which warnings fired (identification and report).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROWS = ["none", "motors", "motors_quad", "delays_off_grid", "vibration", "ekf", "wind",
        "battery_sag", "ground_effect", "all", "px4", "px4+motors", "px4+battery_sag", "px4+all"]


def vehicle_of(row: str):
    from hexaid.sim.profiles import FACTORS, paper, px4, with_factors

    base_name, _, rest = row.partition("+") if row.startswith("px4") else ("paper", "", row)
    base = px4() if base_name == "px4" else paper()
    if base_name == "paper":
        # the paper profile's delays are multiples of the physics step: off-grid delays are
        # a factor of their own here, and on in "all"
        off = dict(T_d_attitude_s=0.0937, T_d_thrust_s=0.0581)
        if rest in ("delays_off_grid", "all"):
            base = dataclasses.replace(base, **off)
    names = list(FACTORS) if rest == "all" else ([] if rest in ("", "none", "delays_off_grid")
                                                 else [rest])
    if "motors_quad" in names and "motors" in names:
        names.remove("motors_quad")
    return with_factors(*names, base=base) if names else base


def run_row(row: str, seed: int, duration_s: float, work: Path) -> dict:
    from hexaid.dob import qfilter, replay
    from hexaid.dob.freqfilter import filter_exact
    from hexaid.ident import identify
    from hexaid.io import Vehicle, read_flight, read_loadcell
    from hexaid.report.build import build_report
    from hexaid.sim.core import simulate
    from hexaid.sim.folder import write_flight_folder
    from hexaid.sim.scenarios import tether_ident

    t_start = time.perf_counter()
    v = vehicle_of(row)
    scen = tether_ident(seed=seed, duration_s=duration_s, vehicle=v)
    res = simulate(scen.config)
    folder = write_flight_folder(scen, res, "ulog", work / row.replace("+", "_"), seed)
    truth = json.loads((folder / "truth.json").read_text())
    flight = read_flight(folder / "flight.ulg")
    veh = Vehicle.load(folder / "vehicle.toml")
    idn = identify(flight, veh)
    th = idn.thrust
    tv = truth["vehicle"]
    real = v.realism
    sag = real is not None and real.battery_sag > 0
    K_true = tv["K_mean"] if sag else tv["K"]
    out: dict = {"row": row, "factors": (real.factors() if real else []), "seed": seed,
                 "K_err_pct": 100 * (th.K / K_true - 1)}
    if real is not None and real.motors:
        out["mean_lag_ms"] = 1e3 * 2 * th.zeta * th.T_th_s
        out["mean_lag_err_pct"] = 100 * (2 * th.zeta * th.T_th_s / real.motor_T_s - 1)
        out["T_th_ms"], out["zeta"] = 1e3 * th.T_th_s, th.zeta
    else:
        out["T_th_err_pct"] = 100 * (th.T_th_s / tv["T_th_s"] - 1)
        out["zeta_err_pct"] = 100 * (th.zeta / tv["zeta"] - 1)
    attitude_ok = v.px4 is None
    for ch in ("roll", "pitch", "thrust"):
        if ch != "thrust" and not attitude_ok:
            continue
        out[f"T_d_{ch}_err_ms"] = 1e3 * (idn.channels[ch].T_d_s - truth["delays_s"][ch])
    out["ident_warnings"] = list(idn.warnings)
    if attitude_ok:
        ident_veh = idn.to_vehicle(veh)
        rep = replay(flight, ident_veh, veh.tau_s, mode="force")
        fs = res.config.control_rate_hz
        qd = filter_exact(res.disturbance_ned_mps2, fs, qfilter(veh.tau_s, veh.q_a), pad_s=40.0)
        qd_on = np.column_stack([np.interp(rep.t_s, res.t_s, qd[:, k]) for k in range(3)])
        sel = rep.t_s > 5.0
        peak = np.abs(qd_on[sel, :2]).max()
        err = rep.d_hat_mps2[0, sel, :2] - qd_on[sel, :2]
        out["force_rmse_pct_peak"] = 100 * float(np.sqrt(np.mean(err ** 2))) / peak
        lc = read_loadcell(folder / "loadcell.csv")
        report = build_report(flight, ident_veh, lc)
        off = report.alignment.clock_offset_s     # None: the report found no alignment
        out["clock_offset_err_ms"] = (float("nan") if off is None else
                                      1e3 * (off - truth["loadcell"]["clock_offset_s"]))
        out["report_pass"] = bool(report.passed)
        out["report_warnings"] = [w for w in report.warnings if not w.startswith("identification:")]
    out["cpu_s"] = time.perf_counter() - t_start
    return out


def fmt_row(r: dict) -> str:
    def f(key, spec="+.1f"):
        return format(r[key], spec) if key in r else "-"

    lag = (f"{f('mean_lag_err_pct')} (2ζT)" if "mean_lag_err_pct" in r
           else f"{f('T_th_err_pct')} / {f('zeta_err_pct')}")
    warn = len(r.get("ident_warnings", [])) + len(r.get("report_warnings", []))
    return (f"| {r['row']} | {f('K_err_pct')} | {lag} | {f('T_d_roll_err_ms')} | "
            f"{f('T_d_pitch_err_ms')} | {f('T_d_thrust_err_ms')} | {f('force_rmse_pct_peak', '.2f')} | "
            f"{f('clock_offset_err_ms')} | {warn} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", default="all_rows", help="comma-separated rows (default: every row)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration", type=float, default=100.0)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    rows = ROWS if args.rows == "all_rows" else args.rows.split(",")
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        print("| factors | K % | T_th % / ζ % | T_d roll ms | T_d pitch ms | T_d thrust ms | "
              "force d̂ RMSE % peak | clock offset ms | warnings |")
        print("|---|---|---|---|---|---|---|---|---|")
        for row in rows:
            r = run_row(row, args.seed, args.duration, Path(tmp))
            results.append(r)
            print(fmt_row(r), flush=True)
            if args.json:
                args.json.write_text(json.dumps(results, indent=1) + "\n")
    for r in results:
        for key in ("ident_warnings", "report_warnings"):
            for w in r.get(key, []):
                print(f"{r['row']}: {w}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
