"""JSON output hygiene (issue 17): floats with the digits they mean."""

import json
import math

import numpy as np

from hexaid.jsonable import to_jsonable


def test_floats_lose_binary_noise_not_meaning():
    doc = to_jsonable({"duration_s": 39.995999999999995, "x": 0.1 + 0.2,
                       "t": np.float64(1.0) / 3.0, "big": 12345.678901234567,
                       "arr": np.array([0.1 + 0.2, np.nan, np.inf])})
    assert json.dumps(doc["duration_s"]) == "39.996"
    assert doc["x"] == 0.3
    assert doc["arr"] == [0.3, None, None]
    for k, v in (("t", 1.0 / 3.0), ("big", 12345.678901234567)):
        assert math.isclose(doc[k], v, rel_tol=1e-14) and len(repr(doc[k])) <= 17


def test_rates_to_a_hundredth_of_a_hertz_in_nested_dicts():
    doc = to_jsonable({"topics": {"imu": {"rate_hz": 249.99612, "count": 5}},
                       "channels": [{"rate_hz": np.float32(99.987)}]})
    assert doc["topics"]["imu"] == {"rate_hz": 250.0, "count": 5}
    assert doc["channels"][0]["rate_hz"] == 99.99
    assert to_jsonable({"ok": np.bool_(True), "n": np.int64(3)}) == {"ok": True, "n": 3}
