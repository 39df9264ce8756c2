"""The load cell as a disturbance acceleration in the earth frame (NED).

A tension-only cell measures the magnitude of the tether force; its direction is the unit
vector from the vehicle to the tether's anchor (the vehicle's *logged* position, resampled,
against the vehicle file's ``[tether] anchor_ned_m``), or a fixed ``direction_ned``.  A
3-axis cell gives the force vector in NED directly.  Divided by the vehicle's mass the force
is the disturbance ``d`` [m/s²] the DOB estimates (through Q).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hexaid.core.rotations import norm_last
from hexaid.errors import InputError, MissingSignalError

__all__ = ["TetherGeometry", "tether_geometry", "unit_vectors", "LoadCellDisturbance",
           "loadcell_disturbance", "cell_force"]


@dataclass(frozen=True)
class TetherGeometry:
    """How the tension maps to a force vector.

    Attributes
    ----------
    kind : str
        ``"anchor"`` (towards ``anchor_ned_m`` from the logged position), ``"direction"``
        (a fixed unit vector) or ``"3-axis"`` (the cell gives the vector).
    anchor_ned_m : tuple of 3 float or None [m, NED]
    direction_ned : tuple of 3 float or None (unit vector, NED)
    """

    kind: str
    anchor_ned_m: tuple[float, float, float] | None = None
    direction_ned: tuple[float, float, float] | None = None

    def describe(self) -> str:
        """One line for the report."""
        if self.kind == "anchor":
            return (f"tension along the line from the vehicle's logged position to the anchor "
                    f"{list(self.anchor_ned_m)} m NED")
        if self.kind == "direction":
            return f"tension along the fixed direction {list(np.round(self.direction_ned, 4))} NED"
        return "3-axis force from the load cell (NED)"


def tether_geometry(vehicle, is_3axis: bool) -> TetherGeometry:
    """The geometry from the vehicle file's ``[tether]`` section (or the cell's 3 axes).

    Raises
    ------
    InputError
        A tension-only cell and a vehicle file with neither ``anchor_ned_m`` nor
        ``direction_ned``.
    """
    if is_3axis:
        return TetherGeometry("3-axis")
    if vehicle.tether_anchor_ned_m is not None:
        return TetherGeometry("anchor", anchor_ned_m=tuple(vehicle.tether_anchor_ned_m))
    if vehicle.tether_direction_ned is not None:
        return TetherGeometry("direction", direction_ned=tuple(vehicle.tether_direction_ned))
    raise InputError("a tension-only load cell needs the tether's direction: add [tether] "
                     "anchor_ned_m = [N, E, D] or direction_ned = [N, E, D] to the vehicle file",
                     path=vehicle.source)


def unit_vectors(geom: TetherGeometry, t_s: np.ndarray, flight=None) -> np.ndarray:
    """Unit vectors (N, 3) of the tether force at ``t_s`` [s, log clock], NED.

    For an anchor, from the flight's ``position`` channel (linear interpolation); the
    3-axis kind has no fixed direction and raises.
    """
    t_s = np.asarray(t_s, float)
    if geom.kind == "direction":
        u = np.asarray(geom.direction_ned, float)
        return np.repeat((u / np.linalg.norm(u))[None, :], t_s.size, axis=0)
    if geom.kind == "anchor":
        if flight is None or not flight.has("position"):
            raise MissingSignalError(
                "the tether's direction needs the vehicle's position (no 'position' channel "
                "in the log); give [tether] direction_ned in the vehicle file instead",
                path=None if flight is None else flight.path)
        p = flight.channel("position").interp(t_s)
        v = np.asarray(geom.anchor_ned_m, float)[None, :] - p
        n = norm_last(v, keepdims=True)
        if np.any(n < 0.05):
            raise InputError("the vehicle's logged position comes within 5 cm of the tether "
                             f"anchor {list(geom.anchor_ned_m)}: the tether direction is "
                             "undefined (is the anchor in the log's local frame?)")
        return v / n
    raise InputError("a 3-axis load cell has no single tether direction")


def cell_force(loadcell) -> np.ndarray:
    """The cell's reading as (N,) tension or (N, 3) force [N]."""
    return loadcell.force_ned_n if loadcell.force_ned_n is not None else loadcell.tension_n


@dataclass(frozen=True)
class LoadCellDisturbance:
    """The load cell on the log's clock and grid, as force and acceleration (NED).

    Attributes
    ----------
    t_s : ndarray (N,) [s, log clock]
    force_ned_n : ndarray (N, 3) [N, NED]  (NaN where the cell does not cover the log)
    accel_ned_mps2 : ndarray (N, 3) [m/s², NED]  ``force / mass``
    direction_ned : ndarray (N, 3) or None  unit vector of the tether (None for 3-axis)
    covered : ndarray (N,) of bool  samples inside the load-cell record
    mass_kg : float [kg]
    geometry : TetherGeometry
    """

    t_s: np.ndarray
    force_ned_n: np.ndarray
    accel_ned_mps2: np.ndarray
    direction_ned: np.ndarray | None
    covered: np.ndarray
    mass_kg: float
    geometry: TetherGeometry


def loadcell_disturbance(loadcell, t_s: np.ndarray, mass_kg: float, geom: TetherGeometry,
                         clock_offset_s: float, drift_ppm: float = 0.0,
                         flight=None, direction_ned: np.ndarray | None = None
                         ) -> LoadCellDisturbance:
    """Map the load cell onto the log's grid ``t_s`` and into an NED acceleration.

    Parameters
    ----------
    loadcell : hexaid.io.loadcell.LoadCell
        ``t_s`` on the cell's clock, ``tension_n`` [N] or ``force_ned_n`` [N, NED].
    t_s : ndarray (N,) [s, log clock]
        The grid (e.g. the replay's).
    mass_kg : float [kg]
    geom : TetherGeometry
    clock_offset_s : float [s]
        Load-cell time at log time 0.
    drift_ppm : float [ppm]
        ``t_cell = clock_offset_s + (1 + drift_ppm·1e-6) t_log``.
    flight : Flight, optional
        For the logged position (anchor geometry).
    direction_ned : ndarray (N, 3), optional
        The tether's unit vectors at ``t_s`` when known (:func:`unit_vectors` of ``geom``,
        ``t_s`` and ``flight``), for a tension cell.

    Returns
    -------
    LoadCellDisturbance
    """
    if not mass_kg > 0:
        raise InputError(f"mass_kg={mass_kg} must be positive")
    t_s = np.asarray(t_s, float)
    t_cell_on_log = (loadcell.t_s - clock_offset_s) / (1.0 + drift_ppm * 1e-6)
    covered = (t_s >= t_cell_on_log[0]) & (t_s <= t_cell_on_log[-1])
    raw = cell_force(loadcell)
    if raw.ndim == 1:
        tension = np.interp(t_s, t_cell_on_log, raw)
        u = unit_vectors(geom, t_s, flight) if direction_ned is None else direction_ned
        force = tension[:, None] * u
    else:
        force = np.column_stack([np.interp(t_s, t_cell_on_log, raw[:, k]) for k in range(3)])
        u = None
    force[~covered] = np.nan
    return LoadCellDisturbance(t_s=t_s, force_ned_n=force, accel_ned_mps2=force / mass_kg,
                               direction_ned=u, covered=covered, mass_kg=float(mass_kg),
                               geometry=geom)
