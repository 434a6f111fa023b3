"""Measurements of the bed and of the drag: free surface, packing fractions, drag windows.

All take plain arrays (bead centres [m], turns, drag [N]) and the geometry in SI units.
"""

from __future__ import annotations

import math

import numpy as np

FIRST_BIN_TURNS = 0.125  # bins of the first-half-turn standard deviation [turn]
STATIONARY_BIN_TURNS = 0.5  # bins of the stationary standard deviation [turn], for windows of >= 1 turn


def free_surface(x: np.ndarray, d: float, container_radius: float) -> float:
    """Mean over 2 d x 2 d columns (inside 0.8 R) of the highest bead top [m]."""
    sel = np.hypot(x[:, 0], x[:, 1]) < 0.8 * container_radius
    cell = 2 * d
    ij = np.floor(x[sel, :2] / cell).astype(np.int64)
    key = ij[:, 0] * 100003 + ij[:, 1]
    order = np.argsort(key)
    key, top = key[order], x[sel, 2][order] + 0.5 * d
    starts = np.r_[0, np.nonzero(np.diff(key))[0] + 1]
    return float(np.maximum.reduceat(top, starts).mean())


def packing_fraction(
    x: np.ndarray, z_surface: float, d: float, container_radius: float, axis_height: float, stirrer_diameter: float
) -> float:
    """Bead volume (by centres) over the volume of r < 0.8 R, 3 d < z < z_s - 3 d, leaving out
    the horizontal band |z - z_axis| < D/2 + 3 d that the stirrer sweeps; NaN when less than
    4 d of height remains."""
    R = container_radius
    band = 0.5 * stirrer_diameter + 3 * d
    lo, hi = 3 * d, z_surface - 3 * d
    sel = (np.hypot(x[:, 0], x[:, 1]) < 0.8 * R) & (x[:, 2] > lo) & (x[:, 2] < hi) & (np.abs(x[:, 2] - axis_height) >= band)
    height = (hi - lo) - max(0.0, min(hi, axis_height + band) - max(lo, axis_height - band))
    vol = math.pi * (0.8 * R) ** 2 * height
    return float(np.sum(sel) * math.pi * d**3 / 6 / vol) if height > 4 * d else float("nan")


def packing_fraction_text(phi: float) -> str:
    """`packing_fraction`'s value for a log line: "0.593 (bulk)", or why it is NaN."""
    if math.isfinite(phi):
        return f"{phi:.3f} (bulk)"
    return "n/a in bulk (less than 4 d of bed between the 3 d margins, outside the stirrer's band)"


def global_packing_fraction(
    n: int, z_surface: float, d: float, container_radius: float, stirrer_diameter: float, stirrer_length: float
) -> float:
    """Bead volume over the container volume below the free surface minus the stirrer's."""
    vol = math.pi * container_radius**2 * z_surface - math.pi * (0.5 * stirrer_diameter) ** 2 * stirrer_length
    return n * math.pi * d**3 / 6 / vol


def bed(
    x: np.ndarray, d: float, container_radius: float, axis_height: float, stirrer_diameter: float, stirrer_length: float
) -> dict:
    """Bead count, free surface [m], packing fractions (bulk, global), axis depth h [m] and h/L."""
    zs = free_surface(x, d, container_radius)
    depth = zs - axis_height
    return {
        "bead_count": int(len(x)),
        "free_surface_height": zs,
        "packing_fraction": packing_fraction(x, zs, d, container_radius, axis_height, stirrer_diameter),
        "packing_fraction_global": global_packing_fraction(len(x), zs, d, container_radius, stirrer_diameter, stirrer_length),
        "depth": depth,
        "depth_over_L": depth / stirrer_length,
    }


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


def drag_summary(
    turns: np.ndarray, drag: np.ndarray, turns_total: float, stationary_turns: float, drag_scale: float, packing: float
) -> dict:
    """The drag means of the first half turn and of the stationary window [N], their values over
    drag_scale = rho_g g L^2 D and over phi drag_scale (`_bulk`, phi = `packing`), and the
    standard error of each mean over the window's bins (`_spread`, bins of `_spread_bin_turns`)."""
    sels = windows(turns_total, stationary_turns, turns)
    out = {}
    for window in ("first_half_turn", "stationary"):
        name, sel = "drag_" + window, sels[window]
        val = float(drag[sel].mean()) if sel.any() else float("nan")
        out[name] = val
        out[name + "_dimensionless"] = val / drag_scale
        out[name + "_dimensionless_bulk"] = val / (drag_scale * packing)
        w = bin_width(window, stationary_turns)
        _, per = binned(turns, drag, w, sel)
        out[name + "_spread"] = float(np.std(per) / math.sqrt(len(per))) if len(per) > 1 else float("nan")
        out[name + "_spread_bin_turns"] = w
    return out
