"""Every notebook in notebooks/ runs without error on the small CPU runs
(WARPDEM_NOTEBOOK_SMALL=1) and draws at least one figure. The small runs are shared through
one cache for the session: the first notebook that needs them runs them (about 3 minutes on
one core for the four scenarios/small/nb_*.yaml), the others find them."""

import os
import sys
from pathlib import Path

import pytest

from warpdem.analysis import tables

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def _listing(folder):
    return {(p.name, p.stat().st_mtime_ns) for p in folder.iterdir()} if folder.is_dir() else set()


@pytest.fixture(scope="session")
def notebook_env(tmp_path_factory):
    """The kernel inherits these: the small runs, one shared cache, this interpreter's
    environment first on PATH (the python3 kernel spec starts `python`) and this checkout on
    PYTHONPATH (warpdem need not be installed to be tested)."""
    keys = ("WARPDEM_NOTEBOOK_SMALL", "WARPDEM_NOTEBOOK_CACHE", "PATH", "MPLBACKEND", "PYTHONPATH")
    saved = {k: os.environ.get(k) for k in keys}
    os.environ["WARPDEM_NOTEBOOK_SMALL"] = "1"
    os.environ["WARPDEM_NOTEBOOK_CACHE"] = str(tmp_path_factory.mktemp("notebook_cache"))
    os.environ["PATH"] = os.path.dirname(sys.executable) + os.pathsep + os.environ.get("PATH", "")
    os.environ["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else []))
    os.environ.pop("MPLBACKEND", None)  # the inline backend, so that figures become image/png outputs
    yield os.environ["WARPDEM_NOTEBOOK_CACHE"]
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def test_notebooks_exist_without_outputs():
    nbformat = pytest.importorskip("nbformat")
    names = [p.name for p in NOTEBOOKS]
    for stem in (
        "01_contact_model_table1",
        "02_fig2_drag_vs_turns",
        "03_fig3_drag_vs_stiffness",
        "04_fig4_drag_vs_depth",
        "05_fig5_6_pressure_and_packing",
        "06_fig7_stress_ellipses",
    ):
        assert stem + ".ipynb" in names
    for p in NOTEBOOKS:
        nb = nbformat.read(p, as_version=4)
        for cell in nb.cells:
            if cell.cell_type == "code":
                assert not cell.outputs and cell.execution_count is None, f"{p.name}: stored with outputs"


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_and_draws(path, notebook_env):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("matplotlib")
    nb = nbformat.read(path, as_version=4)
    before = _listing(ROOT / "results")
    client = nbclient.NotebookClient(nb, kernel_name="python3", timeout=1800, resources={"metadata": {"path": str(path.parent)}})
    client.execute()  # raises CellExecutionError with the traceback on the first failing cell
    pngs = [
        o
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
        if o.get("output_type") in ("display_data", "execute_result") and "image/png" in o.get("data", {})
    ]
    assert pngs, f"{path.name} drew no figure"
    assert _listing(ROOT / "results") == before, f"{path.name} wrote into results/"


def test_series_by_pour():
    """The notebooks draw runs of one modulus poured two ways (fill.mu_during_pour) as separate
    series, and the fields of the stiffest modulus' pour with the most runs."""

    def scn(wall_mu=0.0, walls_mu=0.5, **fill):
        return {"beads": {"mu": 0.5}, "walls": {"mu": walls_mu}, "fill": {"side_wall_mu_during_fill": wall_mu, **fill}}

    assert tables.pour(scn(mu_during_pour=0.0)) == "frictionless"
    assert tables.pour(scn(mu_during_pour=None)) == tables.pour(scn(mu_during_pour=0.3)) == "frictional"
    # the rain and the lattice controls of the rain study are three series, wall friction a fourth
    assert tables.pour(scn(method="rain")) == "rain"
    assert tables.pour(scn(method="lattice")) == "frictional"
    assert tables.pour(scn(0.5, method="rain")) == "rain + wall friction"
    # no fill.side_wall_mu_during_fill: the side wall has walls.mu throughout (the dense runs of results/)
    assert tables.pour(scn(None, mu_during_pour=0.0)) == "frictionless + wall friction"
    assert tables.pour(scn(None, walls_mu=0.0, mu_during_pour=0.0)) == "frictionless"

    def row(E, h, p):
        return {"name": f"{p}_{E:g}_{h:g}", "E": E, "depth_requested_over_L": h, "h_over_L": h + 0.1, "pour": p}

    rows = [
        row(5e7, 1.0, "frictionless"),
        row(5e7, 3.9, "frictionless"),
        row(5e7, 1.0, "frictional"),
        row(5e7, 2.0, "frictional"),
        row(5e7, 3.9, "frictional"),
        row(5e6, 3.9, "frictionless"),
        row(1.5e7, 3.9, "frictionless"),
    ]
    s = tables.depth_series(rows, by_pour=True)
    assert sorted(s) == [(5e7, "frictional"), (5e7, "frictionless")]
    assert list(s[(5e7, "frictional")]["depth_requested_over_L"]) == [1.0, 2.0, 3.9]
    assert sorted(tables.depth_series(rows)) == [5e7]  # without by_pour, the two pours are one series
    h, rs = tables.stiffness_series(rows, by_pour=True)
    assert h == 3.9 and list(rs["E"]) == [5e6, 1.5e7, 5e7] and set(rs["pour"]) == {"frictionless"}
    assert tables.field_reference(rows)["name"] == "frictional_5e+07_3.9"
