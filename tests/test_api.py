"""The Python API (issue 17): ``import hexaid`` exposes the entry points, lazily."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import hexaid

SAMPLES = Path(__file__).resolve().parents[1] / "data" / "samples"
API = ("read_flight", "read_loadcell", "Vehicle", "identify", "replay", "nominal_models",
       "tau_range", "build_report", "write_report")


def test_import_hexaid_is_fast_and_lazy():
    code = ("import sys, hexaid; heavy = [m for m in ('numpy', 'scipy', 'pandas', 'matplotlib',"
            " 'control') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_entry_points_are_the_library_functions():
    from hexaid.analysis import tau_range
    from hexaid.dob import replay
    from hexaid.ident import identify
    from hexaid.io import Vehicle, read_flight
    from hexaid.report import build_report

    assert set(API) <= set(hexaid.__all__) and set(API) <= set(dir(hexaid))
    assert hexaid.read_flight is read_flight and hexaid.identify is identify
    assert hexaid.replay is replay and hexaid.tau_range is tau_range
    assert hexaid.build_report is build_report and hexaid.Vehicle is Vehicle
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        hexaid.nope  # noqa: B018
    assert hexaid.tau_range(0.1).tau_min_small_gain_s == pytest.approx(0.0418218, rel=1e-5)


def test_no_public_name_is_also_a_submodule_name():
    """A lazily imported public name that is also one of its package's modules' names is
    replaced by that module as soon as the module is imported (a notebook's ``import hexaid.ident.identify``
    made ``hexaid.ident.identify`` the module, and the report then failed with "'module'
    object is not callable"); the identification's module is ``identification``."""
    import importlib
    import pkgutil

    clashes = []
    for pkg in ("hexaid", "hexaid.io", "hexaid.ident", "hexaid.dob", "hexaid.analysis",
                "hexaid.report", "hexaid.sim", "hexaid.core", "hexaid.batch", "hexaid.cli"):
        p = importlib.import_module(pkg)
        subs = {m.name for m in pkgutil.iter_modules(p.__path__)}
        clashes += [(pkg, n) for n in getattr(p, "__all__", ()) if n in subs]
    # a package that imports the name eagerly (hexaid.dob's replay) rebinds it after its
    # module: harmless; one that imports it lazily (PEP 562) must not have the clash
    shadowed = []
    for pkg, n in clashes:
        code = f"import types, {pkg}.{n}, {pkg}; print(isinstance({pkg}.{n}, types.ModuleType))"
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        if out.stdout.strip() != "False":
            shadowed.append(f"{pkg}.{n}")
    assert shadowed == []
    code = ("import hexaid.ident.identification, hexaid.ident, hexaid; "
            "print(callable(hexaid.ident.identify) and hexaid.identify is hexaid.ident.identify)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"


def test_nominal_models_accepts_a_vehicle():
    import control

    v = hexaid.Vehicle.load(SAMPLES / "circle" / "vehicle.toml")
    a = hexaid.nominal_models(v)
    b = hexaid.nominal_models(v.roll, v.pitch, v.inertia_kg_m2, v.T_th_s, v.zeta, v.thrust_pid)
    w = np.logspace(-1, 2, 7)
    for x, y in zip(a, b):
        assert np.allclose(control.frequency_response(x, w).frdata,
                           control.frequency_response(y, w).frdata)
    from hexaid.errors import InputError

    with pytest.raises(InputError, match="lacks thrust.T_th"):
        hexaid.nominal_models(v.replace(T_th_s=None))


def test_thrust_model_as_a_python_control_model_with_its_delay():
    import control

    folder = SAMPLES / "ident"
    ident = hexaid.identify(hexaid.read_flight(next(folder.glob("flight.*"))),
                            hexaid.Vehicle.load(folder / "vehicle.toml"))
    th = ident.thrust
    sys_ = th.control_model()
    assert sys_.delay_s == pytest.approx(th.T_d_s) and sys_.delay_s > 0.03
    assert float(control.dcgain(sys_)) == pytest.approx(th.K, rel=1e-9)
    pade = th.control_model(pade_order=5)
    assert pade.delay_s == 0.0
    # the Padé factor is all-pass: same magnitude, phase lower by omega T_d at low frequency
    w = np.array([0.5, 1.0, 2.0])
    r0 = control.frequency_response(sys_, w).frdata.ravel()
    r1 = control.frequency_response(pade, w).frdata.ravel()
    assert np.allclose(np.abs(r1), np.abs(r0), rtol=1e-9)
    dphi = np.unwrap(np.angle(r1)) - np.unwrap(np.angle(r0))
    assert np.allclose(dphi, -w * th.T_d_s, atol=1e-6)
