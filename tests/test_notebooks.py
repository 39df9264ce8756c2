"""The notebooks in notebooks/ run top to bottom on data/samples (issue 9).

Each notebook is executed with nbclient in a kernel that is this interpreter
(``sys.executable -m ipykernel_launcher``, from a kernel spec written for the test, so a
``python3`` kernel spec installed elsewhere on the machine cannot be picked up instead).
A cell that raises fails the test with the cell's source and the error.  The stored
notebooks must be clean: no outputs, no execution counts, kernel ``python3``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
NAMES = sorted(p.name for p in NOTEBOOKS.glob("*.ipynb"))


def test_there_are_the_three_notebooks():
    assert NAMES == ["01_identify_vehicle.ipynb", "02_tau_tuning_study.ipynb",
                     "03_acceptance_report_review.ipynb"]


@pytest.mark.parametrize("name", NAMES)
def test_notebook_is_stored_clean(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    nbformat.validate(nb)
    assert nb.metadata["kernelspec"]["name"] == "python3"
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, cell.source[:60]
    # public API only: no private modules or names
    code = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
    assert "import _" not in code and "._" not in code.replace("self._", "")


@pytest.fixture(scope="module")
def kernel_dir(tmp_path_factory) -> Path:
    """A kernel spec ``python3`` that runs this interpreter."""
    root = tmp_path_factory.mktemp("kernels")
    spec = root / "python3"
    spec.mkdir()
    (spec / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "Python 3 (hexaid tests)", "language": "python"}))
    return root


@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs(name, kernel_dir, monkeypatch):
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import KernelManager

    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    ksm = KernelSpecManager(kernel_dirs=[str(kernel_dir)], ensure_native_kernel=False)
    km = KernelManager(kernel_name="python3", kernel_spec_manager=ksm)
    assert km.kernel_spec.argv[0] == sys.executable
    client = nbclient.NotebookClient(nb, km=km, kernel_name="python3", timeout=300,
                                     resources={"metadata": {"path": str(NOTEBOOKS)}})
    try:
        client.execute()
    except nbclient.exceptions.CellExecutionError as exc:
        pytest.fail(f"{name}: a cell failed:\n{exc}", pytrace=False)
    # every code cell ran, none left an error output
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.execution_count is not None
            assert not [o for o in cell.outputs if o.output_type == "error"]
    # the figures rendered as images (the fit overlays, the sweep, Fig. 7, the report)
    images = sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code"
                 for o in c.outputs)
    assert images >= 2
