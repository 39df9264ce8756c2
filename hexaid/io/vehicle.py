"""The vehicle file (TOML, DESIGN.md): mass, inertia, controller gains, identified values.

:class:`Vehicle` is a frozen dataclass; :meth:`Vehicle.load` reads the TOML of DESIGN.md,
:meth:`Vehicle.to_toml` writes it back (``hexaid ident --save-vehicle``).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hexaid.core.pid import PID
from hexaid.errors import InputError, LogFormatError

__all__ = ["ModelTF", "Vehicle"]

CHANNEL_NAMES = ("roll", "pitch", "thrust")


@dataclass(frozen=True)
class ModelTF:
    """A nominal model as a continuous transfer function (angle setpoint -> angle).

    Written by ``hexaid ident --save-vehicle`` when the attitude model is not eq. 14's
    angle PID (e.g. the cascade an autopilot runs, built from the log's parameters).

    Attributes
    ----------
    num, den : tuple of float
        Coefficients in descending powers of s.
    source : str
        Where it came from (``"log parameters"``, ``"fitted"``, ``"vehicle file"``).
    structure : str
        What it is (e.g. ``"px4 cascade: angle P -> rate PID -> rigid body"``).
    """

    num: tuple[float, ...]
    den: tuple[float, ...]
    source: str = ""
    structure: str = ""


@dataclass(frozen=True)
class Vehicle:
    """A vehicle description.

    Attributes
    ----------
    name : str
    mass_kg : float or None [kg]
        None when unknown: everything per unit mass (d̂ in m/s², the thrust model in
        m/s² per unit setpoint) still works; forces in newtons need it.
    inertia_kg_m2 : tuple of 3 floats [kg m²]
        Jxx, Jyy, Jzz.
    roll, pitch : PID or None
        Attitude angle PID -> torque gains (eq. 14); None -> fitted from data.
    thrust_pid : PID or None
        Thrust PID of eq. 15; None -> open-loop thrust path.
    T_th_s : float or None [s]
        Rotor/ESC lag time constant of eq. 15.
    zeta : float or None
        Damping of the rotor lag of eq. 15.
    thrust_scale_n : float or None [N]
        Newtons per unit of normalised thrust setpoint.
    thrust_scale_mps2 : float or None [m/s²]
        The same per unit mass (``K_mps2``); used when the mass is unknown.
    attitude_models : dict[str, ModelTF]
        ``roll`` / ``pitch`` nominal models used when the axis has no eq. 14 PID.
    model_sources : dict[str, str]
        Where each channel's nominal model came from (``roll``, ``pitch``, ``thrust``);
        ``thrust_scale`` where a scale identified for a run came from (not written to the
        file).
    provenance : tuple of str
        Comment lines written at the top of the file (source log, date, intervals).
    delays_s : dict[str, float]
        Identified T_d per channel (``roll``, ``pitch``, ``thrust``) [s].
    tau_s : float [s]
        Q-filter time constant (eq. 11).
    q_a : tuple of floats
        Q-filter denominator coefficients a0, a1, ... (eq. 11); numerator b0 = a0.
    tether_anchor_ned_m : tuple of 3 floats or None [m, NED]
    tether_direction_ned : tuple of 3 floats or None (unit vector, NED)
    source : Path or None
        The file it was read from.
    """

    name: str = "vehicle"
    mass_kg: float | None = None
    inertia_kg_m2: tuple[float, float, float] = (0.03, 0.03, 0.05)
    roll: PID | None = None
    pitch: PID | None = None
    thrust_pid: PID | None = None
    T_th_s: float | None = None
    zeta: float | None = None
    thrust_scale_n: float | None = None
    thrust_scale_mps2: float | None = None
    attitude_models: dict[str, ModelTF] = field(default_factory=dict)
    model_sources: dict[str, str] = field(default_factory=dict)
    provenance: tuple[str, ...] = ()
    delays_s: dict[str, float] = field(default_factory=dict)
    tau_s: float = 0.25
    q_a: tuple[float, ...] = (1.0, 2.0)
    tether_anchor_ned_m: tuple[float, float, float] | None = None
    tether_direction_ned: tuple[float, float, float] | None = None
    source: Path | None = None

    def __post_init__(self) -> None:
        where = str(self.source) if self.source else None
        if self.mass_kg is not None and not (self.mass_kg > 0 and math.isfinite(self.mass_kg)):
            raise InputError(f"mass_kg={self.mass_kg} must be positive", path=where)
        if len(self.inertia_kg_m2) != 3 or min(self.inertia_kg_m2) <= 0:
            raise InputError(
                f"inertia_kg_m2={list(self.inertia_kg_m2)} must be 3 positive numbers", path=where
            )
        if self.tau_s <= 0:
            raise InputError(f"dob.tau={self.tau_s} must be positive", path=where)
        if self.T_th_s is not None and self.T_th_s <= 0:
            raise InputError(f"thrust.T_th={self.T_th_s} must be positive", path=where)
        if self.zeta is not None and self.zeta <= 0:
            raise InputError(f"thrust.zeta={self.zeta} must be positive", path=where)
        for k in self.delays_s:
            if k not in CHANNEL_NAMES:
                raise InputError(f"[delays] has unknown channel '{k}'", path=where)

    @property
    def attitude_pid(self) -> dict[str, PID | None]:
        return {"roll": self.roll, "pitch": self.pitch}

    def replace(self, **changes: Any) -> "Vehicle":
        """A copy with fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------------ TOML
    @classmethod
    def load(cls, path: str | Path) -> "Vehicle":
        """Read a vehicle file; :class:`InputError` / :class:`LogFormatError` naming it."""
        from hexaid.io.paths import check_input_file

        path = check_input_file(path, "vehicle file")
        if path.stat().st_size > 1 << 20:
            raise InputError(f"vehicle file of {path.stat().st_size} bytes: too large to be one "
                             "(at most 1 MiB)", path=path)
        try:
            with open(path, "rb") as fh:
                doc = tomllib.load(fh)
        except FileNotFoundError:
            raise InputError("vehicle file not found", path=path) from None
        except tomllib.TOMLDecodeError as exc:
            raise LogFormatError(f"not valid TOML ({exc})", path=path) from None
        return cls.from_dict(doc, source=path)

    @classmethod
    def from_dict(cls, doc: dict[str, Any], source: Path | None = None) -> "Vehicle":
        from hexaid.io.vehicle_check import check_vehicle_doc

        where = str(source) if source else None
        check_vehicle_doc(doc, where)  # types, finite, ranges, key by key

        def num(value: Any, key: str) -> float:
            try:
                return float(value)
            except (TypeError, ValueError):
                raise InputError(f"{key}={value!r} is not a number", path=where) from None

        def pid(sec: Any, key: str) -> PID | None:
            if not isinstance(sec, dict) or "P" not in sec:
                return None
            return PID(num(sec["P"], f"{key}.P"), num(sec.get("I", 0.0), f"{key}.I"),
                       num(sec.get("D", 0.0), f"{key}.D"))

        att = doc.get("attitude", {}) or {}
        thr = doc.get("thrust", {}) or {}
        dob = doc.get("dob", {}) or {}
        teth = doc.get("tether", {}) or {}
        inertia = doc.get("inertia_kg_m2", [0.03, 0.03, 0.05])
        if not isinstance(inertia, list) or len(inertia) != 3:
            raise InputError(f"inertia_kg_m2={inertia!r} must be a list of 3", path=where)

        def vec3(key: str) -> tuple[float, float, float] | None:
            v = teth.get(key)
            if v is None:
                return None
            if not isinstance(v, list) or len(v) != 3:
                raise InputError(f"tether.{key}={v!r} must be a list of 3", path=where)
            return tuple(num(x, f"tether.{key}") for x in v)  # type: ignore[return-value]

        direction = vec3("direction_ned")
        if direction is not None:
            n = math.sqrt(sum(x * x for x in direction))
            if n == 0:
                raise InputError("tether.direction_ned must not be zero", path=where)
            direction = tuple(x / n for x in direction)  # type: ignore[assignment]
        return cls(
            name=str(doc.get("name", "vehicle")),
            mass_kg=None if "mass_kg" not in doc else num(doc["mass_kg"], "mass_kg"),
            inertia_kg_m2=tuple(num(x, "inertia_kg_m2") for x in inertia),  # type: ignore[arg-type]
            roll=pid(att.get("roll"), "attitude.roll"),
            pitch=pid(att.get("pitch"), "attitude.pitch"),
            thrust_pid=pid(thr, "thrust"),
            T_th_s=None if "T_th" not in thr else num(thr["T_th"], "thrust.T_th"),
            zeta=None if "zeta" not in thr else num(thr["zeta"], "thrust.zeta"),
            thrust_scale_n=None if "scale_N" not in thr else num(thr["scale_N"], "thrust.scale_N"),
            thrust_scale_mps2=(None if "scale_mps2" not in thr
                               else num(thr["scale_mps2"], "thrust.scale_mps2")),
            attitude_models=_models_from_doc(att, num),
            model_sources=_sources_from_doc(att, thr),
            delays_s={k: num(v, f"delays.{k}") for k, v in (doc.get("delays", {}) or {}).items()},
            tau_s=num(dob.get("tau", 0.25), "dob.tau"),
            q_a=tuple(num(x, "dob.a") for x in dob.get("a", [1.0, 2.0])),
            tether_anchor_ned_m=vec3("anchor_ned_m"),
            tether_direction_ned=direction,  # type: ignore[arg-type]
            source=source,
        )

    def to_toml(self) -> str:
        """The vehicle file text (DESIGN.md layout); reads back to an equal Vehicle."""
        out = [f"# {line}" for line in self.provenance]
        out += [f'name = "{self.name}"']
        if self.mass_kg is not None:
            out.append(f"mass_kg = {self.mass_kg!r}")
        else:
            out.append("# mass_kg unknown: the models are per unit mass (add mass_kg for newtons)")
        out += [f"inertia_kg_m2 = [{', '.join(repr(float(x)) for x in self.inertia_kg_m2)}]", ""]
        for ax in ("roll", "pitch"):
            p = getattr(self, ax)
            m = self.attitude_models.get(ax)
            src = self.model_sources.get(ax)
            if p is None and m is None:
                continue
            out.append(f"[attitude.{ax}]")
            if p is not None:
                out += [f"P = {p.P!r}", f"I = {p.I!r}", f"D = {p.D!r}"]
            elif m is not None:
                out += [f"num = [{', '.join(repr(float(x)) for x in m.num)}]",
                        f"den = [{', '.join(repr(float(x)) for x in m.den)}]"]
                if m.structure:
                    out.append(f"structure = {_toml_str(m.structure)}")
            if src:
                out.append(f"source = {_toml_str(src)}")
            out.append("")
        out.append("[thrust]")
        if self.thrust_pid is not None:
            out += [f"P = {self.thrust_pid.P!r}", f"I = {self.thrust_pid.I!r}",
                    f"D = {self.thrust_pid.D!r}"]
        for key, val in (("T_th", self.T_th_s), ("zeta", self.zeta),
                         ("scale_N", self.thrust_scale_n), ("scale_mps2", self.thrust_scale_mps2)):
            if val is not None:
                out.append(f"{key} = {float(val)!r}")
        if self.model_sources.get("thrust"):
            out.append(f"source = {_toml_str(self.model_sources['thrust'])}")
        out.append("")
        if self.delays_s:
            out.append("[delays]")
            out += [f"{k} = {float(v)!r}" for k, v in self.delays_s.items()]
            out.append("")
        out += ["[dob]", f"tau = {self.tau_s!r}",
                f"a = [{', '.join(repr(float(x)) for x in self.q_a)}]", ""]
        if self.tether_anchor_ned_m is not None or self.tether_direction_ned is not None:
            out.append("[tether]")
            if self.tether_anchor_ned_m is not None:
                out.append(f"anchor_ned_m = [{', '.join(repr(float(x)) for x in self.tether_anchor_ned_m)}]")
            if self.tether_direction_ned is not None:
                d = ", ".join(repr(float(x)) for x in self.tether_direction_ned)
                out.append(f"direction_ned = [{d}]")
            out.append("")
        return "\n".join(out)

    def save(self, path: str | Path) -> Path:
        """Write :meth:`to_toml` to ``path`` atomically."""
        from hexaid.io.atomic import atomic_write_text

        return atomic_write_text(path, self.to_toml())


def _toml_str(text: str) -> str:
    """``text`` as a TOML basic string."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _models_from_doc(att: dict, num) -> dict[str, ModelTF]:
    """``[attitude.<axis>]`` sections that give ``num``/``den`` (and no eq. 14 ``P``)."""
    out = {}
    for ax in ("roll", "pitch"):
        sec = att.get(ax)
        if not isinstance(sec, dict) or "P" in sec or "num" not in sec or "den" not in sec:
            continue
        coeffs = []
        for key in ("num", "den"):
            v = sec[key]
            if not isinstance(v, list) or not v:
                raise InputError(f"attitude.{ax}.{key}={v!r} must be a list of numbers")
            coeffs.append(tuple(num(x, f"attitude.{ax}.{key}") for x in v))
        out[ax] = ModelTF(coeffs[0], coeffs[1], str(sec.get("source", "")),
                          str(sec.get("structure", "")))
    return out


def _sources_from_doc(att: dict, thr: dict) -> dict[str, str]:
    out = {ax: str(att[ax]["source"]) for ax in ("roll", "pitch")
           if isinstance(att.get(ax), dict) and "source" in att[ax]}
    if "source" in thr:
        out["thrust"] = str(thr["source"])
    return out
