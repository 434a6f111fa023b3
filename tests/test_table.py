"""The one results table: warpdem.analysis.tables.run_summary is the row of a run, and
warpdem.sweep.table.collect (what `warpdem table DIR` writes and the notebooks read, through
notebook_table) is one such row per point of a directory, with the point's overrides.

The run is the synthetic file of tests/test_results.py (the runner's layout from made-up rows,
analysed; no simulation), copied under the names a sweep directory or results/ gives it."""

import math
import shutil
from types import SimpleNamespace

import h5py
import numpy as np
import pandas as pd
import pytest
import test_results

from warpdem.analysis import notebook_data, tables
from warpdem.engine import STANDARD_GRAVITY
from warpdem.errors import ConfigError
from warpdem.io.reduce import reduce
from warpdem.stirring.protocol import ROW_STAGE
from warpdem.sweep import table

run_file = test_results.run_file  # the synthetic analysed run, built once for this module


def _point(name, **overrides):
    return SimpleNamespace(name=name, overrides=overrides)


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def test_one_row_per_point_of_a_sweep_directory_with_the_override_columns(run_file, tmp_path):
    out = tmp_path / "sweep"
    out.mkdir()
    # two sweeps share the directory: the second repeats a point and adds a key
    p1, p2, p3 = (
        _point("p1", **{"beads.E": 5e6, "seed": 1}),
        _point("p2", **{"beads.E": 1e7, "seed": 1}),
        _point("p3", **{"beads.mu": 0.3}),
    )
    table.write_manifest(str(out), [p1, p2], "a")
    table.write_manifest(str(out), [p2, p3], "b")
    reduce(run_file["path"], str(out / "p1.h5"))
    shutil.copy(run_file["path"], out / "p2.h5")
    shutil.copy(run_file["path"], out / "stray.h5")  # in no sweep: not a point
    df = table.collect(str(out))
    assert list(df["name"]) == ["p1", "p2", "p3"]
    assert list(df.columns) == ["name", "beads.E", "seed", "beads.mu", *tables.RUN_COLUMNS[1:]]
    assert list(df.columns[4 : 4 + len(tables.SUMMARY_COLUMNS)]) == list(tables.SUMMARY_COLUMNS)
    assert list(df["beads.E"][:2]) == [5e6, 1e7] and math.isnan(df["beads.E"][2]) and df["beads.mu"][2] == 0.3
    assert list(df["status"]) == ["complete", "complete", "missing"]
    assert df["bead_count"][0] == df["bead_count"][1] == 200 and math.isnan(df["drag_stationary"][2])
    assert list(df["analysed"]) == [True, True, False] and df["path"][2] == str(out / "p3.h5")
    assert list(df["device"][:2]) == ["cpu", "cpu"] and list(df["source_commit"][:2]) == ["", ""]  # written without one
    # each row is the file's run_summary, the point's name for the scenario's
    for i, name in enumerate(["p1", "p2", "p3"]):
        row = tables.run_summary(str(out / f"{name}.h5"))
        for k in tables.RUN_COLUMNS[1:]:
            assert _same(df[k][i], row[k]), (name, k)
    # the CSV holds every column; the Markdown the name, the overrides and the summary
    csv, md = table.write_table(str(out))
    with open(csv) as fh:
        assert fh.readline().strip().split(",") == list(df.columns)
    lines = open(md).read().splitlines()
    assert [c.strip() for c in lines[0].strip("|").split("|")] == ["name", "beads.E", "seed", "beads.mu", *tables.SUMMARY_COLUMNS]
    assert len(lines) == 2 + 3 and "missing" in lines[-1]


def test_results_style_directory_matches_the_per_file_summary(run_file, tmp_path):
    """A directory without *.sweep.json (results/): one row per *.h5, named by the file, with the
    per-file function's numbers; the side wall's share checked against the time series."""
    res = tmp_path / "results"
    res.mkdir()
    reduce(run_file["path"], str(res / "study_a.h5"))
    shutil.copy(run_file["path"], res / "study_b.h5")
    (res / "junk.h5").write_bytes(b"not hdf5")
    df = table.collect(str(res))
    assert list(df["name"]) == ["junk", "study_a", "study_b"]
    assert df["status"][0] == "unreadable (ConfigError)" and list(df["status"][1:]) == ["complete", "complete"]
    per_file = tables.drag_table([str(res / "study_a.h5"), str(res / "study_b.h5")])
    assert list(per_file["name"]) == ["tiny", "tiny"]  # the scenario's name
    for i in (1, 2):
        for k in tables.RUN_COLUMNS[1:]:
            want = per_file[k][i - 1]
            if k != "path":
                assert _same(df[k][i], want), k
    row = df.iloc[1]
    with h5py.File(run_file["path"]) as h:
        ts = h["timeseries"]
        rot = ts["stage"][:] == ROW_STAGE["rotate"]
        t, load = ts["turns"][:][rot], ts["wall_load"][:][rot]
        wall_weight = h["analysis/stationary_rotating"].attrs["wall_weight_fraction"]
        for k in ("bead_count", "packing_fraction_global", "depth_over_L", "drag_first_half_turn", "drag_stationary_spread"):
            assert row[k] == pytest.approx(h.attrs[k], rel=1e-12), k
    der = run_file["scn"]["derived"]
    weight = 200 * der["bead_mass"] * STANDARD_GRAVITY
    assert row["side_wall_load_fraction"] == pytest.approx(load[t > 1.5 - 0.75].mean() / weight, rel=1e-12)
    assert row["wall_weight_fraction"] == pytest.approx(float(wall_weight), rel=1e-12)
    assert row["h_over_L"] == row["depth_over_L"] and row["analysed"]
    missing = tables.run_summary(str(res / "nosuch.h5"))
    assert missing["status"] == "missing" and missing["name"] == "nosuch" and math.isnan(missing["E"])
    assert table.collect(str(tmp_path / "empty")).empty


def test_notebooks_read_results_through_the_table_else_the_small_runs(run_file, tmp_path, monkeypatch):
    res = tmp_path / "results"
    res.mkdir()
    reduce(run_file["path"], str(res / "study_a.h5"))
    shutil.copy(res / "study_a.h5", res / "study_b.h5")
    with h5py.File(res / "study_b.h5", "a") as h:
        h.attrs["status"] = "paused"  # not drawn: the notebooks take the complete runs
    monkeypatch.setattr(notebook_data, "results_dir", lambda: res)
    small = []
    monkeypatch.setattr(notebook_data, "small_runs", lambda figure, log=print: small.append(figure) or [run_file["path"]])
    monkeypatch.delenv("WARPDEM_NOTEBOOK_SMALL", raising=False)
    quiet = {"log": lambda *a: None}
    # one analysed run: enough for the fields (fig5), not for a depth series (fig2)
    df, source = table.notebook_table("fig5", **quiet)
    assert source == "results" and list(df["name"]) == ["study_a"] and list(df.columns) == list(tables.RUN_COLUMNS)
    df, source = table.notebook_table("fig2", **quiet)
    assert source == "small" and small == ["fig2"] and list(df["name"]) == ["tiny"]
    assert list(df.columns) == list(tables.RUN_COLUMNS)
    monkeypatch.setenv("WARPDEM_NOTEBOOK_SMALL", "1")
    assert table.notebook_table("fig5", **quiet)[1] == "small" and small == ["fig2", "fig5"]
    with pytest.raises(ConfigError, match="figure = 'fig9'"):
        table.notebook_table("fig9", **quiet)


def test_what_each_figure_needs():
    def row(E, h, analysed=False):
        return {"E": E, "depth_requested_over_L": h, "h_over_L": h + 0.1, "pour": "frictional", "analysed": analysed}

    one = pd.DataFrame([row(5e6, 1.0, analysed=True)])
    depths = pd.DataFrame([row(5e6, 1.0), row(5e6, 2.0)])
    moduli = pd.DataFrame([row(5e6, 3.9), row(5e7, 3.9)])
    assert notebook_data.enough_for("fig5", one) and notebook_data.enough_for("fig7", one)
    assert not notebook_data.enough_for("fig2", one) and not notebook_data.enough_for("fig3", one)
    assert notebook_data.enough_for("fig2", depths) and notebook_data.enough_for("fig4", depths)
    assert not notebook_data.enough_for("fig3", depths) and not notebook_data.enough_for("fig5", depths)
    assert notebook_data.enough_for("fig3", moduli) and not notebook_data.enough_for("fig2", moduli)
    assert not notebook_data.enough_for("fig2", pd.DataFrame(columns=list(tables.RUN_COLUMNS)))
    assert np.isnan(tables.run_summary("nosuch.h5")["drag_stationary"])


def test_the_row_has_the_axis_profile_of_the_stationary_analysis():
    # z_drop / L and the pressures just above the stirrer and at its level, P / (rho_g g L), of every analysed
    # file in results/ are those of the Fig. 6b table (tables.bubble_table), and files written
    # before fill.method existed are lattice pours (the rained ones are the rain_* points of
    # study_rain.sweep.yaml)
    paths = notebook_data.find_results()
    rows = tables.drag_table(paths).set_index("name")
    bubbles = tables.bubble_table(paths).set_index("name")
    assert len(bubbles) >= 5
    for name, b in bubbles.iterrows():
        r = rows.loc[name]
        assert _same(r["z_drop_over_L"], b["z_drop_over_L"]), name
        for col in ("pressure_above_stirrer_dimensionless", "pressure_at_stirrer_level_dimensionless"):
            assert r[col] == pytest.approx(b[col], rel=1e-12), (name, col)
    assert set(rows["fill_method"]) == {"lattice", "rain"}
    for name, method in rows["fill_method"].items():
        assert (method == "rain") == name.startswith("rain_"), name
