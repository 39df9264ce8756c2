"""The identification with no vehicle file on a thrust path outside the open-loop model's
class: the paper's eq. 15 (a PI thrust loop closed around the rotor lag) flown, the log
alone identified (issue 16; docs/method.md, "No vehicle file")."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from json_keys import undocumented

from hexaid.core.pid import PID
from hexaid.ident import identify
from hexaid.ident.residual_test import MAX_RESIDUAL_SETPOINT_R2, setpoint_explained
from hexaid.io import Vehicle, read_flight

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "samples" / "ident"
#: the sample's thrust excitation: thrust alone from 21.5 s, all channels from 30.75 s
INTERVAL = [(21.0, 40.0)]


def test_setpoint_explained_is_the_share_of_a_causal_response():
    """A residual that is a known FIR of the (band-limited) input plus independent noise of
    equal variance: half of it explained (R² = var(h*u) / (var(h*u) + var(e))); the noise alone:
    only the taps' chance share (about taps / rows); a response lagged beyond 0.4 s: not seen."""
    from scipy.signal import butter, sosfilt

    rng = np.random.default_rng(3)
    fs, n = 250.0, 12_000
    # the fit's band: the setpoint below 20 Hz (the taps are 10 ms apart)
    u = sosfilt(butter(4, 20.0, fs=fs, output="sos"), rng.standard_normal(n))
    h = np.zeros(60)
    h[[5, 12, 30]] = (1.0, -0.5, 0.25)           # taps at 20, 48 and 120 ms
    s = np.convolve(u, h)[:n]
    e = rng.standard_normal(n) * np.std(s[100:])
    lengths = [5000, 7000]                       # two ranges: no tap crosses between them
    assert setpoint_explained(s + e, u, lengths, fs) == pytest.approx(0.5, abs=0.02)
    assert setpoint_explained(e, u, lengths, fs) < 0.01
    late = np.concatenate([np.zeros(150), u[:-150]])    # 0.6 s after the input
    assert setpoint_explained(late, u, lengths, fs) < 0.01
    assert np.isnan(setpoint_explained(e[:100], u[:100], [100], fs))   # too few rows


@pytest.fixture(scope="module")
def truth():
    return json.loads((SAMPLE / "truth.json").read_text())


def test_paper_flight_without_vehicle_file_fits_the_thrust_loop(truth):
    """The open-loop rotor lag leaves about half of its residual a response to the setpoint
    (it gave K -7 %, T_d +9 ms, each marked reliable); eq. 15 with P, I fitted recovers the
    loop, and every estimate marked reliable holds the truth within its 95 % interval."""
    res = identify(read_flight(SAMPLE / "flight.ulg"), None, INTERVAL, traces=False)
    th, tv = res.thrust, truth["vehicle"]
    assert th.open_loop_r2 > MAX_RESIDUAL_SETPOINT_R2
    assert th.pid_fitted and th.structure == "eq15"
    assert th.residual_setpoint_r2 < 0.1
    assert th.pid.P == pytest.approx(tv["thrust_pid"]["P"], rel=0.15)
    assert th.pid.I == pytest.approx(tv["thrust_pid"]["I"], rel=0.1)
    assert th.reliable and "thrust PID fitted from the data" in th.why
    for name, est, true in (("K", th.K_mps2, tv["K"] / tv["mass_kg"]), ("T_th", th.T_th_s, tv["T_th_s"]),
                            ("zeta", th.zeta, tv["zeta"]), ("T_d", th.T_d_s, truth["delays_s"]["thrust"])):
        lo, hi = th.ci95[name]
        if name == "K":
            lo, hi = lo / (th.K / th.K_mps2), hi / (th.K / th.K_mps2)
        assert lo <= true <= hi, (name, est, true, lo, hi)
    c = res.channels["thrust"]
    assert c.reliable
    lo, hi = c.ci95["T_d"]
    assert lo <= truth["delays_s"]["thrust"] <= hi
    assert any(getattr(w, "code", None) == "thrust-structure" for w in res.warnings)
    # the vehicle file written from it carries the fitted loop (T_th, ζ are the rotor's in it)
    veh = res.to_vehicle()
    assert veh.thrust_pid == th.pid and veh.T_th_s == th.T_th_s
    # and hexaid ident's text names the fitted loop with its intervals
    from hexaid.cli.ident import format_text

    d = res.to_dict()
    assert undocumented(d) == []            # docs/json.md lists every key (the fitted PID's)
    assert d["thrust"]["pid_fitted"] is True and d["thrust"]["pid"]["I"] == th.pid.I
    assert "thrust PID fitted from the log (eq. 15): P = " in format_text({**d, "vehicle": None})


def test_a_wrong_thrust_pid_is_flagged_not_trusted(truth):
    """A vehicle file whose thrust PID is not the vehicle's (P 0.2, I 3 against 1, 20): the
    residual follows the setpoint, and the thrust model and the thrust delays are marked not
    reliable with that reason (the PID is given: it is not refitted)."""
    veh = Vehicle(thrust_pid=PID(0.2, 3.0, 0.0))
    res = identify(read_flight(SAMPLE / "flight.ulg"), veh, INTERVAL, traces=False)
    th = res.thrust
    assert th.residual_setpoint_r2 > MAX_RESIDUAL_SETPOINT_R2 and not th.pid_fitted
    assert not th.reliable and "response to the setpoint" in th.why
    assert "eq. 15 with the vehicle file's thrust PID" in th.why
    c = res.channels["thrust"]
    assert not c.reliable and c.why.startswith("its nominal model, the thrust model")


def test_the_structure_reason_names_what_it_most_likely_is():
    """The reason's hint follows the evidence: with a good fit and no PID, a thrust loop to
    give in the vehicle file; with a poor fit (tether flights: 31-49 %, 36-89 % of the
    residual explained), an external force the position loop answers; under the limit, none."""
    from types import SimpleNamespace

    from hexaid.ident.reliability import structure_misses

    good = SimpleNamespace(residual_setpoint_r2=0.52, pid=None, fit_percent=94.0, pi_tried=(93.0, 0.4))
    poor = SimpleNamespace(residual_setpoint_r2=0.36, pid=None, fit_percent=31.0, pi_tried=None)
    assert "give its PID in the vehicle file" in structure_misses(good)
    assert "eq. 15 with the PID fitted did not explain it: fit 93 %, 40 %" in structure_misses(good)
    assert "external force" in structure_misses(poor) and "give its PID" not in structure_misses(poor)
    assert structure_misses(SimpleNamespace(residual_setpoint_r2=0.25, pid=None, fit_percent=90.0)) == ""
    assert structure_misses(SimpleNamespace(residual_setpoint_r2=float("nan"), pid=None,
                                            fit_percent=90.0)) == ""
