"""Acceptance criteria: thresholds on the report's metrics, from TOML.

The defaults are the package file ``hexaid/report/default_criteria.toml``
(:data:`DEFAULT_CRITERIA_PATH`); a user's file overrides the keys it names.  In a section
(``alignment``, ``dob``, ``force``, ``tau``) a key and its value make one criterion:

=========================  ==================================
key = value                passes when
=========================  ==================================
``min_<metric> = v``       ``metric >= v``
``max_<metric> = v``       ``metric <= v``
``max_abs_<metric> = v``   ``|metric| <= v``
``<metric> = [lo, hi]``    ``lo <= metric <= hi``
``<flag> = true``          the flag (e.g. ``tau.small_gain_ok``) holds
``<key> = false``          not checked
=========================  ==================================

The ``settings`` section holds how the metrics are computed (not criteria).  A criterion
whose metric could not be computed fails ("not computed").
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from hexaid.errors import InputError, LogFormatError

__all__ = ["DEFAULT_CRITERIA_PATH", "Criteria", "Criterion", "CriterionResult", "load_criteria",
           "evaluate", "format_value", "SECTIONS", "METRICS", "SETTINGS"]

DEFAULT_CRITERIA_PATH = Path(__file__).with_name("default_criteria.toml")
#: sections that hold criteria, and what they judge
SECTIONS = {
    "alignment": "clock alignment of the load cell",
    "dob": "dob d̂ against Q·d of the load cell",
    "force": "force estimate against Q·d of the load cell",
    "tau": "the vehicle's tau against the tau range of its T_d",
}
_COMPARISON = ("rmse_mps2", "rmse_n", "nrmse", "correlation", "bias_mps2", "bias_n", "gain",
               "lag_s", "peak_error_mps2", "peak_error_n", "convergence_s", "rise_s")
#: metrics each section's criteria may name
METRICS = {
    "alignment": ("peak_correlation", "peak_ratio", "offset_ci95_s"),
    "dob": _COMPARISON,
    "force": _COMPARISON,
    "tau": ("small_gain_ok", "stable_exact", "rejection_ok", "tau_margin"),
}
#: settings keys
SETTINGS = ("skip_start_s", "band_fraction", "band_floor_mps2", "hold_s", "rise_fraction",
            "tau_epsilon", "drift_min_span_s")


@dataclass(frozen=True)
class Criterion:
    """One threshold.

    Attributes
    ----------
    section : str
    metric : str
        The metric's key in the section's metrics.
    kind : str
        ``"min"``, ``"max"``, ``"max_abs"``, ``"range"`` or ``"flag"``.
    value : float, (float, float) or bool
    """

    section: str
    metric: str
    kind: str
    value: Any

    @property
    def name(self) -> str:
        """``section.metric``, e.g. ``dob.gain``."""
        return f"{self.section}.{self.metric}"

    def describe(self) -> str:
        """The requirement in words, e.g. ``correlation >= 0.95``."""
        if self.kind == "min":
            return f"{self.metric} >= {self.value:g}"
        if self.kind == "max":
            return f"{self.metric} <= {self.value:g}"
        if self.kind == "max_abs":
            return f"|{self.metric}| <= {self.value:g}"
        if self.kind == "range":
            return f"{self.value[0]:g} <= {self.metric} <= {self.value[1]:g}"
        return f"{self.metric} holds"

    def check(self, v: Any) -> bool:
        """True when the value ``v`` meets the criterion (False when v is missing)."""
        if self.kind == "flag":
            return v is True
        if v is None or isinstance(v, bool):
            return False
        v = float(v)
        if math.isnan(v):
            return False
        if self.kind == "min":
            return v >= self.value
        if self.kind == "max":
            return v <= self.value
        if self.kind == "max_abs":
            return abs(v) <= self.value
        return self.value[0] <= v <= self.value[1]


@dataclass(frozen=True)
class Criteria:
    """The criteria and settings in force.

    Attributes
    ----------
    criteria : tuple of Criterion
    settings : dict[str, float]
    sources : tuple of Path
        The default file and the user's file, when given.
    """

    criteria: tuple[Criterion, ...]
    settings: dict[str, float] = field(default_factory=dict)
    sources: tuple[Path, ...] = ()

    def threshold(self, section: str, metric: str, default: Any = None) -> Any:
        """The value of criterion ``section.metric`` (or ``default`` when not checked)."""
        for c in self.criteria:
            if c.section == section and c.metric == metric:
                return c.value
        return default

    def to_dict(self) -> dict:
        """JSON-ready dict: ``{"criteria": {name: requirement}, "settings", "sources"}``."""
        return {"criteria": {c.name: c.describe() for c in self.criteria},
                "settings": dict(self.settings), "sources": [_source_text(p) for p in self.sources]}


@dataclass(frozen=True)
class CriterionResult:
    """A criterion applied to the report.

    Attributes
    ----------
    criterion : Criterion
    value : float, bool or None
        The metric's value (None: not computed).
    passed : bool
    skipped : bool
        Not applicable (e.g. alignment criteria when the offset was given).
    message : str
        One line: the value, the requirement and what it means when failed.
    """

    criterion: Criterion
    value: Any
    passed: bool
    skipped: bool
    message: str

    @property
    def name(self) -> str:
        return self.criterion.name

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return {"name": self.name, "section": self.criterion.section,
                "metric": self.criterion.metric, "requirement": self.criterion.describe(),
                "value": self.value, "pass": self.passed, "skipped": self.skipped,
                "message": self.message}


def _read(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise InputError("criteria file not found", path=path) from None
    except IsADirectoryError:
        raise InputError("is a folder, not a criteria TOML file", path=path) from None
    except tomllib.TOMLDecodeError as exc:
        raise LogFormatError(f"not valid TOML ({' '.join(str(exc).split())})", path=path) from None


def _num(v: Any, where: str, path: Path) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise InputError(f"{where} = {v!r} must be a finite number", path=path)
    return float(v)


def _parse(doc: Mapping[str, Any], path: Path, base: dict[str, dict[str, Any]] | None
           ) -> dict[str, dict[str, Any]]:
    out = {k: dict(v) for k, v in (base or {}).items()}
    for sec, body in doc.items():
        if sec not in SECTIONS and sec != "settings":
            raise InputError(f"unknown section [{sec}] (known: {', '.join([*SECTIONS, 'settings'])})",
                             path=path)
        if not isinstance(body, dict):
            raise InputError(f"{sec} must be a table [{sec}]", path=path)
        for key, val in body.items():
            where = f"{sec}.{key}"
            if sec == "settings":
                if key not in SETTINGS:
                    raise InputError(f"unknown setting {where} (known: {', '.join(SETTINGS)})",
                                     path=path)
                out.setdefault(sec, {})[key] = _num(val, where, path)
                continue
            metric = _metric_of(key, val)
            if metric not in METRICS[sec]:
                raise InputError(f"unknown criterion {where}: [{sec}] judges "
                                 f"{', '.join(METRICS[sec])}", path=path)
            if isinstance(val, bool):
                pass
            elif isinstance(val, list):
                if len(val) != 2:
                    raise InputError(f"{where} = {val!r} must be [lo, hi]", path=path)
                lo, hi = (_num(x, where, path) for x in val)
                if lo > hi:
                    raise InputError(f"{where} = {val!r}: lo must not exceed hi", path=path)
                val = [lo, hi]
            else:
                val = _num(val, where, path)
            out.setdefault(sec, {})[key] = val
    return out


def _metric_of(key: str, val: Any) -> str:
    if isinstance(val, (bool, list)):
        return key
    for prefix in ("max_abs_", "min_", "max_"):
        if key.startswith(prefix):
            return key[len(prefix):]
    return key


def _criterion(sec: str, key: str, val: Any, path: Path) -> Criterion | None:
    if val is False:
        return None
    if val is True:
        return Criterion(sec, key, "flag", True)
    if isinstance(val, list):
        return Criterion(sec, key, "range", (val[0], val[1]))
    for prefix, kind in (("max_abs_", "max_abs"), ("min_", "min"), ("max_", "max")):
        if key.startswith(prefix):
            return Criterion(sec, key[len(prefix):], kind, float(val))
    raise InputError(f"{sec}.{key} = {val!r}: a single number needs a min_, max_ or max_abs_ "
                     "key (or give [lo, hi])", path=path)


def _source_text(path: Path) -> str:
    """A criteria file as report.json names it: the built-in defaults by their place in the
    package (the same text wherever hexaid is installed), a user's file as given."""
    if Path(path) == DEFAULT_CRITERIA_PATH:
        return "hexaid/report/default_criteria.toml (built in)"
    return str(path)


def load_criteria(path: str | Path | None = None) -> Criteria:
    """The default criteria, overridden by the TOML file ``path`` when given.

    Raises
    ------
    InputError, LogFormatError
        The file is missing, not TOML, or names an unknown section, criterion or setting,
        or a value of the wrong kind; the message names the file and the key.
    """
    merged = _parse(_read(DEFAULT_CRITERIA_PATH), DEFAULT_CRITERIA_PATH, None)
    sources = [DEFAULT_CRITERIA_PATH]
    if path is not None:
        p = Path(path)
        merged = _parse(_read(p), p, merged)
        sources.append(p)
    crits = []
    for sec in SECTIONS:
        for key, val in merged.get(sec, {}).items():
            c = _criterion(sec, key, val, sources[-1])
            if c is not None:
                crits.append(c)
    return Criteria(criteria=tuple(crits), settings=dict(merged.get("settings", {})),
                    sources=tuple(sources))


def format_value(v: Any) -> str:
    """A criterion's value for a message or table (``not computed``, ``yes``/``no``, 4 digits)."""
    if v is None:
        return "not computed"
    if isinstance(v, bool):
        return "yes" if v else "no"
    try:
        return f"{float(v):.4g}"
    except (TypeError, ValueError):
        return str(v)


def evaluate(criteria: Criteria, values: Mapping[str, Mapping[str, Any]],
             skipped: Mapping[str, str] | None = None,
             why_missing: Mapping[str, str] | None = None) -> list[CriterionResult]:
    """Apply every criterion to ``values[section][metric]``.

    Parameters
    ----------
    criteria : Criteria
    values : mapping section -> mapping metric -> value
        The report's metrics; a missing section or metric (or NaN) fails as "not computed".
    skipped : mapping section -> reason, optional
        Sections not applicable to this report (their criteria are skipped, not failed).
    why_missing : mapping ``section.metric`` -> reason, optional
        Why a metric could not be computed (added to the failed criterion's message).
    """
    out = []
    skipped = skipped or {}
    for c in criteria.criteria:
        if c.section in skipped:
            out.append(CriterionResult(c, None, True, True,
                                       f"{c.name}: skipped ({skipped[c.section]})"))
            continue
        v = values.get(c.section, {}).get(c.metric)
        if isinstance(v, float) and math.isnan(v):
            v = None
        ok = c.check(v)
        what = SECTIONS[c.section]
        msg = (f"{c.name} = {format_value(v)} ({what}): requirement {c.describe()} "
               f"{'met' if ok else 'FAILED'}")
        if v is None and (why_missing or {}).get(c.name):
            msg += f" ({why_missing[c.name]})"
        out.append(CriterionResult(c, v, ok, False, msg))
    return out
