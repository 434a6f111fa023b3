"""Run tables for the paper's figures, as pandas DataFrames: the drag of several runs (Figs.
2-4), the series of runs a figure draws, and the bubble above the stirrer (Fig. 6b).

    table = drag_table(glob.glob("results/*.h5"))       # one row per run (drag summaries, E*, h/L, pour)
    depth_series(table), stiffness_series(table)         # the runs of Figs. 2/4 and of Fig. 3
    depth_series(table, by_pour=True)                    # the same, one series per (E, pour)
    field_reference(table)                               # the run Figs. 5-7 draw (stiffest, most analysed depths)
    print(format_table(table))                           # a markdown table of the main columns

Drag means are the runner's summary attributes (`drag_first_half_turn`, `drag_stationary` [N]:
time-series means over 0 < turns <= 0.5 and over the last `stationary_turns` turns) and their
`*_spread` (the runner's standard error over bins). What this module adds is `*_std`,
the standard deviation of the means over bins of the same window (`*_std_bin` [turn]): eighth
turns for the first half turn, half turns for a stationary window of a turn or more (the
cylinder is symmetric, so the drag has a period of half a turn), eighth turns for a shorter
one. Dimensionless drag is F / (rho_g g L^2 D) with the grain density, as in
the runner; `*_dimensionless_bulk` uses phi rho_g.

The pour of a run (`pour`, from its scenario's fill.mu_during_pour): "frictionless" when the
beads were poured without bead-bead friction (fill.mu_during_pour = 0: a dense bed),
"frictional" otherwise (a looser bed). Runs of one modulus poured both ways are two series.

The selections (distinct_runs, depth_series, stiffness_series, field_reference) take a table
or anything pandas makes one of (a list of dicts); rows may lack `pour` ("" for all) and
`turns` (0).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from warpdem.analysis.fields import z_drop as find_z_drop
from warpdem.analysis.runfile import STATIONARY, attr, geometry, open_run, rotation, scenario
from warpdem.errors import ConfigError
from warpdem.stirring.measure import bin_width, binned, windows

__all__ = [
    "POURS",
    "pour",
    "drag_vs_turns",
    "drag_table",
    "format_table",
    "distinct_runs",
    "depth_series",
    "stiffness_series",
    "field_reference",
    "bubble_table",
    "TABLE_COLUMNS",
]

POURS = ("frictionless", "frictional")  # the values of a row's `pour`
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


def pour(scn: dict) -> str:
    """How the run's beads were poured, from its resolved scenario: "frictionless" with
    fill.mu_during_pour = 0 (the dense pour), else "frictional" (with bead friction: default
    beads.mu, or a positive fill.mu_during_pour)."""
    mu = scn.get("fill", {}).get("mu_during_pour")
    return "frictionless" if mu is not None and float(mu) == 0.0 else "frictional"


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


def _drag_row(p) -> dict:
    with open_run(p) as h:
        scn = scenario(h)
        der, st, b = scn["derived"], scn["stirrer"], scn["beads"]
        t, _, drag = rotation(h)
        scale = der["drag_scale_grain"]
        mu_pour = scn["fill"].get("mu_during_pour")
        r = {
            "name": scn["name"],
            "path": str(p),
            "status": attr(h, "status", ""),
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
            "packing_fraction": attr(h, "packing_fraction"),
            "packing_fraction_global": attr(h, "packing_fraction_global"),
            "bead_count": attr(h, "bead_count", -1),
            "pour": pour(scn),
            "mu_during_pour": b["mu"] if mu_pour is None else mu_pour,
            "scale": scale,
        }
        sel = windows(st["turns"], der["stationary_turns"], t)
        for w in ("first_half_turn", "stationary"):
            width = bin_width(w, der["stationary_turns"])
            k = "drag_" + w
            for suffix in ("", "_dimensionless", "_dimensionless_bulk", "_spread"):
                r[k + suffix] = float(attr(h, k + suffix))
            r[k + "_std"] = _std_over_bins(t, drag, sel[w], width)
            r[k + "_std_dimensionless"] = r[k + "_std"] / scale
            r[k + "_std_bin"] = width
        return r


def drag_table(paths) -> pd.DataFrame:
    """One row per run or reduced file, in the order given (index 0, 1, ...), with columns:
    name, path, status, E [Pa], E_star = E / (rho_g g d), d [m], density [kg/m3], L [m], D [m],
    rate [turn/s], turns, stationary_turns, depth_requested_over_L (scenario), h_over_L
    (measured after settling), packing_fraction (bulk, NaN in shallow beds), packing_fraction_global,
    bead_count, pour ("frictionless" or "frictional", see `pour`), mu_during_pour (the bead-bead
    friction of the pour), scale = rho_g g L^2 D [N], and for w in (drag_first_half_turn, drag_stationary):
    w [N] and w_dimensionless, w_dimensionless_bulk, w_spread [N] (the runner's summaries), w_std
    [N] and w_std_dimensionless (standard deviation over bins of w_std_bin turns, see the
    module docstring)."""
    return pd.DataFrame([_drag_row(p) for p in paths])


def _cell(v) -> str:
    if isinstance(v, (float, np.floating)):
        return f"{v:.4g}"
    return str(v)


def format_table(table, columns=TABLE_COLUMNS) -> str:
    """The `columns` of a table as a markdown pipe table (floats to 4 significant digits),
    for printing in a notebook; columns the table lacks are left empty."""
    t = _table(table)
    body = [[_cell(r[c]) if c in t.columns else "" for c in columns] for _, r in t.iterrows()]
    lines = [list(columns), *body]
    widths = [max(len(row[i]) for row in lines) for i in range(len(columns))]

    def line(cells):
        return "| " + " | ".join(c.rjust(w) for c, w in zip(cells, widths)) + " |"

    return "\n".join([line(columns), "|" + "|".join("-" * (w + 1) + ":" for w in widths) + "|", *(line(r) for r in body)])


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
    moduli; ties: the deepest, then the frictionless pour). One run per modulus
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
        rank = (n, hl, p == "frictionless")
        if n >= min_points and (best is None or rank > best[0]):
            best = (rank, hl, t[sel].sort_values("E", kind="stable"))
    return (best[1], best[2]) if best else (float("nan"), t.iloc[:0])


def field_reference(rows) -> pd.Series:
    """The run Figs. 5-7 draw (one row), among drag_table rows of analysed files (the paper:
    stiff beads, E* > 1e6, at h/L = 3.9, and Fig. 6 compares depths): among the rows with
    E* > 1e6 (all rows if none, or if the rows carry no E_star), the (modulus, pour) analysed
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
        (e, _), idx = item
        return (len({cfg[i][2] for i in idx}), e, max(stiff["h_over_L"].iloc[i] for i in idx))

    _, idx = max(groups.items(), key=rank)
    deepest = max(cfg[i][2] for i in idx)
    turns = _column(stiff, "turns", 0)
    best = max((i for i in idx if cfg[i][2] == deepest), key=lambda i: (turns.iloc[i], stiff["h_over_L"].iloc[i]))
    return stiff.iloc[best]


def bubble_table(paths, group: str = STATIONARY) -> pd.DataFrame:
    """One row per file with analysis/<group> (Fig. 6b and the wall load of Section IV), sorted
    by (E, h_over_L): name, path, E, E_star, h_over_L, axis_over_L, z_drop_over_L,
    bubble_size_over_L = (z_drop - h_axis) / L (NaN without a pressure minimum above the
    stirrer), pressure_above_stirrer_dimensionless = P / (rho_g g L), wall_weight_fraction,
    snapshots, pour. z_drop is found in the stored axis profile by warpdem.analysis.fields.z_drop,
    not read from the group's attribute, so that every file is read with the same rule."""
    rows = []
    for p in paths:
        with open_run(p) as h:
            if "analysis" not in h or group not in h["analysis"]:
                continue
            scn, L, D, scale = geometry(h)
            g = h["analysis"][group]
            a = g["axis_profile"]
            za = scn["derived"]["axis_height"]
            zs = float(attr(h, "free_surface_height", scn["container"]["height"]))
            z_drop = find_z_drop(a["z"][:], a["pressure"][:], a["valid"][:].astype(bool), za, D, zs, float(attr(g, "radius")))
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
                    "pressure_above_stirrer_dimensionless": attr(g, "pressure_above_stirrer") / scale,
                    "wall_weight_fraction": attr(g, "wall_weight_fraction"),
                    "snapshots": attr(g, "snapshots", 0),
                    "pour": pour(scn),
                }
            )
    rows.sort(key=lambda r: (r["E"], r["h_over_L"]))
    return pd.DataFrame(rows)
