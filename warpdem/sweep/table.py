"""The results table of a sweep: one row per point, its overrides and its run's summary.

    df = collect("runs/loose")          # a pandas DataFrame
    write_table("runs/loose")           # DIR/table.csv and DIR/table.md (`warpdem table DIR`)

The points and their overrides come from DIR/*.sweep.json (one per sweep file run into DIR,
written by `warpdem sweep`); without one, every DIR/*.h5 is a row without override columns. The summary is read from each output's
root attributes (h5py only, no warpdem import): bead_count, packing_fraction(_global),
depth_over_L (h/L measured after settling), drag_first_half_turn, drag_stationary [N] and their
`_dimensionless` forms F / (rho_g g L^2 D). The walls' share:

- `wall_weight_fraction`: the walls' share of the weight of the beads above the stirrer's axis,
  from the stationary analysis (`warpdem analyze OUT --window stationary`:
  analysis/stationary_rotating); NaN when the run has not been analysed.
- `side_wall_load_fraction`: the side wall's vertical load on the beads (time series
  `wall_load`) over the weight of all beads, averaged over the stationary window (the last
  `stationary_turns` turns of the rotation); NaN without a rotation.
"""

from __future__ import annotations

import glob
import json
import math
import os

MANIFEST = ".sweep.json"  # DIR/<sweep file's stem>.sweep.json: its points (several sweeps may share DIR)
STANDARD_GRAVITY = 9.80665
ROTATE_STAGE = 4  # timeseries/stage of the rotation rows
SUMMARY = (
    "bead_count",
    "packing_fraction",
    "packing_fraction_global",
    "depth_over_L",
    "drag_first_half_turn",
    "drag_stationary",
    "drag_first_half_turn_dimensionless",
    "drag_stationary_dimensionless",
)
COLUMNS = ("name", "status") + SUMMARY + ("wall_weight_fraction", "side_wall_load_fraction")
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


def _scalar(v):
    if hasattr(v, "item") and getattr(v, "size", 1) == 1:
        v = v.item()
    if isinstance(v, bytes):
        v = v.decode()
    return v


def summary(path: str) -> dict:
    """The summary of one output file (NaN for what it lacks; status "missing" without a file)."""
    row = {k: NAN for k in COLUMNS if k not in ("name", "status")}
    if not os.path.exists(path):
        return dict(row, status="missing")
    import h5py  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    try:
        with h5py.File(path, "r", locking=False) as h:
            a = h.attrs
            row["status"] = str(_scalar(a.get("status", "unknown")))
            for k in SUMMARY:
                if k in a:
                    row[k] = _scalar(a[k])
            g = h.get("analysis/stationary_rotating")
            if g is not None and "wall_weight_fraction" in g.attrs:
                row["wall_weight_fraction"] = float(_scalar(g.attrs["wall_weight_fraction"]))
            row["side_wall_load_fraction"] = _side_wall_fraction(h, a, np)
    except OSError as exc:
        return dict(row, status=f"unreadable ({exc.__class__.__name__})")
    return row


def _side_wall_fraction(h, a, np) -> float:
    ts = h.get("timeseries")
    if ts is None or not all(k in ts for k in ("stage", "turns", "wall_load")) or "scenario" not in a:
        return NAN
    try:
        scn = json.loads(_scalar(a["scenario"]))
        derived = scn.get("derived", {})
        window = derived.get("stationary_turns") or scn["output"].get("stationary_turns")
        weight = float(_scalar(a.get("bead_count", derived.get("bead_count")))) * derived["bead_mass"] * STANDARD_GRAVITY
    except (KeyError, TypeError, ValueError):
        return NAN
    rot = ts["stage"][:] == ROTATE_STAGE
    turns, load = ts["turns"][:][rot], ts["wall_load"][:][rot]
    if not turns.size or not window or not weight:
        return NAN
    sel = turns >= turns.max() - window
    return float(np.mean(load[sel]) / weight) if sel.any() else NAN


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


def collect(out_dir: str):
    """A pandas DataFrame, one row per point of the sweep in `out_dir`: name, one column per
    override key (dotted), status (missing before the point ran), then the summary (COLUMNS)."""
    import pandas as pd  # noqa: PLC0415

    points = _points(out_dir)
    keys: list[str] = []
    for p in points:
        keys += [k for k in p["overrides"] if k not in keys]
    rows = []
    for p in points:
        s = summary(os.path.join(out_dir, p["name"] + ".h5"))
        row = {"name": p["name"]}
        row.update({k: p["overrides"].get(k, NAN) for k in keys})
        row.update(s)
        rows.append(row)
    cols = ["name"] + keys + [c for c in COLUMNS if c != "name"]
    return pd.DataFrame(rows, columns=cols)


def _md_value(v):
    return "" if isinstance(v, float) and math.isnan(v) else v


def write_table(out_dir: str, df=None) -> tuple[str, str]:
    """Write DIR/table.csv and DIR/table.md; their paths."""
    df = collect(out_dir) if df is None else df
    csv, md = os.path.join(out_dir, "table.csv"), os.path.join(out_dir, "table.md")
    df.to_csv(csv, index=False)
    try:
        text = df.to_markdown(index=False, floatfmt=".4g")
    except ImportError:  # tabulate missing: a plain pipe table
        head = "| " + " | ".join(map(str, df.columns)) + " |"
        rule = "|" + "---|" * len(df.columns)
        body = ["| " + " | ".join(str(_md_value(v)) for v in r) + " |" for r in df.itertuples(index=False)]
        text = "\n".join([head, rule] + body)
    with open(md, "w") as fh:
        fh.write(text + "\n")
    return csv, md
