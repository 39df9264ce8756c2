"""The DataFlash messages ArduCopter 4.x writes, from a simulated flight of the ``ardupilot``
profile (:func:`dataflash_log`).

Rates, as ArduCopter's scheduler writes them (``Copter::fourhundred_hz_logging``,
``ten_hz_logging_loop``, ``twentyfive_hz_logging``, ``update_altitude``):

=========  ====================  ====================  ===========================
message    ``fast`` (ATTITUDE_   ``attitude``          ``default`` (LOG_BITMASK
           FAST, IMU_FAST)       (ATTITUDE_FAST)       176126: ATTITUDE_MED, IMU ...)
=========  ====================  ====================  ===========================
ATT, RATE  loop rate (400 Hz)    loop rate (400 Hz)    10 Hz
IMU        loop rate (400 Hz)    25 Hz                 25 Hz
CTUN       10 Hz                 10 Hz                 10 Hz
XKF1       25 Hz                 25 Hz                 10 Hz
=========  ====================  ====================  ===========================

Fields (units as ArduCopter logs them): ``ATT.DesRoll/DesPitch/DesYaw`` the attitude
target after ``ATC_INPUT_TC`` shaping, ``Roll/Pitch/Yaw`` the estimate [deg];
``RATE.RDes/PDes/YDes`` the rate target (angle P + feed-forward), ``R/P/Y`` the gyro after
``INS_GYRO_FILTER`` [deg/s], ``ROut/POut/YOut`` 0 (not simulated), ``ADes``/``A`` the
demanded and measured vertical acceleration [cm/s², up], ``AOut`` the throttle out;
``CTUN.ThI`` the throttle in (before the angle boost and the throttle filter), ``ThO``
the throttle out (= ``RATE.AOut``, what the motors get), ``ThH`` the hover throttle;
``IMU.GyrX..Z`` [rad/s, after ``INS_GYRO_FILTER``], ``AccX..Z`` [m/s², FRD, after
``INS_ACCEL_FILTER``: a second-order Butterworth at the loop rate, bilinear with
pre-warping as ArduPilot's ``LowPassFilter2p``, which runs it at the sensor's rate; the
group delay at low frequency, ``√2 / (2π f_c)``, is the same];
``XKF1.PN..PD`` [m], ``VN..VD`` [m/s] (NED).  ``PARM`` holds
:meth:`~hexaid.sim.ardu_loop.ArduParams.log_params`.
"""

from __future__ import annotations

import numpy as np

from hexaid.core.frames import G_MPS2
from hexaid.sim.write_dataflash import DataFlashLog

__all__ = ["dataflash_log", "LOG_BITMASK_DEFAULT", "LOG_BITMASK_FAST", "LOG_RATES", "FORMATS"]

#: ArduCopter's default LOG_BITMASK (ATTITUDE_MED, GPS, PM, CTUN, NTUN, RCIN, IMU, CMD,
#: CURRENT, RCOUT, OPTFLOW, COMPASS, CAMERA, MOTBATT ...; not ATTITUDE_FAST, bit 0)
LOG_BITMASK_DEFAULT = 176126
#: the default with ATTITUDE_FAST (bit 0) and IMU_FAST (bit 18)
LOG_BITMASK_FAST = LOG_BITMASK_DEFAULT | 1 | (1 << 18)

#: log-rate choice -> (LOG_BITMASK, 400 Hz-loop dividers of ATT/RATE, IMU, CTUN, XKF1)
LOG_RATES: dict[str, tuple[int, dict[str, int]]] = {
    "fast": (LOG_BITMASK_FAST, {"ATT": 1, "IMU": 1, "CTUN": 40, "XKF1": 16}),
    "attitude": (LOG_BITMASK_DEFAULT | 1, {"ATT": 1, "IMU": 16, "CTUN": 40, "XKF1": 16}),
    "default": (LOG_BITMASK_DEFAULT, {"ATT": 40, "IMU": 16, "CTUN": 40, "XKF1": 40}),
}

#: message -> (format, columns), ArduCopter 4.x
FORMATS: dict[str, tuple[str, list[str]]] = {
    "PARM": ("QNf", ["TimeUS", "Name", "Value"]),
    "MSG": ("QZ", ["TimeUS", "Message"]),
    "ATT": ("QffffffB", ["TimeUS", "DesRoll", "Roll", "DesPitch", "Pitch", "DesYaw", "Yaw",
                         "AEKF"]),
    "RATE": ("Qfffffffffffff", ["TimeUS", "RDes", "R", "ROut", "PDes", "P", "POut", "YDes", "Y",
                                "YOut", "ADes", "A", "AOut", "AOutSlew"]),
    "CTUN": ("Qffffffefffhh", ["TimeUS", "ThI", "ABst", "ThO", "ThH", "DAlt", "Alt", "BAlt",
                               "DSAlt", "SAlt", "TAlt", "DCRt", "CRt"]),
    "IMU": ("QBffffffIIfBBHH", ["TimeUS", "I", "GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ",
                                "EG", "EA", "T", "GH", "AH", "GHz", "AHz"]),
    "XKF1": ("QBccCfffffffccce", ["TimeUS", "C", "Roll", "Pitch", "Yaw", "VN", "VE", "VD", "dPD",
                                  "PN", "PE", "PD", "GX", "GY", "GZ", "OH"]),
}

_BOOT_US = 5_000_000      # the log starts 5 s after boot


def dataflash_log(res, seed: int = 0, rates: str = "fast") -> DataFlashLog:
    """The DataFlash log of a simulated ``ardupilot``-profile flight.

    Parameters
    ----------
    res : SimResult
        A flight of a vehicle with ``ardupilot`` set, simulated at the loop rate.
    seed : int
        Seed of the hover-throttle learning noise.
    rates : {"fast", "attitude", "default"}
        Which messages are logged at the loop rate (module docstring, :data:`LOG_RATES`).
    """
    cfg, v = res.config, res.config.vehicle
    c = v.ardupilot
    if c is None:
        raise ValueError("dataflash_log needs a flight of the ardupilot profile")
    fs = float(cfg.control_rate_hz)
    tus = (_BOOT_US + np.round(res.t_s * 1e6)).astype(np.uint64)
    K = float(res.thrust_scale_true_n or v.thrust_scale_n)
    hover = float(v.mass_kg * G_MPS2 / K)
    if rates not in LOG_RATES:
        raise ValueError(f"rates={rates!r} is not one of {sorted(LOG_RATES)}")
    bitmask, div = LOG_RATES[rates]
    div = {k: max(1, int(round(d * fs / 400.0))) for k, d in div.items()}
    rates = {"ATT": fs / div["ATT"], "RATE": fs / div["ATT"], "IMU": fs / div["IMU"],
             "CTUN": fs / div["CTUN"], "XKF1": fs / div["XKF1"]}

    def sl(name):
        return slice(None, None, div[name])

    deg = np.degrees
    eul_meas = _euler(res.quat_meas)
    s = sl("ATT")
    m = tus[s].size
    msgs: dict[str, dict[str, np.ndarray]] = {}
    msgs["MSG"] = {"TimeUS": tus[:2], "Message": np.array(
        ["ArduCopter V4.4.4 (hexaid-sim)", "Frame: HEXA/X"])}
    msgs["ATT"] = {"TimeUS": tus[s], "DesRoll": deg(res.r_d[s, 0]), "Roll": deg(eul_meas[s, 0]),
                   "DesPitch": deg(res.r_d[s, 1]), "Pitch": deg(eul_meas[s, 1]),
                   "DesYaw": np.mod(deg(res.yaw_sp[s]), 360.0),
                   "Yaw": np.mod(deg(eul_meas[s, 2]), 360.0), "AEKF": np.full(m, 3)}
    thr_out = res.r_d[:, 2] / K
    zeros = np.zeros(m)
    msgs["RATE"] = {"TimeUS": tus[s], "RDes": deg(res.rate_sp[s, 0]), "R": deg(res.gyro_filtered[s, 0]),
                    "ROut": zeros, "PDes": deg(res.rate_sp[s, 1]), "P": deg(res.gyro_filtered[s, 1]),
                    "POut": zeros, "YDes": deg(res.rate_sp[s, 2]), "Y": deg(res.gyro_filtered[s, 2]),
                    "YOut": zeros, "ADes": -100.0 * res.accel_cmd[s, 2],
                    "A": -100.0 * res.accel_ned_mps2[s, 2], "AOut": thr_out[s], "AOutSlew": zeros}
    s = sl("CTUN")
    m = tus[s].size
    rng = np.random.default_rng(60_000 + seed)
    thr_in = res.throttle_in
    msgs["CTUN"] = {"TimeUS": tus[s], "ThI": thr_in[s], "ABst": thr_out[s] - thr_in[s],
                    "ThO": thr_out[s], "ThH": hover + rng.normal(0.0, 0.0005, m),
                    "DAlt": -res.position_sp[s, 2], "Alt": -res.position_meas[s, 2],
                    "BAlt": -res.position_meas[s, 2], "DSAlt": np.zeros(m), "SAlt": np.zeros(m),
                    "TAlt": np.zeros(m), "DCRt": np.round(-100.0 * res.velocity_sp[s, 2]),
                    "CRt": np.round(-100.0 * res.velocity_meas[s, 2])}
    s = sl("IMU")
    m = tus[s].size
    g, f = res.gyro_filtered[s], _accel_filtered(res.specific_force_meas, c.accel_filter_hz, fs)[s]
    msgs["IMU"] = {"TimeUS": tus[s], "I": np.zeros(m), "GyrX": g[:, 0], "GyrY": g[:, 1],
                   "GyrZ": g[:, 2], "AccX": f[:, 0], "AccY": f[:, 1], "AccZ": f[:, 2],
                   "EG": np.zeros(m), "EA": np.zeros(m), "T": np.full(m, 45.0), "GH": np.ones(m),
                   "AH": np.ones(m), "GHz": np.full(m, c.loop_rate_hz), "AHz": np.full(m, c.loop_rate_hz)}
    s = sl("XKF1")
    m = tus[s].size
    p, vel = res.position_meas[s], res.velocity_meas[s]
    msgs["XKF1"] = {"TimeUS": tus[s], "C": np.zeros(m), "Roll": deg(eul_meas[s, 0]),
                    "Pitch": deg(eul_meas[s, 1]), "Yaw": np.mod(deg(eul_meas[s, 2]), 360.0),
                    "VN": vel[:, 0], "VE": vel[:, 1], "VD": vel[:, 2], "dPD": vel[:, 2],
                    "PN": p[:, 0], "PE": p[:, 1], "PD": p[:, 2], "GX": np.zeros(m),
                    "GY": np.zeros(m), "GZ": np.zeros(m), "OH": np.zeros(m)}
    params = c.log_params(hover, bitmask)
    return DataFlashLog(formats=dict(FORMATS), messages=msgs, params=params,
                        rates_hz={k: float(r) for k, r in rates.items()})


def _accel_filtered(f: np.ndarray, cutoff_hz: float, fs_hz: float) -> np.ndarray:
    """The specific force [m/s², (N, 3)] through ``INS_ACCEL_FILTER``, started in its steady
    state of the first sample (module docstring); unchanged for a cut-off of 0."""
    if not cutoff_hz > 0:
        return f
    from scipy import signal

    b, a = signal.butter(2, cutoff_hz, fs=fs_hz)
    zi = signal.lfilter_zi(b, a)
    return np.column_stack([signal.lfilter(b, a, f[:, i], zi=zi * f[0, i])[0] for i in range(3)])


def _euler(q: np.ndarray) -> np.ndarray:
    """ZYX Euler angles [rad] of quaternions ``[w, x, y, z]`` (time first)."""
    from hexaid.core.rotations import euler_of_quat

    return np.array([euler_of_quat(*row) for row in q])
