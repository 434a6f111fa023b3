"""The results table of a study: one row per point, its overrides and its run's summary.

    df = collect("runs/loose")          # a pandas DataFrame
    write_table("runs/loose")           # DIR/table.csv and DIR/table.md (`warpdem table DIR`)
    df, source = notebook_table("fig2") # what a notebook draws: results/, else the small CPU runs

The points and their overrides come from DIR/*.sweep.json (one per sweep file run into DIR,
written by `warpdem sweep`); without one (results/), every DIR/*.h5 is a point without
overrides. Each point's summary is warpdem.analysis.tables.run_summary of DIR/NAME.h5 (one row
of a run, computed there for every table): the columns after the name and the overrides are
`SUMMARY_COLUMNS` (status, bead count, packing fractions, h/L, the drags and their
dimensionless forms, the walls' share, z_drop and the pressure above the stirrer), then the
rest of `RUN_COLUMNS` (the scenario's E, E*, pour, ..., the drags' spreads and standard
deviations, whether the file is analysed).
"""

from __future__ import annotations

import glob
import json
import os

import pandas as pd

from warpdem.analysis import notebook_data
from warpdem.analysis.tables import RUN_COLUMNS, SUMMARY_COLUMNS, drag_table, format_table

MANIFEST = ".sweep.json"  # DIR/<sweep file's stem>.sweep.json: its points (several sweeps may share DIR)
COLUMNS = ("name",) + SUMMARY_COLUMNS  # what table.md shows, with the override columns after the name
NAN = float("nan")


def write_manifest(out_dir: str, points, stem: str = "sweep") -> str:
    """DIR/STEM.sweep.json: the points' names and overrides, in the sweep's order."""
    path = os.path.join(out_dir, stem + MANIFEST)
    data = {"points": [{"name": p.name, "overrides": p.overrides} for p in points]}
    text = json.dumps(data, indent=1, default=str)
    try:
        with open(path) as fh:
            if fh.read() == text:
                return path
    except OSError:
        pass
    with open(path, "w") as fh:
        fh.write(text)
    return path


def _points(out_dir: str) -> list[dict]:
    """The points of every sweep run into `out_dir` (its *.sweep.json), else one per *.h5."""
    points, seen = [], set()
    for m in sorted(glob.glob(os.path.join(out_dir, "*" + MANIFEST))):
        try:
            with open(m) as fh:
                entries = json.load(fh)["points"]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        for e in entries:
            if e.get("name") not in seen:
                seen.add(e["name"])
                points.append({"name": e["name"], "overrides": dict(e.get("overrides") or {})})
    if points:
        return points
    names = sorted(os.path.splitext(os.path.basename(p))[0] for p in glob.glob(os.path.join(out_dir, "*.h5")))
    return [{"name": n, "overrides": {}} for n in names]


def collect(out_dir: str) -> pd.DataFrame:
    """A pandas DataFrame, one row per point of the sweeps in `out_dir` (or per DIR/*.h5), in
    the sweeps' order: name (the point's: DIR/NAME.h5), one column per override key (dotted),
    then RUN_COLUMNS after the name (run_summary of DIR/NAME.h5: status "missing" before the
    point ran)."""
    points = _points(out_dir)
    keys: list[str] = []
    for p in points:
        keys += [k for k in p["overrides"] if k not in keys]
    runs = drag_table([os.path.join(out_dir, p["name"] + ".h5") for p in points])
    overrides = pd.DataFrame([{k: p["overrides"].get(k, NAN) for k in keys} for p in points], columns=keys, index=runs.index)
    names = pd.Series([p["name"] for p in points], index=runs.index, name="name", dtype=object)
    return pd.concat([names, overrides, runs.drop(columns="name")], axis=1)


def write_table(out_dir: str, df=None) -> tuple[str, str]:
    """Write DIR/table.csv (every column of collect) and DIR/table.md (the name, the overrides
    and the summary: COLUMNS); their paths."""
    df = collect(out_dir) if df is None else df
    csv, md = os.path.join(out_dir, "table.csv"), os.path.join(out_dir, "table.md")
    df.to_csv(csv, index=False)
    shown = [c for c in df.columns if c in COLUMNS or c not in RUN_COLUMNS]
    with open(md, "w") as fh:
        fh.write(format_table(df, shown) + "\n")
    return csv, md


def notebook_table(figure: str, log=print) -> tuple[pd.DataFrame, str]:
    """(table, source) a notebook draws `figure` from ("fig2", "fig3", "fig4", "fig5" (Figs. 5
    and 6), "fig7"): the complete rows of collect(results/) when they hold what the figure needs
    (notebook_data.enough_for) and WARPDEM_NOTEBOOK_SMALL is not 1, source "results"; else the
    rows of the small CPU runs of notebook_data.SMALL[figure] (run on first use and cached,
    notebook_data.small_runs), source "small". Both have the columns of collect."""
    notebook_data.check_figure(figure)
    if os.environ.get("WARPDEM_NOTEBOOK_SMALL", "") == "1":
        log(f"{figure}: WARPDEM_NOTEBOOK_SMALL=1: using the small CPU runs")
    else:
        results = notebook_data.results_dir()
        found = collect(str(results))
        found = found[found["status"] == "complete"].reset_index(drop=True)
        if notebook_data.enough_for(figure, found):
            log(f"{figure}: {len(found)} complete runs in {results}")
            return found, "results"
        log(f"{figure}: results/ has {len(found)} complete runs, not enough for this figure: using the small CPU runs")
    return drag_table(notebook_data.small_runs(figure, log=log)), "small"
