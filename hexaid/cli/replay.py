"""``hexaid replay LOG [--tau T ...] [--mode dob|force] [--out CSV|PARQUET] [--columns all]
[--plot DIR]``: the DOB run open-loop over the recorded IMU and attitude; d̂ time series
``t, d_n, d_e, d_d`` [s, m/s²]."""

from __future__ import annotations

from hexaid.cli.common import add_json_option, add_vehicle_option, emit_json, is_quiet

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser("replay", help="replay the acceleration DOB over a log: d̂(t)",
                       description=__doc__)
    p.add_argument("log", metavar="LOG", help="flight log or flight folder")
    add_vehicle_option(p)
    p.add_argument("--tau", type=float, nargs="+", default=None, metavar="T",
                   help="Q-filter time constant(s) [s] (default: the vehicle file's dob.tau)")
    p.add_argument("--mode", choices=("dob", "force"), default="dob",
                   help="dob: the paper's input-equivalent d̂ (default); force: residual "
                        "against the identified plant")
    p.add_argument("--discretisation", choices=("exact", "online"), default="exact",
                   help="exact: continuous responses in the frequency domain (default); "
                        "online: the vehicle's causal Tustin/ZOH filters")
    p.add_argument("--out", metavar="FILE", default=None,
                   help="write the d̂ time series here: CSV (units in FILE's .units.json "
                        "beside it), or Parquet when FILE ends in .parquet (default: none)")
    p.add_argument("--columns", choices=("contract", "all"), default="contract",
                   help="contract: t, d_n, d_e, d_d (and d̂ of further τ); all: also the "
                        "force m·d̂ and the commands (default: contract)")
    p.add_argument("--plot", metavar="DIR", default=None, help="write figures (PNG) here")
    add_json_option(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from hexaid.cli.common import vehicle_or_default
    from hexaid.dob import complete_vehicle, missing_for_replay, replay_airborne
    from hexaid.io import read_flight, resolve_flight
    from hexaid.io.airframe import require_multirotor
    from hexaid.progress import working

    paths = resolve_flight(args.log, vehicle=args.vehicle)
    vehicle = vehicle_or_default(paths.vehicle, getattr(args, "mass_kg", None))
    flight = require_multirotor(read_flight(paths.log))     # the import draws its own bar
    with working("hexaid replay") as w:
        missing = missing_for_replay(flight, vehicle, args.mode)
        if missing:
            w.set_stage("identifying " + ", ".join(missing))
        vehicle, notes, _, substituted = complete_vehicle(flight, vehicle, args.mode, traces=False)
        w.set_stage("replaying the DOB")
        rep = replay_airborne(flight, vehicle, tau_s=args.tau, mode=args.mode,
                              discretisation=args.discretisation)
        written = []
        if args.out:
            from hexaid.dob.replay import column_unit
            from hexaid.io.csvout import write_table

            w.set_stage(f"writing {args.out}")
            cols = rep.table(args.columns)
            meta = {"log": str(paths.log), "mode": rep.mode, "discretisation": rep.discretisation,
                    "tau_s": list(rep.tau_s), "rate_hz": rep.inputs.fs_hz, "frame": "NED"}
            # t to the µs up to 9999 s (6 significant digits would be 10 ms after 1000 s)
            written = write_table(args.out, cols, {n: column_unit(n) for n in cols}, meta,
                                  formats={"t": "%.10g"})
        if args.plot:
            from pathlib import Path

            from hexaid.dob.plots import plot_commands, plot_d_hat

            w.set_stage(f"drawing the figures into {args.plot}")
            out = Path(args.plot)
            out.mkdir(parents=True, exist_ok=True)
            _save(plot_d_hat(rep, flight=flight), out / "d_hat.png")
            _save(plot_commands(rep), out / "commands.png")
    d = rep.d_hat_mps2
    peaks = [abs(d[i]).max(axis=0) for i in range(len(rep.tau_s))]
    summary = {
        "log": str(paths.log), "mode": rep.mode, "discretisation": rep.discretisation,
        "tau_s": list(rep.tau_s), "samples": int(rep.t_s.size), "rate_hz": rep.inputs.fs_hz,
        "d_hat_rms_mps2": {f"{tau:g}": d[i].std(axis=0).tolist() for i, tau in enumerate(rep.tau_s)},
        "d_hat_peak_mps2": {f"{tau:g}": peaks[i].tolist() for i, tau in enumerate(rep.tau_s)},
        "consistency": rep.consistency, "notes": notes + rep.notes,
        "warnings": flight.warnings + substituted + rep.warnings, "out": args.out,
    }
    emit_json(summary, args.json)
    if not is_quiet(args):
        for line in notes + rep.notes:
            print(f"note: {line}")
        for line in substituted + rep.warnings:
            print(f"warning: {line}")
        for i, tau in enumerate(rep.tau_s):
            pk = peaks[i]
            print(f"tau {tau:g} s: peak |d̂| N {pk[0]:.3f}  E {pk[1]:.3f}  D {pk[2]:.3f} m/s² "
                  f"({rep.t_s.size} samples at {rep.inputs.fs_hz:.0f} Hz, mode {rep.mode})")
        if written:
            print(f"wrote {', '.join(str(w) for w in written)}")
    return 0


def _save(fig, path) -> None:
    import io

    from hexaid.io.atomic import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    atomic_write_bytes(path, buf.getvalue())
