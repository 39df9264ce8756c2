"""The report's verdict: ``pass``, ``fail`` or ``inconclusive``, and why.

A criterion that fails is a *fail* only when the report can be trusted; the verdict is
*inconclusive* (whatever the criteria say) when

- a model behind d̂ was identified from this log (the vehicle file lacks it) and the
  identification marks it unreliable (:func:`model_doubts`);
- the clock alignment could not be trusted: ambiguous (no offset, or a second peak close to
  the first), or a criterion of the ``[alignment]`` section failed (its peak, the peak ratio,
  the width of the offset's 95 % interval; see :data:`TRUST_SECTIONS`).

:func:`decide` combines the two; ``pass`` is true only for the ``pass`` verdict, and the
exit code is 0 only for it.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

__all__ = ["VERDICTS", "TRUST_SECTIONS", "model_doubts", "channel_reliable", "thrust_reliable",
           "decide"]

#: the three verdicts
VERDICTS = ("pass", "fail", "inconclusive")
#: criteria sections that judge whether the comparison can be trusted, not the vehicle:
#: their failures make the verdict inconclusive instead of failed
TRUST_SECTIONS = ("alignment",)


def _reliability(d: Mapping[str, Any], fallback: tuple[bool, str]) -> tuple[bool, str]:
    """``(reliable, why)`` from an ident JSON entry (``reliable``/``why`` when present)."""
    r = d.get("reliable")
    if isinstance(r, bool):
        return r, str(d.get("why") or "")
    return fallback


def thrust_reliable(thrust: Mapping[str, Any]) -> tuple[bool, str]:
    """Whether the identified thrust model can be trusted, and on what evidence.

    Uses the identification's own ``reliable``/``why`` when it has them; otherwise a fit of
    at least 50 % and, when the log has a hover estimate, a gain K within 20 % of
    ``m g / hover thrust``.
    """
    fit = thrust.get("fit_percent")
    K, K_h = thrust.get("K"), thrust.get("K_hover")
    why = []
    if fit is None or not fit == fit or fit < 50.0:
        why.append(f"the thrust model fits the measured thrust {_pct(fit)} (< 50 %)")
    if K is not None and K_h:
        dev = K / K_h - 1.0
        if abs(dev) > 0.2:
            why.append(f"K = {K:.3g} N is {100 * dev:+.0f} % from m g / hover thrust "
                       f"({K_h:.3g} N)")
    fb = (not why, "; ".join(why) or f"fit {_pct(fit)}")
    return _reliability(thrust, fb)


def channel_reliable(name: str, channel: Mapping[str, Any], warnings: Sequence[str] = ()
                     ) -> tuple[bool, str]:
    """Whether the identified delays of channel ``name`` can be trusted.

    Uses the identification's ``reliable``/``why``; otherwise the channel is unreliable when
    its T_d is not finite or the identification warned about the channel (``name: ...``).
    """
    td = channel.get("T_d")
    own = [w[len(name) + 2:] for w in warnings if w.startswith(f"{name}: ")]
    why = []
    if td is None or not td == td:
        why.append("T_d not identified")
    why += own
    return _reliability(channel, (not why, "; ".join(why) or "no warning"))


def _pct(v: Any) -> str:
    return "—" if v is None or not v == v else f"{float(v):.0f} %"


def model_doubts(identification: Mapping[str, Any] | None, identified: Sequence[str],
                 used_delays: Sequence[str] = ()) -> list[str]:
    """Why the models behind d̂ cannot be trusted (empty when they can).

    Parameters
    ----------
    identification : dict or None
        The report's identification summary (the ident JSON: ``thrust``, ``channels``,
        ``warnings``); None when nothing was identified (the vehicle file gives it all).
    identified : sequence of str
        The vehicle-file keys identified from this log (``thrust.T_th``, ``delays.roll``...).
    used_delays : sequence of str
        Channels whose identified delay the report relies on beyond the replay (the τ
        check's T_d).

    Returns
    -------
    list of str
        One reason per unreliable model, naming what was identified and the evidence.
    """
    if identification is None:
        return []
    warns = list(identification.get("warnings") or [])
    out = []
    th_keys = [k for k in identified if k in ("thrust.T_th", "thrust.zeta")]
    if "thrust.scale_N" in identified and not (identification.get("thrust") or {}).get("K_hover"):
        th_keys.append("thrust.scale_N")
    if th_keys:
        ok, why = thrust_reliable(identification.get("thrust") or {})
        if not ok:
            out.append(f"the thrust model ({', '.join(th_keys)}) was identified from this log "
                       f"and is not reliable: {why}")
    chans = identification.get("channels") or {}
    need = []
    for k in identified:
        if k.startswith("delays."):
            need.append(k.split(".", 1)[1])
        elif k.startswith("attitude."):
            need.append(k.split(".", 1)[1])
    need += [c for c in used_delays if c not in need]
    for name in need:
        ok, why = channel_reliable(name, chans.get(name) or {}, warns)
        if not ok:
            out.append(f"the {name} channel's delay was identified from this log and is not "
                       f"reliable: {why}")
    return out


def decide(results: Sequence[Any], doubts: Sequence[str]) -> tuple[str, list[str]]:
    """The verdict and the reasons it is not a plain pass/fail.

    Parameters
    ----------
    results : sequence of CriterionResult
    doubts : sequence of str
        Reasons the comparison cannot be trusted (models, alignment).

    Returns
    -------
    verdict : str
        ``"inconclusive"`` when there is a doubt or a criterion of a
        :data:`TRUST_SECTIONS` section failed; else ``"fail"`` when a criterion failed;
        else ``"pass"``.
    reasons : list of str
        The doubts and the failed trust criteria (empty for pass and fail).
    """
    reasons = list(doubts)
    for r in results:
        if r.criterion.section in TRUST_SECTIONS and not r.passed and not r.skipped:
            reasons.append(r.message)
    if reasons:
        return "inconclusive", reasons
    if any(not r.passed and not r.skipped for r in results):
        return "fail", []
    return "pass", []
