"""Run tables for the paper's figures, as pandas DataFrames: the summary of each run (the one
row a study table holds per run), the series of runs a figure draws, and the bubble above the
stirrer (Fig. 6b).

    run_summary("results/NAME.h5")                       # one run's row (a dict, RUN_COLUMNS)
    half_turns("results/NAME.h5")                        # its drag and side-wall load per half turn
    table = drag_table(glob.glob("results/*.h5"))       # one row per file (run_summary)
    depth_series(table), stiffness_series(table)         # the runs of Figs. 2/4 and of Fig. 3
    depth_series(table, by_pour=True)                    # the same, one series per (E, pour)
    field_reference(table)                               # the run Figs. 5-7 draw (stiffest, most analysed depths)
    print(format_table(table))                           # a markdown table of the main columns

A study's table (warpdem.sweep.table.collect: one row per point of a sweep directory, with its
overrides, or per file of results/) is made of these rows; the notebooks draw from it.

Drag means are the runner's summary attributes (`drag_first_half_turn`, `drag_stationary` [N]:
time-series means over 0 < turns <= 0.5 and over the last `stationary_turns` turns) and their
`*_spread` (the runner's standard error over bins). What this module adds is `*_std`,
the standard deviation of the means over bins of the same window (`*_std_bin` [turn]): eighth
turns for the first half turn, half turns for a stationary window of a turn or more (the
cylinder is symmetric, so the drag has a period of half a turn), eighth turns for a shorter
one. Dimensionless drag is F / (rho_g g L^2 D) with the grain density, as in
the runner; `*_dimensionless_bulk` uses phi rho_g.

The walls' share of the weight, two ways:

- `wall_weight_fraction`: the walls' share of the weight of the beads above the stirrer's axis,
  from the snapshots' contact lists (the stationary analysis, `warpdem analyze OUT --window
  stationary`: analysis/stationary_rotating); NaN when the run has not been analysed.
- `side_wall_load_fraction`: the side wall's vertical load on the beads (time series
  `wall_load` [N]) over the weight of all beads, averaged over the stationary window of the drag
  (the last `stationary_turns` turns of the scenario's `turns`); NaN before the rotation reaches it.

The pour of a run (`pour`, from its scenario's fill): "rain" when the beads were rained in
(fill.method rain), else "frictionless" when they were poured from the lattice without
bead-bead friction (fill.mu_during_pour = 0: a dense bed), "frictional" otherwise (a looser
bed); " + wall friction" is appended when the side wall had friction during the fill
(fill.side_wall_mu_during_fill, default walls.mu, default beads.mu). Runs of one modulus
poured two ways are two series.

The selections (distinct_runs, depth_series, stiffness_series, field_reference) take a table
or anything pandas makes one of (a list of dicts); rows may lack `pour` ("" for all) and
`turns` (0).
"""

from __future__ import annotations

import math
import os

import numpy as np
import pandas as pd

from warpdem.analysis.fields import first_above_stirrer, level_pressure
from warpdem.analysis.fields import z_drop as find_z_drop
from warpdem.analysis.runfile import (
    FIRST,
    ROTATE_ROW_STAGE,
    STATIONARY,
    attr,
    geometry,
    open_run,
    pressure_scale,
    rotation,
    scenario,
)
from warpdem.engine import STANDARD_GRAVITY
from warpdem.errors import ConfigError
from warpdem.stirring.measure import bin_width, binned, windows

__all__ = [
    "POURS",
    "WALL_FRICTION",
    "pour",
    "drag_vs_turns",
    "run_summary",
    "drag_table",
    "format_table",
    "distinct_runs",
    "depth_series",
    "stiffness_series",
    "field_reference",
    "bubble_table",
    "TABLE_COLUMNS",
    "SUMMARY_COLUMNS",
    "RUN_COLUMNS",
]

# the values of a row's `pour`, each with or without WALL_FRICTION appended
POURS = ("rain", "frictionless", "frictional")
WALL_FRICTION = " + wall friction"
# the columns format_table prints by default
TABLE_COLUMNS = (
    "name",
    "E_star",
    "h_over_L",
    "packing_fraction_global",
    "drag_first_half_turn_dimensionless",
    "drag_stationary_dimensionless",
    "drag_stationary_std_dimensionless",
)
WINDOWS = ("first_half_turn", "stationary")
# a run's summary: what `warpdem table` writes per point (after its name and overrides)
SUMMARY_COLUMNS = (
    "status",
    "bead_count",
    "packing_fraction",
    "packing_fraction_global",
    "depth_over_L",
    "drag_first_half_turn",
    "drag_stationary",
    "drag_first_half_turn_dimensionless",
    "drag_stationary_dimensionless",
    "wall_weight_fraction",
    "side_wall_load_fraction",
    "fill_method",
    "z_drop_over_L",
    "pressure_above_stirrer_dimensionless",
    "pressure_at_stirrer_level_dimensionless",
)
# every column of a run's row (run_summary), in order
RUN_COLUMNS = (
    ("name",)
    + SUMMARY_COLUMNS
    + (
        "path",
        "E",
        "E_star",
        "d",
        "density",
        "L",
        "D",
        "rate",
        "turns",
        "stationary_turns",
        "depth_requested_over_L",
        "h_over_L",
        "pour",
        "mu_during_pour",
        "scale",
        "analysed",
        "device",
        "source_commit",
    )
    + tuple(f"drag_{w}{s}" for w in WINDOWS for s in ("_dimensionless_bulk", "_spread", "_std", "_std_dimensionless", "_std_bin"))
)
NAN = float("nan")


def pour(scn: dict) -> str:
    """How the run's beads were poured, from its resolved scenario: "rain" (fill.method rain),
    else "frictionless" with fill.mu_during_pour = 0 (the dense lattice pour), else "frictional"
    (with bead friction: default beads.mu, or a positive fill.mu_during_pour); WALL_FRICTION
    appended when the side wall's friction during the fill (fill.side_wall_mu_during_fill,
    default walls.mu, default beads.mu) is positive."""
    fill = scn.get("fill", {})
    if fill.get("method") == "rain":
        kind = "rain"
    else:
        mu = fill.get("mu_during_pour")
        kind = "frictionless" if mu is not None and float(mu) == 0.0 else "frictional"
    mus = (fill.get("side_wall_mu_during_fill"), scn.get("walls", {}).get("mu"), scn.get("beads", {}).get("mu", 0.5))
    wall_mu = next(m for m in mus if m is not None)
    return kind + WALL_FRICTION if float(wall_mu) > 0.0 else kind


def _std_over_bins(t, drag, sel, width):
    _, means = binned(t, drag, width, sel)
    return float(np.std(means)) if len(means) > 1 else float("nan")


def drag_vs_turns(path: str) -> dict:
    """Drag of one run during the rotation: `turns` [turn], `time` [s], `drag` [N],
    `drag_dimensionless` = F / (rho_g g L^2 D), and the run's `name`, `E` [Pa], `E_star`,
    `h_over_L` (measured depth) and `scale` = rho_g g L^2 D [N]."""
    with open_run(path) as h:
        scn = scenario(h)
        t, time_, drag = rotation(h)
        scale = scn["derived"]["drag_scale_grain"]
        return {
            "name": scn["name"],
            "E": scn["beads"]["E"],
            "E_star": scn["derived"]["E_star"],
            "h_over_L": attr(h, "depth_over_L"),
            "turns": t,
            "time": time_,
            "drag": drag,
            "drag_dimensionless": drag / scale,
            "scale": scale,
        }


def half_turns(path: str) -> dict:
    """The rotation of one run in half turns (the drag's period: the cylinder is symmetric), as
    docs/reproduction.md tabulates the stand-ins: `turns` [turn], the bins' ends 0.5, 1, ...
    (the last one's at the last row, for a run that stopped within a half turn);
    `drag` [N] and `drag_dimensionless` = F / (rho_g g L^2 D), the means over each right-closed
    bin ((k-1)/2, k/2] of turns; `side_wall_load_fraction`, the side wall's vertical load
    (time series `wall_load`) over the weight of all beads in the same bins (NaN without that
    column). Bins holding under half the median number of rows are left out (`binned`)."""
    with open_run(path) as h:
        scn = scenario(h)
        der = scn["derived"]
        t, _, drag = rotation(h)
        centres, means = binned(t, drag, 0.5)
        weight = attr(h, "bead_count", der["bead_count"]) * der["bead_mass"] * STANDARD_GRAVITY
        load = _wall_load(h)
        side = binned(t, load, 0.5)[1] / weight if load is not None and len(t) else np.full(len(means), NAN)
        ends = centres + 0.25
        if len(ends):
            ends[-1] = min(ends[-1], float(t.max()))
        return {
            "turns": ends,
            "drag": means,
            "drag_dimensionless": means / der["drag_scale_grain"],
            "side_wall_load_fraction": side,
        }


def run_summary(path) -> dict:
    """The summary of one run or reduced file, a dict of RUN_COLUMNS: name (the scenario's),
    path, status (the output's; "missing" without a file, "unreadable (...)" for a file that is
    not a readable warpdem output, with NaN for the rest and the file's stem as name), bead_count,
    packing_fraction (bulk, NaN in shallow beds), packing_fraction_global, depth_over_L = h_over_L
    (h/L measured after settling), E [Pa], E_star = E / (rho_g g d), d [m], density [kg/m3], L [m],
    D [m], rate [turn/s], turns, stationary_turns, depth_requested_over_L (scenario), pour
    ("rain", "frictionless" or "frictional", maybe + wall friction: see `pour`), mu_during_pour (the bead-bead friction of the
    pour), scale = rho_g g L^2 D [N], analysed (the file holds the first-half-turn and stationary
    analyses), the walls' share (wall_weight_fraction, side_wall_load_fraction: the module
    docstring), fill_method (lattice or rain), z_drop_over_L,
    pressure_above_stirrer_dimensionless = P / (rho_g g L) and
    pressure_at_stirrer_level_dimensionless (`bubble_table`) from the stationary analysis (NaN
    without it), and for w in (drag_first_half_turn, drag_stationary): w [N] and w_dimensionless,
    w_dimensionless_bulk, w_spread [N] (the runner's summaries), w_std [N] and
    w_std_dimensionless (standard deviation over bins of w_std_bin turns, see the module
    docstring)."""
    p = str(path)
    row = dict.fromkeys(RUN_COLUMNS, NAN)
    row.update(name=os.path.splitext(os.path.basename(p))[0], path=p, analysed=False)
    if not os.path.exists(p):
        return dict(row, status="missing")
    try:
        with open_run(p) as h:
            row.update(_read_summary(h))
    except (ConfigError, OSError) as exc:  # not a warpdem output, or a dataset its run is still writing
        return dict(row, status=f"unreadable ({type(exc).__name__})")
    return row


def _read_summary(h) -> dict:
    scn = scenario(h)
    der, st, b = scn["derived"], scn["stirrer"], scn["beads"]
    t, _, drag = rotation(h)
    scale = der["drag_scale_grain"]
    mu_pour = scn["fill"].get("mu_during_pour")
    groups = h["analysis"] if "analysis" in h else {}
    r = {
        "name": scn["name"],
        "status": attr(h, "status", "unknown"),
        "bead_count": attr(h, "bead_count"),
        "packing_fraction": attr(h, "packing_fraction"),
        "packing_fraction_global": attr(h, "packing_fraction_global"),
        "depth_over_L": attr(h, "depth_over_L"),
        "wall_weight_fraction": attr(groups[STATIONARY], "wall_weight_fraction") if STATIONARY in groups else NAN,
        "E": b["E"],
        "E_star": der["E_star"],
        "d": b["d"],
        "density": b["density"],
        "L": st["length"],
        "D": st["diameter"],
        "rate": st["rate"],
        "turns": st["turns"],
        "stationary_turns": der["stationary_turns"],
        "depth_requested_over_L": st["depth"] / st["length"],
        "h_over_L": attr(h, "depth_over_L"),
        "pour": pour(scn),
        "mu_during_pour": b["mu"] if mu_pour is None else mu_pour,
        "scale": scale,
        "analysed": FIRST in groups and STATIONARY in groups,
        "fill_method": scn["fill"].get("method", "lattice"),
        "device": attr(h, "device", ""),
        "source_commit": attr(h, "source_commit", ""),
    }
    if STATIONARY in groups and "axis_profile" in groups[STATIONARY]:
        g = groups[STATIONARY]
        r["z_drop_over_L"] = _z_drop(h, scn, g) / st["length"]
        r["pressure_above_stirrer_dimensionless"] = attr(g, "pressure_above_stirrer") / pressure_scale(scn)
        r["pressure_at_stirrer_level_dimensionless"] = _level_pressure(scn, g) / pressure_scale(scn)
    sel = windows(st["turns"], der["stationary_turns"], t)
    for w in WINDOWS:
        width = bin_width(w, der["stationary_turns"])
        k = "drag_" + w
        for suffix in ("", "_dimensionless", "_dimensionless_bulk", "_spread"):
            r[k + suffix] = float(attr(h, k + suffix))
        r[k + "_std"] = _std_over_bins(t, drag, sel[w], width)
        r[k + "_std_dimensionless"] = r[k + "_std"] / scale
        r[k + "_std_bin"] = width
    count = r["bead_count"] if not math.isnan(r["bead_count"]) else der["bead_count"]
    r["side_wall_load_fraction"] = _side_wall_load(h, sel["stationary"]) / (count * der["bead_mass"] * STANDARD_GRAVITY)
    return r


def _wall_load(h) -> np.ndarray | None:
    """The side-wall load [N] of the rotation rows (time series `wall_load`); None without it."""
    ts = h["timeseries"]
    if "wall_load" not in ts:
        return None
    return ts["wall_load"][:][ts["stage"][:] == ROTATE_ROW_STAGE]


def _side_wall_load(h, sel) -> float:
    """Mean side-wall load [N] over the rotation rows `sel`; NaN without rows or without the column."""
    load = _wall_load(h)
    if load is None or not sel.any():
        return NAN
    return float(np.mean(load[sel]))


def drag_table(paths) -> pd.DataFrame:
    """One row per run or reduced file (run_summary), in the order given (index 0, 1, ...), with
    the columns RUN_COLUMNS."""
    return pd.DataFrame([run_summary(p) for p in paths], columns=list(RUN_COLUMNS))


def _cell(v) -> str:
    if isinstance(v, (float, np.floating)):
        return f"{v:.4g}"
    return str(v)


def format_table(table, columns=TABLE_COLUMNS) -> str:
    """The `columns` of a table as a markdown pipe table (floats to 4 significant digits; numbers
    right-aligned, text left-aligned), for printing in a notebook and for `warpdem table`'s
    table.md; columns the table lacks are left empty."""
    t = _table(table)
    body = [[_cell(r[c]) if c in t.columns else "" for c in columns] for _, r in t.iterrows()]
    lines = [list(columns), *body]
    widths = [max(len(row[i]) for row in lines) for i in range(len(columns))]
    numeric = [c in t.columns and pd.api.types.is_numeric_dtype(t[c]) and not pd.api.types.is_bool_dtype(t[c]) for c in columns]

    def line(cells):
        return "| " + " | ".join(c.rjust(w) if n else c.ljust(w) for c, w, n in zip(cells, widths, numeric)) + " |"

    rule = "|" + "|".join("-" * (w + 1) + ":" if n else "-" * (w + 2) for w, n in zip(widths, numeric)) + "|"
    return "\n".join([line(columns), rule, *(line(r) for r in body)])


def _table(rows) -> pd.DataFrame:
    return rows if isinstance(rows, pd.DataFrame) else pd.DataFrame(list(rows))


def _key(x, digits=3):
    return float(f"{x:.{digits}g}")


def _column(t, name, default):
    return t[name] if name in t.columns else pd.Series(default, index=t.index)


def _configs(t) -> list[tuple]:
    """(modulus to 3 digits, pour, requested depth to 0.01) of each row."""
    return [(_key(e), p, round(h, 2)) for e, p, h in zip(t["E"], _column(t, "pour", ""), t["depth_requested_over_L"])]


def distinct_runs(rows) -> pd.DataFrame:
    """The rows with one run per configuration (modulus, pour, requested depth): where several
    runs share one (e.g. a one-turn and a three-turn run of the same bed), the one with the
    most turns (column `turns`; ties: the first given), whose stationary window is the
    longest. Order and index kept."""
    t = _table(rows)
    if t.empty:
        return t
    best = {}
    for i, (k, n) in enumerate(zip(_configs(t), _column(t, "turns", 0))):
        if k not in best or n > best[k][1]:
            best[k] = (i, n)
    return t.iloc[sorted(i for i, _ in best.values())]


def depth_series(rows, min_points: int = 2, by_pour: bool = False) -> dict:
    """{E [Pa]: rows sorted by measured h/L} for every Young's modulus run at `min_points` or
    more requested depths (Figs. 2 and 4), one run per depth (`distinct_runs`: the longest);
    by_pour: {(E, pour): rows}, one series per pour (column `pour`), so that dense and loose
    beds of one modulus are not mixed. Each series is a DataFrame."""
    t = distinct_runs(rows)
    if t.empty:
        return {}
    cfg = _configs(t)
    keys = [(e, p) if by_pour else e for e, p, _ in cfg]
    out = {}
    for key in sorted(set(keys)):
        sel = np.array([k == key for k in keys])
        if len({c[2] for c, s in zip(cfg, sel) if s}) >= min_points:
            out[key] = t[sel].sort_values("h_over_L", kind="stable")
    return out


def stiffness_series(rows, min_points: int = 2, by_pour: bool = False) -> tuple[float, pd.DataFrame]:
    """(requested h/L, rows sorted by E) for the requested depth holding the most Young's moduli
    (at least `min_points`; ties: the deepest), as in Fig. 3 (h/L = 3.7); (nan, an empty
    table) if none. by_pour: the rows of one pour only (the (depth, pour) holding the most
    moduli; ties: the deepest, then the rain, then the frictionless pour). One run per modulus
    (`distinct_runs`: the longest)."""
    t = distinct_runs(rows)
    if t.empty:
        return float("nan"), t
    cfg = _configs(t)
    groups = [(h, p) if by_pour else (h, "") for _, p, h in cfg]
    best = None
    for hl, p in dict.fromkeys(groups):
        sel = np.array([g == (hl, p) for g in groups])
        n = len({c[0] for c, s in zip(cfg, sel) if s})
        rank = (n, hl, p.startswith("rain"), p.startswith("frictionless"))
        if n >= min_points and (best is None or rank > best[0]):
            best = (rank, hl, t[sel].sort_values("E", kind="stable"))
    return (best[1], best[2]) if best else (float("nan"), t.iloc[:0])


def field_reference(rows) -> pd.Series:
    """The run Figs. 5-7 draw (one row), among drag_table rows of analysed files (the paper:
    its rained bed of stiff beads, E* > 1e6, at h/L = 3.9, and Fig. 6 compares depths): among
    the rows with E* > 1e6 (all rows if none, or if the rows carry no E_star), the (modulus,
    pour) of the paper's preparation (a pour named rain...) if any, else of any pour, analysed
    at the most requested depths (ties: the stiffer modulus, then the pour with the deeper
    run); of its runs, the deepest requested depth, and of those the longest (most turns)."""
    t = _table(rows)
    if t.empty:
        raise ConfigError(["field_reference: no rows (no analysed file)"])
    stiff = t[_column(t, "E_star", math.inf) > 1e6]
    if stiff.empty:
        stiff = t
    cfg = _configs(stiff)
    groups = {}
    for i, (e, p, _) in enumerate(cfg):
        groups.setdefault((e, p), []).append(i)

    def rank(item):
        (e, p), idx = item
        return (str(p).startswith("rain"), len({cfg[i][2] for i in idx}), e, max(stiff["h_over_L"].iloc[i] for i in idx))

    _, idx = max(groups.items(), key=rank)
    deepest = max(cfg[i][2] for i in idx)
    turns = _column(stiff, "turns", 0)
    best = max((i for i in idx if cfg[i][2] == deepest), key=lambda i: (turns.iloc[i], stiff["h_over_L"].iloc[i]))
    return stiff.iloc[best]


def _level_pressure(scn, g) -> float:
    """The mean pressure [Pa] at the stirrer's level of an analysis group, from its stored grid
    (warpdem.analysis.fields.level_pressure)."""
    L, D = scn["stirrer"]["length"], scn["stirrer"]["diameter"]
    grid = (g["points"][:], g["pressure"][:], g["valid"][:].astype(bool))
    return level_pressure(*grid, scn["derived"]["axis_height"], L, D, float(attr(g, "radius")))


def _z_drop(h, scn, g) -> float:
    """z_drop [m] of an analysis group's axis profile (warpdem.analysis.fields.z_drop; NaN
    without a pressure minimum above the stirrer)."""
    a = g["axis_profile"]
    zs = float(attr(h, "free_surface_height", scn["container"]["height"]))
    za, D = scn["derived"]["axis_height"], scn["stirrer"]["diameter"]
    return find_z_drop(a["z"][:], a["pressure"][:], a["valid"][:].astype(bool), za, D, zs, float(attr(g, "radius")))


def bubble_table(paths, group: str = STATIONARY) -> pd.DataFrame:
    """One row per file with analysis/<group> (Fig. 6b and the wall load of Section IV), sorted
    by (E, h_over_L): name, path, E, E_star, h_over_L, axis_over_L, z_drop_over_L,
    bubble_size_over_L = (z_drop - h_axis) / L (NaN without a pressure minimum above the
    stirrer), pressure_above_stirrer_dimensionless = P / (rho_g g L) at the first valid point of
    the axis profile above the stirrer (z_above_stirrer_over_L above the axis),
    pressure_above_stirrer_of_hydrostatic = P / (phi rho_g g (z_surface - z)) with the bulk
    packing fraction phi (the weight of the column above that point, pressure 1 when no wall or
    arch carries any of it), pressure_at_stirrer_level_dimensionless = P / (rho_g g L) averaged
    at the stirrer's level (warpdem.analysis.fields.level_pressure, on the group's stored grid),
    pressure_at_stirrer_level_of_hydrostatic = that over phi rho_g g (z_surface - z_axis),
    drag_dimensionless (the run's drag over the group's window when it is the first half turn or
    the stationary window, else NaN) and drag_over_level_pressure = drag_dimensionless /
    pressure_at_stirrer_level_dimensionless (F / (P L D) at that pressure),
    wall_weight_fraction, snapshots, pour. z_drop is found in the stored
    axis profile by warpdem.analysis.fields.z_drop, not read from the group's attribute, so that
    every file is read with the same rule; the level pressure likewise from the stored grid."""
    rows = []
    for p in paths:
        with open_run(p) as h:
            if "analysis" not in h or group not in h["analysis"]:
                continue
            scn, L, D, scale = geometry(h)
            g = h["analysis"][group]
            za = scn["derived"]["axis_height"]
            z_drop = _z_drop(h, scn, g)
            a = g["axis_profile"]
            z = a["z"][:]
            k = first_above_stirrer(z, a["valid"][:].astype(bool), za, scn["stirrer"]["diameter"])
            z_p = float(z[k]) if k >= 0 else NAN
            zs = float(attr(h, "free_surface_height", scn["container"]["height"]))
            p_dim = attr(g, "pressure_above_stirrer") / scale
            p_level = _level_pressure(scn, g) / scale
            window = str(attr(g, "window", ""))
            drag = float(attr(h, f"drag_{window}_dimensionless")) if window in WINDOWS else NAN
            rows.append(
                {
                    "name": scn["name"],
                    "path": str(p),
                    "E": scn["beads"]["E"],
                    "E_star": scn["derived"]["E_star"],
                    "h_over_L": attr(h, "depth_over_L"),
                    "axis_over_L": za / L,
                    "z_drop_over_L": z_drop / L,
                    "bubble_size_over_L": (z_drop - za) / L,
                    "z_above_stirrer_over_L": (z_p - za) / L,
                    "pressure_above_stirrer_dimensionless": p_dim,
                    "pressure_above_stirrer_of_hydrostatic": p_dim / (attr(h, "packing_fraction") * (zs - z_p) / L),
                    "pressure_at_stirrer_level_dimensionless": p_level,
                    "pressure_at_stirrer_level_of_hydrostatic": p_level / (attr(h, "packing_fraction") * (zs - za) / L),
                    "drag_dimensionless": drag,
                    "drag_over_level_pressure": drag / p_level,
                    "wall_weight_fraction": attr(g, "wall_weight_fraction"),
                    "snapshots": attr(g, "snapshots", 0),
                    "pour": pour(scn),
                }
            )
    rows.sort(key=lambda r: (r["E"], r["h_over_L"]))
    return pd.DataFrame(rows)
