"""``hexaid simulate SCENARIO [--profile paper|px4|ardupilot|realistic]
--format ulog|tlog|mcap|bin [--log-rates fast|attitude|default] --out DIR [--json PATH|-]``: a
closed-loop flight with known truth (``truth.json``) beside the log, its vehicle file and its
load-cell CSV.  ``--profile`` picks the inner loops the vehicle flies: ``paper`` (eq. 14/15,
the default), ``px4`` (PX4's attitude P -> rate PID cascade, its parameters written into
the log), ``ardupilot`` (ArduCopter's input shaping -> angle P + rate feed-forward -> rate
PID cascade, written as a DataFlash ``.bin`` with its ``PARM`` parameters; ``--log-rates``
picks ATTITUDE_FAST logging or ArduCopter's default rates) or ``realistic`` (``px4`` with
per-motor dynamics, vibration, an EKF-like attitude estimate, gusty wind, battery sag and
ground effect at take-off)."""

from __future__ import annotations

from hexaid.cli.common import add_json_option, emit_json, is_quiet

__all__ = ["register"]

SCENARIO_NAMES = ("ident", "tether", "circle", "tether_ident")
PROFILE_NAMES = ("paper", "px4", "ardupilot", "realistic")


def register(sub) -> None:
    p = sub.add_parser("simulate", help="simulate the paper's closed loop and write a flight folder",
                       description=__doc__)
    p.add_argument("scenario", choices=SCENARIO_NAMES,
                   help="ident: hover with doublets and multisines (identification); tether: "
                   "hover while an elastic tether is pulled (the acceptance test); circle: "
                   "circular flight; tether_ident: identification part between tether pulls")
    p.add_argument("--profile", choices=PROFILE_NAMES, default="paper",
                   help="vehicle profile: the paper's loops, PX4's cascade, ArduCopter's "
                        "cascade (with --format bin), or PX4's with every realism factor on "
                        "(default paper)")
    p.add_argument("--format", dest="fmt", choices=("ulog", "tlog", "mcap", "bin"), default=None,
                   help="log format (default ulog; bin, ArduPilot DataFlash, for --profile "
                        "ardupilot, its default)")
    p.add_argument("--log-rates", choices=("fast", "attitude", "default"), default="fast",
                   help="bin: ATT/RATE/IMU at the 400 Hz loop rate (LOG_BITMASK ATTITUDE_FAST, "
                        "IMU_FAST; the default), ATT/RATE only (ATTITUDE_FAST; IMU 25 Hz), or "
                        "ArduCopter's default rates (ATT/RATE/CTUN 10 Hz, IMU 25 Hz)")
    p.add_argument("--out", required=True, metavar="DIR", help="flight folder to write")
    p.add_argument("--seed", type=int, default=0,
                   help="random seed of the noise and the manoeuvres")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="flight duration [s] (default: the scenario's)")
    p.add_argument("--dob", choices=("on", "off"), default=None,
                   help="online DOB fed back or not (default: the scenario's)")
    p.add_argument("--clock-offset", type=float, default=None, metavar="S",
                   help="tether, tether_ident: load-cell clock offset [s] (default: the "
                   "scenario's, 12.345)")
    p.add_argument("--drift-ppm", type=float, default=None, metavar="PPM",
                   help="tether, tether_ident: load-cell clock drift [ppm] (default: the "
                   "scenario's, 20)")
    add_json_option(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from hexaid.errors import InputError
    from hexaid.progress import working
    from hexaid.sim.folder import simulate_folder

    if args.duration is not None and not args.duration > 1.0:
        raise InputError(f"--duration {args.duration} must be more than 1 s")
    kwargs = {}
    if args.fmt is None:
        args.fmt = "bin" if args.profile == "ardupilot" else "ulog"
    if args.fmt == "bin":
        kwargs["log_rates"] = args.log_rates
    if args.dob is not None:
        if args.scenario == "ident":
            raise InputError("--dob applies to the tether and circle scenarios")
        kwargs["dob_enabled"] = args.dob == "on"
    if args.scenario in ("tether", "tether_ident"):
        if args.clock_offset is not None:
            kwargs["clock_offset_s"] = args.clock_offset
        if args.drift_ppm is not None:
            kwargs["drift_ppm"] = args.drift_ppm
    elif args.clock_offset is not None or args.drift_ppm is not None:
        raise InputError("--clock-offset/--drift-ppm apply to the tether scenarios")
    with working("hexaid simulate") as w:
        w.set_stage(f"{args.scenario}, seed {args.seed}")
        out = simulate_folder(args.scenario, args.fmt, args.out, seed=args.seed,
                              duration_s=args.duration, profile=args.profile, **kwargs)
    if args.json is not None:
        import json

        truth = json.loads((out / "truth.json").read_text())
        emit_json({"out": str(out), "scenario": args.scenario, "format": args.fmt,
                   "seed": args.seed, "duration_s": truth.get("duration_s"),
                   "files": sorted(p.name for p in out.iterdir())}, args.json)
    if not is_quiet(args):
        print(f"wrote {out}")
    return 0
