"""Which T_d feeds the τ bounds: :func:`delay_for_tau`, the one rule ``hexaid tau LOG`` and
``hexaid batch`` apply.

1. The vehicle file's ``[delays]``, when it has any: the largest (the worst case for the
   lower bounds), without an interval.
2. Otherwise the identified T_d (eq. 25; the direct fit where eq. 25 gave none) of the
   channels marked reliable, the largest, with the interval ``(max lo, max hi)`` over them.
   When no channel is reliable, the same over all identified channels, with a warning
   that the bounds come from unreliable delays (never a refusal).  A channel identified on
   its rate loop (the attitude loop unreliable) holds only the delay after the rate
   setpoint: its T_d is a lower bound, so the bounds from it are marked not reliable, with a
   warning (``tau-delay-lower-bound``).
3. The interval's lower bound below 0 is clamped at 0 (a delay is not negative), with a
   note.  A T_d at or below 0 gives the bounds of its 95 % upper bound (at least 1 ms),
   with a warning.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from hexaid.errors import InputError, notice

__all__ = ["TauDelay", "delay_for_tau", "CHANNELS", "MIN_TAU_DELAY_S"]

CHANNELS = ("roll", "pitch", "thrust")
#: smallest T_d [s] the bounds are computed for when the identified one is not positive
MIN_TAU_DELAY_S = 1e-3


@dataclass(frozen=True)
class TauDelay:
    """The delay the τ bounds use.

    Attributes
    ----------
    T_d_s : float [s]
    ci95 : (float, float) or None [s]
    source : str
        Where it came from (vehicle file, or the identified channel).
    channel : str
    reliable : bool
        False when it comes from delays the identification marked unreliable, or from a
        rate loop's delay (a lower bound of the channel's).
    notes, warnings : list of str
    """

    T_d_s: float
    ci95: tuple[float, float] | None
    source: str
    channel: str = ""
    reliable: bool = True
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"T_d": self.T_d_s, "ci95": None if self.ci95 is None else list(self.ci95),
                "source": self.source, "channel": self.channel, "reliable": self.reliable,
                "notes": list(self.notes), "warnings": list(self.warnings)}


def _finite(x) -> bool:
    return x is not None and math.isfinite(float(x))


def delay_for_tau(vehicle=None, ident=None, vehicle_path=None, log_name: str = "") -> TauDelay:
    """The T_d [s] and interval for :func:`hexaid.analysis.tau_range` (module docstring).

    Parameters
    ----------
    vehicle : hexaid.io.Vehicle or None
    ident : hexaid.ident.Identification or None
    vehicle_path : path, optional
        Named in the source text.
    log_name : str
        Named in the source text.

    Raises
    ------
    InputError
        Neither the vehicle file nor the identification gives any delay.
    """
    if vehicle is not None and vehicle.delays_s:
        ch = max(vehicle.delays_s, key=lambda k: vehicle.delays_s[k])
        where = f" in {vehicle_path}" if vehicle_path else ""
        src = (f"vehicle file [delays].{ch} (max over {', '.join(sorted(vehicle.delays_s))})"
               f"{where}")
        td = float(vehicle.delays_s[ch])
        if td > 0:
            return TauDelay(td, None, src, ch)
        return TauDelay(MIN_TAU_DELAY_S, None, src, ch, False, warnings=[
            f"the vehicle file's delay {ch} = {td:g} s is not positive: the bounds are "
            f"those of {MIN_TAU_DELAY_S * 1e3:g} ms"])
    if ident is None:
        raise InputError("no [delays] in the vehicle file and no identification")
    found: dict[str, tuple[float, tuple[float, float] | None, bool]] = {}
    for name in CHANNELS:
        c = ident.channels.get(name)
        if c is None:
            continue
        ci = (c.ci95 or {}).get("T_d")
        td = c.T_d_s
        if not _finite(td):
            td, ci = c.T_d_direct_s, (c.ci95 or {}).get("T_d_direct")
        if _finite(td):
            ci = tuple(float(v) for v in ci) if ci is not None and all(map(_finite, ci)) else None
            found[name] = (float(td), ci, bool(getattr(c, "reliable", True)))
    if not found:
        raise InputError("identification found no delay T_d for roll, pitch or thrust")
    notes: list[str] = []
    warnings: list[str] = []
    use = {k: v for k, v in found.items() if v[2]}
    reliable = bool(use)
    if not use:
        use = found
        warnings.append(notice("tau-delay-unreliable", f"no identified delay is reliable "
                               f"({', '.join(found)}): the bounds come from unreliable delays; "
                               "see ident's 'why'"))
    elif len(use) < len(found):
        left = sorted(set(found) - set(use))
        notes.append(f"left out the unreliable delay{'s' if len(left) > 1 else ''} {', '.join(left)}")
    ch = max(use, key=lambda k: use[k][0])
    cis = [v[1] for v in use.values() if v[1] is not None]
    ci = None
    if len(cis) == len(use):
        ci = (max(c[0] for c in cis), max(c[1] for c in cis))
    td = use[ch][0]
    chan = ident.channels[ch]
    if getattr(chan, "loop", "attitude") == "rate":
        # the rate setpoint comes after the attitude controller: the rate loop holds only the
        # delay after it, so T_d and the lower bounds on τ derived from it are too small
        warnings.append(notice(
            "tau-delay-lower-bound",
            f"T_d = {td * 1e3:.1f} ms ({ch}) is its rate loop's (the attitude loop could not be "
            "identified): the delay after the rate setpoint only, a lower bound of the channel's; "
            "tau_min is then a lower bound too, and the safe tau may be larger", channel=ch))
        reliable = False
    if td <= 0:
        hi = ci[1] if ci is not None else float("nan")
        new = max(hi, MIN_TAU_DELAY_S) if _finite(hi) else MIN_TAU_DELAY_S
        warnings.append(notice("negative-delay", f"T_d = {td * 1e3:.1f} ms ({ch}) is not positive: "
                               f"the bounds are those of {new * 1e3:.1f} ms (its 95 % upper "
                               f"bound, at least {MIN_TAU_DELAY_S * 1e3:g} ms)", channel=ch))
        td, reliable = new, False
    if ci is not None:
        lo, hi = ci
        if lo < 0:
            notes.append(f"the 95 % lower bound of T_d ({lo * 1e3:.1f} ms) is clamped at 0")
            lo = 0.0
        hi = max(hi, td)
        ci = (lo, hi)
    src = (f"identified{' from ' + log_name if log_name else ''}: {ch} "
           f"(max over {', '.join(use)}{'' if reliable else ', unreliable'})")
    return TauDelay(td, ci, src, ch, reliable, notes, warnings)
