"""``hexaid tau (--td SECONDS | LOG)``: the admissible Q-filter time constant τ.

JSON (DESIGN.md): ``{"tau_min_small_gain", "tau_min_exact", "tau_max", "T_d", ...}`` in
seconds (:meth:`hexaid.analysis.TauRange.to_dict`) plus ``"T_d_source"``, ``"T_d_reliable"``,
``"notes"`` and ``"warnings"``.  With a LOG, T_d follows
:func:`hexaid.analysis.delay_for_tau` (the vehicle file's ``[delays]``, else the identified
ones, reliable ones first; an unreliable T_d gives the bounds with a warning).
"""

from __future__ import annotations

import sys

from hexaid.cli.common import add_json_option, add_vehicle_option, emit_json, is_quiet

__all__ = ["register", "run", "resolve_delay", "format_text"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "tau", help="admissible Q-filter time constant tau for the delay T_d",
        description="Bounds on the Q-filter time constant tau for the unmodelled delay "
        "Delta = exp(-s T_d) - 1: the small-gain bound ||Q Delta||_inf < 1 (eq. 24, evaluated "
        "exactly), the exact stability boundary of 1 + Q Delta = 0, and the largest tau that "
        "keeps |1 - Q| <= epsilon over the disturbance band.")
    p.add_argument("log", metavar="LOG", nargs="?", default=None,
                   help="flight log or folder: T_d from the vehicle file's [delays], else "
                   "identified from the log")
    p.add_argument("--td", type=float, default=None, metavar="SECONDS",
                   help="the delay T_d [s] directly (instead of LOG)")
    p.add_argument("--td-ci95", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                   help="95 %% interval of T_d [s] to propagate onto the bounds (with --td)")
    p.add_argument("--a", type=float, nargs="+", default=None, metavar="A",
                   help="Q-filter denominator a0 a1 ... of eq. 11 (default: the vehicle "
                   "file's [dob] a, else 1 2)")
    p.add_argument("--b", type=float, nargs="+", default=None, metavar="B",
                   help="Q-filter numerator b0 b1 ... (default b0 = a0)")
    p.add_argument("--epsilon", type=float, default=None, metavar="E",
                   help="rejection tolerance: |1 - Q(jw)| <= E over the band (default 0.5)")
    p.add_argument("--band-hz", type=float, default=None, metavar="F",
                   help="disturbance band edge [Hz] (default 1)")
    p.add_argument("--tau", type=float, default=None, metavar="T",
                   help="a tau [s] to judge against the bounds (default: the vehicle "
                   "file's [dob] tau when a vehicle file is used)")
    p.add_argument("--plot", default=None, metavar="FILE.png",
                   help="write the Fig. 7 Bode plot (|1/Delta| against |Q|) to FILE")
    add_vehicle_option(p)
    add_json_option(p)
    p.set_defaults(func=run)


def resolve_delay(log: str, vehicle_path: str | None, mass_kg: float | None = None):
    """The :class:`hexaid.analysis.TauDelay` for ``log``, the vehicle (or None) and the
    log's own import warnings (empty when the log was not read).

    The vehicle file's ``[delays]`` when it has any, else the identification of the log
    (no vehicle file or mass needed), by :func:`hexaid.analysis.delay_for_tau`.
    """
    from hexaid.analysis.delay import delay_for_tau
    from hexaid.cli.common import vehicle_or_default
    from hexaid.io.folder import resolve_flight

    paths = resolve_flight(log, vehicle=vehicle_path)
    vehicle = vehicle_or_default(paths.vehicle, mass_kg)
    ident, import_warnings = None, []
    if not vehicle.delays_s:
        from hexaid.ident import identify
        from hexaid.io.airframe import require_multirotor
        from hexaid.io.read import read_flight
        from hexaid.progress import working

        flight = require_multirotor(read_flight(paths.log))     # the import draws its own bar
        import_warnings = list(flight.warnings)
        with working("hexaid tau") as w:
            w.set_stage(f"identifying the delays of {paths.log.name}")
            ident = identify(flight, vehicle, traces=False)
    chosen = delay_for_tau(vehicle, ident, vehicle_path=paths.vehicle,
                           log_name=paths.log.name)
    return chosen, (vehicle if paths.vehicle is not None else None), import_warnings


def run(args) -> int:
    from hexaid.analysis.tau import DEFAULT_BAND_HZ, DEFAULT_EPSILON, tau_range
    from hexaid.cli.common import load_vehicle
    from hexaid.errors import InputError

    if (args.td is None) == (args.log is None):
        raise InputError("give exactly one of --td SECONDS or LOG")
    if args.log is not None:
        if args.td_ci95 is not None:
            raise InputError("--td-ci95 goes with --td; with LOG the interval comes from "
                             "identification")
        chosen, vehicle, import_warnings = resolve_delay(args.log, args.vehicle,
                                                         getattr(args, "mass_kg", None))
        T_d, ci, source = chosen.T_d_s, chosen.ci95, chosen.source
        notes, warns, reliable = chosen.notes, import_warnings + chosen.warnings, chosen.reliable
    else:
        vehicle = load_vehicle(args.vehicle)
        T_d, ci, source = args.td, args.td_ci95, "--td"
        notes, warns, reliable = [], [], True
    a = args.a if args.a is not None else (vehicle.q_a if vehicle is not None else (1.0, 2.0))
    tau = args.tau if args.tau is not None else (vehicle.tau_s if vehicle is not None else None)
    res = tau_range(T_d, a=a, b=args.b,
                    epsilon=DEFAULT_EPSILON if args.epsilon is None else args.epsilon,
                    band_hz=DEFAULT_BAND_HZ if args.band_hz is None else args.band_hz,
                    T_d_ci95=None if ci is None else tuple(ci), tau_s=tau)
    out = res.to_dict()
    out["T_d_source"] = source
    out["T_d_reliable"] = reliable
    out["notes"], out["warnings"] = list(notes), list(warns)
    if args.plot:
        from hexaid.analysis.bode import plot_fig7

        fig = plot_fig7(res.T_d_s, a=res.a, b=res.b, result=res)
        try:
            fig.savefig(args.plot, dpi=100)
        except (OSError, ValueError) as exc:
            raise InputError(f"cannot write the plot ({' '.join(str(exc).split())})",
                             path=args.plot) from None
        out["plot"] = str(args.plot)
    emit_json(out, args.json)
    if not is_quiet(args):
        sys.stdout.write(format_text(out))
    return 0


def _s(v: float | None) -> str:
    return "unbounded" if v is None else f"{v:.4g} s"


def format_text(d: dict) -> str:
    """The ``tau`` result as readable lines."""
    ci = d["ci95"]

    def with_ci(key: str) -> str:
        c = ci.get(key)
        if c is None:
            return ""
        return f"   (95 %: {_s(c[0])} .. {_s(c[1])})"

    lines = [
        f"T_d = {d['T_d']:.4g} s   [{d['T_d_source']}]{with_ci('T_d')}",
        f"Q-filter a = {d['a']}, b = {d['b']}",
        f"tau_min (small gain, ||Q Delta||_inf < 1, eq. 24) = {_s(d['tau_min_small_gain'])}"
        f"{with_ci('tau_min_small_gain')}",
        f"tau_min (exact, 1 + Q Delta = 0)                  = {_s(d['tau_min_exact'])}"
        f"{with_ci('tau_min_exact')}",
        f"  small gain / exact = {d['conservatism']:.3f}",
        f"tau_max (|1 - Q| <= {d['epsilon']:g} up to {d['band_hz']:g} Hz)        = "
        f"{_s(d['tau_max'])}",
    ]
    if d["empty"]:
        lines.append("admissible range (small gain .. tau_max): EMPTY"
                     + ("" if d["empty_exact"] else
                        f"; exact boundary .. tau_max: {_s(d['tau_min_exact'])} .. "
                        f"{_s(d['tau_max'])}"))
    else:
        lines.append(f"admissible range: {_s(d['tau_min_small_gain'])} .. {_s(d['tau_max'])}")
    c = d.get("check")
    if c:
        lines.append(
            f"tau = {c['tau_s']:.4g} s: ||Q Delta||_inf = {c['hinf']['peak']:.4f} "
            f"({'<' if c['small_gain_ok'] else '>='} 1), "
            f"{'stable' if c['stable_exact'] else 'UNSTABLE'} with the delay, "
            f"max |1 - Q| over the band = {c['rejection_max']:.3f} "
            f"({'ok' if c['rejection_ok'] else 'above epsilon'})")
    if d.get("plot"):
        lines.append(f"plot: {d['plot']}")
    lines += [f"note: {n}" for n in d.get("notes", [])]
    lines += [f"warning: {w}" for w in d.get("warnings", [])]
    return "\n".join(lines) + "\n"
