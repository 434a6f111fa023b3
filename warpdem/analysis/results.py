"""Results gathered for the paper's figures (notebooks/): reduced copies of run files, the
drag of several runs as one table, the fields written by `warpdem analyze`, and the small CPU
runs the notebooks fall back on when no reduced results are committed.

    reduce("run.h5", "results/fig2_E5MPa_h3L.h5")       # attributes, timeseries, analysis; no snapshots
    rows = drag_table(glob.glob("results/*.h5"))        # one dict per run (drag summaries, E*, h/L, pour)
    depth_series(rows), stiffness_series(rows)           # the runs of Figs. 2/4 and of Fig. 3
    depth_series(rows, by_pour=True)                     # the same, one series per (E, pour)
    field_reference(rows)                                # the run Figs. 5-7 draw (stiffest, most analysed depths)
    axis_profile(path, STATIONARY), vertical_cut(path, STATIONARY), stress_ellipses(cut)
    paths, source = notebook_paths("fig2")               # results/*.h5, else cached small runs
    table_one(E=1.5e9), pair_collision(e=0.6)            # Table I, a two-bead Hertz collision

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
"""

from __future__ import annotations

import contextlib
import glob
import hashlib
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from warpdem.errors import ConfigError

G = 9.81  # [m/s2], as in the runner and the scenario's derived values
ROTATE_ROW_STAGE = 4  # the time series' `stage` value during the rotation (runner.ROW_STAGE["rotate"])
FIRST = "first_half_turn_rotating"  # analysis groups written by `warpdem analyze --window ...`
STATIONARY = "stationary_rotating"
FIRST_BIN_TURNS = 0.125  # bins of the first-half-turn standard deviation [turn]
STATIONARY_BIN_TURNS = 0.5  # bins of the stationary standard deviation [turn], for windows of >= 1 turn


# ---------------------------------------------------------------------------------- reduce
def _copy_attrs(src, dst):
    for k, v in src.attrs.items():
        dst.attrs[k] = v


# analysis datasets `reduce(fields="float32")` leaves out: the eigen-decomposition of `stress`,
# which `principal_fields` recomputes (coarse.principal_stresses)
DERIVED_FIELDS = ("principal_stresses", "principal_directions")


def _copy(obj, dst, name, level, fields="float64", in_analysis=False):
    import h5py  # noqa: PLC0415

    if isinstance(obj, h5py.Group):
        g = dst.create_group(name)
        _copy_attrs(obj, g)
        for k in obj:
            if fields == "float32" and in_analysis and k in DERIVED_FIELDS and isinstance(obj[k], h5py.Dataset):
                continue
            _copy(obj[k], g, k, level, fields, in_analysis or name == "analysis")
        return
    data = obj[()]
    dtype = obj.dtype
    # the coarse-grained fields carry a statistical uncertainty of percents: float32's rounding
    # (2^-24 relative) is far below it and halves them; the time series stay bitwise
    if fields == "float32" and in_analysis and dtype == np.float64 and obj.shape and obj.size >= 64:
        data, dtype = data.astype(np.float32), np.dtype(np.float32)
    # gzip + shuffle is lossless
    kw = dict(compression="gzip", compression_opts=level, shuffle=True) if level and obj.shape and obj.size >= 64 else {}
    ds = dst.create_dataset(name, data=data, dtype=dtype, **kw)
    _copy_attrs(obj, ds)


def _snapshot_order(keys):
    return sorted(keys, key=lambda k: (0, int(k)) if k.isdigit() else (1, k))


def reduce(run_path: str, out_path: str, level: int = 4, fields: str = "float32") -> dict:
    """Write `out_path`, a copy of the run file `run_path` without the raw snapshots: every root
    attribute, `timeseries/`, `analysis/` (and any other group) with their attributes, and an
    empty `snapshots/` group whose attributes list what was dropped (`dropped`, `dropped_turns`
    [turn], `dropped_time` [s], `dropped_step`), so that open_output, info and the plots read it.
    Datasets are gzip-compressed (level 0: none). fields = "float32" (the default, for results/):
    the analysis fields (float64 arrays of >= 64 values) are rounded to float32 (relative
    error <= 2^-24) and their principal stresses and directions left out (`principal_fields`
    recomputes them from the stress), a third of the size; everything else is bitwise that of
    the run. fields = "float64": every value bitwise. A reduced file may be reduced again (its
    record of the dropped snapshots is kept). Written to a temporary file and renamed.
    Returns {"snapshots_dropped", "bytes_in", "bytes_out"}."""
    import h5py  # noqa: PLC0415

    from warpdem.stirring.runner import open_output  # noqa: PLC0415

    if fields not in ("float32", "float64"):
        raise ConfigError([f"reduce: fields = {fields!r}: allowed: float32, float64"])
    if os.path.exists(out_path) and os.path.samefile(run_path, out_path):
        raise ConfigError([f"reduce: the output {out_path!r} is the run file itself; give another path"])
    tmp = out_path + ".tmp"
    with open_output(run_path) as src, h5py.File(tmp, "w") as dst:
        _copy_attrs(src, dst)
        for name in src:
            if name != "snapshots":
                _copy(src[name], dst, name, level, fields)
        snaps = dst.create_group("snapshots")
        keys = _snapshot_order(src["snapshots"].keys()) if "snapshots" in src else []
        if "snapshots" in src:
            _copy_attrs(src["snapshots"], snaps)
        if keys or "dropped" not in snaps.attrs:  # else a reduced file: keep what its reduction dropped
            snaps.attrs["dropped"] = len(keys)
            for a, dtype in (("turns", np.float64), ("time", np.float64), ("step", np.int64)):
                snaps.attrs[f"dropped_{a}"] = np.array([src["snapshots"][k].attrs.get(a, -1) for k in keys], dtype=dtype)
        if "reduced_from" not in src.attrs:
            dst.attrs["reduced_from"] = os.path.basename(run_path)
        # once rounded, always: a float32 file reduced again with fields="float64" stays float32
        dst.attrs["reduced_fields"] = "float32" if fields == "float32" or src.attrs.get("reduced_fields") == "float32" else "float64"
    os.replace(tmp, out_path)
    return {"snapshots_dropped": len(keys), "bytes_in": os.path.getsize(run_path), "bytes_out": os.path.getsize(out_path)}


def principal_fields(group) -> tuple[np.ndarray, np.ndarray]:
    """(principal stresses [Pa] descending, (n, 3); directions, (n, 3, 3), as columns) of an open
    analysis group: stored by `warpdem analyze`, recomputed from `stress` where `reduce` left
    them out."""
    if all(k in group for k in DERIVED_FIELDS):
        return group["principal_stresses"][()], group["principal_directions"][()]
    from warpdem.analysis.coarse import principal_stresses  # noqa: PLC0415

    return principal_stresses(group["stress"][()].astype(np.float64))


# ---------------------------------------------------------------------------------- drag
def _open(path):
    from warpdem.stirring.runner import open_output  # noqa: PLC0415

    return open_output(str(path))


def _attr(h, key, default=float("nan")):
    v = h.attrs.get(key, default)
    return v.item() if isinstance(v, np.generic) or (isinstance(v, np.ndarray) and v.size == 1) else v


def _rotation(h):
    ts = h["timeseries"]
    if "stage" not in ts:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    rot = ts["stage"][:] == ROTATE_ROW_STAGE
    return ts["turns"][:][rot], ts["time"][:][rot], ts["drag_force"][:][rot]


def windows(turns_total: float, stationary_turns: float, turns: np.ndarray) -> dict:
    """Row masks of the runner's summary windows: first half turn 0 < t <= 0.5, stationary
    t > turns_total - stationary_turns (t in turns)."""
    return {"first_half_turn": (turns > 0) & (turns <= 0.5), "stationary": turns > turns_total - stationary_turns}


def binned(turns: np.ndarray, values: np.ndarray, width: float, sel: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Means of `values` over right-closed bins ((k-1) w, k w] of `width` turns: (bin centres
    [turn], means). Bins holding fewer than half the median number of rows (a stray last row
    past the nominal end) are left out."""
    t, v = np.asarray(turns), np.asarray(values)
    if sel is not None:
        t, v = t[sel], v[sel]
    if not len(t):
        return np.zeros(0), np.zeros(0)
    k = np.ceil(t / width - 1e-9).astype(np.int64) - 1
    ks, counts = np.unique(k, return_counts=True)
    keep = counts >= 0.5 * np.median(counts)
    ks = ks[keep]
    return (ks + 0.5) * width, np.array([v[k == j].mean() for j in ks])


def bin_width(window: str, stationary_turns: float) -> float:
    """Bin width [turn] of a summary window's uncertainty: 1/8 turn for the first half turn and
    for stationary windows under one turn, else 1/2 turn (the runner's `*_spread` uses it too)."""
    if window == "stationary" and stationary_turns >= 2 * STATIONARY_BIN_TURNS:
        return STATIONARY_BIN_TURNS
    return FIRST_BIN_TURNS


def _std_over_bins(t, drag, sel, width):
    _, means = binned(t, drag, width, sel)
    return float(np.std(means)) if len(means) > 1 else float("nan")


POURS = ("frictionless", "frictional")  # the values of a row's `pour`


def pour(scn: dict) -> str:
    """How the run's beads were poured, from its resolved scenario: "frictionless" with
    fill.mu_during_pour = 0 (the dense pour), else "frictional" (with bead friction: default
    beads.mu, or a positive fill.mu_during_pour)."""
    mu = scn.get("fill", {}).get("mu_during_pour")
    return "frictionless" if mu is not None and float(mu) == 0.0 else "frictional"


def drag_vs_turns(path: str) -> dict:
    """Drag of one run during the rotation: `turns` [turn], `time` [s], `drag` [N],
    `drag_dimensionless` = F / (rho_g g L^2 D), and the run's `name`, `E` [Pa], `E_star`,
    `h_over_L` (measured depth) and `scale` = rho_g g L^2 D [N]."""
    with _open(path) as h:
        scn = json.loads(h.attrs["scenario"])
        t, time_, drag = _rotation(h)
        scale = scn["derived"]["drag_scale_grain"]
        return {"name": scn["name"], "E": scn["beads"]["E"], "E_star": scn["derived"]["E_star"], "h_over_L": _attr(h, "depth_over_L"),
                "turns": t, "time": time_, "drag": drag, "drag_dimensionless": drag / scale, "scale": scale}


def drag_table(paths) -> list[dict]:
    """One row (dict) per run or reduced file, in the order given:
    name, path, status, E [Pa], E_star = E / (rho_g g d), d [m], density [kg/m3], L [m], D [m],
    rate [turn/s], turns, stationary_turns, depth_requested_over_L (scenario), h_over_L
    (measured after settling), packing_fraction (bulk, NaN in shallow beds), packing_fraction_global,
    bead_count, pour ("frictionless" or "frictional", see `pour`), mu_during_pour (the bead-bead
    friction of the pour), scale = rho_g g L^2 D [N], and for w in (drag_first_half_turn, drag_stationary):
    w [N] and w_dimensionless, w_dimensionless_bulk, w_spread [N] (the runner's summaries), w_std
    [N] and w_std_dimensionless (standard deviation over bins of w_std_bin turns, see the
    module docstring)."""
    rows = []
    for p in paths:
        with _open(p) as h:
            scn = json.loads(h.attrs["scenario"])
            der, st, b = scn["derived"], scn["stirrer"], scn["beads"]
            t, _, drag = _rotation(h)
            scale = der["drag_scale_grain"]
            r = {"name": scn["name"], "path": str(p), "status": _attr(h, "status", ""), "E": b["E"], "E_star": der["E_star"], "d": b["d"],
                 "density": b["density"], "L": st["length"], "D": st["diameter"], "rate": st["rate"], "turns": st["turns"],
                 "stationary_turns": der["stationary_turns"], "depth_requested_over_L": st["depth"] / st["length"],
                 "h_over_L": _attr(h, "depth_over_L"), "packing_fraction": _attr(h, "packing_fraction"),
                 "packing_fraction_global": _attr(h, "packing_fraction_global"), "bead_count": _attr(h, "bead_count", -1),
                 "pour": pour(scn), "mu_during_pour": b["mu"] if scn["fill"].get("mu_during_pour") is None else scn["fill"]["mu_during_pour"],
                 "scale": scale}
            sel = windows(st["turns"], der["stationary_turns"], t)
            for w in ("first_half_turn", "stationary"):
                width = bin_width(w, der["stationary_turns"])
                k = "drag_" + w
                for suffix in ("", "_dimensionless", "_dimensionless_bulk", "_spread"):
                    r[k + suffix] = float(_attr(h, k + suffix))
                r[k + "_std"] = _std_over_bins(t, drag, sel[w], width)
                r[k + "_std_dimensionless"] = r[k + "_std"] / scale
                r[k + "_std_bin"] = width
            rows.append(r)
    return rows


def format_table(rows, keys=("name", "E_star", "h_over_L", "packing_fraction_global", "drag_first_half_turn_dimensionless",
                             "drag_stationary_dimensionless", "drag_stationary_std_dimensionless")) -> str:
    """Rows as aligned text columns (for printing in a notebook)."""
    def cell(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    table = [list(keys)] + [[cell(r.get(k, "")) for k in keys] for r in rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(keys))]
    return "\n".join("  ".join(c.rjust(w) for c, w in zip(row, widths)) for row in table)


def _key(x, digits=3):
    return float(f"{x:.{digits}g}")


def _config(r) -> tuple:
    return (_key(r["E"]), r.get("pour", ""), round(r["depth_requested_over_L"], 2))


def distinct_runs(rows) -> list[dict]:
    """The rows with one run per configuration (modulus, pour, requested depth): where several
    runs share one (e.g. a one-turn and a three-turn run of the same bed), the one with the
    most turns (row key `turns`; ties: the first given), whose stationary window is the
    longest. Order kept."""
    best = {}
    for i, r in enumerate(rows):
        k = _config(r)
        if k not in best or r.get("turns", 0) > rows[best[k]].get("turns", 0):
            best[k] = i
    keep = set(best.values())
    return [r for i, r in enumerate(rows) if i in keep]


def depth_series(rows, min_points: int = 2, by_pour: bool = False) -> dict:
    """{E [Pa]: rows sorted by measured h/L} for every Young's modulus run at `min_points` or
    more requested depths (Figs. 2 and 4), one run per depth (`distinct_runs`: the longest);
    by_pour: {(E, pour): rows}, one series per pour (row key `pour`), so that dense and loose
    beds of one modulus are not mixed."""
    by_e = {}
    for r in distinct_runs(rows):
        by_e.setdefault((_key(r["E"]), r.get("pour", "")) if by_pour else _key(r["E"]), []).append(r)
    out = {}
    for e, rs in sorted(by_e.items()):
        if len({round(r["depth_requested_over_L"], 2) for r in rs}) >= min_points:
            out[e] = sorted(rs, key=lambda r: r["h_over_L"])
    return out


def stiffness_series(rows, min_points: int = 2, by_pour: bool = False) -> tuple[float, list]:
    """(requested h/L, rows sorted by E) for the requested depth holding the most Young's moduli
    (at least `min_points`; ties: the deepest), as in Fig. 3 (h/L = 3.7); (nan, []) if none.
    by_pour: the rows of one pour only (the (depth, pour) holding the most moduli; ties: the
    deepest, then the frictionless pour). One run per modulus (`distinct_runs`: the longest)."""
    by_h = {}
    for r in distinct_runs(rows):
        hl = round(r["depth_requested_over_L"], 2)
        by_h.setdefault((hl, r.get("pour", "")) if by_pour else (hl, ""), []).append(r)
    best = None
    for (hl, p), rs in by_h.items():
        n = len({_key(r["E"]) for r in rs})
        rank = (n, hl, p == "frictionless")
        if n >= min_points and (best is None or rank > best[0]):
            best = (rank, hl, sorted(rs, key=lambda r: r["E"]))
    return (best[1], best[2]) if best else (float("nan"), [])


def field_reference(rows) -> dict:
    """The run Figs. 5-7 draw, among drag_table rows of analysed files (the paper: stiff beads,
    E* > 1e6, at h/L = 3.9, and Fig. 6 compares depths): among the rows with E* > 1e6 (all rows
    if none, or if the rows carry no E_star), the (modulus, pour) analysed at the most
    requested depths (ties: the stiffer modulus, then the pour with the deeper run); of its
    runs, the deepest requested depth, and of those the longest (most turns)."""
    if not rows:
        raise ConfigError(["field_reference: no rows (no analysed file)"])
    stiff = [r for r in rows if r.get("E_star", float("inf")) > 1e6] or list(rows)
    groups = {}
    for r in stiff:
        groups.setdefault((_key(r["E"]), r.get("pour", "")), []).append(r)

    def rank(item):
        (e, _), rs = item
        return (len({_config(r)[2] for r in rs}), e, max(r["h_over_L"] for r in rs))

    _, rs = max(groups.items(), key=rank)
    deepest = max(_config(r)[2] for r in rs)
    return max((r for r in rs if _config(r)[2] == deepest), key=lambda r: (r.get("turns", 0), r["h_over_L"]))


# ---------------------------------------------------------------------------------- fields
def analysis_groups(path: str) -> list[str]:
    """Names of the analysis groups of a run or reduced file (e.g. stationary_rotating)."""
    with _open(path) as h:
        return sorted(h["analysis"].keys()) if "analysis" in h else []


def has_analysis(path: str, groups=(FIRST, STATIONARY)) -> bool:
    return set(groups) <= set(analysis_groups(path))


def _geometry(h):
    scn = json.loads(h.attrs["scenario"])
    L, D, rho = scn["stirrer"]["length"], scn["stirrer"]["diameter"], scn["beads"]["density"]
    return scn, L, D, rho * G * L


def axis_profile(path: str, group: str = STATIONARY) -> dict:
    """Pressure and volume fraction on the central vertical axis from analysis/<group>:
    z [m], z_over_L, depth_over_L (below the free surface), pressure [Pa],
    pressure_dimensionless = P / (rho_g g L), volume_fraction, valid, axis_over_L (stirrer
    axis height / L), h_over_L (measured depth), surface_over_L, z_above_stirrer_over_L and
    pressure_above_stirrer_dimensionless (the first valid point above the stirrer, where
    analysis.py reads `pressure_above_stirrer`; NaN if none), and the group's attributes."""
    with _open(path) as h:
        scn, L, D, scale = _geometry(h)
        if "analysis" not in h or group not in h["analysis"]:
            raise ConfigError([f"{path!r}: no analysis/{group}; run `warpdem analyze {path}` (have {analysis_groups(path)})"])
        g = h["analysis"][group]
        a = g["axis_profile"]
        z = a["z"][:]
        zs = float(_attr(h, "free_surface_height", scn["container"]["height"]))
        out = {"name": scn["name"], "E": scn["beads"]["E"], "E_star": scn["derived"]["E_star"], "z": z, "z_over_L": z / L,
               "depth_over_L": (zs - z) / L, "pressure": a["pressure"][:], "pressure_dimensionless": a["pressure"][:] / scale,
               "volume_fraction": a["volume_fraction"][:], "valid": a["valid"][:].astype(bool), "axis_over_L": scn["derived"]["axis_height"] / L,
               "h_over_L": _attr(h, "depth_over_L"), "surface_over_L": zs / L, "L": L, "D": D, "scale": scale}
        above = np.nonzero(out["valid"] & (z > scn["derived"]["axis_height"] + 0.5 * D))[0]
        out["z_above_stirrer_over_L"] = float(z[above[0]] / L) if len(above) else float("nan")
        out["pressure_above_stirrer_dimensionless"] = float(out["pressure_dimensionless"][above[0]]) if len(above) else float("nan")
        out["attrs"] = {k: _attr(g, k) for k in g.attrs}
        return out


def vertical_cut(path: str, group: str = STATIONARY, normal: str = "y", offset: float = 0.0) -> dict:
    """Fields of analysis/<group> on the vertical plane `normal` = offset [m] (rotating frame:
    "y" is the plane through the stirrer axis, "x" one across it), interpolated linearly between
    the two nearest grid planes (a point is valid where both are). Returns u [m] (x for normal
    "y", y for "x") and z [m] as 2D arrays [i_u, i_z], u_over_L, z_over_L, pressure [Pa],
    pressure_dimensionless = P / (rho_g g L), volume_fraction, stress (.., 3, 3) [Pa],
    stress_plane (.., 2, 2) [Pa] (the in-plane block: (u, z)), valid, axis_over_L, L, D, cell (du, dz) [m]."""
    if normal not in ("x", "y"):
        raise ConfigError([f"normal = {normal!r}: allowed: x, y"])
    with _open(path) as h:
        scn, L, D, scale = _geometry(h)
        if "analysis" not in h or group not in h["analysis"]:
            raise ConfigError([f"{path!r}: no analysis/{group}; run `warpdem analyze {path}` (have {analysis_groups(path)})"])
        g = h["analysis"][group]
        shape = tuple(int(n) for n in g.attrs["grid_shape"])
        pts = g["points"][:].reshape(shape + (3,))
        fields = {"pressure": g["pressure"][:].reshape(shape), "volume_fraction": g["volume_fraction"][:].reshape(shape),
                  "stress": g["stress"][:].reshape(shape + (3, 3)), "valid": g["valid"][:].reshape(shape).astype(bool)}
    ax = 1 if normal == "y" else 0
    coord = pts[0, :, 0, 1] if ax == 1 else pts[:, 0, 0, 0]
    j1 = int(np.clip(np.searchsorted(coord, offset), 1, len(coord) - 1)) if len(coord) > 1 else 0
    j0 = max(j1 - 1, 0)
    w = 0.0 if j0 == j1 else float(np.clip((offset - coord[j0]) / (coord[j1] - coord[j0]), 0.0, 1.0))

    def take(a, j):
        return a[:, j] if ax == 1 else a[j]

    out = {k: (1 - w) * take(v, j0) + w * take(v, j1) for k, v in fields.items() if k != "valid"}
    out["valid"] = take(fields["valid"], j0) & take(fields["valid"], j1) if 0.0 < w < 1.0 else take(fields["valid"], j0 if w == 0.0 else j1)
    p = take(pts, j0)
    iu = 0 if normal == "y" else 1
    u, z = p[..., iu], p[..., 2]
    out.update(u=u, z=z, u_over_L=u / L, z_over_L=z / L, pressure_dimensionless=out["pressure"] / scale,
               stress_plane=out["stress"][..., [iu, 2], :][..., :, [iu, 2]], normal=normal, offset=offset, L=L, D=D, scale=scale,
               axis_over_L=scn["derived"]["axis_height"] / L, name=scn["name"],
               cell=(float(np.diff(u[:, 0]).mean()) if u.shape[0] > 1 else L, float(np.diff(z[0]).mean()) if z.shape[1] > 1 else L))
    return out


def stress_ellipses(cut: dict, z_stride: int = 1, valid_only: bool = True) -> dict:
    """The in-plane section of the stress ellipsoid OM = sigma.n / P (paper eq. 5) at every
    point of a `vertical_cut` with P > 0 (valid ones only unless valid_only is False; every
    `z_stride`-th grid row in z, to space them as in the other direction): centres u_over_L,
    z_over_L; valid; anisotropy (major - minor) / (major + minor); semi-axes major,
    minor (eigenvalues of the in-plane stress over P, dimensionless, major >= minor); angle [deg]
    of the major axis from the u axis; tilt [deg] of the major axis from the vertical (0 to 90);
    pressure_dimensionless (for the colour)."""
    S = cut["stress_plane"]
    P = cut["pressure"]
    ok = (cut["valid"] if valid_only else np.ones_like(cut["valid"])) & (P > 0)
    ok[:, np.arange(ok.shape[1]) % max(1, int(z_stride)) != 0] = False
    lam, vec = np.linalg.eigh(S[ok])  # ascending: column 1 is the major direction
    major = vec[:, :, 1]
    angle = np.degrees(np.arctan2(major[:, 1], major[:, 0]))
    tilt = np.degrees(np.arccos(np.clip(np.abs(major[:, 1]), 0.0, 1.0)))
    a, b = np.abs(lam[:, 1]) / P[ok], np.abs(lam[:, 0]) / P[ok]
    return {"u_over_L": cut["u_over_L"][ok], "z_over_L": cut["z_over_L"][ok], "valid": cut["valid"][ok], "major": a, "minor": b,
            "anisotropy": (a - b) / (a + b), "angle": angle, "tilt": tilt, "pressure_dimensionless": cut["pressure_dimensionless"][ok]}


def bubble_table(paths, group: str = STATIONARY) -> list[dict]:
    """One row per file with analysis/<group> (Fig. 6b and the wall load of Section IV): name, E,
    E_star, h_over_L, axis_over_L, z_drop_over_L, bubble_size_over_L = (z_drop - h_axis) / L
    (NaN without a pressure minimum above the stirrer), pressure_above_stirrer_dimensionless
    = P / (rho_g g L), wall_weight_fraction, snapshots, pour. z_drop is found again in the stored axis
    profile (`analysis.z_drop`), so files analysed before its prominence rule read the same as
    new ones."""
    from warpdem.analysis.fields import z_drop as find_z_drop  # noqa: PLC0415

    rows = []
    for p in paths:
        with _open(p) as h:
            if "analysis" not in h or group not in h["analysis"]:
                continue
            scn, L, D, scale = _geometry(h)
            g = h["analysis"][group]
            a = g["axis_profile"]
            za = scn["derived"]["axis_height"]
            zs = float(_attr(h, "free_surface_height", scn["container"]["height"]))
            z_drop = find_z_drop(a["z"][:], a["pressure"][:], a["valid"][:].astype(bool), za, D, zs, float(_attr(g, "radius")))
            rows.append({"name": scn["name"], "path": str(p), "E": scn["beads"]["E"], "E_star": scn["derived"]["E_star"],
                         "h_over_L": _attr(h, "depth_over_L"), "axis_over_L": za / L,
                         "z_drop_over_L": z_drop / L, "bubble_size_over_L": (z_drop - za) / L,
                         "pressure_above_stirrer_dimensionless": _attr(g, "pressure_above_stirrer") / scale,
                         "wall_weight_fraction": _attr(g, "wall_weight_fraction"), "snapshots": _attr(g, "snapshots", 0),
                         "pour": pour(scn)})
    return sorted(rows, key=lambda r: (r["E"], r["h_over_L"]))


# ---------------------------------------------------------------------------------- contact model
# The paper's Table I as printed (E = 1.5 GPa, nu = 0.45, e = 0.6, d = 1.5 mm, rho_g = 2500):
# particle-particle and particle-cylinder k_n* [N m^-3/2], k_t* [N m^-3/2], gamma_n*, gamma_t*
# [kg s^-1 m^-1/4]. The particle-cylinder k_n* is printed "34 x 10^7", a typo for 34 x 10^6
# (physics.md section 2).
TABLE_I_PRINTED = {"particle-particle": {"kn": 24e6, "kt": 26e6, "gamma_n": 2.6, "gamma_t": 2.7},
                   "particle-cylinder": {"kn": 34e7, "kt": 37e6, "gamma_n": 4.4, "gamma_t": 4.6}}


def table_one(E: float = 1.5e9, nu: float = 0.45, e: float = 0.6, d: float = 1.5e-3, density: float = 2500.0, mu: float = 0.5) -> dict:
    """The coefficients of the paper's Table I from warpdem.engine.materials (LIGGGHTS definitions) for
    beads of modulus E [Pa], Poisson ratio nu, restitution e, diameter d [m] and density [kg/m3]
    against each other and against a cylinder of the same material (R* = d/2, m* = m): per
    contact kind, kn, kt [N m^-3/2], gamma_n, gamma_t [kg s^-1 m^-1/4] (warpdem) and the same
    from the paper's closed-form expressions (`paper_*`), plus E_star = E / (rho_g g d) and
    overlap_weight_over_d, the overlap under one bead's weight over d (how stiff the beads are
    compared with gravity)."""
    from warpdem.engine.materials import Material, MaterialTable, hertz_coefficients  # noqa: PLC0415

    mats = MaterialTable()
    bead = mats.add(Material("bead", E, nu, density))
    cyl = mats.add(Material("cylinder", E, nu))  # the scenario default: the cylinder is made of the beads' material
    mats.set_pair(bead, bead, e=e, mu=mu)
    mats.set_pair(bead, cyl, e=e, mu=mu)
    m = density * math.pi * d**3 / 6
    beta = mats.effective(bead, bead)["beta"]
    kn_pp = E * math.sqrt(d) / (3 * (1 - nu**2))
    kn_pc = 2 * E / (3 * (1 - nu**2)) * math.sqrt(d / 2)
    ratio = 3 * (1 - nu) / (2 - nu)
    paper = {"particle-particle": {"kn": kn_pp, "kt": ratio * kn_pp, "gamma_n": -math.sqrt(5 / 2) * beta * math.sqrt(m * kn_pp),
                                   "gamma_t": -math.sqrt(5 / 3) * beta * math.sqrt(m * ratio * kn_pp)},
             "particle-cylinder": {"kn": kn_pc, "kt": ratio * kn_pc, "gamma_n": -math.sqrt(5) * beta * math.sqrt(math.sqrt(2) * m * kn_pc),
                                   "gamma_t": -math.sqrt(10 / 3) * beta * math.sqrt(math.sqrt(2) * m * ratio * kn_pc)}}
    out = {"E_star": E / (density * G * d), "mass": m, "beta": beta}
    for kind, (other, r_eff, m_eff) in {"particle-particle": (bead, d / 4, m / 2), "particle-cylinder": (cyl, d / 2, m)}.items():
        eff = mats.effective(bead, other)
        c = hertz_coefficients(eff["y_eff"], eff["g_eff"], eff["beta"], r_eff, m_eff)
        c.update({f"paper_{k}": v for k, v in paper[kind].items()})
        c["overlap_weight_over_d"] = (m * G / c["kn"]) ** (2 / 3) / d
        c["y_eff"], c["r_eff"], c["m_eff"] = eff["y_eff"], r_eff, m_eff
        out[kind] = c
    return out


def pair_collision(E: float = 1.5e9, nu: float = 0.45, e: float = 1.0, d: float = 1.5e-3, density: float = 2500.0, v: float = 0.05,
                   steps_per_contact: int = 400, device: str = "cpu") -> dict:
    """Two beads meeting head on at +-v [m/s] without gravity or friction, one step at a time:
    overlap [m] and normal force [N] on bead 0 every step of the contact, with the Hertz closed
    forms for comparison: force_hertz = (4/3) Y* sqrt(R*) delta^1.5, max_overlap_hertz and
    contact_time_hertz [s] (elastic, physics.md section 6), and the measured max_overlap,
    contact_time and restitution (separation over approach speed)."""
    from warpdem.engine.materials import Material, MaterialTable, hertz_contact_time, hertz_max_overlap  # noqa: PLC0415
    from warpdem.engine.model import ModelBuilder  # noqa: PLC0415
    from warpdem.engine.simulation import Simulation  # noqa: PLC0415

    mats = MaterialTable()
    p = mats.add(Material("bead", E, nu, density))
    mats.set_pair(p, p, e=e, mu=0.0)
    R = 0.5 * d
    m = density * math.pi * d**3 / 6
    eff = mats.effective(p, p)
    tc = hertz_contact_time(eff["y_eff"], R / 2, m / 2, 2 * v)
    dt = tc / steps_per_contact
    gap = 2 * v * dt  # they touch after about one step
    b = ModelBuilder(mats, gravity=(0.0, 0.0, 0.0))
    b.add_particle((-R - gap / 2, 0.0, 0.0), R, p, v=(v, 0.0, 0.0))
    b.add_particle((R + gap / 2, 0.0, 0.0), R, p, v=(-v, 0.0, 0.0))
    sim = Simulation(b.finalize(device), dt=dt)
    overlap, force = [], []
    for _ in range(3 * steps_per_contact):
        sim.run(1)
        x = sim.positions()
        delta = 2 * R - float(np.linalg.norm(x[1] - x[0]))
        if delta > 0:
            overlap.append(delta)
            force.append(-float(sim.forces()[0, 0]))  # bead 0 is pushed towards -x
        elif overlap:
            break
    overlap, force = np.array(overlap), np.array(force)
    vel = sim.velocities()
    return {"overlap": overlap, "force": force, "force_hertz": 4.0 / 3.0 * eff["y_eff"] * math.sqrt(R / 2) * np.maximum(overlap, 0.0) ** 1.5,
            "max_overlap": float(overlap.max()), "max_overlap_hertz": hertz_max_overlap(eff["y_eff"], R / 2, m / 2, 2 * v),
            "contact_time": len(overlap) * dt, "contact_time_hertz": tc, "restitution": float((vel[1, 0] - vel[0, 0]) / (2 * v)),
            "dt": dt, "E": E, "e": e, "v": v, "d": d}


# ---------------------------------------------------------------------------------- notebooks
# Small CPU stand-ins for the paper's runs (scenarios/small/nb_*.yaml), by figure.
SMALL = {
    "fig2": ["nb_E5MPa_h0.6L", "nb_E5MPa_h1.25L", "nb_E20MPa_h0.6L", "nb_E20MPa_h1.25L"],
    "fig3": ["nb_E5MPa_h1.25L", "nb_E20MPa_h1.25L"],
    "fig4": ["nb_E5MPa_h0.6L", "nb_E5MPa_h1.25L", "nb_E20MPa_h0.6L", "nb_E20MPa_h1.25L"],
    "fig5": ["nb_E20MPa_h0.6L", "nb_E20MPa_h1.25L"],
    "fig7": ["nb_E20MPa_h1.25L"],
}
ANALYSIS_WINDOWS = ("first-half-turn", "stationary")
ANALYSIS_GRID = (10, 10, 40)  # the paper's grid


def repo_root() -> Path:
    """The source checkout holding this package (scenarios/, results/, notebooks/)."""
    root = Path(__file__).resolve().parents[1]
    if not (root / "scenarios").is_dir():
        raise ConfigError([f"{root}: not a warpdem source checkout (no scenarios/); the notebooks need one (pip install -e .)"])
    return root


def cache_dir() -> Path:
    """Where the notebooks keep their small runs: $WARPDEM_NOTEBOOK_CACHE, else notebooks/_cache/."""
    d = Path(os.environ.get("WARPDEM_NOTEBOOK_CACHE") or repo_root() / "notebooks" / "_cache")
    d.mkdir(parents=True, exist_ok=True)
    return d


def find_results(directory=None) -> list[str]:
    """Complete warpdem files (status `complete`) in `directory` (default results/), sorted."""
    directory = Path(directory) if directory is not None else repo_root() / "results"
    out = []
    for p in sorted(glob.glob(str(directory / "*.h5"))):
        try:
            with _open(p) as h:
                if _attr(h, "status", "") == "complete":
                    out.append(p)
        except ConfigError:
            continue
    return out


@contextlib.contextmanager
def _lock(path):
    """An exclusive lock file, so that notebooks run at the same time share one run."""
    try:
        import fcntl  # noqa: PLC0415
    except ImportError:  # pragma: no cover - not POSIX: no sharing between processes
        yield
        return
    with open(path, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _small_scenario(scenario):
    from warpdem.stirring.config import Scenario  # noqa: PLC0415

    path = Path(scenario)
    if path.suffix not in (".yaml", ".yml"):
        path = repo_root() / "scenarios" / "small" / f"{scenario}.yaml"
    return path, Scenario.from_yaml(str(path))


def cached_path(scenario: str, cache=None) -> Path:
    """Where small_run keeps `scenario`: <cache>/<name>-<key>.h5, the key hashing the scenario's
    keys, the analysis settings and the warpdem version (a changed scenario runs again)."""
    from warpdem import __version__  # noqa: PLC0415

    _, scn = _small_scenario(scenario)
    key = hashlib.sha1(json.dumps({"scenario": scn.user_keys(), "windows": ANALYSIS_WINDOWS, "grid": ANALYSIS_GRID, "version": __version__},
                                  sort_keys=True).encode()).hexdigest()[:10]
    cache = Path(cache) if cache is not None else cache_dir()
    return cache / f"{scn.resolved['name']}-{key}.h5"


def small_run(scenario: str, cache=None, device: str = "cpu", log=print) -> str:
    """The reduced, analysed file of a small scenario (a name from scenarios/small/ or a YAML
    path), run on `device` into `cache` (default cache_dir()) on first use and found there
    afterwards (cached_path). Runs through Scenario.run, analyses with analysis.analyze (windows
    first-half-turn and stationary, rotating frame, 10x10x40, R = 2 d) as `warpdem analyze`
    does, then reduce(); the full run file is deleted."""
    from warpdem.analysis.fields import analyze  # noqa: PLC0415
    from warpdem.stirring.runner import Log  # noqa: PLC0415

    path, scn = _small_scenario(scenario)
    out = cached_path(str(path), cache)
    if out.exists():
        return str(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with _lock(str(out) + ".lock"):
        if out.exists():  # another process ran it while we waited
            return str(out)
        full = out.with_suffix(".run.h5")
        t0 = time.perf_counter()
        c0 = time.process_time()
        log(f"running {path.name} on {device} (cached as {out})")
        scn.run(str(full), device=device, log=Log(30.0, sys.stdout))
        for w in ANALYSIS_WINDOWS:
            analyze(str(full), window=w, frame="rotating", grid_shape=ANALYSIS_GRID, radius="2d", device=device, log=log, vti=False)
        reduce(str(full), str(out))
        for p in (full, Path(str(full) + ".ckpt")):
            if p.exists():
                p.unlink()
        log(f"{scn.resolved['name']}: {time.perf_counter() - t0:.0f} s wall, {time.process_time() - c0:.0f} s CPU")
    return str(out)


def _has_what(figure, paths) -> bool:
    if not paths:
        return False
    if figure in ("fig2", "fig4"):
        return bool(depth_series(drag_table(paths)))
    if figure == "fig3":
        return bool(stiffness_series(drag_table(paths))[1])
    return any(has_analysis(p) for p in paths)


def notebook_paths(figure: str, log=print) -> tuple[list[str], str]:
    """(files, source) a notebook draws `figure` from ("fig2", "fig3", "fig4", "fig5" (Figs. 5
    and 6), "fig7"): the complete files in results/ when they hold what the figure needs (a
    depth series, a stiffness series, or first-half-turn and stationary analyses) and
    WARPDEM_NOTEBOOK_SMALL is not 1, source "results"; else the small CPU runs of SMALL[figure],
    run on first use into cache_dir(), source "small"."""
    if figure not in SMALL:
        raise ConfigError([f"figure = {figure!r}: allowed: {', '.join(SMALL)}"])
    small = os.environ.get("WARPDEM_NOTEBOOK_SMALL", "") == "1"
    if not small:
        found = find_results()
        if _has_what(figure, found):
            log(f"{figure}: {len(found)} files from {repo_root() / 'results'}")
            return found, "results"
        log(f"{figure}: results/ has {len(found)} complete files, not enough for this figure: using the small CPU runs")
    else:
        log(f"{figure}: WARPDEM_NOTEBOOK_SMALL=1: using the small CPU runs")
    return [small_run(name, log=log) for name in SMALL[figure]], "small"
