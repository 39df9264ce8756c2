"""``hexaid ident LOG``: thrust model (K, T_th, ζ) and delays T_n, T_p, T_d per channel.

JSON (DESIGN.md): ``{"thrust": {"K" (N, null without mass), "K_mps2", "K_hover_mps2", "T_th",
"zeta", "fit_percent", "ci95": {...}, "reliable", "why"}, "channels": {"roll"|"pitch"|"thrust":
{"T_n", "T_p", "T_d", "T_d_direct", "ci95": {...}, "loop", "reliable", "why"}}}`` plus context
(:meth:`hexaid.ident.Identification.to_dict`).  No vehicle file and no mass are needed: the
thrust model is then per unit mass.  ``--save-vehicle`` writes the vehicle file back
(atomically) with the thrust model, ``[delays]``, the attitude models and their sources.
"""

from __future__ import annotations

import math
import sys

from hexaid.cli.common import add_json_option, add_vehicle_option, emit_json, is_quiet

__all__ = ["register", "run", "format_text", "parse_intervals"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "ident", help="identify the thrust model and the delays T_n, T_p, T_d per channel",
        description="Fit the thrust model (gain K, rotor lag T_th, damping zeta of eq. 15) by "
        "output error and the delays of roll, pitch and thrust: T_d = T_p - T_n (eq. 25) and "
        "the direct fit of Lambda_p = exp(-s T_d) Lambda_n (eq. 17), each with a 95 %% "
        "interval.")
    p.add_argument("log", metavar="LOG", help="flight log (.ulg, .tlog, .bin, .mcap) or folder")
    add_vehicle_option(p)
    add_json_option(p)
    p.add_argument("--plot", metavar="DIR", default=None,
                   help="write PNG fit overlays and residuals per channel into DIR")
    p.add_argument("--save-vehicle", metavar="OUT.toml", default=None,
                   help="write the vehicle file with everything identified (thrust model, "
                   "[delays], attitude models and where each came from, 95 %% intervals as "
                   "comments)")
    p.add_argument("--interval", metavar="T", type=float, nargs="+", action="append",
                   default=None,
                   help="use these segments T0 T1 [T0 T1 ...] [s since log start] instead of "
                   "the automatic in-air selection (repeatable)")
    p.set_defaults(func=run)


def parse_intervals(values) -> list[tuple[float, float]] | None:
    """``--interval`` values (lists of numbers) as ``[(t0, t1), ...]``."""
    from hexaid.errors import InputError

    if not values:
        return None
    flat = [float(x) for group in values for x in group]
    if len(flat) % 2:
        raise InputError(f"--interval needs pairs T0 T1, got {len(flat)} numbers")
    return [(flat[i], flat[i + 1]) for i in range(0, len(flat), 2)]


def run(args) -> int:
    from hexaid.cli.common import vehicle_or_default
    from hexaid.errors import InputError
    from hexaid.ident import identify
    from hexaid.io.airframe import require_multirotor
    from hexaid.io.folder import resolve_flight
    from hexaid.io.read import read_flight
    from hexaid.progress import working

    intervals = parse_intervals(args.interval)
    paths = resolve_flight(args.log, vehicle=args.vehicle)
    vehicle = vehicle_or_default(paths.vehicle, getattr(args, "mass_kg", None))
    flight = require_multirotor(read_flight(paths.log))     # the import draws its own bar
    with working("hexaid ident") as w:
        w.set_stage("identifying the thrust model and the delays")
        ident = identify(flight, vehicle, intervals, traces=bool(args.plot))
        out = ident.to_dict()
        out["warnings"] = list(flight.warnings) + out["warnings"]   # the log's own first
        out["vehicle"] = None if paths.vehicle is None else str(paths.vehicle)
        if args.plot:
            from hexaid.ident.plots import save_plots

            w.set_stage(f"drawing the fit plots into {args.plot}")
            try:
                out["plots"] = [str(p) for p in save_plots(ident, args.plot)]
            except OSError as exc:
                raise InputError(f"cannot write the plots ({' '.join(str(exc).split())})",
                                 path=args.plot) from None
    if args.save_vehicle:
        try:
            ident.to_vehicle(vehicle).save(args.save_vehicle)
        except OSError as exc:
            raise InputError(f"cannot write the vehicle file ({' '.join(str(exc).split())})",
                             path=args.save_vehicle) from None
        out["saved_vehicle"] = str(args.save_vehicle)
    emit_json(out, args.json)
    if not is_quiet(args):
        sys.stdout.write(format_text(out))
    return 0


def _ms(v) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v * 1e3:7.1f}"


def _ci_ms(ci, scale: float = 1e3, spec: str = ".1f") -> str:
    if not ci or ci[0] is None or not all(math.isfinite(x) for x in ci):
        return "(no interval)"
    return f"[{ci[0] * scale:{spec}} .. {ci[1] * scale:{spec}}]"


def _ci_plain(ci) -> str:
    return _ci_ms(ci, 1.0, ".3g")


def _trust(x: dict) -> str:
    return ("reliable" if x.get("reliable") else "NOT RELIABLE") + f": {x.get('why', '')}"


def format_text(d: dict) -> str:
    """The ident result as readable lines."""
    t = d["thrust"]
    ci = t["ci95"]
    m = d.get("mass_kg")
    lines = [f"log: {d.get('log')}   grid {d['grid_rate_hz']:.0f} Hz   segments "
             + ", ".join(f"{a:.1f}-{b:.1f} s" for a, b in d["segments"]),
             f"mass: {m:g} kg" if m is not None else
             "mass: unknown (per unit mass; --mass-kg KG or mass_kg in a vehicle file for newtons)"]
    k_line = f"thrust ({t['structure']}): K_mps2 = {t['K_mps2']:.3f} m/s² per unit"
    if t["K_fitted"] and "K_mps2" in ci:
        k_line += f" [{ci['K_mps2'][0]:.3f} .. {ci['K_mps2'][1]:.3f}]"
    if t.get("K") is not None:
        k_line += f"   K = {t['K']:.3f} N"
    if t.get("K_hover_mps2"):
        k_line += f"   (g / hover thrust {t['hover_thrust']:.3f} = {t['K_hover_mps2']:.3f} m/s²)"
    lines += [
        k_line,
        f"  T_th = {t['T_th'] * 1e3:.2f} ms [{ci['T_th'][0] * 1e3:.2f} .. {ci['T_th'][1] * 1e3:.2f}]"
        f"   zeta = {t['zeta']:.3f} [{ci['zeta'][0]:.3f} .. {ci['zeta'][1]:.3f}]"
        f"   offset = {t['offset_mps2']:.3f} m/s²",
        f"  fit {t['fit_percent']:.1f} %   held out {t['fit_percent_holdout']:.1f} %",
    ]
    if t.get("pid_fitted"):
        lines.append(f"  thrust PID fitted from the log (eq. 15): P = {t['pid']['P']:.3g} "
                     f"{_ci_plain(ci.get('P'))}   I = {t['pid']['I']:.3g} {_ci_plain(ci.get('I'))} 1/s")
    lines += [
        f"  {_trust(t)}",
        "delays [ms]      T_n      T_p      T_d  (95 %)              T_d_direct  (95 %)         loop",
    ]
    for name, c in d["channels"].items():
        lines.append(f"  {name:<7} {_ms(c['T_n'])}  {_ms(c['T_p'])}  {_ms(c['T_d'])}  "
                     f"{_ci_ms(c['ci95']['T_d']):<20} {_ms(c['T_d_direct'])}  "
                     f"{_ci_ms(c['ci95']['T_d_direct']):<20} {c.get('loop', '')}")
    for name, c in d["channels"].items():
        lines.append(f"  {name}: {_trust(c)}")
    am = d["attitude_model"]
    lines.append(f"attitude model: {am['source']}")
    for ax, a in am.get("axes", {}).items():
        if a.get("source"):
            lines.append(f"  {ax}: {a['source']}" + (f" ({a['structure']})" if a.get("structure") else ""))
    for w in d["warnings"]:
        lines.append(f"warning: {w}")
    if d.get("saved_vehicle"):
        lines.append(f"vehicle file written: {d['saved_vehicle']}")
    if d.get("plots"):
        lines.append(f"plots: {', '.join(d['plots'])}")
    return "\n".join(lines) + "\n"
