"""Rotor lag from thrust-stand step responses (one motor on a load cell).

A bench CSV holds the load-cell reading after a step of the motor command; the command's
own time is not in the file.  Each candidate model's step response
``y(t) = y0 + Δ h(t - t0)`` is fitted by least squares with the step time ``t0``, the
level ``y0`` and the step ``Δ`` free:

- ``first``: ``h = 1 - exp(-t/T)`` (the authors' model of the peterkrull data);
- ``second``: the step response of ``1 / (T² s² + 2 ζ T s + 1)`` (eq. 15's rotor lag).

A dead time is not identifiable apart from ``t0`` when the command time is not logged:
any dead time is absorbed by ``t0``, and the result says so.  The models are compared
by AIC (``n ln(RSS/n) + 2k``) and by a held-out fit (odd samples predicted by the model
fitted on the even ones).  Intervals are ±1.96 σ from the Jacobian, with σ² from the
residuals.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hexaid.errors import InputError

__all__ = ["StepFit", "BenchResult", "read_bench_csv", "step_window", "fit_step", "identify_bench",
           "MODELS"]

MODELS = ("first", "second")


@dataclass(frozen=True)
class StepFit:
    """One model fitted to one step.

    Attributes
    ----------
    model : str  ``first`` or ``second``
    T_th_s : float [s]
    zeta : float or None  (second order only)
    t0_s : float [s]  the step's apparent start (step time + any dead time)
    delta : float  step size (unit of the reading)
    y0 : float  level before the step
    rss : float
    aic : float
    holdout_rmse : float  RMSE of the odd samples under the fit on the even ones
    ci95 : dict[str, tuple[float, float]]
    n : int
    """

    model: str
    T_th_s: float
    zeta: float | None
    t0_s: float
    delta: float
    y0: float
    rss: float
    aic: float
    holdout_rmse: float
    ci95: dict[str, tuple[float, float]] = field(default_factory=dict)
    n: int = 0

    def to_dict(self) -> dict:
        return {"model": self.model, "T_th": self.T_th_s, "zeta": self.zeta, "t0_s": self.t0_s,
                "delta": self.delta, "y0": self.y0, "rss": self.rss, "aic": self.aic,
                "holdout_rmse": self.holdout_rmse, "ci95": {k: list(v) for k, v in self.ci95.items()},
                "n": self.n}


@dataclass(frozen=True)
class BenchResult:
    """Every model on one bench file, and the one the data support (lowest AIC)."""

    path: str
    window_s: tuple[float, float]
    fits: dict[str, StepFit]
    best: str
    note: str

    def to_dict(self) -> dict:
        return {"path": self.path, "window_s": list(self.window_s), "best": self.best,
                "note": self.note, "fits": {k: f.to_dict() for k, f in self.fits.items()}}


def read_bench_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """A headerless two-column bench CSV: time [s], reading (any unit); InputError otherwise."""
    path = Path(path)
    try:
        d = np.loadtxt(path, delimiter=",", ndmin=2)
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read the bench CSV ({exc})", path=str(path)) from None
    if d.shape[1] < 2 or d.shape[0] < 20:
        raise InputError("a bench CSV needs two columns (time [s], reading) and 20 rows or more",
                         path=str(path))
    t, y = d[:, 0], d[:, 1]
    if not np.all(np.diff(t) > 0):
        raise InputError("the bench CSV's time column does not increase", path=str(path))
    return t, y


def step_window(t: np.ndarray, y: np.ndarray, pre_s: float = 1.0) -> tuple[int, int]:
    """Index range around the first step: from ``pre_s`` before the first sample that
    departs from the starting level by a quarter of the largest departure, to just before
    the reading returns half-way (a step back), or the end."""
    base = np.median(y[: max(5, int(np.searchsorted(t, t[0] + 0.5)))])
    dev = y - base
    peak = dev[np.argmax(np.abs(dev))]
    k = int(np.argmax(np.abs(dev) > 0.25 * abs(peak)))
    i0 = int(np.searchsorted(t, t[k] - pre_s))
    after = np.flatnonzero((np.abs(dev) < 0.5 * abs(peak)) & (t > t[k] + 0.3))
    i1 = int(after[0]) - 2 if after.size else t.size
    return i0, i1


def _response(model: str, t: np.ndarray, T: float, zeta: float) -> np.ndarray:
    """Unit step response at ``t`` (0 before 0), in closed form."""
    tt = np.maximum(t, 0.0)
    if model == "first":
        return 1.0 - np.exp(-tt / T)
    w = 1.0 / T
    if abs(zeta - 1.0) < 1e-6:
        return 1.0 - np.exp(-w * tt) * (1.0 + w * tt)
    if zeta < 1.0:
        wd = w * np.sqrt(1.0 - zeta * zeta)
        return 1.0 - np.exp(-zeta * w * tt) * (np.cos(wd * tt)
                                                + zeta / np.sqrt(1.0 - zeta * zeta) * np.sin(wd * tt))
    r = np.sqrt(zeta * zeta - 1.0)
    p1, p2 = w * (zeta - r), w * (zeta + r)
    return 1.0 - (p2 * np.exp(-p1 * tt) - p1 * np.exp(-p2 * tt)) / (p2 - p1)


def fit_step(t: np.ndarray, y: np.ndarray, model: str, T0_s: float = 0.1, zeta0: float = 1.0,
             mask: np.ndarray | None = None) -> StepFit:
    """Fit ``model`` to one step (``t`` [s], reading ``y``); ``mask`` selects the samples
    fitted (default all).  Starts: ``T0_s``, ``zeta0``, the step at the largest slope."""
    from scipy.optimize import least_squares

    if model not in MODELS:
        raise ValueError(f"model={model!r} must be one of {MODELS}")
    sel = np.ones(t.size, bool) if mask is None else mask
    y0 = float(np.median(y[: max(3, t.size // 10)]))
    delta0 = float(np.median(y[-max(3, t.size // 10):]) - y0)
    t_step = float(t[int(np.argmax(np.abs(np.diff(y)))) ])
    if model == "first":
        x0, lo, hi = [T0_s, t_step, y0, delta0], [1e-3, t[0], -np.inf, -np.inf], \
            [2.0, t[-1], np.inf, np.inf]
    else:
        x0, lo, hi = [T0_s, zeta0, t_step, y0, delta0], [1e-3, 0.05, t[0], -np.inf, -np.inf], \
            [2.0, 5.0, t[-1], np.inf, np.inf]

    def pred(x, tt):
        if model == "first":
            T, t0, a, d = x
            return a + d * _response("first", tt - t0, T, 1.0)
        T, z, t0, a, d = x
        return a + d * _response("second", tt - t0, T, z)

    def res(x):
        return pred(x, t[sel]) - y[sel]

    # the step time makes the cost rough: start from several step times around the jump
    best = None
    for dt0 in (-0.04, -0.02, 0.0, 0.02):
        xs = list(x0)
        xs[-3] = min(max(t_step + dt0, t[0]), t[-1])
        r = least_squares(res, xs, bounds=(lo, hi), x_scale="jac")
        if best is None or r.cost < best.cost:
            best = r
    n, k = int(sel.sum()), len(x0)
    rss = float(2 * best.cost)
    s2 = rss / max(n - k, 1)
    try:
        cov = s2 * np.linalg.inv(best.jac.T @ best.jac)
        sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        sd = np.full(k, np.nan)
    names = ["T_th", "t0", "y0", "delta"] if model == "first" else ["T_th", "zeta", "t0", "y0", "delta"]
    ci = {nm: (float(v - 1.96 * s), float(v + 1.96 * s)) for nm, v, s in zip(names, best.x, sd)}
    x = dict(zip(names, best.x))
    holdout = float("nan")
    if mask is None:
        even = np.zeros(t.size, bool)
        even[::2] = True
        fe = fit_step(t, y, model, T0_s, zeta0, mask=even)
        xe = [fe.T_th_s] + ([fe.zeta] if model == "second" else []) + [fe.t0_s, fe.y0, fe.delta]
        holdout = float(np.sqrt(np.mean((pred(xe, t[~even]) - y[~even]) ** 2)))
    return StepFit(model=model, T_th_s=float(x["T_th"]), zeta=float(x["zeta"]) if "zeta" in x else None,
                   t0_s=float(x["t0"]), delta=float(x["delta"]), y0=float(x["y0"]), rss=rss,
                   aic=float(n * np.log(rss / n) + 2 * k), holdout_rmse=holdout, ci95=ci, n=n)


def identify_bench(path: str | Path, T0_s: float = 0.1, zeta0: float = 1.0) -> BenchResult:
    """Fit every model of :data:`MODELS` to the first step of a bench CSV."""
    t, y = read_bench_csv(path)
    i0, i1 = step_window(t, y)
    if i1 - i0 < 20:
        raise InputError("no step found in the bench CSV (under 20 samples around it)",
                         path=str(path))
    tw, yw = t[i0:i1], y[i0:i1]
    fits = {m: fit_step(tw, yw, m, T0_s, zeta0) for m in MODELS}
    best = min(fits, key=lambda m: fits[m].aic)
    note = ("the command time is not in the file: a dead time cannot be told apart from the "
            "step time t0 and is absorbed by it")
    return BenchResult(path=str(path), window_s=(float(tw[0]), float(tw[-1])), fits=fits,
                       best=best, note=note)
